// glaze: Kubelka–Munk glazes (nodes/glaze/Glaze.cpp). GPU against the fp64 reference in both formats;
// the KM stress grid (K, S, thickness over {0, 1e-6, 1, 1e4}: finite, in [0, 1], R + T ≤ 1);
// continuity of the S → 0 and K → 0 limits; a single layer over black and white paper; zero
// thickness returns the paper exactly; Curtis' inverse; two-layer composition; size rules and
// errors. Exact inputs come from `glaze_image`, a test-only node that hands out a stored image.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "nodes/glaze/KubelkaMunk.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// Images handed out by `glaze_image` (param slot); any float values, NaN and inf included.
std::map<std::int64_t, ImageF>& slots() {
    static std::map<std::int64_t, ImageF> s;
    return s;
}

const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        NodeType t;
        t.name = "glaze_image";
        t.family = "test";
        t.description = "the stored test image of `slot` (tests only)";
        t.params = {intParam("slot", 0, 0, 1e6, "which stored image")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            return std::vector<Size>{slots().at(c.params.getInt("slot")).size()};
        };
        t.gpu = [](NodeGpuContext& c) -> Status { return c.upload(c.output(), slots().at(c.params().getInt("slot"))); };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{slots().at(c.params.getInt("slot")).cast<double>()};
        };
        reg.add(std::move(t));
        NodeType p;  // the shared test pattern (tests/TestNodes.h), for realistic inputs
        p.name = "pattern";
        p.family = "test";
        p.description = "deterministic premultiplied RGBA noise (tests only)";
        p.params = {intParam("seed", 1, 0, 1e9, "random seed")};
        p.toleranceFloat = 0;
        p.toleranceHalf = 5e-4;
        p.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), test::patternImage(c.output().size, c.params().getInt("seed")));
        };
        p.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{test::patternImage(c.outputSizes[0], c.params.getInt("seed")).cast<double>()};
        };
        reg.add(std::move(p));
        return reg;
    }();
    return r;
}

// Stores `img` in `slot` and adds a glaze_image node `id` handing it out.
void addImage(Graph& g, const std::string& id, std::int64_t slot, ImageF img) {
    slots()[slot] = std::move(img);
    must(g.addNode("glaze_image", id));
    must(g.setParam(id, "slot", slot));
}

ImageF uniformImage(int w, int h, float v) {
    ImageF img(w, h);
    for (auto& p : img.pixels) p = v;
    return img;
}

std::vector<double> v3(double a, double b, double c) { return {a, b, c}; }

// GPU render of several outputs in one evaluation.
std::vector<ImageF> gpuRender(Graph& g, const std::vector<std::string>& outs, gpu::Format fmt) {
    g.settings().format = fmt;
    Evaluator ev(test::testBackend());
    std::vector<PortRef> refs;
    for (const auto& o : outs) refs.push_back(PortRef::parse(o));
    Status st = ev.evaluate(g, refs);
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    std::vector<ImageF> imgs;
    for (const auto& r : refs) {
        auto img = ev.read(r);
        EXPECT_TRUE(img.ok());
        imgs.push_back(img.ok() ? *img : ImageF());
    }
    g.settings().format = gpu::Format::RGBA32F;
    return imgs;
}

std::vector<ImageD> toDouble(const std::vector<ImageF>& imgs) {
    std::vector<ImageD> out;
    for (const auto& i : imgs) out.push_back(i.cast<double>());
    return out;
}

std::vector<ImageD> refRender(Graph& g, const std::vector<std::string>& outs) {
    std::vector<PortRef> refs;
    for (const auto& o : outs) refs.push_back(PortRef::parse(o));
    auto r = evaluateReference(g, refs);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? *r : std::vector<ImageD>(outs.size());
}

// Curtis' formulas exactly as printed (a, b, sinh, cosh), for K, S, x > 0 and moderate b·S·x —
// an oracle that shares nothing with the node or nodes/glaze/KubelkaMunk.h.
km::Layer curtis(double K, double S, double x) {
    const double a = 1 + K / S, b = std::sqrt(a * a - 1), u = b * S * x;
    const double c = a * std::sinh(u) + b * std::cosh(u);
    return {std::sinh(u) / c, b / c};
}

const double kGrid[4] = {0, 1e-6, 1, 1e4};

