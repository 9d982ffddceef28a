// Numerical stress suite, part 2 (issue #5; part 1 is tests/StressTest.cpp):
//   StressFormats.*  every registered node type rendered in fp16 and fp32 against the fp64
//                    reference (the half error within the node's toleranceHalf), and banding of
//                    a gradient through 10 chained nodes in half;
//   StressNanInf.*   every node type fed an image with NaN, +Inf and −Inf pixels: no crash, no GL
//                    or evaluation error (GPU and reference), and the bad values stay within the
//                    node's documented reach (docs/numerics.md, "NaN and Inf").
// The node graphs come from the registry, so a new node type is covered as soon as it is
// registered (with its default params; the table below gives the few that need more to do
// anything, e.g. brush strokes).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "tests/StressTestSupport.h"

using namespace gouache;
using namespace gouache::stress;

namespace {

const std::string kSource = GOUACHE_SOURCE_DIR;
const Size kSize{48, 40};

// The params a node type states for these tests (NodeType::Exercise): real work in the format
// test, the params its reach holds under in the NaN test (forNaN).
NodeType::Exercise::Params paramsFor(const NodeType& t, bool forNaN) {
    return forNaN && t.exercise.localParams ? *t.exercise.localParams : t.exercise.params;
}

// Types the registry-wide tests leave out, and why.
std::string skipReason(const NodeType& t) {
    if (t.isSink()) return "a sink (writes files; its input is what the other nodes make)";
    if (t.family == "test") return "a test-only node";
    return "";
}

// How far (Chebyshev distance in pixels) a bad input pixel on `port` may reach in the outputs
// of `t` with paramsFor(t, true) (NodeType::Exercise::reach); −1: not local (no bound promised).
// Documented in docs/numerics.md ("NaN and Inf").
int reachOf(const NodeType& t, const std::string& port) {
    // A pixel function (NodeType::pixel) reads its inputs at the pixel it writes, by construction.
    if (t.pixel) return 0;
    return t.exercise.reach ? t.exercise.reach(port) : -1;
}

// The pattern with every value rounded to half: the GPU sees the same input in both formats,
// so the half error measured is the node's own, not the upload's.
ImageF halfExactPattern(std::int64_t seed, Size size = kSize, bool halfExact = true) {
    ImageF img = test::patternImage(size, seed);
    if (halfExact)
        for (float& v : img.pixels) v = roundToHalf(v);
    return img;
}

// A smooth transfer LUT for watercolor (its top row is read): half-exact ramps per channel.
ImageF smoothLut(Size size = kSize) {
    ImageF img(size.width, size.height);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            const double u = double(x) / (img.width - 1);
            float* p = img.at(x, y);
            p[0] = roundToHalf(float(0.1 + 0.8 * u)), p[1] = roundToHalf(float(0.7 - 0.5 * u));
            p[2] = roundToHalf(float(0.3 + 0.4 * u * u)), p[3] = 1;
        }
    return img;
}

// The graph: `type` as node "n", every input port fed by its own half-exact pattern (or by `bad`
// on port `badPort`), params from paramsFor.
// At another size and with inputs that are not half-exact where asked.
Graph nodeGraph(const NodeType& t, bool forNaN, int badPort = -1, const ImageF* bad = nullptr, Size size = kSize,
                bool halfExact = true) {
    Graph g(registry());
    g.settings().size = size;
    g.setBaseDir(kSource);  // Exercise params name files relative to the source tree
    must(g.addNode(t.name, "n"));
    for (const auto& [k, v] : paramsFor(t, forNaN)) must(g.setParam("n", k, v));
    for (std::size_t i = 0; i < t.inputs.size(); ++i) {
        const std::string src = "in" + std::to_string(i);
        if (int(i) == badPort && t.name == "convolve" && t.inputs[i].name == "kernel") {
            ImageF k(3, 3);  // a kernel image: the bad image's top-left 3×3
            for (int y = 0; y < 3; ++y)
                for (int x = 0; x < 3; ++x) std::copy(bad->at(x, y), bad->at(x, y) + 4, k.at(x, y));
            addImage(g, src, k);
        } else if (int(i) == badPort) addImage(g, src, *bad);
        else if (t.name == "watercolor" && t.inputs[i].name == "transfer")
            addImage(g, src, smoothLut(size));  // a LUT of random texels would amplify rounding by its slope
        else if (t.name == "convolve" && t.inputs[i].name == "kernel")
            addImage(g, src, halfExactPattern(std::int64_t(40 + i), {3, 3}, halfExact));  // a 3×3 kernel image
        else addImage(g, src, halfExactPattern(std::int64_t(40 + i), size, halfExact));
        must(g.connect({src}, "n", t.inputs[i].name));
    }
    return g;
}

