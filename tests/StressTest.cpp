// Numerical stress suite, part 1 (issue #5): long iterated filter chains, the blend and
// Porter–Duff edge-value grid, noise far from the origin, Kubelka–Munk stacks at extreme values.
// Part 2 (tests/StressFormatsTest.cpp): fp16 vs fp32 for every node type, banding through a
// chain, NaN/Inf inputs for every node type. Bounds and measured values: docs/numerics.md.
//
// Where an existing test already covers an item of the issue, this file extends it rather than
// repeating it (each section says which test covers the rest).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "tests/StressTestSupport.h"

using namespace gouache;
using namespace gouache::stress;

namespace {

// ---------------------------------------------------------------------------------------------
// 1000 iterations of smooth, sharpen and blur on a random 64×64 image.
//
// Boundary: wrap. With the image tiling, every one of these kernels (weights summing to 1) keeps
// the mean exactly in exact arithmetic, so any mean drift is rounding; clamp would let the edge
// pixels' weights differ from 1 and black would drain the mean through the border, so neither is
// a fair expectation. Each chain is one graph (the planner keeps ≤ 3 textures live along it).

constexpr int kIterations = 1000;
const Size kIterSize{64, 64};
constexpr std::int64_t kIterSeed = 31;

// pattern → `nodes` chained nodes of `type` (ids f0 … f<nodes−1>), each with `params`.
Graph iteratedChain(const std::string& type, int nodes, const std::vector<std::pair<std::string, ParamValue>>& params) {
    Graph g(registry());
    g.settings().size = kIterSize;
    addPattern(g, "p", kIterSeed);
    std::string prev = "p";
    for (int i = 0; i < nodes; ++i) {
        const std::string id = "f" + std::to_string(i);
        must(g.addNode(type, id));
        for (const auto& [k, v] : params) must(g.setParam(id, k, v));
        must(g.connect({prev}, id, "in"));
        prev = id;
    }
    return g;
}

struct MeanDrift {
    double gpu = 0, ref = 0;  // max over channels of |mean_n − mean_0|
};
MeanDrift meanDrift(const ImageF& gpu, const ImageD& ref, const ImageF& in) {
    MeanDrift d;
    for (int c = 0; c < 4; ++c) {
        const double m0 = mean(in, c);
        d.gpu = std::max(d.gpu, std::abs(mean(gpu, c) - m0));
        d.ref = std::max(d.ref, std::abs(mean(ref, c) - m0));
    }
    return d;
}

// Smoothing chains (smooth, blur) converge to the mean: fp32 must keep the mean within meanBound,
// stay finite, stay within the input's range (a weighted average cannot leave it, so a value
// outside it is drift towards saturation), and end where the fp64 reference ends.
void checkSmoothingChain(const std::string& what, Graph& g, const std::string& last, double meanBound,
                         double tolAgainstRef) {
    const ImageF in = test::patternImage(kIterSize, kIterSeed);
    const ImageF out = gpuRender1(g, last);
    const ImageD ref = refRender1(g, last);
    ASSERT_EQ(out.size(), ref.size());
    const MeanDrift d = meanDrift(out, ref, in);
    const test::ImageError e = test::compare(out, ref);
    double lo = INFINITY, hi = -INFINITY, rlo = INFINITY, rhi = -INFINITY;
    for (std::size_t i = 0; i < out.pixels.size(); ++i) {
        if (i % 4 != 0) continue;  // red is enough for the range report
        lo = std::min(lo, double(out.pixels[i])), hi = std::max(hi, double(out.pixels[i]));
        rlo = std::min(rlo, ref.pixels[i]), rhi = std::max(rhi, ref.pixels[i]);
    }
    std::printf(
        "[iter] %-8s x%d: mean drift fp32 %.3g (fp64 reference %.3g); max |fp32 - ref| %.3g (bound %.3g); "
        "red range fp32 [%.7f, %.7f], ref [%.7f, %.7f]\n",
        what.c_str(), kIterations, d.gpu, d.ref, e.maxAbs, tolAgainstRef, lo, hi, rlo, rhi);
    EXPECT_EQ(countNonFinite(out), 0) << what;
    EXPECT_LE(d.gpu, meanBound) << what << ": mean preserved within " << meanBound << " in fp32";
    EXPECT_LE(d.ref, 1e-12) << what << ": the fp64 reference keeps the mean";
    EXPECT_LE(e.maxAbs, tolAgainstRef) << what << ": fp32 ends where the fp64 reference ends";
    for (int c = 0; c < 4; ++c) {
        double inLo = INFINITY, inHi = -INFINITY;
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x)
                inLo = std::min(inLo, double(in.at(x, y)[c])), inHi = std::max(inHi, double(in.at(x, y)[c]));
        for (int y = 0; y < out.height; ++y)
            for (int x = 0; x < out.width; ++x) {
                const double v = out.at(x, y)[c];
                if (v < inLo - 1e-6 || v > inHi + 1e-6) {
                    ADD_FAILURE() << what << ": (" << x << ", " << y << ") channel " << c << " = " << v
                                  << " left the input's range [" << inLo << ", " << inHi << "]";
                    return;
                }
            }
    }
}

}  // namespace