// One glaze node `id` with layer 0 only (K, S per channel), thickness from `thick`.
void addSingleLayer(Graph& g, const std::string& id, const std::string& thick, const std::vector<double>& K,
                    const std::vector<double>& S, const std::string& result, const std::vector<double>& paper = {}) {
    must(g.addNode("glaze", id));
    must(g.connect({thick}, id, "thickness0"));
    must(g.setParam(id, "k0", K));
    must(g.setParam(id, "s0", S));
    must(g.setParam(id, "thickness_channel", std::string("r")));
    must(g.setParam(id, "result", result));
    if (!paper.empty()) must(g.setParam(id, "paper_color", paper));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The reference itself against Curtis' printed formulas and its own limit cases.

TEST(GlazeReference, MatchesCurtisFormulaAndLimits) {
    double worst = 0;
    for (double K : {0.01, 0.3, 1.0, 2.5, 7.0})
        for (double S : {0.02, 0.5, 1.0, 3.0})
            for (double x : {0.01, 0.2, 1.0, 4.0}) {
                km::Layer r = km::layer(K, S, x), c = curtis(K, S, x);
                worst = std::max({worst, std::abs(r.R - c.R), std::abs(r.T - c.T)});
            }
    std::printf("[glaze] reference vs Curtis' sinh/cosh formula: max |diff| %.3g\n", worst);
    EXPECT_LE(worst, 1e-14);
    // The limit cases, exactly as the brief gives them.
    EXPECT_EQ(km::layer(2.0, 0.0, 3.0).R, 0.0);
    EXPECT_DOUBLE_EQ(km::layer(2.0, 0.0, 3.0).T, std::exp(-6.0));
    EXPECT_DOUBLE_EQ(km::layer(0.0, 2.0, 3.0).R, 6.0 / 7.0);
    EXPECT_DOUBLE_EQ(km::layer(0.0, 2.0, 3.0).T, 1.0 / 7.0);
    EXPECT_EQ(km::layer(2.0, 3.0, 0.0).R, 0.0);
    EXPECT_EQ(km::layer(2.0, 3.0, 0.0).T, 1.0);
    // Thick layers saturate at R∞ = a − b without overflow.
    const double a = 1 + 0.5 / 2.0, b = std::sqrt(a * a - 1);
    EXPECT_NEAR(km::layer(0.5, 2.0, 1e6).R, a - b, 1e-15);
    EXPECT_EQ(km::layer(0.5, 2.0, 1e6).T, 0.0);
}

// ---------------------------------------------------------------------------------------------
// GPU against the reference on realistic inputs.

GPU_TEST(GlazeNode, FourLayersOverPaperImageMatchReference) {
    Graph g(registry());
    g.settings().size = {64, 48};
    for (int i = 0; i < 4; ++i) {
        std::string id = "t" + std::to_string(i);
        must(g.addNode("pattern", id));
        must(g.setParam(id, "seed", std::int64_t(10 + i)));
    }
    must(g.addNode("pattern", "paper"));
    must(g.setParam("paper", "seed", std::int64_t(3)));
    must(g.addNode("glaze", "gl"));
    for (int i = 0; i < 4; ++i) must(g.connect({"t" + std::to_string(i)}, "gl", "thickness" + std::to_string(i)));
    must(g.connect({"paper"}, "gl", "paper"));
    must(g.setParam("gl", "scale0", 2.0));
    must(g.setParam("gl", "scale1", 0.5));
    must(g.setParam("gl", "scale2", 6.0));
    must(g.setParam("gl", "scale3", 1.5));
    test::checkAgainstReference(g, "gl", "glaze");
    must(g.setParam("gl", "result", std::string("stack_reflectance")));
    test::checkAgainstReference(g, "gl", "glaze");
    must(g.setParam("gl", "result", std::string("stack_transmittance")));
    test::checkAgainstReference(g, "gl", "glaze");
}

GPU_TEST(GlazeNode, ColoursModeNoiseThicknessAndChannelsMatchReference) {
    Graph g(registry());
    g.settings().size = {64, 64};
    must(g.addNode("noise", "n0"));
    must(g.setParam("n0", "scale", std::vector<double>{3, 3}));
    must(g.addNode("blur", "b0"));
    must(g.connect({"n0"}, "b0", "in"));
    must(g.setParam("b0", "sigma", 1.5));
    must(g.addNode("noise", "n1"));
    must(g.setParam("n1", "seed", std::int64_t(5)));
    must(g.setParam("n1", "mode", std::string("turbulence")));
    must(g.addNode("pattern", "n2"));
    must(g.setParam("n2", "seed", std::int64_t(21)));
    must(g.addNode("glaze", "gl"));
    must(g.connect({"b0"}, "gl", "thickness0"));
    must(g.connect({"n1"}, "gl", "thickness2"));
    must(g.connect({"n2"}, "gl", "thickness3"));
    must(g.setParam("gl", "mode0", std::string("colors")));
    must(g.setParam("gl", "over_white0", v3(0.93, 0.42, 0.62)));
    must(g.setParam("gl", "over_black0", v3(0.05, 0.02, 0.04)));
    must(g.setParam("gl", "mode2", std::string("colors")));
    must(g.setParam("gl", "over_white2", v3(0.30, 0.40, 0.80)));
    must(g.setParam("gl", "over_black2", v3(0.10, 0.12, 0.30)));  // a semi-opaque blue
    must(g.setParam("gl", "scale0", 3.0));
    must(g.setParam("gl", "scale2", 2.0));
    must(g.setParam("gl", "scale3", 10.0));
    must(g.setParam("gl", "k3", v3(4.0, 0.02, 20.0)));
    must(g.setParam("gl", "s3", v3(0.0, 8.0, 0.5)));
    must(g.setParam("gl", "paper_color", v3(0.95, 0.9, 0.8)));
    for (const char* ch : {"luminance", "g", "a"}) {
        must(g.setParam("gl", "thickness_channel", std::string(ch)));
        std::printf("[glaze] thickness_channel %s\n", ch);
        test::checkAgainstReference(g, "gl", "glaze");
    }
}

// ---------------------------------------------------------------------------------------------
// The stress grid: K, S, x each over {0, 1e-6, 1, 1e4}, all 64 combinations per channel.

GPU_TEST(GlazeStress, GridIsFiniteBoundedAndConservesEnergy) {
    Graph g(registry());
    ImageF thick(4, 1);
    for (int i = 0; i < 4; ++i)
        for (int k = 0; k < 4; ++k) thick.at(i, 0)[k] = float(kGrid[i]);
    addImage(g, "x", 100, thick);
    // 16 (K, S) pairs, three per node (one per channel): nodes 0..5, pair 3n + c (mod 16).
    auto pairOf = [](int n, int c) { return (3 * n + c) % 16; };
    std::vector<std::string> outs;
    for (int n = 0; n < 6; ++n) {
        std::vector<double> K(3), S(3);
        for (int c = 0; c < 3; ++c) {
            K[c] = kGrid[pairOf(n, c) / 4];
            S[c] = kGrid[pairOf(n, c) % 4];
        }
        const std::string s = std::to_string(n);
        addSingleLayer(g, "R" + s, "x", K, S, "stack_reflectance");
        addSingleLayer(g, "T" + s, "x", K, S, "stack_transmittance");
        addSingleLayer(g, "B" + s, "x", K, S, "over_paper", v3(0, 0, 0));
        addSingleLayer(g, "W" + s, "x", K, S, "over_paper", v3(1, 1, 1));
        for (const char* kind : {"R", "T", "B", "W"}) outs.push_back(kind + s);
    }
    auto ref = refRender(g, outs);
    struct Run {
        const char* name;
        double slack;  // rounding allowance on the bounds
        double tol;    // |gpu − ref| allowed
        std::vector<ImageD> imgs;
    };
    const NodeType* t = registry().find("glaze");
    std::vector<Run> runs;
    runs.push_back({"reference", 1e-12, 0, ref});
    runs.push_back({"gpu float", 1e-6, t->toleranceFloat, toDouble(gpuRender(g, outs, gpu::Format::RGBA32F))});
    runs.push_back({"gpu half", 1e-3, t->toleranceHalf, toDouble(gpuRender(g, outs, gpu::Format::RGBA16F))});
    for (const Run& run : runs) {
        double worstErr = 0, worstSum = 0;
        int checked = 0;
        for (int n = 0; n < 6; ++n)
            for (int c = 0; c < 3; ++c)
                for (int i = 0; i < 4; ++i) {
                    const double K = kGrid[pairOf(n, c) / 4], S = kGrid[pairOf(n, c) % 4], x = kGrid[i];
                    const double R = run.imgs[4 * n + 0].at(i, 0)[c], T = run.imgs[4 * n + 1].at(i, 0)[c];
                    const double B = run.imgs[4 * n + 2].at(i, 0)[c], W = run.imgs[4 * n + 3].at(i, 0)[c];
                    const std::string where = std::string(run.name) + " K=" + std::to_string(K) +
                                              " S=" + std::to_string(S) + " x=" + std::to_string(x);
                    for (double v : {R, T, B, W}) {
                        EXPECT_TRUE(std::isfinite(v)) << where;
                        EXPECT_GE(v, 0.0) << where;
                        EXPECT_LE(v, 1.0) << where;
                    }
                    EXPECT_LE(R + T, 1.0 + run.slack) << where;
                    worstSum = std::max(worstSum, R + T - 1);
                    EXPECT_NEAR(B, R, run.slack) << where << ": over black paper is the layer's R";
                    for (int k = 0; k < 4; ++k) {
                        const double e = std::abs(run.imgs[4 * n + k].at(i, 0)[c] - ref[4 * n + k].at(i, 0)[c]);
                        worstErr = std::max(worstErr, e);
                        EXPECT_LE(e, run.tol) << where << " output " << k;
                    }
                    ++checked;
                }
        std::printf("[glaze] stress grid %-9s: %d combinations, max |gpu - ref| %.3g, max R + T - 1 %.3g\n", run.name,
                    checked, worstErr, worstSum);
        EXPECT_EQ(checked, 72);  // 64 combinations + 8 repeated (6 nodes x 3 channels = 18 pairs)
    }
}

// Hostile thickness values: NaN, negative, +inf and huge are finite and clamped as documented.
GPU_TEST(GlazeStress, HostileThicknessIsClamped) {
    Graph g(registry());
    const float inf = std::numeric_limits<float>::infinity();
    const float vals[6] = {std::numeric_limits<float>::quiet_NaN(), -1.0f, -inf, inf, 3e38f, 0.0f};
    ImageF thick(6, 1);
    for (int i = 0; i < 6; ++i)
        for (int k = 0; k < 4; ++k) thick.at(i, 0)[k] = vals[i];
    addImage(g, "x", 101, thick);
    addSingleLayer(g, "gl", "x", v3(0.0, 1.0, 1e6), v3(1e6, 0.0, 1e6), "over_paper", v3(0.8, 0.8, 0.8));
    must(g.setParam("gl", "scale0", 1e6));
    auto ref = refRender(g, {"gl"});
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        ImageF img = gpuRender(g, {"gl"}, fmt)[0];
        const double tol = fmt == gpu::Format::RGBA32F ? 1e-6 : 1e-3;
        for (int i = 0; i < 6; ++i)
            for (int c = 0; c < 3; ++c) {
                const double v = img.at(i, 0)[c];
                EXPECT_TRUE(std::isfinite(v)) << i;
                EXPECT_NEAR(v, ref[0].at(i, 0)[c], tol) << "pixel " << i << " channel " << c;
                if (i < 3) EXPECT_NEAR(v, 0.8, tol) << "NaN and negative thickness: no paint, the paper shows";
            }
        // +inf and 3e38 (times 1e6) clamp to the same saturated layer.
        for (int c = 0; c < 3; ++c) EXPECT_EQ(img.at(3, 0)[c], img.at(4, 0)[c]);
        EXPECT_NEAR(img.at(3, 0)[0], 1.0, tol) << "K = 0: an infinitely thick scattering layer is white";
        EXPECT_NEAR(img.at(3, 0)[1], 0.0, tol) << "S = 0: an infinitely thick absorbing layer is black";
    }
}

