// Regions (graph/PlanBuilder.cpp, NodeType::domain / inputRegion / scratchSizes): a render restricted to
// a region of interest must equal the same rect of the full render, bit for bit in fp32, for every
// node family; nodes outside the region run no pass; the plan's peak memory is what the backend
// measures.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

Graph patternGraph(Size size = {64, 48}, std::int64_t seed = 3) {
    Graph g(test::testNodes());
    g.settings().size = size;
    g.settings().format = gpu::Format::RGBA32F;
    EXPECT_TRUE(g.addNode("pattern", "p").ok());
    EXPECT_TRUE(g.setParam("p", "width", std::int64_t(size.width)).ok());
    EXPECT_TRUE(g.setParam("p", "height", std::int64_t(size.height)).ok());
    EXPECT_TRUE(g.setParam("p", "seed", seed).ok());
    return g;
}

// Adds node `id` of `type` reading `from` on port `port`, with params.
void add(Graph& g, const std::string& type, const std::string& id, const std::string& from,
         std::vector<std::pair<std::string, ParamValue>> params = {}, const std::string& port = "in") {
    must(g.addNode(type, id));
    if (!from.empty()) must(g.connect({from}, id, port));
    for (auto& [k, v] : params) must(g.setParam(id, k, v));
}

// Counts of the pixels inside `r` whose four floats differ (bitwise) between a and b.
int differingPixels(const ImageF& a, const ImageF& b, Rect r) {
    int n = 0;
    for (int y = r.y; y < r.y1(); ++y)
        for (int x = r.x; x < r.x1(); ++x)
            if (std::memcmp(a.at(x, y), b.at(x, y), 4 * sizeof(float)) != 0) ++n;
    return n;
}

struct RoiRun {
    std::uint64_t fullPasses = 0, roiPasses = 0;
    int differing = 0;
    int differingRegionSized = 0;  // the same ROI with region-sized textures (regionSizedValues)
    double worstRegionSized = 0;   // their largest difference
};

double largestDifference(const ImageF& a, const ImageF& b, Rect r) {
    double worst = 0;
    for (int y = r.y; y < r.y1(); ++y)
        for (int x = r.x; x < r.x1(); ++x)
            for (int c = 0; c < 4; ++c) {
                const double d = std::abs(double(a.at(x, y)[c]) - double(b.at(x, y)[c]));
                worst = std::isnan(d) ? std::numeric_limits<double>::infinity() : std::max(worst, d);
            }
    return worst;
}

// Renders `out` whole, then with the region of interest `roi`, and compares the rect.
RoiRun renderBoth(const Graph& g, const std::string& out, Rect roi) {
    RoiRun r;
    auto& be = test::testBackend();
    Evaluator full(be);
    Status s = full.evaluate(g, {{out, ""}});
    EXPECT_TRUE(s.ok()) << s.geterror();
    if (!s.ok()) return r;
    auto a = full.read({out, ""});
    r.fullPasses = full.lastStats().passes;
    // Pool textures keep what they held: fill every texture the ROI run may get with NaN first,
    // so a pixel it fails to compute shows (instead of the full run's leftovers).
    {
        std::vector<Size> sizes;
        for (const auto& v : full.lastPlan()->values) sizes.push_back(v.size);
        for (const auto& st : full.lastPlan()->steps)
            for (const auto& sc : st.scratch) sizes.push_back(sc.size);
        std::vector<gpu::TextureRef> held;
        for (const Size& sz : sizes)
            for (int k = 0; k < 4; ++k)
                if (auto t = be.acquireTexture(sz, gpu::Format::RGBA32F); t.ok()) {
                    EXPECT_TRUE(
                        be.upload(*t, ImageF(sz.width, sz.height, std::numeric_limits<float>::quiet_NaN())).ok());
                    held.push_back(*t);
                }
        for (const auto& t : held) be.releaseTexture(t);
    }
    Evaluator part(be);
    part.setRegionOfInterest(roi);
    s = part.evaluate(g, {{out, ""}});
    EXPECT_TRUE(s.ok()) << s.geterror();
    if (!s.ok()) return r;
    auto b = part.read({out, ""});
    r.roiPasses = part.lastStats().passes;
    EXPECT_TRUE(a.ok() && b.ok());
    if (!a.ok() || !b.ok()) return r;
    const Rect clip = roi.intersect(Rect::of(a->size()));
    r.differing = differingPixels(*a, *b, clip);
    // Every texture storing only its region: the same pixels (gpu/RegionShader.h places them).
    EvaluatorOptions regionSized;
    regionSized.regionSizedValues = true;
    Evaluator small(be, regionSized);
    small.setRegionOfInterest(roi);
    s = small.evaluate(g, {{out, ""}});
    EXPECT_TRUE(s.ok()) << s.geterror();
    if (!s.ok()) return r;
    auto c = small.read({out, ""});
    EXPECT_TRUE(c.ok());
    if (c.ok()) {
        r.differingRegionSized = differingPixels(*a, *c, clip);
        r.worstRegionSized = largestDifference(*a, *c, clip);
    }
    return r;
}

