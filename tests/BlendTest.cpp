// The blend family (porter_duff, blend_equation, blend, and over's opacity/mask): every mode and
// operator on the GPU against the fp64 reference in both working formats, a grid of edge values
// (0, tiny, 0.5, 1, 2 for colour and alpha) that must stay finite and match the reference,
// Porter–Duff identities, opacity/mask rules, and a few values worked out by hand from the W3C
// formulas (so that the GPU and the reference cannot share a mistake unseen).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

const std::vector<std::string> kModes = {
    "normal",     "multiply",   "screen",     "overlay",   "darken", "lighten",    "color_dodge", "color_burn",
    "hard_light", "soft_light", "difference", "exclusion", "hue",    "saturation", "color",       "luminosity"};
const std::vector<std::string> kOps = {"clear",   "src",     "dst",      "src_over", "dst_over", "src_in", "dst_in",
                                       "src_out", "dst_out", "src_atop", "dst_atop", "xor",      "plus"};
const std::vector<std::string> kEquations = {"add", "subtract", "reverse_subtract", "min", "max"};
const std::vector<std::string> kFactors = {"zero",           "one",
                                           "src_color",      "one_minus_src_color",
                                           "dst_color",      "one_minus_dst_color",
                                           "src_alpha",      "one_minus_src_alpha",
                                           "dst_alpha",      "one_minus_dst_alpha",
                                           "constant_color", "one_minus_constant_color",
                                           "constant_alpha", "one_minus_constant_alpha"};

// The grid's values, for colour (premultiplied, so colour may exceed alpha: straight colours up
// to 2/tiny) and for alpha alike.
std::vector<float> gridValues(float tiny) { return {0.0f, tiny, 0.5f, 1.0f, 2.0f}; }

// 125×125: the source varies along x, the backdrop along y, so every pixel is one combination of
// (cs.r, cs.g, αs) × (cb.r, cb.g, αb) over the 5 values; blue = value[(2·ir − ig) mod 5], which is
// grey (r = g = b) whenever ir = ig, so SetSat's Cmax = Cmin case is in the grid too.
ImageF gridImage(bool backdrop, float tiny) {
    const auto v = gridValues(tiny);
    ImageF img(125, 125);
    for (int y = 0; y < 125; ++y)
        for (int x = 0; x < 125; ++x) {
            int i = backdrop ? y : x;
            int ir = i % 5, ig = (i / 5) % 5, ia = i / 25;
            float* p = img.at(x, y);
            p[0] = v[ir];
            p[1] = v[ig];
            p[2] = v[(2 * ir - ig + 5) % 5];
            p[3] = v[ia];
        }
    return img;
}

// Built-ins + `pattern` (as in tests/TestNodes) + `blend_grid` (the edge-value grid above).
const NodeRegistry& blendTestNodes() {
    static const NodeRegistry registry = [] {
        NodeRegistry r;
        registerBuiltinNodes(r);
        NodeType p;
        p.name = "pattern";
        p.family = "test";
        p.description = "deterministic premultiplied RGBA noise (tests only)";
        p.params = {intParam("seed", 1, 0, 1e9, "random seed"), intParam("width", 0, 0, 4096, "0: graph width"),
                    intParam("height", 0, 0, 4096, "0: graph height")};
        p.toleranceFloat = 0;
        p.toleranceHalf = 5e-4;
        p.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            Size s = c.settings.size;
            if (auto w = c.params.getInt("width")) s.width = int(w);
            if (auto h = c.params.getInt("height")) s.height = int(h);
            return std::vector<Size>{s};
        };
        p.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), test::patternImage(c.output().size, c.params().getInt("seed")));
        };
        p.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{test::patternImage(c.outputSizes[0], c.params.getInt("seed")).cast<double>()};
        };
        r.add(std::move(p));

        NodeType g;
        g.name = "blend_grid";
        g.family = "test";
        g.description = "125x125 grid of edge values for blend tests (tests only)";
        g.params = {boolParam("backdrop", false, "vary along y (backdrop) instead of x (source)"),
                    floatParam("tiny", 1e-8, 0, 1, "the small non-zero value of the grid")};
        g.toleranceFloat = 0;
        g.toleranceHalf = 0;  // used with half-representable values only
        g.outputSizes = [](const SizeContext&) -> Result<std::vector<Size>> { return std::vector<Size>{{125, 125}}; };
        g.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), gridImage(c.params().getBool("backdrop"), float(c.params().getFloat("tiny"))));
        };
        g.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{
                gridImage(c.params.getBool("backdrop"), float(c.params.getFloat("tiny"))).cast<double>()};
        };
        r.add(std::move(g));
        return r;
    }();
    return registry;
}