// Continuity: the S → 0 and K → 0 branches agree with the general formula at S, K = ε. A branch
// that disagreed would jump: |f(ε) − f(0)| ≫ |f(2ε) − f(ε)|. Where f is smooth on [0, 2ε] the
// two differences are equal to first order (a √-like dependence gives a ratio of 2.4), so we
// require |f(ε) − f(0)| ≤ 3·|f(2ε) − f(ε)| + a rounding allowance. ε is 1e-6 wherever that is
// small against the scale on which R and T vary with the parameter: for S → 0 that scale is 1/x
// (u ≈ (K + S)·x); for K → 0 it is 1/(S·x² + x) (u² ≈ 2K·S·x²), which at x = 1e4 is far below
// 1e-6 (T falls from 1e-4 at K = 0 to 2e-9 at K = 1e-6 there — a steep but smooth function,
// not a jump). There ε = 1e-2 × that scale, down to 1e-14.
GPU_TEST(GlazeStress, LimitsAreContinuousWithTheGeneralFormula) {
    Graph g(registry());
    for (int i = 0; i < 4; ++i) addImage(g, "x" + std::to_string(i), 120 + i, uniformImage(1, 1, float(kGrid[i])));
    const double fixed[3] = {1e-6, 1.0, 1e4};  // the other parameter, one value per channel
    auto epsFor = [&](int which, double P, double x) {
        const double scale = which == 0 ? 1 / x : 1 / (P * x * x + x);  // inf at x = 0
        return std::min(1e-6, 1e-2 * scale);
    };
    std::vector<std::string> outs;
    auto id = [](const char* q, int which, int i, int j) {
        return std::string(q) + std::to_string(which) + "_" + std::to_string(i) + "_" + std::to_string(j);
    };
    for (int which = 0; which < 2; ++which)  // 0: S → 0 with K = P; 1: K → 0 with S = P
        for (int i = 0; i < 4; ++i)
            for (int j = 0; j < 3; ++j) {
                std::vector<double> P(fixed, fixed + 3), V(3);
                for (int c = 0; c < 3; ++c) V[c] = j * epsFor(which, fixed[c], kGrid[i]);
                const auto& K = which == 0 ? P : V;
                const auto& S = which == 0 ? V : P;
                const std::string x = "x" + std::to_string(i);
                addSingleLayer(g, id("R", which, i, j), x, K, S, "stack_reflectance");
                addSingleLayer(g, id("T", which, i, j), x, K, S, "stack_transmittance");
                outs.push_back(id("R", which, i, j));
                outs.push_back(id("T", which, i, j));
            }
    struct Run {
        const char* name;
        double slack;
        std::vector<ImageD> imgs;
    };
    std::vector<Run> runs = {{"reference", 1e-12, refRender(g, outs)},
                             {"gpu float", 1e-6, toDouble(gpuRender(g, outs, gpu::Format::RGBA32F))}};
    for (const Run& run : runs) {
        double worst = 0;
        int at1e6 = 0, checked = 0;
        for (int which = 0; which < 2; ++which)
            for (int i = 0; i < 4; ++i)
                for (int q = 0; q < 2; ++q)  // R, T
                    for (int c = 0; c < 3; ++c) {
                        auto val = [&](int j) { return run.imgs[((which * 4 + i) * 3 + j) * 2 + q].at(0, 0)[c]; };
                        const double jump = std::abs(val(1) - val(0)), step = std::abs(val(2) - val(1));
                        worst = std::max(worst, jump);
                        const double eps = epsFor(which, fixed[c], kGrid[i]);
                        at1e6 += eps == 1e-6;
                        ++checked;
                        EXPECT_LE(jump, 3 * step + run.slack)
                            << run.name << (which == 0 ? " S -> 0 with K = " : " K -> 0 with S = ") << fixed[c]
                            << ", x = " << kGrid[i] << ", eps = " << eps << (q == 0 ? ", R" : ", T") << ": f(0) "
                            << val(0) << " f(eps) " << val(1) << " f(2 eps) " << val(2);
                    }
        std::printf("[glaze] continuity %-9s: %d checks (%d at eps = 1e-6), max |f(eps) - f(0)| %.3g\n", run.name,
                    checked, at1e6, worst);
    }
}