const Rect kRois[] = {{10, 8, 20, 16}, {0, 0, 16, 12}, {44, 30, 20, 18}, {63, 0, 1, 48}};

// Region-sized textures give the same bits where passes fetch texels; where they sample with
// texture() (bilinear taps), the coordinate is mapped through the stored rect, one more fp32
// rounding: within `bilinearBound` of the full render.
void expectRoiExact(const Graph& g, const std::string& out, const std::string& what, double bilinearBound = 0) {
    for (const Rect& roi : kRois) {
        RoiRun r = renderBoth(g, out, roi);
        EXPECT_EQ(r.differing, 0) << what << ": roi " << roi.str() << " differs from the full render";
        if (bilinearBound == 0)
            EXPECT_EQ(r.differingRegionSized, 0)
                << what << ": roi " << roi.str() << " with region-sized textures differs from the full render (worst "
                << r.worstRegionSized << ")";
        EXPECT_LE(r.worstRegionSized, bilinearBound) << what << ": roi " << roi.str() << " with region-sized textures, "
                                                     << r.differingRegionSized << " pixels differ";
    }
}

}  // namespace

TEST(RegionRect, Helpers) {
    Rect a{2, 3, 10, 5};
    EXPECT_EQ(a.intersect({8, 0, 10, 4}), (Rect{8, 3, 4, 1}));
    EXPECT_TRUE(a.intersect({20, 20, 2, 2}).empty());
    EXPECT_EQ(a.unite({0, 0, 1, 1}), (Rect{0, 0, 12, 8}));
    EXPECT_EQ(a.unite(Rect{}), a);
    EXPECT_EQ(a.grow(2, 1), (Rect{0, 2, 14, 7}));
    EXPECT_TRUE(a.contains({3, 4, 2, 2}));
    EXPECT_FALSE(a.contains({0, 4, 2, 2}));
    EXPECT_TRUE(Rect::of({4, 4}).covers({4, 4}));
    EXPECT_FALSE((Rect{0, 0, 4, 3}).covers({4, 4}));
}

// The scissor: a pass with one leaves every pixel outside the rect as it was (rows from the top).
GPU_TEST(RegionScissor, PassWritesOnlyInsideTheRect) {
    auto& be = test::testBackend();
    auto t = be.acquireTexture({16, 8}, gpu::Format::RGBA32F);
    ASSERT_TRUE(t.ok());
    must(be.upload(*t, ImageF(16, 8, 0.25f)));
    gpu::PassDesc p;
    p.label = "scissor-test";
    p.fragmentSource = "void main() { o_color = vec4(1.0); }\n";
    p.target = *t;
    p.scissor = Rect{3, 1, 5, 2};
    must(be.runPass(p));
    auto img = be.download(*t);
    ASSERT_TRUE(img.ok());
    for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 16; ++x) {
            const bool inside = x >= 3 && x < 8 && y >= 1 && y < 3;
            EXPECT_EQ(img->at(x, y)[0], inside ? 1.0f : 0.25f) << x << "," << y;
        }
    be.releaseTexture(*t);
}