std::vector<std::string> outputsOf(const NodeType& t) {
    std::vector<std::string> outs;
    for (const auto& o : t.outputs) outs.push_back("n." + o);
    return outs;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// fp16 working format: for every node type, |half − fp64 ref| ≤ toleranceHalf · max(1, |ref|)
// (and fp32 within toleranceFloat), on the same graph. Prints the table of docs/numerics.md.

GPU_TEST(StressFormats, EveryNodeTypeInHalfStaysWithinItsDocumentedBound) {
    int covered = 0;
    std::printf("[half] %-15s %-8s %12s %12s %12s %12s %12s\n", "node", "output", "float-ref", "tolFloat", "half-ref",
                "tolHalf", "half-float");
    for (const NodeType* t : registry().all()) {
        const std::string why = skipReason(*t);
        if (!why.empty()) {
            std::printf("[half] %-15s skipped: %s\n", t->name.c_str(), why.c_str());
            continue;
        }
        SCOPED_TRACE(t->name);
        Graph g = nodeGraph(*t, false);
        const auto outs = outputsOf(*t);
        const auto ref = refRender(g, outs);
        const auto f32 = gpuRender(g, outs, gpu::Format::RGBA32F);
        const auto f16 = gpuRender(g, outs, gpu::Format::RGBA16F);
        for (std::size_t o = 0; o < outs.size(); ++o) {
            const auto ef = test::compare(f32[o], ref[o]);
            const auto eh = test::compare(f16[o], ref[o]);
            const auto ehf = test::compare(f16[o], f32[o].cast<double>());
            std::printf("[half] %-15s %-8s %12.3g %12.3g %12.3g %12.3g %12.3g\n", t->name.c_str(),
                        t->outputs[o].c_str(), ef.maxRel, t->toleranceFloat, eh.maxRel, t->toleranceHalf, ehf.maxRel);
            EXPECT_TRUE(eh.sameSize && eh.finite) << outs[o];
            EXPECT_LE(eh.maxRel, t->toleranceHalf) << outs[o] << ": half vs the fp64 reference";
            EXPECT_LE(ef.maxRel, t->toleranceFloat) << outs[o] << ": float vs the fp64 reference";
        }
        ++covered;
    }
    EXPECT_GE(covered, 25) << "every built-in node type but the sink";
}

// Where users work: every node type at 512², its inputs not half-exact (so the half bound must hold
// the inputs' own rounding to half on upload, as a float file read into the half format has),
// both formats against the fp64 reference within the node's tolerance for its params. The
// in-process bench (bench/results/nodes.md) repeats this at 512² and 2048² on noise.
GPU_TEST(StressFormats, EveryNodeTypeAt512WithInputsNotHalfExact) {
    const Size size{512, 512};
    int covered = 0;
    for (const NodeType* t : registry().all()) {
        if (!skipReason(*t).empty()) continue;
        SCOPED_TRACE(t->name);
        Graph g = nodeGraph(*t, false, -1, nullptr, size, /*halfExact=*/false);
        const auto outs = outputsOf(*t);
        const auto ref = refRender(g, outs);
        const NodeType::Tolerance tol = t->tolerance(g.findNode("n")->paramSet(g.settings().frame));
        for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            const auto out = gpuRender(g, outs, f);
            for (std::size_t o = 0; o < outs.size(); ++o) {
                const auto e = test::compare(out[o], ref[o]);
                const bool half = f == gpu::Format::RGBA16F;
                std::printf("[512] %-15s %-8s %-5s %12.3g (bound %.3g)\n", t->name.c_str(), t->outputs[o].c_str(),
                            gpu::formatName(f), e.maxRel, half ? tol.fp16 : tol.fp32);
                EXPECT_TRUE(e.sameSize && e.finite) << outs[o] << " " << gpu::formatName(f);
                EXPECT_LE(e.maxRel, half ? tol.fp16 : tol.fp32) << outs[o] << " " << gpu::formatName(f);
            }
        }
        ++covered;
    }
    EXPECT_GE(covered, 25) << "every built-in node type but the sink";
}