// ---------------------------------------------------------------------------------------------
// A single layer over black and white paper; zero thickness.

GPU_TEST(GlazeSingleLayer, OverBlackGivesROverWhiteGivesRPlusTSquaredOverOneMinusR) {
    const std::vector<double> K = v3(0.3, 1.7, 0.05), S = v3(0.7, 0.02, 2.5);
    const double x = 1.3;
    Graph g(registry());
    addImage(g, "x", 103, uniformImage(8, 8, float(x)));
    addSingleLayer(g, "black", "x", K, S, "over_paper", v3(0, 0, 0));
    addSingleLayer(g, "white", "x", K, S, "over_paper", v3(1, 1, 1));
    const std::vector<std::string> outs = {"black", "white"};
    auto ref = refRender(g, outs);
    auto gpu = gpuRender(g, outs, gpu::Format::RGBA32F);
    auto half = gpuRender(g, outs, gpu::Format::RGBA16F);
    const double xf = double(float(x));
    for (int c = 0; c < 3; ++c) {
        km::Layer l = curtis(K[c], S[c], xf);
        const double overWhite = l.R + l.T * l.T / (1 - l.R);
        EXPECT_NEAR(ref[0].at(3, 5)[c], l.R, 1e-14);
        EXPECT_NEAR(ref[1].at(3, 5)[c], overWhite, 1e-14);
        EXPECT_NEAR(gpu[0].at(3, 5)[c], l.R, 1e-6);
        EXPECT_NEAR(gpu[1].at(3, 5)[c], overWhite, 1e-6);
        EXPECT_NEAR(half[0].at(3, 5)[c], l.R, 1e-3);
        EXPECT_NEAR(half[1].at(3, 5)[c], overWhite, 1e-3);
    }
}