GPU_TEST(RegionExact, Filters) {
    {
        Graph g = patternGraph();
        add(g, "blur", "f", "p", {{"sigma", 2.5}, {"algorithm", std::string("exact")}});
        expectRoiExact(g, "f", "blur exact clamp");
        must(g.setParam("f", "boundary", std::string("wrap")));
        expectRoiExact(g, "f", "blur exact wrap");
        must(g.setParam("f", "boundary", std::string("black")));
        must(g.setParam("f", "sigma_y", 0.0));
        expectRoiExact(g, "f", "blur horizontal only, black");
    }
    {
        Graph g = patternGraph();
        add(g, "blur", "f", "p", {{"sigma", 3.0}, {"algorithm", std::string("linear")}});
        expectRoiExact(g, "f", "blur linear", 1e-6);
    }
    {
        Graph g = patternGraph();
        add(g, "box_blur", "f", "p",
            {{"radius_x", std::int64_t(3)}, {"radius_y", std::int64_t(1)}, {"boundary", std::string("wrap")}});
        expectRoiExact(g, "f", "box_blur wrap");
    }
    {
        Graph g = patternGraph();
        add(g, "smooth", "f", "p", {{"iterations", std::int64_t(3)}});
        add(g, "sharpen", "s", "f", {{"iterations", std::int64_t(2)}, {"boundary", std::string("wrap")}});
        expectRoiExact(g, "s", "smooth x3 then sharpen x2 wrap");
    }
    {
        Graph g = patternGraph();
        add(g, "unsharp_mask", "f", "p", {{"radius", 2.0}, {"amount", 1.5}});
        expectRoiExact(g, "f", "unsharp_mask");
    }
    {
        Graph g = patternGraph();
        add(g, "convolve", "f", "p", {{"kernel", std::string("1 2 1  2 4 2  1 2 1")}, {"normalize", true}});
        add(g, "convolve", "h", "f", {{"kernel", std::string("0 -1 0 -1 5 -1 0 -2 0")}});
        add(g, "edge_detect", "e", "h",
            {{"mode", std::string("sobel")}, {"alpha", std::string("keep")}, {"step", std::int64_t(2)}});
        expectRoiExact(g, "e", "convolve separable, convolve 2-D, edge_detect");
    }
    {
        Graph g = patternGraph();
        must(g.addNode("pattern", "k"));  // a 5×3 kernel image
        must(g.setParam("k", "width", std::int64_t(5)));
        must(g.setParam("k", "height", std::int64_t(3)));
        add(g, "convolve", "f", "p", {{"normalize", true}, {"boundary", std::string("wrap")}});
        must(g.connect({"k"}, "f", "kernel"));
        expectRoiExact(g, "f", "convolve with a kernel image");
        add(g, "convolve", "h", "f",
            {{"kernel", std::string("1 2 1  2 4 2  1 2 1")}, {"normalize", true}, {"sampling", std::string("linear")}});
        expectRoiExact(g, "h", "convolve with a kernel image, then linear sampling", 1e-6);
    }
    {
        Graph g = patternGraph();
        add(g, "dilate", "d", "p",
            {{"radius", std::int64_t(3)}, {"shape", std::string("disc")}, {"boundary", std::string("wrap")}});
        add(g, "erode", "e", "d", {{"radius", std::int64_t(2)}});
        add(g, "median", "f", "e", {{"size", std::string("5x5")}, {"boundary", std::string("black")}});
        expectRoiExact(g, "f", "dilate disc wrap, erode box, median 5x5 black");
    }
    {
        // The pattern's channels as vectors and depths: up to 6 px of motion; depths 0 … 1 around
        // a focal distance of 0.5 (radii up to the max).
        Graph g = patternGraph();
        must(g.addNode("pattern", "m"));
        must(g.setParam("m", "seed", std::int64_t(9)));
        add(g, "vector_blur", "v", "p", {{"scale", 6.0}, {"samples", std::int64_t(9)}, {"max_length", 5.0}});
        must(g.connect({"m"}, "v", "motion"));
        add(g, "z_defocus", "d", "v",
            {{"focal_distance", 0.5},
             {"size", 3.0},
             {"max_radius", std::int64_t(4)},
             {"bokeh", std::string("polygon")}});
        must(g.connect({"m"}, "d", "depth"));
        expectRoiExact(g, "d", "vector_blur then z_defocus");
        must(g.setParam("v", "boundary", std::string("wrap")));
        must(g.setParam("d", "boundary", std::string("black")));
        expectRoiExact(g, "d", "vector_blur wrap then z_defocus black");
    }
}