// Existing: FilterSmooth.FiftyIterationsKeepTheMean (50 iterations, fp32 only, no reference).
GPU_TEST(StressIterate, SmoothThousandTimesKeepsTheMeanAndMatchesTheReference) {
    // 10 nodes × 100 iterations (the node's maximum) = 1000 passes.
    Graph g = iteratedChain("smooth", 10, {{"iterations", std::int64_t(100)}, {"boundary", std::string("wrap")}});
    // Both converge to the (same) mean; what is left is rounding near the mean's value. The
    // binomial's sixteenths are exact in float: the drift is the passes' own rounding (8.2e-9
    // measured on llvmpipe).
    checkSmoothingChain("smooth", g, "f9", 5e-8, 1e-6);
}

// Existing: FilterBlur.ConstantStaysConstant (one blur). 1000 chained blur nodes (2000 passes).
GPU_TEST(StressIterate, BlurThousandTimesKeepsTheMeanAndMatchesTheReference) {
    Graph g = iteratedChain("blur", kIterations, {{"sigma", 1.0}, {"boundary", std::string("wrap")}});
    // The Gaussian's 7 weights rounded to float one by one summed to 1 + ~5e-8, which over 2000
    // passes scaled the image by ~1e-4 (mean drift 2.8e-5 at a mean of 0.25). Their float values
    // now sum to exactly 1 (filter::floatWeightsSummingToOne): measured drift 9.3e-9 and max
    // |fp32 − ref| 1.2e-7 on llvmpipe, as smooth's, and the same bounds.
    checkSmoothingChain("blur", g, "f" + std::to_string(kIterations - 1), 5e-8, 1e-6);
}