// The edges of every param range: for every node type and every numeric param with a stated
// bound, that param at its minimum and at its maximum (every component; the others as
// paramsFor), both formats against the fp64 reference within the node's tolerance for those
// params (NodeType::tolerance: the per-param bounds of blend, smooth/sharpen, render_mix, ...).
// A combination the schema or the node refuses (a grade whose white point meets its black point)
// must be refused cleanly, and is counted.
GPU_TEST(StressFormats, EveryNodeTypeAtTheEdgesOfItsParamRanges) {
    int rendered = 0, refused = 0;
    double worstFloat = 0, worstHalf = 0;
    std::string worstFloatAt, worstHalfAt;
    for (const NodeType* t : registry().all()) {
        if (!skipReason(*t).empty()) continue;
        for (const ParamSpec& spec : t->params) {
            const bool numeric = spec.type == ParamType::Int || spec.type == ParamType::Float ||
                                 spec.type == ParamType::Vec2 || spec.type == ParamType::Vec3 ||
                                 spec.type == ParamType::Color;
            if (!numeric) continue;
            for (const std::optional<double>& edge : {spec.min, spec.max}) {
                if (!edge) continue;
                ParamValue v;
                if (spec.type == ParamType::Int) v = std::int64_t(*edge);
                else if (spec.type == ParamType::Float) v = *edge;
                else v = std::vector<double>(spec.components(), *edge);
                const std::string what = t->name + " " + spec.name + " = " + paramValueToString(v);
                SCOPED_TRACE(what);
                Graph g = nodeGraph(*t, false);
                if (!g.setParam("n", spec.name, v).ok()) {
                    ++refused;
                    continue;
                }
                const auto outs = outputsOf(*t);
                PlanOptions po;
                for (const auto& o : outs) po.outputs.push_back(PortRef::parse(o));
                auto plan = Plan::build(g, po);
                Status fits = plan.ok() ? checkPlanFits(g, *plan, test::testBackend().limits()) : Status(plan.error());
                if (!fits.ok()) {  // refused with its message (65536 a side on this device): not a crash
                    EXPECT_NE(fits.error().kind, ErrorKind::Internal) << fits.geterror();
                    ++refused;
                    continue;
                }
                const auto ref = refRender(g, outs);
                const NodeType::Tolerance tol = t->tolerance(g.findNode("n")->paramSet(g.settings().frame));
                for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
                    const auto out = gpuRender(g, outs, f);
                    for (std::size_t o = 0; o < outs.size(); ++o) {
                        const bool half = f == gpu::Format::RGBA16F;
                        // Values beyond half's range cannot be stored in half (v^100 of 1.2): there
                        // only required not to be NaN; the rest is compared.
                        ImageD r = ref[o];
                        ImageF v = out[o];
                        if (half && v.pixels.size() == r.pixels.size())
                            for (std::size_t i = 0; i < r.pixels.size(); ++i)
                                if (std::abs(r.pixels[i]) > 65504.0) {
                                    EXPECT_FALSE(std::isnan(v.pixels[i])) << outs[o];
                                    r.pixels[i] = 0, v.pixels[i] = 0;
                                }
                        const auto e = test::compare(v, r);
                        const double bound = half ? tol.fp16 : tol.fp32;
                        EXPECT_TRUE(e.sameSize && e.finite) << outs[o] << " " << gpu::formatName(f);
                        EXPECT_LE(e.maxRel, bound) << outs[o] << " " << gpu::formatName(f);
                        double& worst = half ? worstHalf : worstFloat;
                        if (e.maxRel / std::max(bound, 1e-30) > worst) {
                            worst = e.maxRel / std::max(bound, 1e-30);
                            (half ? worstHalfAt : worstFloatAt) = what + " (" + outs[o] + ")";
                        }
                    }
                }
                ++rendered;
            }
        }
    }
    std::printf(
        "[edges] %d param edges rendered in both formats, %d refused cleanly; worst error / bound: float %.3g (%s), "
        "half %.3g (%s)\n",
        rendered, refused, worstFloat, worstFloatAt.c_str(), worstHalf, worstHalfAt.c_str());
    EXPECT_GE(rendered, 100);
}