// fg: pattern seed 3 (48×40, smaller than bg, so the transparent-outside rule is exercised);
// bg: pattern seed 4 (64×48); `node` of `type` blends them; with `withMask`, a pattern mask
// (seed 5, 56×30) is connected too.
Graph patternGraph(const std::string& type, bool withMask = false) {
    Graph g(blendTestNodes());
    g.settings().size = {64, 48};
    EXPECT_TRUE(g.addNode("pattern", "fg").ok());
    EXPECT_TRUE(g.setParam("fg", "seed", std::int64_t(3)).ok());
    EXPECT_TRUE(g.setParam("fg", "width", std::int64_t(48)).ok());
    EXPECT_TRUE(g.setParam("fg", "height", std::int64_t(40)).ok());
    EXPECT_TRUE(g.addNode("pattern", "bg").ok());
    EXPECT_TRUE(g.setParam("bg", "seed", std::int64_t(4)).ok());
    EXPECT_TRUE(g.addNode(type, "node").ok());
    EXPECT_TRUE(g.connect({"fg"}, "node", "fg").ok());
    EXPECT_TRUE(g.connect({"bg"}, "node", "bg").ok());
    if (withMask) {
        EXPECT_TRUE(g.addNode("pattern", "mask").ok());
        EXPECT_TRUE(g.setParam("mask", "seed", std::int64_t(5)).ok());
        EXPECT_TRUE(g.setParam("mask", "width", std::int64_t(56)).ok());
        EXPECT_TRUE(g.setParam("mask", "height", std::int64_t(30)).ok());
        EXPECT_TRUE(g.connect({"mask"}, "node", "mask").ok());
    }
    return g;
}

ImageF render(const Graph& g, const std::string& out) {
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {PortRef::parse(out)});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (!st.ok()) return {};
    auto img = ev.read(PortRef::parse(out));
    EXPECT_TRUE(img.ok());
    return img.ok() ? *img : ImageF{};
}

ImageD reference(const Graph& g, const std::string& out) {
    auto r = evaluateReference(g, {PortRef::parse(out)});
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? (*r)[0] : ImageD{};
}

double maxAbsDiff(const ImageF& a, const ImageF& b) {
    EXPECT_EQ(a.size(), b.size());
    if (a.size() != b.size()) return INFINITY;
    double m = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) m = std::max(m, double(std::abs(a.pixels[i] - b.pixels[i])));
    return m;
}

}  // namespace

// --- every mode / operator / equation against the fp64 reference ------------------------------

GPU_TEST(BlendModes, EveryModeMatchesReferenceInBothFormats) {
    for (const auto& mode : kModes) {
        SCOPED_TRACE(mode);
        std::printf("mode %s\n", mode.c_str());
        Graph g = patternGraph("blend");
        must(g.setParam("node", "mode", mode));
        auto errors = test::checkAgainstReference(g, "node", "blend");
        // The node's half tolerance is set by the ill-conditioned modes (quotients near their
        // poles, SetSat of near-grey colours); the others must do as well as plain over.
        if (mode != "color_dodge" && mode != "color_burn" && mode != "saturation")
            for (const auto& e : errors)
                if (e.format == gpu::Format::RGBA16F) EXPECT_LE(e.error.maxRel, 2e-3) << mode;
    }
}

GPU_TEST(BlendModes, StraightInputsOpacityAndMaskMatchReference) {
    for (const auto& mode : kModes) {
        SCOPED_TRACE(mode);
        std::printf("mode %s (straight inputs, opacity 0.7, mask)\n", mode.c_str());
        Graph g = patternGraph("blend", true);
        must(g.setParam("node", "mode", mode));
        must(g.setParam("node", "fg_straight", true));
        must(g.setParam("node", "bg_straight", true));
        must(g.setParam("node", "opacity", 0.7));
        test::checkAgainstReference(g, "node", "blend");
    }
}

GPU_TEST(BlendPorterDuff, EveryOperatorMatchesReferenceInBothFormats) {
    for (const auto& op : kOps) {
        SCOPED_TRACE(op);
        std::printf("operator %s\n", op.c_str());
        Graph g = patternGraph("porter_duff");
        must(g.setParam("node", "operator", op));
        test::checkAgainstReference(g, "node", "porter_duff");
        Graph m = patternGraph("porter_duff", true);
        must(m.setParam("node", "operator", op));
        must(m.setParam("node", "opacity", 0.6));
        test::checkAgainstReference(m, "node", "porter_duff");
    }
}

GPU_TEST(BlendEquation, EveryEquationAndFactorMatchesReferenceInBothFormats) {
    const std::vector<double> constant{0.3, 0.6, 0.9, 0.4};
    for (const auto& eq : kEquations) {
        SCOPED_TRACE(eq);
        std::printf("equation %s\n", eq.c_str());
        Graph g = patternGraph("blend_equation");
        must(g.setParam("node", "equation", eq));
        test::checkAgainstReference(g, "node", "blend_equation");
    }
    // Each factor as source factor (against a fixed destination factor) and as destination
    // factor, with the subtracting equations too so that a sign slip shows.
    for (const auto& f : kFactors) {
        SCOPED_TRACE(f);
        std::printf("factor %s\n", f.c_str());
        Graph g = patternGraph("blend_equation");
        must(g.setParam("node", "constant", constant));
        must(g.setParam("node", "src_factor", f));
        must(g.setParam("node", "dst_factor", std::string("one_minus_dst_color")));
        test::checkAgainstReference(g, "node", "blend_equation");
        must(g.setParam("node", "src_factor", std::string("dst_alpha")));
        must(g.setParam("node", "dst_factor", f));
        must(g.setParam("node", "equation", std::string("reverse_subtract")));
        test::checkAgainstReference(g, "node", "blend_equation");
        must(g.setParam("node", "equation", std::string("subtract")));
        test::checkAgainstReference(g, "node", "blend_equation");
    }
    // Separate alpha equation and factors (glBlendFuncSeparate / glBlendEquationSeparate), with
    // opacity and a mask.
    Graph g = patternGraph("blend_equation", true);
    must(g.setParam("node", "constant", constant));
    must(g.setParam("node", "src_factor", std::string("src_alpha")));
    must(g.setParam("node", "dst_factor", std::string("constant_color")));
    must(g.setParam("node", "src_alpha_factor", std::string("one_minus_constant_alpha")));
    must(g.setParam("node", "dst_alpha_factor", std::string("src_color")));
    must(g.setParam("node", "alpha_equation", std::string("max")));
    must(g.setParam("node", "opacity", 0.8));
    test::checkAgainstReference(g, "node", "blend_equation");
}