// Sharpen (2δ − smooth) doubles the highest frequency every pass: after n passes the image's
// largest value A_n grows like 2^n, so 1000 passes overflow fp32 (A > 3.4e38 from n ≈ 128 on)
// whatever the precision — the fp64 reference itself reaches ~1e300. What fp32 must do is
// follow the reference while the reference is representable: finite, the mean kept within
// 1e-4 relative to the image's amplitude, |fp32 − ref| ≤ n · toleranceFloat · max(1, A_n)
// (the node's per-iteration tolerance, as FilterSharpen.* uses it), and no overflow before the
// reference's own values approach FLT_MAX. Checked every 10 passes (100 nodes × 10 iterations).
GPU_TEST(StressIterate, SharpenThousandTimesFollowsTheReferenceUntilFp32Overflows) {
    constexpr int kPer = 10, kNodes = kIterations / kPer;
    Graph g = iteratedChain("sharpen", kNodes, {{"iterations", std::int64_t(kPer)}, {"boundary", std::string("wrap")}});
    std::vector<std::string> outs;
    for (int i = 0; i < kNodes; ++i) outs.push_back("f" + std::to_string(i));
    const std::vector<ImageF> gpu = gpuRender(g, outs, gpu::Format::RGBA32F);
    const std::vector<ImageD> ref = refRender(g, outs);
    const ImageF in = test::patternImage(kIterSize, kIterSeed);
    const double tol = registry().find("sharpen")->toleranceFloat;
    const double fltMax = std::numeric_limits<float>::max();
    int firstNonFinite = -1, lastRepresentable = -1;
    double worstRel = 0, worstMean = 0;
    for (int i = 0; i < kNodes; ++i) {
        const int n = (i + 1) * kPer;
        const double A = maxAbs(ref[i]);
        ASSERT_TRUE(std::isfinite(A)) << "the fp64 reference stays finite for 1000 passes (2^1000 < DBL_MAX)";
        const int bad = countNonFinite(gpu[i]);
        if (bad && firstNonFinite < 0) firstNonFinite = n;
        // Intermediate sums reach Σ|w| = 3.5 times the previous pass's values: allow that factor.
        if (A * 3.5 * 2 >= fltMax) continue;
        lastRepresentable = n;
        EXPECT_EQ(bad, 0) << "fp32 overflowed after " << n << " passes while the reference peaks at " << A;
        if (bad) continue;
        const double scale = std::max(1.0, A);
        double diff = 0;
        for (std::size_t k = 0; k < ref[i].pixels.size(); ++k)
            diff = std::max(diff, std::abs(double(gpu[i].pixels[k]) - ref[i].pixels[k]));
        const double rel = diff / scale;
        worstRel = std::max(worstRel, rel / n);
        EXPECT_LE(rel, n * tol) << "after " << n << " passes (A = " << A << ")";
        const MeanDrift d = meanDrift(gpu[i], ref[i], in);
        worstMean = std::max(worstMean, d.gpu / scale);
        EXPECT_LE(d.gpu / scale, 1e-4) << "after " << n << " passes: mean drift " << d.gpu << " at amplitude " << A;
        EXPECT_LE(d.ref / scale, 1e-12) << "after " << n << " passes";
        if (n % 100 == 0 || n <= 30)
            std::printf(
                "[iter] sharpen x%-4d amplitude %.3g: |fp32 - ref| / max(1, A) %.3g, mean drift fp32 %.3g "
                "(ref %.3g)\n",
                n, A, rel, d.gpu, d.ref);
    }
    std::printf(
        "[iter] sharpen: reference representable in fp32 (with the 3.5x margin) up to %d passes; fp32 first "
        "non-finite after %d passes; worst |fp32 - ref| / (n max(1, A)) %.3g (tolerance %.3g per pass); "
        "worst mean drift / max(1, A) %.3g; reference amplitude after 1000 passes %.3g\n",
        lastRepresentable, firstNonFinite, worstRel, tol, worstMean, maxAbs(ref.back()));
    EXPECT_GE(lastRepresentable, 100) << "the test sees the growth for at least 100 passes";
    EXPECT_TRUE(firstNonFinite < 0 || firstNonFinite > lastRepresentable);
}

// ---------------------------------------------------------------------------------------------
// Blend modes and Porter–Duff on the issue's grid: α ∈ {0, 1e-8, 1e-4, 1}, colour ∈ {−1, 0, 1e-8,
// 1, 4, 1e4}. Existing: Blend*.EdgeValueGridIsFiniteAndMatchesReference (values {0, tiny, 0.5, 1,
// 2}, valid and invalid premultiplied pairs): this grid adds negative, large and tiny-alpha values,
// where un-premultiplying divides by α = 1e-8 (straight colours up to 1e12) or must be guarded at
// α = 0 (colour 1e4 at α 0 would be an infinite straight colour).