// fp32 subnormal inputs (GPUs may flush them to zero; the reference keeps them): every node type
// fed, on each port in turn, the pattern with subnormal pixels — a premultiplied pixel whose alpha
// and colour are subnormal, subnormal colour under alpha 1, a subnormal alpha over colour 0, and
// negative subnormals — renders in fp32 finite wherever the reference is, and within the node's
// float tolerance of the fp64 reference.
GPU_TEST(StressFormats, EveryNodeTypeWithSubnormalInputsMatchesTheReference) {
    const float sub = std::numeric_limits<float>::denorm_min() * 1000.0f;  // 1.4e-42
    const float subMax = std::numeric_limits<float>::min() * 0.5f;         // 5.9e-39, subnormal too
    ASSERT_TRUE(std::fpclassify(sub) == FP_SUBNORMAL && std::fpclassify(subMax) == FP_SUBNORMAL);
    int covered = 0;
    for (const NodeType* t : registry().all()) {
        if (!skipReason(*t).empty() || t->inputs.empty()) continue;
        SCOPED_TRACE(t->name);
        const auto outs = outputsOf(*t);
        for (std::size_t port = 0; port < t->inputs.size(); ++port) {
            if (t->name == "watercolor" && t->inputs[port].name == "transfer") continue;  // a LUT, not an image
            SCOPED_TRACE(t->inputs[port].name);
            ImageF img = halfExactPattern(std::int64_t(40 + port));
            for (int y = 0; y < img.height; ++y)
                for (int x = 0; x < img.width; ++x) {
                    float* px = img.at(x, y);
                    switch ((x * 7 + y * 3) % 8) {
                        case 0: px[0] = px[1] = px[2] = sub, px[3] = subMax; break;           // subnormal premultiplied
                        case 1: px[0] = subMax, px[1] = sub, px[2] = -sub, px[3] = 1; break;  // under opaque
                        case 2: px[0] = px[1] = px[2] = 0, px[3] = sub; break;                // subnormal alpha
                        case 3: px[0] = -subMax, px[1] = -sub, px[2] = 0; break;              // negative colour
                        default: break;
                    }
                }
            Graph g = nodeGraph(*t, false, int(port), &img);
            const auto ref = refRender(g, outs);
            Status st;
            const auto f32 = gpuRender(g, outs, gpu::Format::RGBA32F, &st);
            ASSERT_TRUE(st.ok()) << st.geterror();
            for (std::size_t o = 0; o < outs.size(); ++o) {
                const auto e = test::compare(f32[o], ref[o]);
                std::printf("[subnormal] %-15s %-10s %-7s float-ref %10.3g (tolerance %g)\n", t->name.c_str(),
                            t->inputs[port].name.c_str(), t->outputs[o].c_str(), e.maxRel, t->toleranceFloat);
                EXPECT_TRUE(e.sameSize && e.finite) << outs[o];
                EXPECT_LE(e.maxRel, t->toleranceFloat) << outs[o] << ": float vs the fp64 reference";
            }
        }
        ++covered;
    }
    EXPECT_GE(covered, 20);
}

// ---------------------------------------------------------------------------------------------
// NaN and ±Inf in an input image.