GPU_TEST(BlendOver, OpacityMaskAndStraightInputsMatchReference) {
    Graph g = patternGraph("over", true);
    must(g.setParam("node", "opacity", 0.35));
    test::checkAgainstReference(g, "node", "over");
    must(g.setParam("node", "fg_straight", true));
    must(g.setParam("node", "bg_straight", true));
    test::checkAgainstReference(g, "node", "over");
}

// --- edge values ----------------------------------------------------------------------------

// Renders `node` over the grid in `format` and compares with the reference: every value finite
// and within the node's tolerance (scaled). In half, values whose reference exceeds the largest
// half (65504) cannot be stored and are only required not to be NaN.
void checkGrid(Graph& g, const std::string& type, gpu::Format format, const std::string& what) {
    g.settings().format = format;
    const NodeType* t = g.registry().find(type);
    ImageF gpuImg = render(g, "node");
    ImageD ref = reference(g, "node");
    ASSERT_EQ(gpuImg.size(), ref.size());
    const double tol = format == gpu::Format::RGBA32F ? t->toleranceFloat : t->toleranceHalf;
    double worst = 0;
    int nonFinite = 0, refNonFinite = 0, overflow = 0, bad = 0;
    std::size_t worstAt = 0;
    for (std::size_t i = 0; i < ref.pixels.size(); ++i) {
        double r = ref.pixels[i], v = gpuImg.pixels[i];
        if (!std::isfinite(r)) ++refNonFinite;
        if (format == gpu::Format::RGBA16F && std::abs(r) > 65504.0) {
            ++overflow;
            if (std::isnan(v)) ++nonFinite;
            continue;
        }
        if (!std::isfinite(v)) {
            ++nonFinite;
            continue;
        }
        double e = std::abs(v - r) / std::max(1.0, std::abs(r));
        if (e > tol) ++bad;
        if (e > worst) worst = e, worstAt = i;
    }
    std::printf("[grid] %-14s %-5s %-22s max rel %.3g (tolerance %.3g)%s\n", type.c_str(), gpu::formatName(format),
                what.c_str(), worst, tol, overflow ? "  (some values beyond the half range)" : "");
    EXPECT_EQ(refNonFinite, 0) << what << ": the reference itself made NaN/Inf";
    EXPECT_EQ(nonFinite, 0) << what << " in " << gpu::formatName(format);
    std::size_t px = worstAt / 4;
    EXPECT_EQ(bad, 0) << what << " in " << gpu::formatName(format) << ": worst " << worst << " at pixel (" << px % 125
                      << ", " << px / 125 << ") channel " << worstAt % 4 << ": gpu " << gpuImg.pixels[worstAt]
                      << ", ref " << ref.pixels[worstAt];
}

Graph gridGraph(const std::string& type, double tiny) {
    Graph g(blendTestNodes());
    EXPECT_TRUE(g.addNode("blend_grid", "fg").ok());
    EXPECT_TRUE(g.setParam("fg", "tiny", tiny).ok());
    EXPECT_TRUE(g.addNode("blend_grid", "bg").ok());
    EXPECT_TRUE(g.setParam("bg", "tiny", tiny).ok());
    EXPECT_TRUE(g.setParam("bg", "backdrop", true).ok());
    EXPECT_TRUE(g.addNode(type, "node").ok());
    EXPECT_TRUE(g.connect({"fg"}, "node", "fg").ok());
    EXPECT_TRUE(g.connect({"bg"}, "node", "bg").ok());
    return g;
}

GPU_TEST(BlendModes, EdgeValueGridIsFiniteAndMatchesReference) {
    // fp32 with tiny = 1e-8 (straight colours up to 2e8); fp16 with tiny = 2^-24, the smallest
    // half, so that the GPU sees exactly the values the reference sees.
    for (const auto& mode : kModes) {
        SCOPED_TRACE(mode);
        for (bool straight : {false, true}) {
            Graph g = gridGraph("blend", 1e-8);
            must(g.setParam("node", "mode", mode));
            must(g.setParam("node", "fg_straight", straight));
            must(g.setParam("node", "bg_straight", straight));
            checkGrid(g, "blend", gpu::Format::RGBA32F, mode + (straight ? " straight" : ""));
            Graph h = gridGraph("blend", std::ldexp(1.0, -24));
            must(h.setParam("node", "mode", mode));
            must(h.setParam("node", "fg_straight", straight));
            must(h.setParam("node", "bg_straight", straight));
            checkGrid(h, "blend", gpu::Format::RGBA16F, mode + (straight ? " straight" : ""));
        }
    }
}