namespace {

const std::vector<float> kGridAlpha = {0.0f, 1e-8f, 1e-4f, 1.0f};
const std::vector<float> kGridColour = {-1.0f, 0.0f, 1e-8f, 1.0f, 4.0f, 1e4f};
constexpr int kGridN = 6 * 6 * 4;  // (r, g, α) combinations per image axis

// In half the GPU sees values rounded to half: 1e-8 would become 0 (a duplicate), so the half
// grid uses the smallest half 2^-24 in its place and 1e-4 rounded to half; the reference gets
// the same values.
float gridValue(float v, bool half) {
    if (!half) return v;
    if (v == 1e-8f) return std::ldexp(1.0f, -24);
    return roundToHalf(v);
}

// kGridN × kGridN: the source varies along x, the backdrop along y. Blue takes a third colour so
// that r, g and b differ (the non-separable modes see real hues), grey where ir = ig.
ImageF stressGrid(bool backdrop, bool half) {
    ImageF img(kGridN, kGridN);
    for (int y = 0; y < kGridN; ++y)
        for (int x = 0; x < kGridN; ++x) {
            const int i = backdrop ? y : x;
            const int ir = i % 6, ig = (i / 6) % 6, ia = i / 36;
            float* p = img.at(x, y);
            p[0] = gridValue(kGridColour[ir], half);
            p[1] = gridValue(kGridColour[ig], half);
            p[2] = gridValue(kGridColour[(2 * ir - ig + 12) % 6], half);
            p[3] = gridValue(kGridAlpha[ia], half);
        }
    return img;
}

Graph stressGridGraph(const std::string& type, bool half) {
    Graph g(registry());
    addImage(g, "fg", stressGrid(false, half));
    addImage(g, "bg", stressGrid(true, half));
    must(g.addNode(type, "node"));
    must(g.connect({"fg"}, "node", "fg"));
    must(g.connect({"bg"}, "node", "bg"));
    return g;
}

struct GridResult {
    double worstRel = 0;     // |gpu − ref| / max(1, |ref|)
    double worstScaled = 0;  // |gpu − ref| / scale, the bound checked
    int nonFinite = 0, refNonFinite = 0, bad = 0, overflow = 0;
    std::string worstWhere;
};

// Compares the node's output with the reference. The bound is the node's tolerance (for its
// params) relative to the formula's condition at that pixel: S = Σ_i |x_i · ∂f/∂x_i| over the
// eight input values (fg and bg RGBA), from central differences of the fp64 reference at ±1e-6
// relative. That is what rounding the inputs or the terms by ε does to an exact evaluation (with
// colours of ±1e4, co = cs·Fa + cb·Fb reaches 1e4-sized terms while the sum can be 0; multiply's
// cs·cb has S = 2|cs·cb|, not M²), so scale = max(1, |ref|, S) and |gpu − ref| ≤ tol · scale,
// in both formats. Where the formula has a kink or a pole between the two samples, S is large
// there, as the condition is. The non-separable modes (hue, saturation, color, luminosity; W3C
// SetLum then ClipColor) are computed through intermediate colours as large as the inputs'
// largest |value| M even where the result is small (SetLum adds a luminance difference to every
// channel): their scale also holds M (`intermediatesOfInputSize`), the rounding of those terms.
GridResult checkStressGrid(Graph& g, const std::string& type, gpu::Format format, bool intermediatesOfInputSize) {
    const NodeType* t = g.registry().find(type);
    const Node* node = g.findNode("node");
    const ParamSet params = node->paramSet(g.settings().frame);
    const NodeType::Tolerance bounds = t->tolerance(params);
    const double tol = format == gpu::Format::RGBA32F ? bounds.fp32 : bounds.fp16;
    const ImageF out = gpuRender1(g, "node", format);
    const auto refs = refRender(g, {"node", "fg", "bg"});
    const ImageD& ref = refs[0];
    GridResult r;
    if (out.size() != ref.size()) {
        ADD_FAILURE() << "size";
        return r;
    }
    // The condition S per pixel and channel.
    ImageD cond(ref.width, ref.height, 0.0);
    constexpr double h = 1e-6;
    for (int k = 0; k < 2; ++k)
        for (int c = 0; c < 4; ++c) {
            ImageD lo = refs[std::size_t(1 + k)], hi = lo;
            for (std::size_t i = std::size_t(c); i < lo.pixels.size(); i += 4) {
                lo.pixels[i] *= 1 - h;
                hi.pixels[i] *= 1 + h;
            }
            auto eval = [&](const ImageD& in) {
                std::vector<const ImageD*> ins = {k == 0 ? &in : &refs[1], k == 1 ? &in : &refs[2]};
                NodeCpuContext ctx{"node", params, ins, {Size{ref.width, ref.height}}, g.settings(), g.baseDir()};
                auto res = t->cpu(ctx);
                EXPECT_TRUE(res.ok());
                return res.ok() ? std::move((*res)[0]) : ImageD(ref.width, ref.height, 0.0);
            };
            const ImageD fl = eval(lo), fh = eval(hi);
            for (std::size_t i = 0; i < cond.pixels.size(); ++i) {
                const double d = std::abs(fh.pixels[i] - fl.pixels[i]) / (2 * h);
                if (std::isfinite(d)) cond.pixels[i] += d;
                else cond.pixels[i] = INFINITY;
            }
        }
    for (int y = 0; y < ref.height; ++y)
        for (int x = 0; x < ref.width; ++x) {
            double M = 0;
            if (intermediatesOfInputSize)
                for (int c = 0; c < 4; ++c)
                    M = std::max({M, std::abs(refs[1].at(x, y)[c]), std::abs(refs[2].at(x, y)[c])});
            for (int c = 0; c < 4; ++c) {
                const double termScale = std::max(cond.at(x, y)[c], M);
                const double rv = ref.at(x, y)[c], v = out.at(x, y)[c];
                if (!std::isfinite(rv)) {
                    ++r.refNonFinite;
                    continue;
                }
                if (format == gpu::Format::RGBA16F && std::abs(rv) > 65504.0) {
                    ++r.overflow;  // not storable in half: only required not to be NaN
                    if (std::isnan(v)) ++r.nonFinite;
                    continue;
                }
                if (!std::isfinite(v)) {
                    ++r.nonFinite;
                    continue;
                }
                const double d = std::abs(v - rv);
                r.worstRel = std::max(r.worstRel, d / std::max(1.0, std::abs(rv)));
                const double scaled = d / std::max({1.0, std::abs(rv), termScale});
                if (scaled > tol) ++r.bad;
                if (scaled > r.worstScaled) {
                    r.worstScaled = scaled;
                    char buf[240];
                    std::snprintf(buf, sizeof buf,
                                  "pixel (%d, %d) channel %d: gpu %.9g, ref %.9g; fg (%g %g %g %g) bg (%g %g %g %g)", x,
                                  y, c, v, rv, refs[1].at(x, y)[0], refs[1].at(x, y)[1], refs[1].at(x, y)[2],
                                  refs[1].at(x, y)[3], refs[2].at(x, y)[0], refs[2].at(x, y)[1], refs[2].at(x, y)[2],
                                  refs[2].at(x, y)[3]);
                    r.worstWhere = buf;
                }
            }
        }
    EXPECT_EQ(r.refNonFinite, 0) << "the reference itself made NaN/Inf";
    EXPECT_EQ(r.nonFinite, 0) << gpu::formatName(format);
    EXPECT_EQ(r.bad, 0) << gpu::formatName(format) << ": worst " << r.worstScaled << " (tolerance " << tol << ") at "
                        << r.worstWhere;
    return r;
}

const std::vector<std::string> kModes = {
    "normal",     "multiply",   "screen",     "overlay",   "darken", "lighten",    "color_dodge", "color_burn",
    "hard_light", "soft_light", "difference", "exclusion", "hue",    "saturation", "color",       "luminosity"};
const std::vector<std::string> kOps = {"clear",   "src",     "dst",      "src_over", "dst_over", "src_in", "dst_in",
                                       "src_out", "dst_out", "src_atop", "dst_atop", "xor",      "plus"};

}  // namespace