GPU_TEST(RegionExact, TransformsAndPixelWise) {
    {
        Graph g = patternGraph({150, 110});
        add(g, "resize", "r", "p", {{"width", std::int64_t(70)}, {"height", std::int64_t(52)}});
        expectRoiExact(g, "r", "resize lanczos3 down");
        must(g.setParam("r", "fit", std::string("fit")));
        must(g.setParam("r", "filter", std::string("mitchell")));
        must(g.setParam("r", "width", std::int64_t(90)));
        expectRoiExact(g, "r", "resize mitchell fit");
    }
    {
        Graph g = patternGraph({30, 20});
        add(g, "resize", "r", "p", {{"scale", 2.5}, {"filter", std::string("box")}});
        expectRoiExact(g, "r", "resize box up");
    }
    {
        Graph g = patternGraph();
        add(g, "transform", "t", "p",
            {{"rotate", 30.0}, {"scale", std::vector<double>{1.3, 0.8}}, {"translate", std::vector<double>{5, -3}}});
        expectRoiExact(g, "t", "transform bilinear black");
        must(g.setParam("t", "filter", std::string("bicubic")));
        must(g.setParam("t", "outside", std::string("clamp")));
        expectRoiExact(g, "t", "transform bicubic clamp");
        must(g.setParam("t", "filter", std::string("mipmap")));
        expectRoiExact(g, "t", "transform mipmap (whole input)");
        must(g.setParam("t", "filter", std::string("nearest")));
        must(g.setParam("t", "outside", std::string("wrap")));
        expectRoiExact(g, "t", "transform nearest wrap");
    }
    {
        Graph g = patternGraph();
        add(g, "cornerpin", "t", "p", {{"top_right", std::vector<double>{0.9, 0.1}}});
        expectRoiExact(g, "t", "cornerpin");
    }
    {
        Graph g = patternGraph();
        must(g.addNode("pattern", "q"));
        must(g.setParam("q", "width", std::int64_t(40)));
        must(g.setParam("q", "height", std::int64_t(30)));
        must(g.setParam("q", "seed", std::int64_t(9)));
        add(g, "blur", "qb", "q", {{"sigma", 1.5}});
        add(g, "over", "o", "qb", {}, "fg");
        must(g.connect({"p"}, "o", "bg"));
        add(g, "gamma", "c", "o");
        expectRoiExact(g, "c", "blur -> over (smaller fg) -> gamma");
    }
    {
        Graph g = patternGraph();
        add(g, "crop", "k", "p",
            {{"x", std::int64_t(-5)},
             {"y", std::int64_t(4)},
             {"width", std::int64_t(60)},
             {"height", std::int64_t(48)}});
        add(g, "blur", "b", "k", {{"sigma", 2.0}});
        expectRoiExact(g, "b", "crop (partly outside) -> blur");
    }
}