GPU_TEST(BlendPorterDuff, EdgeValueGridIsFiniteAndMatchesReference) {
    for (const auto& op : kOps) {
        Graph g = gridGraph("porter_duff", 1e-8);
        must(g.setParam("node", "operator", op));
        checkGrid(g, "porter_duff", gpu::Format::RGBA32F, op);
    }
}

GPU_TEST(BlendModes, GridHalfValuesReachTheGpuExactly) {
    // The half grid relies on its values being representable; check that the upload keeps them.
    Graph g = gridGraph("blend", std::ldexp(1.0, -24));
    g.settings().format = gpu::Format::RGBA16F;
    ImageF img = render(g, "fg");
    ImageF want = gridImage(false, float(std::ldexp(1.0, -24)));
    EXPECT_EQ(maxAbsDiff(img, want), 0.0);
}

// --- Porter–Duff algebra --------------------------------------------------------------------

// Every operator from Porter & Duff's own construction (1984, section 4), not from a factor
// table: a pixel's coverage splits into the regions where only the source covers it
// (αs·(1 − αb)), only the backdrop (αb·(1 − αs)), and both (αs·αb); each operator shows, in each
// region, the source's colour, the backdrop's or nothing (their table 1, written here as which
// picture each region shows). With premultiplied colour, a region showing the source adds
// cs·(its area)/αs. `plus` is their "plus": the sum. fp32 on the GPU against this, in double.
GPU_TEST(BlendPorterDuff, EveryOperatorIsItsRegionsOfPorterAndDuff) {
    struct Regions {
        const char* op;
        char sourceOnly, backdropOnly, both;  // 'S' source, 'B' backdrop, 0 nothing
    };
    const Regions table[] = {{"clear", 0, 0, 0},          {"src", 'S', 0, 'S'},        {"dst", 0, 'B', 'B'},
                             {"src_over", 'S', 'B', 'S'}, {"dst_over", 'S', 'B', 'B'}, {"src_in", 0, 0, 'S'},
                             {"dst_in", 0, 0, 'B'},       {"src_out", 'S', 0, 0},      {"dst_out", 0, 'B', 0},
                             {"src_atop", 0, 'B', 'S'},   {"dst_atop", 'S', 0, 'B'},   {"xor", 'S', 'B', 0}};
    Graph base(blendTestNodes());
    base.settings().size = {64, 48};
    must(base.addNode("pattern", "fg"));
    must(base.setParam("fg", "seed", std::int64_t(3)));
    must(base.addNode("pattern", "bg"));
    must(base.setParam("bg", "seed", std::int64_t(4)));
    const ImageF fg = render(base, "fg"), bg = render(base, "bg");
    ASSERT_EQ(fg.size(), bg.size());
    auto composite = [&](const std::string& op) {
        Graph g = base;
        must(g.addNode("porter_duff", "node"));
        must(g.setParam("node", "operator", op));
        must(g.connect({"fg"}, "node", "fg"));
        must(g.connect({"bg"}, "node", "bg"));
        return render(g, "node");
    };
    int checked = 0;
    for (const Regions& r : table) {
        SCOPED_TRACE(r.op);
        const ImageF got = composite(r.op);
        ASSERT_EQ(got.size(), bg.size());
        double worst = 0;
        for (int y = 0; y < bg.height; ++y)
            for (int x = 0; x < bg.width; ++x) {
                const float* s = fg.at(x, y);
                const float* b = bg.at(x, y);
                const double as = s[3], ab = b[3];
                const double onlyS = as * (1 - ab), onlyB = ab * (1 - as), both = as * ab;
                for (int c = 0; c < 4; ++c) {
                    // Straight colour times area; premultiplied: cs / αs · area (0 where αs is 0:
                    // the region is then empty too).
                    auto shown = [&](char who, double area) {
                        if (who == 'S') return as > 0 ? double(s[c]) / as * area : 0.0;
                        if (who == 'B') return ab > 0 ? double(b[c]) / ab * area : 0.0;
                        return 0.0;
                    };
                    const double want = shown(r.sourceOnly, onlyS) + shown(r.backdropOnly, onlyB) + shown(r.both, both);
                    worst = std::max(worst, std::abs(double(got.at(x, y)[c]) - want) / std::max(1.0, std::abs(want)));
                }
            }
        EXPECT_LE(worst, 1e-6) << r.op;
        ++checked;
    }
    EXPECT_EQ(checked, 12);
    // plus: the sum, unclamped.
    const ImageF got = composite("plus");
    double worst = 0;
    for (std::size_t i = 0; i < got.pixels.size(); ++i)
        worst = std::max(worst, std::abs(double(got.pixels[i]) - (double(fg.pixels[i]) + double(bg.pixels[i]))));
    EXPECT_LE(worst, 1e-6);
}