namespace {

// The pattern with bad pixels: NaN in all four channels, +Inf, −Inf, and NaN in alpha only and
// in red only, each at its own pixel, far enough apart that reaches do not overlap the checks.
struct BadPixel {
    int x, y;
    const char* what;
};
const std::vector<BadPixel> kBad = {
    {10, 10, "NaN"}, {36, 10, "+Inf"}, {10, 30, "-Inf"}, {36, 30, "NaN alpha"}, {24, 20, "NaN red"}};

ImageF badImage(std::int64_t seed) {
    ImageF img = halfExactPattern(seed);
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
    for (const auto& b : kBad) {
        float* p = img.at(b.x, b.y);
        const std::string w = b.what;
        if (w == "NaN") p[0] = p[1] = p[2] = p[3] = nan;
        if (w == "+Inf") p[0] = p[1] = p[2] = p[3] = inf;
        if (w == "-Inf") p[0] = p[1] = p[2] = p[3] = -inf;
        if (w == "NaN alpha") p[3] = nan;
        if (w == "NaN red") p[0] = nan;
    }
    return img;
}

int distanceToBad(int x, int y) {
    int d = 1 << 30;
    for (const auto& b : kBad) d = std::min(d, std::max(std::abs(x - b.x), std::abs(y - b.y)));
    return d;
}

// Pixels (outside `reach` of every bad pixel) where `with` differs from `clean` or is not
// finite where `clean` is, and the farthest non-finite pixel's distance.
struct Spread {
    int differing = 0;       // beyond the reach
    int farthestBad = -1;    // Chebyshev distance of the farthest non-finite output pixel (−1: none)
    int nonFiniteAtBad = 0;  // bad input pixels whose output pixel is not finite (in some channel)
    std::string which;       // their names
};
template <class T>
Spread spreadOf(const Image<T>& with, const Image<T>& clean, int reach) {
    Spread s;
    if (with.size() != clean.size()) {
        s.differing = -1;
        return s;
    }
    for (int y = 0; y < with.height; ++y)
        for (int x = 0; x < with.width; ++x) {
            const int d = distanceToBad(x, y);
            bool finite = true, same = true;
            for (int c = 0; c < 4; ++c) {
                const double a = with.at(x, y)[c], b = clean.at(x, y)[c];
                finite = finite && std::isfinite(a);
                same = same && (a == b || (std::isnan(a) && std::isnan(b)));
            }
            if (!finite) s.farthestBad = std::max(s.farthestBad, d);
            if (!finite && d == 0) {
                ++s.nonFiniteAtBad;
                for (const auto& b : kBad)
                    if (b.x == x && b.y == y) s.which += std::string(s.which.empty() ? "" : ", ") + b.what;
            }
            if (reach >= 0 && d > reach && !same) ++s.differing;
        }
    return s;
}

}  // namespace

// A new node type cannot be forgotten here: every type with image inputs either is a pixel
// function (reach 0 by construction) or states its reach (NodeType::Exercise).
TEST(StressNanInf, EveryTypeWithInputsStatesItsReach) {
    int stated = 0;
    for (const NodeType* t : registry().all()) {
        if (!skipReason(*t).empty() || t->inputs.empty()) continue;
        EXPECT_TRUE(t->pixel || t->exercise.reach) << t->name << ": a type with image inputs that is not a pixel "
                                                   << "function states its reach (NodeType::Exercise::reach)";
        stated += t->pixel || t->exercise.reach;
    }
    EXPECT_GE(stated, 20);
}

GPU_TEST(StressNanInf, EveryNodeTypeRendersAndKeepsBadValuesWithinItsReach) {
    int covered = 0;
    for (const NodeType* t : registry().all()) {
        if (!skipReason(*t).empty()) continue;
        SCOPED_TRACE(t->name);
        const auto outs = outputsOf(*t);
        if (t->inputs.empty()) {
            std::printf("[nan] %-15s a generator: no image input\n", t->name.c_str());
            continue;
        }
        for (std::size_t port = 0; port < t->inputs.size(); ++port) {
            const std::string& portName = t->inputs[port].name;
            SCOPED_TRACE(portName);
            const int reach = reachOf(*t, portName);
            const ImageF bad = badImage(std::int64_t(40 + port));
            Graph g = nodeGraph(*t, true, int(port), &bad);
            Graph clean = nodeGraph(*t, true);
            for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
                Status st;
                const auto with = gpuRender(g, outs, fmt, &st);
                ASSERT_TRUE(st.ok()) << gpu::formatName(fmt) << ": " << st.geterror();
                const auto ok = gpuRender(clean, outs, fmt);
                for (std::size_t o = 0; o < outs.size(); ++o) {
                    const Spread s = spreadOf(with[o], ok[o], reach);
                    std::printf(
                        "[nan] %-15s %-10s %-7s %-5s bad pixels non-finite out: %d of %zu, farthest "
                        "non-finite at distance %d (reach %d), changed beyond the reach: %d [%s]\n",
                        t->name.c_str(), portName.c_str(), t->outputs[o].c_str(), gpu::formatName(fmt),
                        s.nonFiniteAtBad, kBad.size(), s.farthestBad, reach, s.differing, s.which.c_str());
                    EXPECT_EQ(s.differing, 0) << outs[o] << " in " << gpu::formatName(fmt)
                                              << ": bad input values reached beyond " << reach << " pixels";
                    // Documented as finite whatever the input (they clamp what they read).
                    if (t->name == "glaze" || t->name == "watercolor" || portName == "mask")
                        EXPECT_EQ(s.farthestBad, -1) << outs[o] << " in " << gpu::formatName(fmt)
                                                     << ": documented to clamp NaN/Inf to finite values";
                }
            }
            // The fp64 reference must not crash either (e.g. a NaN turned into a LUT index) and
            // follows the same locality.
            auto ref = evaluateReference(g, {PortRef::parse(outs[0])});
            ASSERT_TRUE(ref.ok()) << ref.geterror();
            auto refClean = evaluateReference(clean, {PortRef::parse(outs[0])});
            ASSERT_TRUE(refClean.ok()) << refClean.geterror();
            const Spread s = spreadOf((*ref)[0], (*refClean)[0], reach);
            EXPECT_EQ(s.differing, 0) << "reference: bad input values reached beyond " << reach << " pixels";
        }
        ++covered;
    }
    EXPECT_GE(covered, 20);
}