GPU_TEST(RegionExact, PaintAndWatercolor) {
    const std::string strokes = R"([{"points": [[8, 8], [30, 20]], "radius": 5}, {"points": [[50, 40]], "radius": 4}])";
    for (const char* type : {"brush", "clone_brush", "liquefy"}) {
        Graph g = patternGraph();
        add(g, type, "b", "p", {{"strokes", JsonText{strokes}}});
        if (std::string(type) == "clone_brush") must(g.setParam("b", "offset", std::vector<double>{6, 3}));
        add(g, "blur", "f", "b", {{"sigma", 1.0}});
        expectRoiExact(g, "f", type);
    }
    {
        Graph g = patternGraph();
        add(g, "watercolor", "w", "p", {{"unlit_distortions", std::int64_t(3)}, {"boundary", std::string("wrap")}},
            "shading");
        must(g.addNode("pattern", "n"));
        must(g.connect({"n"}, "w", "noise"));
        expectRoiExact(g, "w", "watercolor");
    }
    // The data input (smaller than the shading: placed at the top-left), smoothed in the pack pass.
    for (const char* boundary : {"clamp", "wrap", "black"})
        for (const char* smooth : {"all", "unlit"}) {
            Graph g = patternGraph();
            add(g, "watercolor", "w", "p",
                {{"unlit_distortions", std::int64_t(3)},
                 {"boundary", std::string(boundary)},
                 {"smooth", std::string(smooth)}},
                "shading");
            must(g.addNode("pattern", "d"));
            must(g.setParam("d", "seed", std::int64_t(8)));
            must(g.setParam("d", "width", std::int64_t(50)));
            must(g.setParam("d", "height", std::int64_t(40)));
            must(g.connect({"d"}, "w", "data"));
            expectRoiExact(g, "w", std::string("watercolor with data, ") + boundary + ", smooth " + smooth);
        }
}

// A brush with no dab in the region passes its input through there (no pass); a node whose
// domain misses the region only clears it.
GPU_TEST(RegionSkip, BrushOutsideRegionAndCropOutsideDomain) {
    Graph g = patternGraph();
    add(g, "brush", "b", "p", {{"strokes", JsonText{R"([{"points": [[50, 40]], "radius": 4}])"}}});
    add(g, "gamma", "c", "b");
    PlanOptions po;
    po.outputs = {{"c", ""}};
    po.roi = Rect{0, 0, 20, 20};
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    bool folded = false;
    for (const auto& s : plan->skipped)
        if (g.nodes()[s.node].id == "b") folded = s.reason == SkipReason::FoldedInRegion;
    EXPECT_TRUE(folded) << "the brush has no dab in the region";
    for (const auto& st : plan->steps) EXPECT_NE(g.nodes()[st.node].id, "b");
    test::NullBackend nb;
    Evaluator ev(nb);
    ev.setRegionOfInterest(Rect{0, 0, 20, 20});
    must(ev.evaluate(g, {{"c", ""}}));
    EXPECT_EQ(ev.executionCounts().count("b"), 0u);
    for (const auto& l : nb.labels) EXPECT_EQ(l.rfind("b/", 0), std::string::npos) << l;
    // The region reaches the dab: the brush runs.
    ev.setRegionOfInterest(Rect{40, 30, 20, 10});
    must(ev.evaluate(g, {{"c", ""}}));
    EXPECT_EQ(ev.executionCounts().at("b"), 1);

    // crop k shows the pattern at x >= 64 only; a crop of k's first 32 columns misses it.
    Graph h = patternGraph();
    add(h, "crop", "k", "p", {{"x", std::int64_t(-64)}, {"width", std::int64_t(128)}});
    add(h, "blur", "kb", "k", {{"sigma", 1.0}});
    add(h, "crop", "view", "kb", {{"width", std::int64_t(32)}});
    PlanOptions ho;
    ho.outputs = {{"view", ""}};
    auto hp = Plan::build(h, ho);
    ASSERT_TRUE(hp.ok()) << hp.geterror();
    std::map<std::string, SkipReason> why;
    for (const auto& s : hp->skipped) why[h.nodes()[s.node].id] = s.reason;
    EXPECT_EQ(why.count("k"), 1u);
    if (why.count("k")) EXPECT_EQ(why["k"], SkipReason::OutsideRegion);
    EXPECT_EQ(why.count("p"), 1u) << "nothing reads the pattern";
    test::NullBackend nb2;
    Evaluator e2(nb2);
    must(e2.evaluate(h, {{"view", ""}}));
    EXPECT_EQ(e2.executionCounts().count("k"), 0u);
    EXPECT_EQ(e2.executionCounts().count("p"), 0u);
    // On the GPU the view is transparent, as the full render says.
    Evaluator e3(test::testBackend());
    must(e3.evaluate(h, {{"view", ""}}));
    auto img = e3.read({"view", ""});
    ASSERT_TRUE(img.ok());
    double sum = 0;
    for (float v : img->pixels) sum += std::abs(v);
    EXPECT_EQ(sum, 0.0);
}