GPU_TEST(BlendPorterDuff, SrcOverEqualsOver) {
    Graph g = patternGraph("porter_duff");
    must(g.addNode("over", "over"));
    must(g.connect({"fg"}, "over", "fg"));
    must(g.connect({"bg"}, "over", "bg"));
    ImageF pd = render(g, "node"), over = render(g, "over");
    EXPECT_LE(maxAbsDiff(pd, over), 2.4e-7) << "same arithmetic up to fused multiply-adds";
    ImageD rpd = reference(g, "node"), rover = reference(g, "over");
    for (std::size_t i = 0; i < rpd.pixels.size(); ++i) ASSERT_NEAR(rpd.pixels[i], rover.pixels[i], 1e-15);
}

GPU_TEST(BlendPorterDuff, DstOverIsSrcOverWithInputsSwapped) {
    Graph g(blendTestNodes());
    g.settings().size = {40, 32};
    must(g.addNode("pattern", "a"));
    must(g.setParam("a", "seed", std::int64_t(11)));
    must(g.addNode("pattern", "b"));
    must(g.setParam("b", "seed", std::int64_t(12)));
    must(g.addNode("porter_duff", "dst_over"));
    must(g.setParam("dst_over", "operator", std::string("dst_over")));
    must(g.connect({"a"}, "dst_over", "fg"));
    must(g.connect({"b"}, "dst_over", "bg"));
    must(g.addNode("porter_duff", "src_over"));
    must(g.connect({"b"}, "src_over", "fg"));
    must(g.connect({"a"}, "src_over", "bg"));
    EXPECT_LE(maxAbsDiff(render(g, "dst_over"), render(g, "src_over")), 2.4e-7);
    ImageD x = reference(g, "dst_over"), y = reference(g, "src_over");
    for (std::size_t i = 0; i < x.pixels.size(); ++i) ASSERT_NEAR(x.pixels[i], y.pixels[i], 1e-15);
}

GPU_TEST(BlendPorterDuff, ClearGivesZeroAndXorOfOpaqueImagesGivesZero) {
    Graph g(blendTestNodes());
    g.settings().size = {24, 16};
    must(g.addNode("pattern", "a"));
    must(g.addNode("pattern", "b"));
    must(g.setParam("b", "seed", std::int64_t(2)));
    must(g.addNode("porter_duff", "clear"));
    must(g.setParam("clear", "operator", std::string("clear")));
    must(g.connect({"a"}, "clear", "fg"));
    must(g.connect({"b"}, "clear", "bg"));
    // Two opaque, varied images: the pattern's colour with alpha exactly 1, made with
    // blend_equation (RGB: src·1 + dst·0; alpha: src·0 + dst·1 of an opaque constant).
    for (const char* id : {"1", "2"}) {
        std::string c = std::string("o") + id, o = std::string("opaque") + id;
        must(g.addNode("constant", c));
        must(g.setParam(c, "color", std::vector<double>{0.9, 0.2, 0.4, 1.0}));
        must(g.addNode("blend_equation", o));
        must(g.setParam(o, "dst_factor", std::string("zero")));
        must(g.setParam(o, "src_alpha_factor", std::string("zero")));
        must(g.setParam(o, "dst_alpha_factor", std::string("one")));
        must(g.connect({id[0] == '1' ? "a" : "b"}, o, "fg"));
        must(g.connect({c}, o, "bg"));
    }
    must(g.addNode("porter_duff", "xor"));
    must(g.setParam("xor", "operator", std::string("xor")));
    must(g.connect({"opaque1"}, "xor", "fg"));
    must(g.connect({"opaque2"}, "xor", "bg"));
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        g.settings().format = fmt;
        ImageF o1 = render(g, "opaque1");
        for (int i = 3; i < int(o1.pixels.size()); i += 4) ASSERT_EQ(o1.pixels[i], 1.0f) << "opaque";
        EXPECT_GT(maxAbsDiff(o1, render(g, "opaque2")), 0.1) << "two different images";
        for (const char* out : {"clear", "xor"}) {
            ImageF img = render(g, out);
            ASSERT_EQ(img.size(), (Size{24, 16}));
            for (float v : img.pixels) ASSERT_EQ(v, 0.0f) << out << " in " << gpu::formatName(fmt);
            ImageD ref = reference(g, out);
            for (double v : ref.pixels) ASSERT_EQ(v, 0.0) << out << " (reference)";
        }
    }
}

// --- opacity and mask -----------------------------------------------------------------------

GPU_TEST(BlendOpacity, ZeroOpacityReturnsBgExactly) {
    auto bg = test::patternImage({64, 48}, 4);
    auto check = [&](Graph& g, const std::string& what) {
        must(g.setParam("node", "opacity", 0.0));
        for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            g.settings().format = fmt;
            ImageF out = render(g, "node");
            ImageF want = render(g, "bg");  // bg as the GPU holds it in this format
            EXPECT_EQ(maxAbsDiff(out, want), 0.0) << what << " in " << gpu::formatName(fmt);
        }
        ImageD ref = reference(g, "node");
        for (std::size_t i = 0; i < ref.pixels.size(); ++i)
            ASSERT_EQ(ref.pixels[i], double(bg.pixels[i])) << what << " (reference)";
    };
    for (const auto& mode : kModes) {
        Graph g = patternGraph("blend", true);
        must(g.setParam("node", "mode", mode));
        check(g, "blend " + mode);
    }
    for (const auto& op : kOps) {
        Graph g = patternGraph("porter_duff");
        must(g.setParam("node", "operator", op));
        check(g, "porter_duff " + op);
    }
    for (const auto& eq : kEquations) {
        Graph g = patternGraph("blend_equation");
        must(g.setParam("node", "equation", eq));
        check(g, "blend_equation " + eq);
    }
    Graph over = patternGraph("over", true);
    check(over, "over");
}