// ---------------------------------------------------------------------------------------------
// Banding: a horizontal gradient through 10 chained nodes that together are the identity (gamma
// and its inverse, the sRGB pair, degamma and its inverse gamma, multiply by opaque white, the
// identity convolution, a vertical blur of a horizontal ramp, over with a transparent fg), in
// the half working format. Two ramps of 256 pixels: the full range [0, 1] (8-bit steps of 1/255)
// and a dark ramp [0, 1/64] (steps of 6.1e-5, ~8 half ulps at its top).

namespace {

// The half next to h toward 0 (h a positive half value).
float halfTowardZero(float h) {
    Imath::half f(h);
    std::uint16_t bits = f.bits();
    if (bits & 0x7fff) --bits;
    f.setBits(bits);
    return float(f);
}

struct Banding {
    int levels = 0;      // distinct output values along the row
    int reversals = 0;   // steps that go down
    double maxErr = 0;   // max |out − ideal|
    double maxStep = 0;  // largest step between neighbours
    double minStep = INFINITY;
    int eightBitMismatches = 0;  // pixels whose round(255·out) differs from round(255·ideal)
    int worstX = 0;
    int formatLevels = 0;  // distinct levels the format can hold at the darkest intermediate
};

Banding bandingOf(double top, gpu::Format format) {
    const int W = 256;
    Graph g(registry());
    g.settings().size = {W, 4};
    ImageF ramp(W, 4);
    for (int y = 0; y < 4; ++y)
        for (int x = 0; x < W; ++x) {
            float* p = ramp.at(x, y);
            p[0] = p[1] = p[2] = float(top * x / (W - 1));
            p[3] = 1;
        }
    addImage(g, "ramp", ramp);
    must(g.addNode("constant", "white"));
    must(g.setParam("white", "color", std::vector<double>{1, 1, 1, 1}));
    must(g.addNode("constant", "clear"));
    must(g.setParam("clear", "color", std::vector<double>{0, 0, 0, 0}));
    struct Step {
        std::string type;
        std::vector<std::pair<std::string, ParamValue>> params;
        std::string fg;  // two-input nodes: the fg source
    };
    const std::vector<double> g22{2.2, 2.2, 2.2};
    const std::vector<Step> chain = {
        {"gamma", {{"gamma", g22}}, ""},
        {"gamma", {{"gamma", g22}, {"invert", true}}, ""},
        {"srgb", {{"direction", std::string("to-linear")}}, ""},
        {"srgb", {{"direction", std::string("to-srgb")}}, ""},
        {"degamma", {{"gamma", 2.2}}, ""},
        {"gamma", {{"gamma", g22}, {"invert", true}}, ""},
        {"blend", {{"mode", std::string("multiply")}}, "white"},
        {"convolve", {{"kernel", std::string("0 0 0  0 1 0  0 0 0")}}, ""},
        {"blur", {{"sigma_x", 0.0}, {"sigma_y", 1.0}}, ""},
        {"over", {}, "clear"},
    };
    std::string prev = "ramp";
    for (std::size_t i = 0; i < chain.size(); ++i) {
        const std::string id = "c" + std::to_string(i);
        must(g.addNode(chain[i].type, id));
        for (const auto& [k, v] : chain[i].params) must(g.setParam(id, k, v));
        if (chain[i].fg.empty()) must(g.connect({prev}, id, "in"));
        else {
            must(g.connect({chain[i].fg}, id, "fg"));
            must(g.connect({prev}, id, "bg"));
        }
        prev = id;
    }
    const ImageF out = gpuRender1(g, prev, format);
    Banding b;
    std::set<float> levels;
    for (int x = 0; x < W; ++x) {
        const float v = out.at(x, 1)[0];
        levels.insert(v);
        const double ideal = top * x / (W - 1);
        if (std::abs(v - ideal) > b.maxErr) b.worstX = x;
        b.maxErr = std::max(b.maxErr, std::abs(v - ideal));
        if (std::lround(255 * v) != std::lround(255 * ideal)) ++b.eightBitMismatches;
        if (x > 0) {
            const double step = double(v) - out.at(x - 1, 1)[0];
            if (step < 0) ++b.reversals;
            b.maxStep = std::max(b.maxStep, step);
            b.minStep = std::min(b.minStep, step);
        }
    }
    b.levels = int(levels.size());
    // The levels the format itself keeps at the chain's darkest intermediate (c^2.2 after the
    // first gamma), rounding to nearest or toward zero (llvmpipe's float → half store truncates:
    // see docs/numerics.md); no node may lose levels beyond these.
    std::set<float> nearest, truncated;
    for (int x = 0; x < W; ++x) {
        const float v = float(std::pow(top * x / (W - 1), 2.2));
        const float h = roundToHalf(v);
        nearest.insert(h);
        truncated.insert(h > v ? halfTowardZero(h) : h);
    }
    b.formatLevels = format == gpu::Format::RGBA16F ? int(std::min(nearest.size(), truncated.size())) : W;
    return b;
}

}  // namespace