// The ROI cost: a 1/16 region of a filter chain runs on far fewer pixels (the GPU test here is
// on counts; bench/roi_bench.cpp measures the time).
TEST(RegionPlan, RegionsFlowBackThroughFilters) {
    Graph g = patternGraph({128, 128});
    add(g, "blur", "b", "p", {{"sigma", 2.0}, {"algorithm", std::string("exact")}});  // radius 6
    add(g, "gamma", "c", "b");
    PlanOptions po;
    po.outputs = {{"c", ""}};
    po.roi = Rect{32, 32, 32, 32};
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    std::map<std::string, Rect> region;
    for (const auto& st : plan->steps) region[g.nodes()[st.node].id] = st.region;
    EXPECT_EQ(region["c"], (Rect{32, 32, 32, 32}));
    EXPECT_EQ(region["b"], (Rect{32, 32, 32, 32}));
    EXPECT_EQ(region["p"], (Rect{26, 26, 44, 44}));
    // A partial value is another cache entry than the whole one.
    PlanOptions wo;
    wo.outputs = {{"c", ""}};
    auto whole = Plan::build(g, wo);
    ASSERT_TRUE(whole.ok());
    EXPECT_NE(plan->value(plan->outputs[0])->hash, whole->value(whole->outputs[0])->hash);
}

// The plan's peak (outputs, lifetimes and scratch) is what the backend measures, on every
// example graph, whole and with a region of interest.
GPU_TEST(RegionPeak, PlanPeakEqualsMeasuredOnExampleGraphs) {
    const std::filesystem::path dir = std::filesystem::path(GOUACHE_SOURCE_DIR) / "graphs";
    int graphs = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
        if (e.path().extension() != ".json") continue;
        GraphLoad load = loadGraphFile(e.path().string(), builtinNodes());
        ASSERT_TRUE(load.ok()) << e.path();
        Graph g = std::move(*load.graph);
        // Values, not files: the graph's written inputs, so nothing is written by the test.
        std::vector<PortRef> outs;
        for (const auto& o : g.effectiveOutputs()) {
            const Node* n = g.findNode(o.node);
            if (n && n->type->isSink()) {
                if (const PortRef* src = n->inputFor("in")) outs.push_back(*src);
            } else outs.push_back(o);
        }
        ASSERT_FALSE(outs.empty()) << e.path();
        for (int withRoi = 0; withRoi < 2; ++withRoi) {
            // With 8-bit values kept as bytes (PlanOptions::keepBytes, the default) and without.
            for (bool keepBytes : {false, true}) {
                EvaluatorOptions eo;
                eo.keepBytes = keepBytes;
                Evaluator ev(test::testBackend(), eo);
                if (withRoi) ev.setRegionOfInterest(Rect{8, 8, 40, 24});
                Status st = ev.evaluate(g, outs);
                ASSERT_TRUE(st.ok()) << e.path() << ": " << st.geterror();
                const std::string where =
                    e.path().string() + (withRoi ? " with roi" : "") + (keepBytes ? " keeping bytes" : "");
                EXPECT_EQ(ev.lastPlan()->peakLiveBytes, ev.lastStats().peakLiveBytes) << where;
                EXPECT_EQ(ev.lastPlan()->peakLiveTextures, ev.lastStats().peakLiveTextures) << where;
            }
            // Region-sized textures: the plan's region peak is what they take, and every output
            // has the same pixels in the rect as with whole textures.
            Evaluator whole(test::testBackend());
            EvaluatorOptions eo;
            eo.regionSizedValues = true;
            Evaluator small(test::testBackend(), eo);
            const Rect roi = withRoi ? Rect{8, 8, 40, 24} : Rect{0, 0, 1 << 20, 1 << 20};
            whole.setRegionOfInterest(roi);
            small.setRegionOfInterest(roi);
            // The region-sized run first: the whole run's held outputs would count in its peak.
            Status st = small.evaluate(g, outs);
            ASSERT_TRUE(st.ok()) << e.path() << " region-sized: " << st.geterror();
            const std::string where = e.path().string() + (withRoi ? " with roi" : "") + ", region-sized";
            EXPECT_EQ(small.lastPlan()->peakRegionBytes, small.lastStats().peakLiveBytes) << where;
            st = whole.evaluate(g, outs);
            ASSERT_TRUE(st.ok()) << e.path() << ": " << st.geterror();
            for (const auto& o : outs) {
                auto a = whole.read(o), b = small.read(o);
                ASSERT_TRUE(a.ok() && b.ok()) << where << " " << o.str();
                EXPECT_EQ(differingPixels(*a, *b, roi.intersect(Rect::of(a->size()))), 0) << where << " " << o.str();
            }
        }
        ++graphs;
    }
    EXPECT_GE(graphs, 8);
}