GPU_TEST(StressGrid, BlendModesOnTheIssueGridAreFiniteAndMatchTheReference) {
    for (const auto& mode : kModes)
        for (bool straight : {false, true})
            for (bool half : {false, true}) {
                const std::string what = mode + (straight ? " straight" : "") + (half ? " half" : " float");
                SCOPED_TRACE(what);
                Graph g = stressGridGraph("blend", half);
                must(g.setParam("node", "mode", mode));
                must(g.setParam("node", "fg_straight", straight));
                must(g.setParam("node", "bg_straight", straight));
                const bool setLum = mode == "hue" || mode == "saturation" || mode == "color" || mode == "luminosity";
                const GridResult r =
                    checkStressGrid(g, "blend", half ? gpu::Format::RGBA16F : gpu::Format::RGBA32F, setLum);
                std::printf("[grid] blend %-24s max |gpu-ref|/max(1,|ref|) %.3g, /scale %.3g%s\n", what.c_str(),
                            r.worstRel, r.worstScaled, r.overflow ? " (some results beyond the half range)" : "");
            }
}

GPU_TEST(StressGrid, PorterDuffOnTheIssueGridIsFiniteAndMatchesTheReference) {
    for (const auto& op : kOps)
        for (bool half : {false, true}) {
            const std::string what = op + (half ? " half" : " float");
            SCOPED_TRACE(what);
            Graph g = stressGridGraph("porter_duff", half);
            must(g.setParam("node", "operator", op));
            const GridResult r =
                checkStressGrid(g, "porter_duff", half ? gpu::Format::RGBA16F : gpu::Format::RGBA32F, false);
            std::printf("[grid] porter_duff %-18s max |gpu-ref|/max(1,|ref|) %.3g, /scale %.3g\n", what.c_str(),
                        r.worstRel, r.worstScaled);
        }
    for (bool half : {false, true}) {  // over: the same operator as src_over, its own node
        Graph g = stressGridGraph("over", half);
        const GridResult r = checkStressGrid(g, "over", half ? gpu::Format::RGBA16F : gpu::Format::RGBA32F, false);
        std::printf("[grid] over %-25s max |gpu-ref|/max(1,|ref|) %.3g, /scale %.3g\n", half ? "half" : "float",
                    r.worstRel, r.worstScaled);
    }
}