GPU_TEST(GlazeSingleLayer, ZeroThicknessGivesThePaperExactly) {
    Graph g(registry());
    g.settings().size = {32, 32};
    addImage(g, "zero", 104, uniformImage(32, 32, 0.0f));
    must(g.addNode("pattern", "paper"));
    must(g.setParam("paper", "seed", std::int64_t(8)));
    // Paper pattern values are in [0, 1] already (premultiplied noise), so no clamping applies.
    must(g.addNode("glaze", "onImage"));
    must(g.connect({"paper"}, "onImage", "paper"));
    must(g.addNode("glaze", "onColour"));
    must(g.setParam("onColour", "paper_color", v3(0.123456789, 0.5, 0.987654321)));
    for (const char* id : {"onImage", "onColour"})
        for (int i = 0; i < 4; ++i) {
            must(g.connect({"zero"}, id, "thickness" + std::to_string(i)));
            must(g.setParam(id, "scale" + std::to_string(i), 1e6));
            must(g.setParam(id, "k" + std::to_string(i), v3(1e4, 1.0, 0.0)));
            must(g.setParam(id, "s" + std::to_string(i), v3(1e4, 0.0, 1.0)));
        }
    const auto& paperColour = g.findNode("onColour")->paramSet().getVector("paper_color");
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        auto imgs = gpuRender(g, {"onImage", "onColour", "paper"}, fmt);
        for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 32; ++x)
                for (int c = 0; c < 3; ++c) {
                    ASSERT_EQ(imgs[0].at(x, y)[c], imgs[2].at(x, y)[c]) << gpu::formatName(fmt) << " " << x << "," << y;
                    if (fmt == gpu::Format::RGBA32F) ASSERT_EQ(imgs[1].at(x, y)[c], float(paperColour[c]));
                }
        EXPECT_EQ(imgs[0].at(5, 5)[3], 1.0f);
    }
    auto ref = refRender(g, {"onImage", "paper"});
    for (std::size_t i = 0; i < ref[0].pixels.size(); ++i)
        if (i % 4 != 3) ASSERT_EQ(ref[0].pixels[i], ref[1].pixels[i]);
}