// --roi crops write_layers' inputs as it does write's, and an EXR records the rect's place: its data
// window at x, y of a display window the full frame's size. Read back, it lands where it was.
GPU_TEST(RegionCli, RoiExrsKeepTheirPlaceInTheFrame) {
    const std::string cli = GOUACHE_CLI;
    const std::string dir = test::makeTempDir("roi-exr");
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/exr-layers.json";
    const std::string layers = dir + "/layers.exr", beauty = dir + "/full.exr";
    // The example's write_layers node is "exr"; its png is written too.
    const std::string cmd = cli + " render -q " + graph + " --set exr.path=" + layers + " --set png.path=" + dir +
                            "/out.png --roi 10,20,64,48";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    auto in = OIIO::ImageInput::open(layers);
    ASSERT_TRUE(in) << layers;
    const OIIO::ImageSpec spec = in->spec();
    in->close();
    EXPECT_EQ(spec.width, 64);
    EXPECT_EQ(spec.height, 48);
    EXPECT_EQ(spec.x, 10);
    EXPECT_EQ(spec.y, 20);
    EXPECT_EQ(spec.full_width, 256);
    EXPECT_EQ(spec.full_height, 160);
    EXPECT_GE(spec.nchannels, 8) << "every layer is there, cropped alike";
    // The whole frame, then both read back: the rect's pixels agree, and outside it the crop is empty.
    const std::string full =
        cli + " render -q " + graph + " --set exr.path=" + beauty + " --set png.path=" + dir + "/full.png";
    ASSERT_EQ(std::system(full.c_str()), 0) << full;
    auto load = [](const std::string& file, int& w, int& h) {
        auto f = OIIO::ImageInput::open(file);
        EXPECT_TRUE(f) << file;
        std::vector<float> px;
        if (!f) return px;
        OIIO::ImageSpec s = f->spec();
        w = s.full_width, h = s.full_height;
        px.assign(std::size_t(w) * h * 4, 0.0f);
        // Into the display window, as the read node places it.
        std::vector<float> data(std::size_t(s.width) * s.height * 4);
        EXPECT_TRUE(f->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, data.data()));
        for (int j = 0; j < s.height; ++j)
            for (int i = 0; i < s.width; ++i)
                for (int c = 0; c < 4; ++c)
                    px[(std::size_t(j + s.y) * w + i + s.x) * 4 + c] = data[(std::size_t(j) * s.width + i) * 4 + c];
        f->close();
        return px;
    };
    int w1 = 0, h1 = 0, w2 = 0, h2 = 0;
    auto crop = load(layers, w1, h1), whole = load(beauty, w2, h2);
    ASSERT_EQ(w1, w2);
    ASSERT_EQ(h1, h2);
    std::size_t inside = 0, differ = 0, outsideLit = 0;
    for (int y = 0; y < h1; ++y)
        for (int x = 0; x < w1; ++x)
            for (int c = 0; c < 4; ++c) {
                const std::size_t i = (std::size_t(y) * w1 + x) * 4 + c;
                if (x >= 10 && x < 74 && y >= 20 && y < 68) {
                    ++inside;
                    if (crop[i] != whole[i]) ++differ;
                } else if (crop[i] != 0.0f) {
                    ++outsideLit;
                }
            }
    EXPECT_EQ(inside, 64u * 48u * 4u);
    EXPECT_EQ(differ, 0u);
    EXPECT_EQ(outsideLit, 0u);
    std::filesystem::remove_all(dir);
}