GPU_TEST(BlendMask, TransparentMaskReturnsBgAndPartialMaskInterpolates) {
    for (const std::string type : {"blend", "porter_duff", "blend_equation", "over"}) {
        SCOPED_TRACE(type);
        Graph g = patternGraph(type);
        if (type == "blend") must(g.setParam("node", "mode", std::string("difference")));
        if (type == "porter_duff") must(g.setParam("node", "operator", std::string("xor")));
        // A 20×16 mask of alpha 0: bg everywhere (inside the mask by its alpha, outside because
        // the mask counts as transparent there).
        must(g.addNode("constant", "m0"));
        must(g.setParam("m0", "color", std::vector<double>{1, 1, 1, 0}));
        must(g.setParam("m0", "width", std::int64_t(20)));
        must(g.setParam("m0", "height", std::int64_t(16)));
        must(g.connect({"m0"}, "node", "mask"));
        ImageF bg = render(g, "bg");
        EXPECT_EQ(maxAbsDiff(render(g, "node"), bg), 0.0) << "mask alpha 0";
        // An opaque 20×16 mask: the full result inside, bg outside.
        must(g.setParam("m0", "color", std::vector<double>{0, 0, 0, 1}));
        ImageF masked = render(g, "node");
        must(g.disconnect("node", "mask"));
        ImageF full = render(g, "node");
        for (int y = 0; y < 48; ++y)
            for (int x = 0; x < 64; ++x)
                for (int k = 0; k < 4; ++k) {
                    float want = (x < 20 && y < 16) ? full.at(x, y)[k] : bg.at(x, y)[k];
                    ASSERT_EQ(masked.at(x, y)[k], want) << x << "," << y;
                }
        // A mask of alpha 0.5 with opacity 0.5 is a quarter of the way from bg to the result.
        must(g.connect({"m0"}, "node", "mask"));
        must(g.setParam("m0", "color", std::vector<double>{0, 0, 0, 0.5}));
        must(g.setParam("node", "opacity", 0.5));
        ImageF quarter = render(g, "node");
        for (int y = 0; y < 16; ++y)
            for (int x = 0; x < 20; ++x)
                for (int k = 0; k < 4; ++k) {
                    double want = 0.75 * bg.at(x, y)[k] + 0.25 * full.at(x, y)[k];
                    ASSERT_NEAR(quarter.at(x, y)[k], want, 1e-6 * std::max(1.0, std::abs(want)));
                }
        test::checkAgainstReference(g, "node", type);
    }
}

GPU_TEST(BlendOver, OpacityScalesTheForeground) {
    // over with opacity k = over of k·fg: fg (0.8, 0.4, 0.2) straight at alpha 0.5 on an opaque
    // bg (0.1, 0.2, 0.3) at opacity 0.5: fg·k = (0.2, 0.1, 0.05, 0.25),
    // out = fg·k + bg·0.75 = (0.275, 0.25, 0.275, 1).
    Graph g(blendTestNodes());
    g.settings().size = {4, 4};
    must(g.addNode("constant", "fg"));
    must(g.setParam("fg", "color", std::vector<double>{0.8, 0.4, 0.2, 0.5}));
    must(g.addNode("constant", "bg"));
    must(g.setParam("bg", "color", std::vector<double>{0.1, 0.2, 0.3, 1.0}));
    must(g.addNode("over", "node"));
    must(g.connect({"fg"}, "node", "fg"));
    must(g.connect({"bg"}, "node", "bg"));
    must(g.setParam("node", "opacity", 0.5));
    const double want[4] = {0.275, 0.25, 0.275, 1.0};
    ImageF img = render(g, "node");
    ImageD ref = reference(g, "node");
    for (int k = 0; k < 4; ++k) {
        EXPECT_NEAR(img.at(1, 2)[k], want[k], 1e-6);
        EXPECT_NEAR(ref.at(1, 2)[k], want[k], 1e-15);
    }
    // Same with a mask of alpha 0.5 instead of the opacity.
    must(g.setParam("node", "opacity", 1.0));
    must(g.addNode("constant", "m"));
    must(g.setParam("m", "color", std::vector<double>{0.3, 0.3, 0.3, 0.5}));
    must(g.connect({"m"}, "node", "mask"));
    img = render(g, "node");
    for (int k = 0; k < 4; ++k) EXPECT_NEAR(img.at(3, 0)[k], want[k], 1e-6);
}