// ---------------------------------------------------------------------------------------------
// Curtis' inverse.

TEST(GlazeInverse, RecoversKAndSFromTheColoursTheyProduce) {
    double worst = 0;
    for (double K : {0.001, 0.05, 0.3, 1.0, 3.0, 6.0})
        for (double S : {0.001, 0.05, 0.3, 1.0, 3.0}) {
            km::Layer l = km::layer(K, S, 1.0);
            const double overBlack = km::compose(l, {0, 0}).R;
            const double overWhite = km::compose(l, {1, 0}).R;
            auto ks = km::fromColors(overWhite, overBlack, "test");
            ASSERT_TRUE(ks.ok()) << ks.geterror();
            const double e = std::max(std::abs(ks->K - K) / K, std::abs(ks->S - S) / S);
            worst = std::max(worst, e);
            EXPECT_LE(e, 1e-7) << "K " << K << " S " << S << " -> " << ks->K << ", " << ks->S;
        }
    std::printf("[glaze] Curtis inverse: max relative error of recovered K, S %.3g\n", worst);
    // The edges are their limits: no scattering, no absorption, clear.
    auto noS = km::fromColors(std::exp(-2 * 0.7), 0.0, "test");
    ASSERT_TRUE(noS.ok());
    EXPECT_NEAR(noS->K, 0.7, 1e-15);
    EXPECT_EQ(noS->S, 0.0);
    auto noK = km::fromColors(1.0, 0.25, "test");
    ASSERT_TRUE(noK.ok());
    EXPECT_EQ(noK->K, 0.0);
    EXPECT_NEAR(noK->S, 1.0 / 3.0, 1e-15);
    EXPECT_NEAR(km::layer(0.0, noK->S, 1.0).R, 0.25, 1e-15);
    auto clear = km::fromColors(1.0, 0.0, "test");
    ASSERT_TRUE(clear.ok());
    EXPECT_EQ(clear->K, 0.0);
    EXPECT_EQ(clear->S, 0.0);
    // Not invertible: over black not darker than over white; black over white.
    EXPECT_FALSE(km::fromColors(0.4, 0.5, "test").ok());
    EXPECT_FALSE(km::fromColors(0.4, 0.4, "test").ok());
    EXPECT_FALSE(km::fromColors(0.0, 0.0, "test").ok());
}