// ---------------------------------------------------------------------------------------------
// Noise at lattice offsets 0, 10³, 10⁶ and −10⁶. Existing: NoiseNode.FarFromTheOriginIsAsExactAsAtTheOrigin
// (fbm, raw range, seed 0, β 2 and 1.9, offsets in x/y/z). Here the other modes, a shuffled
// permutation, wrap (periodic lattice), the classic basis and the z slice param at the same
// offsets: the error vs the fp64 reference at an offset stays within the node's tolerance and
// within 3× the error at the origin (+1e-6): no precision collapse.

GPU_TEST(StressNoise, EveryModeFarFromTheOriginIsAsExactAsAtTheOrigin) {
    struct Case {
        std::string mode;
        bool wrap;
        std::string basis = "improved";
    };
    const std::vector<Case> cases = {{"turbulence", false}, {"seed_remap", false},     {"fbm", true},
                                     {"turbulence", true},  {"fbm", false, "classic"}, {"seed_remap", true, "classic"}};
    for (const auto& c : cases) {
        double errOrigin = -1;
        for (double base : {0.0, 1e3, 1e6, -1e6}) {
            const std::string what =
                c.basis + " " + c.mode + (c.wrap ? " wrap" : "") + " offset " + std::to_string(base);
            SCOPED_TRACE(what);
            std::printf("[noise] %s\n", what.c_str());
            Graph g(registry());
            g.settings().size = {48, 48};
            must(g.addNode("noise", "n"));
            must(g.setParam("n", "mode", c.mode));
            must(g.setParam("n", "basis", c.basis));
            must(g.setParam("n", "wrap", c.wrap));
            must(g.setParam("n", "seed", std::int64_t(7)));
            must(g.setParam("n", "octaves", std::int64_t(5)));
            must(g.setParam("n", "beta", c.wrap ? 2.0 : 1.9));
            must(g.setParam("n", "scale", std::vector<double>{6, 6}));
            must(g.setParam("n", "range", std::string("raw")));
            must(g.setParam("n", "offset", std::vector<double>{base + 0.37, base - 0.61, 0.0}));
            must(g.setParam("n", "z", base + 0.23));  // the slice param, not offset.z
            auto errs = test::checkAgainstReference(g, "n", "noise");
            ASSERT_EQ(errs.size(), 2u);
            const double e = errs[0].error.maxRel;
            if (base == 0) errOrigin = e;
            else EXPECT_LE(e, 3 * errOrigin + 1e-6) << "no precision collapse away from the origin";
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Kubelka–Munk at K, S, thickness ∈ {0, 1e-6, 1, 1e4}. Existing: GlazeStress.GridIsFiniteBoundedAndConservesEnergy
// covers the full grid for one layer (all 64 combinations: finite, R and T in [0, 1], R + T ≤ 1,
// over black = R, GPU = reference); GlazeStress.HostileThicknessIsClamped covers NaN/Inf/negative
// thickness. Here the same grid through four-layer stacks (the composition step
// R = R1 + T1²R2/(1 − R1R2) divides by 1 − R1R2, which reaches 0 for two white layers):
// every layer takes every (K, S) pair and every thickness, in 256 thickness combinations.

GPU_TEST(StressKubelkaMunk, FourLayerStacksOnTheGridAreFiniteBoundedAndConserveEnergy) {
    const double kGrid[4] = {0, 1e-6, 1, 1e4};
    Graph g(registry());
    // Pixel x = (i0, i1, i2, i3) base 4: layer l's thickness is kGrid[digit l of x], rounded to
    // half (1e-6 becomes 1.013e-6) so that both formats and the reference see the same input:
    // with K = 1e4 that 1.3% is a visible change of the layer, not the node's error.
    for (int l = 0; l < 4; ++l) {
        ImageF th(256, 1);
        for (int x = 0; x < 256; ++x)
            for (int k = 0; k < 4; ++k) th.at(x, 0)[k] = roundToHalf(float(kGrid[(x >> (2 * l)) & 3]));
        addImage(g, "x" + std::to_string(l), th);
    }
    // Node n, layer l, channel c takes (K, S) pair (12n + 3l + c) mod 16: 6 nodes give every
    // layer every pair.
    auto pairOf = [](int n, int l, int c) { return (12 * n + 3 * l + c) % 16; };
    std::vector<std::string> outs;
    for (int n = 0; n < 6; ++n)
        for (const char* result : {"stack_reflectance", "stack_transmittance", "over_paper"}) {
            const std::string id = std::string(result).substr(0, 7) + std::to_string(n);
            must(g.addNode("glaze", id));
            for (int l = 0; l < 4; ++l) {
                std::vector<double> K(3), S(3);
                for (int c = 0; c < 3; ++c) K[c] = kGrid[pairOf(n, l, c) / 4], S[c] = kGrid[pairOf(n, l, c) % 4];
                const std::string L = std::to_string(l);
                must(g.connect({"x" + L}, id, "thickness" + L));
                must(g.setParam(id, "k" + L, K));
                must(g.setParam(id, "s" + L, S));
            }
            must(g.setParam(id, "thickness_channel", std::string("r")));
            must(g.setParam(id, "result", std::string(result)));
            must(g.setParam(id, "paper_color", std::vector<double>{1, 1, 1}));  // white paper: the hardest
            outs.push_back(id);
        }
    const auto ref = refRender(g, outs);
    const NodeType* t = registry().find("glaze");
    struct Run {
        const char* name;
        double slack, tol;
        std::vector<ImageD> imgs;
    };
    std::vector<Run> runs;
    auto toD = [](const std::vector<ImageF>& v) {
        std::vector<ImageD> o;
        for (const auto& i : v) o.push_back(i.cast<double>());
        return o;
    };
    runs.push_back({"reference", 1e-12, 0, ref});
    runs.push_back({"gpu float", 1e-6, t->toleranceFloat, toD(gpuRender(g, outs, gpu::Format::RGBA32F))});
    runs.push_back({"gpu half", 1e-3, t->toleranceHalf, toD(gpuRender(g, outs, gpu::Format::RGBA16F))});
    for (const Run& run : runs) {
        double worstErr = 0, worstSum = -1, lo = INFINITY, hi = -INFINITY;
        int failures = 0;
        for (int n = 0; n < 6; ++n)
            for (int x = 0; x < 256; ++x)
                for (int c = 0; c < 3; ++c) {
                    const double R = run.imgs[3 * n].at(x, 0)[c], T = run.imgs[3 * n + 1].at(x, 0)[c],
                                 P = run.imgs[3 * n + 2].at(x, 0)[c];
                    bool ok = true;
                    for (double v : {R, T, P}) {
                        ok = ok && std::isfinite(v) && v >= 0 && v <= 1 + run.slack;
                        lo = std::min(lo, v), hi = std::max(hi, v);
                    }
                    ok = ok && R + T <= 1 + run.slack;
                    worstSum = std::max(worstSum, R + T - 1);
                    for (int k = 0; k < 3; ++k) {
                        const double e = std::abs(run.imgs[3 * n + k].at(x, 0)[c] - ref[3 * n + k].at(x, 0)[c]);
                        worstErr = std::max(worstErr, e);
                        ok = ok && e <= run.tol;
                    }
                    if (!ok && ++failures <= 5)
                        ADD_FAILURE() << run.name << " node " << n << " pixel " << x << " channel " << c << ": R " << R
                                      << " T " << T << " over white " << P << " (ref " << ref[3 * n].at(x, 0)[c] << ", "
                                      << ref[3 * n + 1].at(x, 0)[c] << ", " << ref[3 * n + 2].at(x, 0)[c] << ")";
                }
        std::printf(
            "[km] 4-layer stacks %-9s: 4608 stacks, values in [%.3g, %.3g], max R + T - 1 %.3g, max |gpu - ref| "
            "%.3g\n",
            run.name, lo, hi, worstSum, worstErr);
        EXPECT_EQ(failures, 0) << run.name;
    }
}