GPU_TEST(BlendStraight, StraightFlagsPremultiplyOnRead) {
    // A constant that stores straight colour (premultiplied=true keeps it as given) read with
    // fg_straight/bg_straight must equal the premultiplied constant read normally.
    for (const std::string type : {"blend", "porter_duff", "blend_equation", "over"}) {
        SCOPED_TRACE(type);
        Graph g(blendTestNodes());
        g.settings().size = {8, 8};
        for (const char* id : {"fs", "fp"}) {
            must(g.addNode("constant", id));
            must(g.setParam(id, "color", std::vector<double>{0.9, 0.5, 0.1, 0.4}));
        }
        must(g.setParam("fs", "premultiplied", true));
        for (const char* id : {"bs", "bp"}) {
            must(g.addNode("constant", id));
            must(g.setParam(id, "color", std::vector<double>{0.2, 0.6, 0.8, 0.7}));
        }
        must(g.setParam("bs", "premultiplied", true));
        must(g.addNode(type, "straight"));
        must(g.connect({"fs"}, "straight", "fg"));
        must(g.connect({"bs"}, "straight", "bg"));
        must(g.setParam("straight", "fg_straight", true));
        must(g.setParam("straight", "bg_straight", true));
        must(g.addNode(type, "premul"));
        must(g.connect({"fp"}, "premul", "fg"));
        must(g.connect({"bp"}, "premul", "bg"));
        if (type == "blend")
            for (const char* id : {"straight", "premul"}) must(g.setParam(id, "mode", std::string("soft_light")));
        EXPECT_LE(maxAbsDiff(render(g, "straight"), render(g, "premul")), 1e-6);
        ImageD a = reference(g, "straight"), b = reference(g, "premul");
        for (std::size_t i = 0; i < a.pixels.size(); ++i) ASSERT_NEAR(a.pixels[i], b.pixels[i], 1e-15);
    }
}

// --- values worked out by hand from the W3C formulas ----------------------------------------

namespace {

// blend of one opaque-or-not constant pair; returns {gpu, reference} of pixel (0, 0).
std::pair<std::vector<double>, std::vector<double>> blendPixel(const std::string& mode, std::vector<double> cs,
                                                               std::vector<double> cb) {
    Graph g(blendTestNodes());
    g.settings().size = {2, 2};
    EXPECT_TRUE(g.addNode("constant", "fg").ok());
    EXPECT_TRUE(g.setParam("fg", "color", cs).ok());
    EXPECT_TRUE(g.addNode("constant", "bg").ok());
    EXPECT_TRUE(g.setParam("bg", "color", cb).ok());
    EXPECT_TRUE(g.addNode("blend", "node").ok());
    EXPECT_TRUE(g.setParam("node", "mode", mode).ok());
    EXPECT_TRUE(g.connect({"fg"}, "node", "fg").ok());
    EXPECT_TRUE(g.connect({"bg"}, "node", "bg").ok());
    ImageF img = render(g, "node");
    ImageD ref = reference(g, "node");
    std::vector<double> a(img.at(0, 0), img.at(0, 0) + 4), b(ref.at(0, 0), ref.at(0, 0) + 4);
    return {a, b};
}

void expectPixel(const std::string& mode, std::vector<double> cs, std::vector<double> cb, std::vector<double> want) {
    auto [gpuPx, refPx] = blendPixel(mode, cs, cb);
    for (int k = 0; k < 4; ++k) {
        EXPECT_NEAR(refPx[k], want[k], 1e-12) << mode << " reference channel " << k;
        EXPECT_NEAR(gpuPx[k], want[k], 1e-6) << mode << " gpu channel " << k;
    }
}

}  // namespace