// In colours mode a unit-thickness layer over white and black paper shows the two colours.
GPU_TEST(GlazeInverse, ColoursModeRendersItsColoursOnTheGpu) {
    const std::vector<double> w = v3(0.93, 0.42, 0.62), b = v3(0.05, 0.02, 0.04);
    Graph g(registry());
    addImage(g, "one", 105, uniformImage(4, 4, 1.0f));
    for (const char* id : {"overWhite", "overBlack"}) {
        must(g.addNode("glaze", id));
        must(g.connect({"one"}, id, "thickness0"));
        must(g.setParam(id, "mode0", std::string("colors")));
        must(g.setParam(id, "over_white0", w));
        must(g.setParam(id, "over_black0", b));
    }
    must(g.setParam("overWhite", "paper_color", v3(1, 1, 1)));
    must(g.setParam("overBlack", "paper_color", v3(0, 0, 0)));
    auto ref = refRender(g, {"overWhite", "overBlack"});
    auto gpu = gpuRender(g, {"overWhite", "overBlack"}, gpu::Format::RGBA32F);
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(ref[0].at(1, 1)[c], w[c], 1e-12);
        EXPECT_NEAR(ref[1].at(1, 1)[c], b[c], 1e-12);
        EXPECT_NEAR(gpu[0].at(1, 1)[c], w[c], 1e-6);
        EXPECT_NEAR(gpu[1].at(1, 1)[c], b[c], 1e-6);
    }
}

GPU_TEST(GlazeInverse, ImpossibleColoursAreAnInvalidGraphNamingTheLayer) {
    Graph g(registry());
    addImage(g, "one", 106, uniformImage(4, 4, 1.0f));
    must(g.addNode("glaze", "gl"));
    must(g.connect({"one"}, "gl", "thickness0"));
    must(g.setParam("gl", "mode1", std::string("colors")));
    must(g.setParam("gl", "over_white1", v3(0.9, 0.3, 0.9)));
    must(g.setParam("gl", "over_black1", v3(0.1, 0.5, 0.1)));  // green: darker over white
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {{"gl"}});
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
    EXPECT_NE(st.geterror().find("/nodes/gl"), std::string::npos) << st.geterror();
    EXPECT_NE(st.geterror().find("layer 1 channel g"), std::string::npos) << st.geterror();
    EXPECT_NE(st.geterror().find("over_black1"), std::string::npos) << st.geterror();
    EXPECT_FALSE(evaluateReference(g, {{"gl"}}).ok());
}

// ---------------------------------------------------------------------------------------------
// Two layers: the node equals the explicit composition formula.

GPU_TEST(GlazeCompose, TwoLayersEqualTheExplicitFormula) {
    const std::vector<double> K1 = v3(0.2, 1.4, 0.6), S1 = v3(0.05, 0.3, 1.1);
    const std::vector<double> K2 = v3(0.9, 0.1, 2.0), S2 = v3(0.6, 0.02, 0.2);
    const std::vector<double> paper = v3(0.9, 0.85, 0.7);
    Graph g(registry());
    ImageF t1(16, 16), t2(16, 16);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x)
            for (int k = 0; k < 4; ++k) {
                t1.at(x, y)[k] = float(0.1 + 0.2 * x);
                t2.at(x, y)[k] = float(0.05 + 0.3 * y);
            }
    addImage(g, "t1", 107, t1);
    addImage(g, "t2", 108, t2);
    for (const char* r : {"over_paper", "stack_reflectance", "stack_transmittance"}) {
        must(g.addNode("glaze", r));
        must(g.connect({"t1"}, r, "thickness0"));
        must(g.connect({"t2"}, r, "thickness1"));
        must(g.setParam(r, "k0", K1));
        must(g.setParam(r, "s0", S1));
        must(g.setParam(r, "k1", K2));
        must(g.setParam(r, "s1", S2));
        must(g.setParam(r, "thickness_channel", std::string("b")));
        must(g.setParam(r, "paper_color", paper));
        must(g.setParam(r, "result", std::string(r)));
    }
    const std::vector<std::string> outs = {"over_paper", "stack_reflectance", "stack_transmittance"};
    auto ref = refRender(g, outs);
    auto gpu = gpuRender(g, outs, gpu::Format::RGBA32F);
    double worstRef = 0, worstGpu = 0;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x)
            for (int c = 0; c < 3; ++c) {
                // The explicit formulas, with Curtis' printed layer formula.
                km::Layer l1 = curtis(K1[c], S1[c], t1.at(x, y)[0]), l2 = curtis(K2[c], S2[c], t2.at(x, y)[0]);
                const double R2p = l2.R + l2.T * l2.T * paper[c] / (1 - l2.R * paper[c]);  // layer 2 over paper
                const double overPaper = l1.R + l1.T * l1.T * R2p / (1 - l1.R * R2p);
                const double R = l1.R + l1.T * l1.T * l2.R / (1 - l1.R * l2.R);
                const double T = l1.T * l2.T / (1 - l1.R * l2.R);
                const double want[3] = {overPaper, R, T};
                for (int k = 0; k < 3; ++k) {
                    worstRef = std::max(worstRef, std::abs(ref[k].at(x, y)[c] - want[k]));
                    worstGpu = std::max(worstGpu, std::abs(gpu[k].at(x, y)[c] - want[k]));
                }
            }
    std::printf("[glaze] two layers vs explicit formula: reference %.3g, gpu float %.3g\n", worstRef, worstGpu);
    EXPECT_LE(worstRef, 1e-14);
    EXPECT_LE(worstGpu, registry().find("glaze")->toleranceFloat);
}