// Each sink's display window is its own source's full frame, whether sinks share a source or
// not, and a sink's own origin moves with the rect.
GPU_TEST(RegionCli, RoiDisplayWindowsFollowEachSinksSource) {
    const std::string cli = GOUACHE_CLI;
    const std::string dir = test::makeTempDir("roi-windows");
    const std::string graph = dir + "/g.json";
    std::ofstream(graph) << R"({ "format": "gouache-graph", "version": 1,
  "settings": { "width": 64, "height": 48 },
  "nodes": {
    "big":   { "type": "constant", "params": { "color": [0.5, 0.5, 0.5, 1] } },
    "small": { "type": "constant", "params": { "color": [1, 0, 0, 1], "width": 16, "height": 12 } },
    "w1": { "type": "write", "inputs": { "in": "big" }, "params": { "path": "w1.exr" } },
    "w2": { "type": "write", "inputs": { "in": "big" }, "params": { "path": "w2.exr", "origin": [100, 200] } },
    "w3": { "type": "write", "inputs": { "in": "small" }, "params": { "path": "w3.exr" } } } })";
    const std::string cmd = cli + " render -q " + graph + " --roi 2,3,8,6";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    struct Want {
        const char* file;
        int x, y, fullW, fullH;
    };
    for (Want w : {Want{"w1.exr", 2, 3, 64, 48}, Want{"w2.exr", 102, 203, 64, 48}, Want{"w3.exr", 2, 3, 16, 12}}) {
        auto in = OIIO::ImageInput::open(dir + "/" + w.file);
        ASSERT_TRUE(in) << w.file;
        const OIIO::ImageSpec spec = in->spec();
        in->close();
        EXPECT_EQ(spec.width, 8) << w.file;
        EXPECT_EQ(spec.x, w.x) << w.file;
        EXPECT_EQ(spec.y, w.y) << w.file;
        EXPECT_EQ(spec.full_width, w.fullW) << w.file;
        EXPECT_EQ(spec.full_height, w.fullH) << w.file;
    }
    std::filesystem::remove_all(dir);
}

GPU_TEST(RegionCli, RoiRenderWritesTheRectAndPlanShowsRegions) {
    const std::string cli = GOUACHE_CLI;
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/filter.json";
    const auto out = std::filesystem::temp_directory_path() / "gouache_roi_test.png";
    const auto exr = std::filesystem::temp_directory_path() / "gouache_roi_test.exr";
    std::filesystem::remove(out);
    const std::string cmd = cli + " render -q " + graph + " --set png.path=" + out.string() +
                            " --set exr.path=" + exr.string() + " --roi 16,8,40,20";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
    auto in = OIIO::ImageInput::open(out.string());
    ASSERT_TRUE(in) << out;
    EXPECT_EQ(in->spec().width, 40);
    EXPECT_EQ(in->spec().height, 20);
    in->close();
    // The EXR keeps the rect's place in the frame; the PNG, which has no data window, does not.
    auto ex = OIIO::ImageInput::open(exr.string());
    ASSERT_TRUE(ex) << exr;
    EXPECT_EQ(ex->spec().width, 40);
    EXPECT_EQ(ex->spec().x, 16);
    EXPECT_EQ(ex->spec().y, 8);
    EXPECT_GT(ex->spec().full_width, 40);
    ex->close();
    std::filesystem::remove(out);
    std::filesystem::remove(exr);
    const auto planOut = std::filesystem::temp_directory_path() / "gouache_roi_plan.txt";
    const std::string pcmd = cli + " plan " + graph + " --roi 16,8,40,20 > " + planOut.string();
    ASSERT_EQ(std::system(pcmd.c_str()), 0) << pcmd;
    std::ifstream f(planOut);
    std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("region 16,8,40x20"), std::string::npos) << text;
    EXPECT_NE(text.find("roi_crop"), std::string::npos) << text;
    std::filesystem::remove(planOut);
}