GPU_TEST(BlendModes, HandComputedValues) {
    // Opaque source and backdrop: the result is B(Cb, Cs) itself.
    expectPixel("multiply", {0.5, 0.25, 1, 1}, {0.5, 0.5, 0.3, 1}, {0.25, 0.125, 0.3, 1});
    expectPixel("screen", {0.5, 0.25, 1, 1}, {0.5, 0.5, 0.3, 1}, {0.75, 0.625, 1, 1});
    // overlay = hard_light(Cs, Cb): Cb 0.25 ≤ 0.5 → Cs·2Cb; Cb 0.75 → screen(Cs, 2Cb−1).
    expectPixel("overlay", {0.6, 0.6, 0.6, 1}, {0.25, 0.75, 0.5, 1}, {0.3, 0.8, 0.6, 1});
    expectPixel("hard_light", {0.25, 0.75, 0.5, 1}, {0.6, 0.6, 0.6, 1}, {0.3, 0.8, 0.6, 1});
    // soft_light: Cs 0.25, Cb 0.5 → 0.5 − 0.5·0.5·0.5 = 0.375; Cs 0.75, Cb 0.16 (≤ 0.25):
    // D = ((16·0.16 − 12)·0.16 + 4)·0.16 = 0.398336, B = 0.16 + 0.5·(0.398336 − 0.16) = 0.279168;
    // Cs 1, Cb 0.64: D = 0.8, B = 0.64 + 0.16 = 0.8.
    expectPixel("soft_light", {0.25, 0.75, 1, 1}, {0.5, 0.16, 0.64, 1}, {0.375, 0.279168, 0.8, 1});
    // color_dodge edge rules: Cb = 0 → 0 even with Cs = 1; Cs = 1 → 1; else min(1, Cb/(1−Cs)).
    expectPixel("color_dodge", {1, 1, 0.5, 1}, {0, 0.2, 0.3, 1}, {0, 1, 0.6, 1});
    // color_burn edge rules: Cb = 1 → 1 even with Cs = 0; Cs = 0 → 0; else 1 − min(1, (1−Cb)/Cs).
    expectPixel("color_burn", {0, 0, 0.5, 1}, {1, 0.8, 0.8, 1}, {1, 0, 0.6, 1});
    expectPixel("difference", {0.2, 0.9, 0.5, 1}, {0.7, 0.3, 0.5, 1}, {0.5, 0.6, 0, 1});
    expectPixel("exclusion", {0.2, 0.9, 0.5, 1}, {0.7, 0.3, 0.5, 1}, {0.62, 0.66, 0.5, 1});
    expectPixel("darken", {0.2, 0.9, 0.5, 1}, {0.7, 0.3, 0.5, 1}, {0.2, 0.3, 0.5, 1});
    expectPixel("lighten", {0.2, 0.9, 0.5, 1}, {0.7, 0.3, 0.5, 1}, {0.7, 0.9, 0.5, 1});
    // luminosity of a grey 0.5 onto pure red: SetLum((1,0,0), 0.5) = (1.2, 0.2, 0.2), x > 1 with
    // L = 0.5: C = 0.5 + (C − 0.5)·0.5/0.7 → (1, 0.2857142857, 0.2857142857).
    expectPixel("luminosity", {0.5, 0.5, 0.5, 1}, {1, 0, 0, 1}, {1, 0.5 - 0.3 * 0.5 / 0.7, 0.5 - 0.3 * 0.5 / 0.7, 1});
    // color: red's hue and saturation with a grey 0.5's luminosity: the same numbers.
    expectPixel("color", {1, 0, 0, 1}, {0.5, 0.5, 0.5, 1}, {1, 0.5 - 0.3 * 0.5 / 0.7, 0.5 - 0.3 * 0.5 / 0.7, 1});
    // hue of a grey source: SetSat(grey, ·) = 0 (Cmax = Cmin), then SetLum(0, Lum(Cb)) = grey.
    expectPixel("hue", {0.4, 0.4, 0.4, 1}, {0.2, 0.6, 0.4, 1}, {0.458, 0.458, 0.458, 1});
    // saturation: backdrop (0.2, 0.6, 0.4) gets Sat(Cs) = 0.2: (0, 0.2, 0.1), + d = 0.458 − 0.129.
    expectPixel("saturation", {0.1, 0.3, 0.2, 1}, {0.2, 0.6, 0.4, 1}, {0.329, 0.529, 0.429, 1});
    // Compositing with alpha: multiply, straight Cs 0.5 at αs 0.5 onto Cb 0.5 at αb 0.5:
    // co = 0.25·0.5 + 0.25·0.5 + 0.25·0.25 = 0.3125, αo = 0.75.
    expectPixel("multiply", {0.5, 0.5, 0.5, 0.5}, {0.5, 0.5, 0.5, 0.5}, {0.3125, 0.3125, 0.3125, 0.75});
    // A transparent source leaves the backdrop; a transparent backdrop gives the source.
    expectPixel("color_burn", {0.3, 0.6, 0.9, 0}, {0.2, 0.4, 0.6, 0.8}, {0.16, 0.32, 0.48, 0.8});
    expectPixel("hue", {0.3, 0.6, 0.9, 0.8}, {0.2, 0.4, 0.6, 0}, {0.24, 0.48, 0.72, 0.8});
}

GPU_TEST(BlendModes, NormalEqualsOver) {
    Graph g = patternGraph("blend");
    must(g.addNode("over", "over"));
    must(g.connect({"fg"}, "over", "fg"));
    must(g.connect({"bg"}, "over", "bg"));
    ImageD a = reference(g, "node"), b = reference(g, "over");
    for (std::size_t i = 0; i < a.pixels.size(); ++i) ASSERT_NEAR(a.pixels[i], b.pixels[i], 1e-15);
    EXPECT_LE(maxAbsDiff(render(g, "node"), render(g, "over")), 1e-6);
}

GPU_TEST(BlendEquation, DefaultsArePremultipliedOverAndMinMaxIgnoreFactors) {
    Graph g = patternGraph("blend_equation");
    must(g.addNode("over", "over"));
    must(g.connect({"fg"}, "over", "fg"));
    must(g.connect({"bg"}, "over", "bg"));
    EXPECT_LE(maxAbsDiff(render(g, "node"), render(g, "over")), 2.4e-7);
    // min with arbitrary factors equals min with others.
    must(g.setParam("node", "equation", std::string("min")));
    must(g.setParam("node", "src_factor", std::string("zero")));
    ImageF a = render(g, "node");
    must(g.setParam("node", "src_factor", std::string("constant_color")));
    must(g.setParam("node", "dst_factor", std::string("dst_color")));
    EXPECT_EQ(maxAbsDiff(a, render(g, "node")), 0.0);
    // ...and is the componentwise min of the (top-left placed) inputs.
    ImageF fg = test::patternImage({48, 40}, 3), bg = test::patternImage({64, 48}, 4);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x)
            for (int k = 0; k < 4; ++k) {
                float f = (x < 48 && y < 40) ? fg.at(x, y)[k] : 0.0f;
                ASSERT_EQ(a.at(x, y)[k], std::min(f, bg.at(x, y)[k]));
            }
}