// ---------------------------------------------------------------------------------------------
// Sizes, missing layers, inputs that are not needed.

GPU_TEST(GlazeNode, MismatchedSizesAreAnInvalidGraphNamingThePorts) {
    Graph g(registry());
    addImage(g, "a", 109, uniformImage(32, 32, 0.5f));
    addImage(g, "b", 110, uniformImage(16, 32, 0.5f));
    addImage(g, "p", 111, uniformImage(8, 8, 0.5f));
    must(g.addNode("glaze", "gl"));
    must(g.connect({"a"}, "gl", "thickness1"));
    must(g.connect({"a"}, "gl", "thickness2"));
    must(g.connect({"b"}, "gl", "thickness3"));
    must(g.connect({"p"}, "gl", "paper"));
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {{"gl"}});
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
    const std::string& m = st.geterror();
    for (const char* s : {"/nodes/gl", "thickness1 is 32x32", "thickness3 is 16x32", "paper is 8x8"})
        EXPECT_NE(m.find(s), std::string::npos) << s << " in: " << m;
    EXPECT_EQ(m.find("thickness2 is"), std::string::npos) << m;
}

GPU_TEST(GlazeNode, SizeComesFromTheFirstThicknessThenPaperThenGraph) {
    Graph g(registry());
    g.settings().size = {12, 10};
    addImage(g, "a", 112, uniformImage(20, 6, 0.5f));
    addImage(g, "p", 113, uniformImage(7, 9, 0.25f));
    must(g.addNode("glaze", "withLayer"));
    must(g.connect({"a"}, "withLayer", "thickness2"));
    must(g.addNode("glaze", "paperOnly"));
    must(g.connect({"p"}, "paperOnly", "paper"));
    must(g.addNode("glaze", "nothing"));
    auto imgs = gpuRender(g, {"withLayer", "paperOnly", "nothing"}, gpu::Format::RGBA32F);
    EXPECT_EQ(imgs[0].size(), (Size{20, 6}));
    EXPECT_EQ(imgs[1].size(), (Size{7, 9}));
    EXPECT_EQ(imgs[2].size(), (Size{12, 10}));
    EXPECT_EQ(imgs[1].at(3, 3)[0], 0.25f) << "no glazes: the paper";
    EXPECT_EQ(imgs[2].at(3, 3)[1], 0.89f) << "no glazes, no paper input: paper_color";
    test::checkAgainstReference(g, "withLayer", "glaze");
}

GPU_TEST(GlazeNode, InputsThatCannotShowAreNotEvaluated) {
    Graph g(registry());
    g.settings().size = {8, 8};
    must(g.addNode("pattern", "t0"));
    must(g.addNode("pattern", "t1"));
    must(g.addNode("pattern", "t2"));
    must(g.addNode("pattern", "paper"));
    must(g.addNode("glaze", "gl"));
    must(g.connect({"t0"}, "gl", "thickness0"));
    must(g.connect({"t1"}, "gl", "thickness1"));
    must(g.connect({"t2"}, "gl", "thickness2"));
    must(g.connect({"paper"}, "gl", "paper"));
    must(g.setParam("gl", "scale1", 0.0));  // no layer
    must(g.setParam("gl", "k2", v3(0, 0, 0)));
    must(g.setParam("gl", "s2", v3(0, 0, 0)));                           // clear: R = 0, T = 1 at any thickness
    must(g.setParam("gl", "result", std::string("stack_reflectance")));  // paper unused
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"gl"}}));
    const auto& run = ev.lastStats().executedNodes;
    EXPECT_NE(std::find(run.begin(), run.end(), "t0"), run.end());
    for (const char* id : {"t1", "t2", "paper"}) EXPECT_EQ(std::find(run.begin(), run.end(), id), run.end()) << id;
    test::checkAgainstReference(g, "gl", "glaze");
}