GPU_TEST(StressFormats, GradientThroughTenNodesInHalfShowsNoBanding) {
    for (double top : {1.0, 1.0 / 64}) {
        const double ideal = top / 255;
        for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            const Banding b = bandingOf(top, fmt);
            std::printf(
                "[banding] ramp [0, %g] %-5s: %d distinct levels of 256 (the format keeps %d), %d reversals, "
                "max |out - ideal| %.3g (%.3g steps, at x = %d), steps in [%.3g, %.3g] x the ideal step, "
                "8-bit mismatches %d\n",
                top, gpu::formatName(fmt), b.levels, b.formatLevels, b.reversals, b.maxErr, b.maxErr / ideal, b.worstX,
                b.minStep / ideal, b.maxStep / ideal, b.eightBitMismatches);
            SCOPED_TRACE(std::string(gpu::formatName(fmt)) + " ramp top " + std::to_string(top));
            EXPECT_EQ(b.reversals, 0) << "the ramp stays monotonic";
            // The chain goes through c^2.2 twice (gamma, then degamma on already rounded values),
            // so one level more than a single rounding loses may merge (measured: 240 vs 241).
            EXPECT_GE(b.levels, b.formatLevels - 1) << "no level lost beyond what the format loses at c^2.2";
            if (fmt == gpu::Format::RGBA32F) {
                EXPECT_EQ(b.levels, 256);
                EXPECT_LE(b.maxErr, 1e-6);
            } else if (top == 1.0) {
                // Full range: every level distinct, no step below half or above 1.5 ideal steps
                // (a band would show as a 0 step next to a 2x one), and at most one half ulp at
                // 1 (2^-11) per node of drift: the half error of each node rounding its output.
                EXPECT_EQ(b.levels, 256);
                EXPECT_GE(b.minStep, 0.5 * ideal);
                EXPECT_LE(b.maxStep, 1.5 * ideal);
                EXPECT_LE(b.maxErr, 10 * std::ldexp(1.0, -11));
            }
        }
    }
}
