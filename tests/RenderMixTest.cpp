// render_mix (nodes/rendermix/RenderMix.cpp): Boyer & Sobczyk's weight and distance rules, GPU against the fp64
// reference in every space and mode, skipped renderings, wb_dist, and the scene asset generator.
#include <OpenImageIO/imageio.h>

#include <gtest/gtest.h>

#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/rendermix/Distance.h"
#include "nodes/rendermix/Weight.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"
#include "tools/SceneGen.h"

using namespace gouache;
namespace rm = gouache::rendermix;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// Synthetic world positions, exact in half (multiples of 1/16, |v| <= 8): the GPU in both working
// formats and the fp64 reference see the very same P, so errors measure render_mix alone.
//   P = ((x − W/2)/8, ((7x + 3y) mod 13)/16, (y − H/2)/8)
ImageF positionImage(Size s) {
    ImageF img(s.width, s.height);
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            float* p = img.at(x, y);
            p[0] = float(x - s.width / 2) / 8.0f;
            p[1] = float((7 * x + 3 * y) % 13) / 16.0f;
            p[2] = float(y - s.height / 2) / 8.0f;
            p[3] = 1.0f;
        }
    return img;
}

// Positions from a list (the world-space grid tests put P on elements, on cell faces and outside
// the grid): pixel i holds list[i mod n] of the list `set` picks. Each list is its own param value,
// so its own content hash.
std::vector<std::vector<std::array<float, 3>>>& positionLists() {
    static std::vector<std::vector<std::array<float, 3>>> lists;
    return lists;
}

ImageF listedPositions(Size s, std::int64_t set) {
    const auto& list = positionLists().at(std::size_t(set));
    ImageF img(s.width, s.height);
    for (int i = 0; i < s.width * s.height; ++i) {
        float* p = img.at(i % s.width, i / s.width);
        const auto& q = list[std::size_t(i) % list.size()];
        p[0] = q[0], p[1] = q[1], p[2] = q[2], p[3] = 1.0f;
    }
    return img;
}

const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        reg.add(*test::testNodes().find("pattern"));
        reg.add(
            test::imageSourceType("rm_listed_positions", "P from a list the test registered (tests only)",
                                  [](Size size, const ParamSet& p) { return listedPositions(size, p.getInt("set")); },
                                  {intParam("set", 0, 0, 1e6, "index into positionLists()")}));
        reg.add(test::imageSourceType("rm_positions", "synthetic P image (tests only)",
                                      [](Size size, const ParamSet&) { return positionImage(size); }));
        return reg;
    }();
    return r;
}

void addPattern(Graph& g, const std::string& id, int seed) {
    must(g.addNode("pattern", id));
    must(g.setParam(id, "seed", std::int64_t(seed)));
}

void addWhite(Graph& g, const std::string& id) {
    must(g.addNode("constant", id));
    must(g.setParam(id, "color", std::vector<double>{1, 1, 1, 1}));
}

std::vector<double> scaled(std::vector<double> v, double s) {
    for (double& x : v) x *= s;
    return v;
}

// Three patterned renderings on in0, in1 and in3 (in2 left open), a patterned background.
Graph mixGraph(Size size, const std::string& space, const std::string& mode, const std::vector<double>& points,
               double unit) {
    Graph g(registry());
    g.settings().size = size;
    addPattern(g, "r0", 1);
    addPattern(g, "r1", 2);
    addPattern(g, "r3", 3);
    addPattern(g, "bg", 4);
    must(g.addNode("render_mix", "m"));
    must(g.connect({"r0"}, "m", "in0"));
    must(g.connect({"r1"}, "m", "in1"));
    must(g.connect({"r3"}, "m", "in3"));
    must(g.connect({"bg"}, "m", "background"));
    must(g.setParam("m", "space", space));
    must(g.setParam("m", "mode", mode));
    must(g.setParam("m", "points", points));
    must(g.setParam("m", "dist0", scaled({0, 0, 6, 12}, unit)));
    must(g.setParam("m", "dist1", scaled({6, 12, 15, 20}, unit)));
    must(g.setParam("m", "dist3", scaled({15, 25, 30, 60}, unit)));
    must(g.setParam("m", "wb_distances", scaled({4, 8, 9, 14}, unit)));
    if (space == "world") {
        must(g.addNode("rm_positions", "P"));
        must(g.connect({"P"}, "m", "position"));
    }
    return g;
}

// Worst measured error of `output` over both formats (checkAgainstReference EXPECTs the bound).
void checkBoth(Graph& g, const char* what) {
    SCOPED_TRACE(what);
    for (const char* out : {"m", "m.wb_dist"}) {
        auto r = test::checkAgainstReference(g, out, "render_mix");
        EXPECT_EQ(r.size(), 2u);
    }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Boyer & Sobczyk's rules on the host.

TEST(RenderMixWeight, SeedPiecewiseFormulaAtBreakpointsAndBetween) {
    const std::array<double, 4> dr{10, 20, 30, 40};
    EXPECT_EQ(rm::weight(9.999, dr), 0.0);
    EXPECT_EQ(rm::weight(10, dr), 0.0);  // d = dr0: (d − dr0)/(dr1 − dr0) = 0
    EXPECT_EQ(rm::weight(15, dr), 0.5);
    EXPECT_EQ(rm::weight(20, dr), 1.0);  // d = dr1: not < dr1, ≤ dr2
    EXPECT_EQ(rm::weight(25, dr), 1.0);
    EXPECT_EQ(rm::weight(30, dr), 1.0);     // d = dr2
    EXPECT_EQ(rm::weight(32.5, dr), 0.75);  // (dr3 − d)/(dr3 − dr2)
    EXPECT_EQ(rm::weight(40, dr), 0.0);     // d = dr3
    EXPECT_EQ(rm::weight(40.001, dr), 0.0);
    // Degenerate ramps: dr0 = dr1 and dr2 = dr3 give a box, never a division by zero.
    const std::array<double, 4> box{10, 10, 30, 30};
    EXPECT_EQ(rm::weight(9.5, box), 0.0);
    EXPECT_EQ(rm::weight(10, box), 1.0);
    EXPECT_EQ(rm::weight(30, box), 1.0);
    EXPECT_EQ(rm::weight(30.5, box), 0.0);
    const std::array<double, 4> spike{5, 5, 5, 5};
    EXPECT_EQ(rm::weight(5, spike), 1.0);
    EXPECT_EQ(rm::weight(4.99, spike), 0.0);
    EXPECT_EQ(rm::weight(std::nan(""), dr), 0.0);
}

TEST(RenderMixDistance, SegmentRuleAndModes) {
    const rm::P3 a{0, 0, 0}, b{10, 0, 0};
    EXPECT_DOUBLE_EQ(rm::segmentDistance(a, b, {-3, 4, 0}), 5.0);   // t < 0: |PiF|
    EXPECT_DOUBLE_EQ(rm::segmentDistance(a, b, {13, -4, 0}), 5.0);  // t > |PiPi+1|²: |Pi+1F|
    EXPECT_DOUBLE_EQ(rm::segmentDistance(a, b, {4, 3, 0}), 3.0);    // |PiPi+1 × PiF| / |PiPi+1|
    EXPECT_DOUBLE_EQ(rm::segmentDistance(a, b, {4, 3, 4}), 5.0);    // 3-D: the cross product's norm
    EXPECT_DOUBLE_EQ(rm::segmentDistance(a, a, {3, 4, 0}), 5.0);    // zero length: the point

    const std::vector<rm::P3> tri{{0, 0, 0}, {10, 0, 0}, {10, 10, 0}};
    const rm::P3 f{2, 6, 0};  // near the closing segment (10,10)→(0,0)
    EXPECT_DOUBLE_EQ(rm::keyDistance(rm::elements(tri, rm::Mode::Points), f), std::sqrt(40.0));
    EXPECT_DOUBLE_EQ(rm::keyDistance(rm::elements(tri, rm::Mode::Polyline), f), 6.0);
    EXPECT_NEAR(rm::keyDistance(rm::elements(tri, rm::Mode::Loop), f), 4.0 / std::sqrt(2.0), 1e-12);
    EXPECT_EQ(rm::elements(tri, rm::Mode::Polyline).size(), 2u);
    EXPECT_EQ(rm::elements(tri, rm::Mode::Loop).size(), 3u);
    EXPECT_EQ(rm::elements({{1, 2, 0}}, rm::Mode::Loop).size(), 1u);
}

// The bounds inputsNeeded relies on hold on every pixel centre (brute force over random key
// geometry), and the naive "max over corners" would not be one.
TEST(RenderMixDistance, RectangleBoundsHoldOnEveryPixelCentre) {
    std::mt19937 rng(12345);
    std::uniform_real_distribution<double> u(-40.0, 100.0);
    std::uniform_int_distribution<int> count(1, 6);
    const Size size{48, 32};
    const rm::Rect r{0.5, 0.5, size.width - 0.5, size.height - 0.5};
    int tightLower = 0;
    for (int trial = 0; trial < 300; ++trial) {
        std::vector<rm::P3> pts;
        const int n = count(rng);
        for (int i = 0; i < n; ++i) pts.push_back({u(rng), u(rng), 0});
        for (auto mode : {rm::Mode::Points, rm::Mode::Polyline, rm::Mode::Loop}) {
            auto els = rm::elements(pts, mode);
            auto b = rm::distanceBounds(els, r);
            double lo = INFINITY, hi = 0;
            for (int y = 0; y < size.height; ++y)
                for (int x = 0; x < size.width; ++x) {
                    double d = rm::keyDistance(els, {x + 0.5, y + 0.5, 0});
                    lo = std::min(lo, d);
                    hi = std::max(hi, d);
                }
            ASSERT_LE(b.lower, lo) << "trial " << trial;
            ASSERT_GE(b.upper, hi) << "trial " << trial;
            EXPECT_LE(b.upper - hi, 2.0) << "the upper bound stays useful (grid margin ~0.9 px)";
            if (lo - b.lower < 1.0) ++tightLower;
        }
    }
    EXPECT_GT(tightLower, 800) << "the lower bound is exact up to the pixel grid";
    // Key points on the four corners: every corner is at distance 0 yet the centre is not.
    std::vector<rm::P3> cornersPts{{0.5, 0.5, 0}, {47.5, 0.5, 0}, {0.5, 31.5, 0}, {47.5, 31.5, 0}};
    auto els = rm::elements(cornersPts, rm::Mode::Points);
    auto b = rm::distanceBounds(els, r);
    EXPECT_GE(b.upper, rm::keyDistance(els, {24, 16, 0}));
    EXPECT_GT(rm::keyDistance(els, {24, 16, 0}), 28.0);
}

// ---------------------------------------------------------------------------------------------
// GPU against the fp64 reference.

GPU_TEST(RenderMixGpu, PixelSpaceEveryModeMatchesReference) {
    const std::vector<double> pts{10, 10, 0, 50, 20, 0, 30, 40, 0};
    for (const char* mode : {"points", "polyline", "loop"}) {
        Graph g = mixGraph({64, 48}, "pixels", mode, pts, 1.0);
        checkBoth(g, mode);
    }
}

GPU_TEST(RenderMixGpu, NormalizedSpaceEveryModeMatchesReference) {
    const std::vector<double> pts{0.2, 0.3, 0, 0.8, 0.2, 0, 0.5, 0.85, 0};
    for (const char* mode : {"points", "polyline", "loop"}) {
        Graph g = mixGraph({64, 48}, "normalized", mode, pts, 1.0 / 64);
        checkBoth(g, mode);
    }
}

GPU_TEST(RenderMixGpu, WorldSpaceEveryModeMatchesReferenceOnSyntheticPositions) {
    const std::vector<double> pts{-2, 0.2, -1, 1, 0.5, 1.5, 3, 0, -2};
    for (const char* mode : {"points", "polyline", "loop"}) {
        Graph g = mixGraph({64, 48}, "world", mode, pts, 0.1);
        checkBoth(g, mode);
    }
}

GPU_TEST(RenderMixGpu, UnclampedSumWithoutBackgroundMatchesReference) {
    Graph g = mixGraph({40, 40}, "pixels", "polyline", {5, 5, 0, 35, 30, 0}, 1.0);
    must(g.disconnect("m", "background"));
    must(g.setParam("m", "clamp", false));
    // Overlapping full weights: the sum exceeds 1 and is kept.
    must(g.setParam("m", "dist1", std::vector<double>{0, 0, 10, 20}));
    checkBoth(g, "unclamped");
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"m"}}));
    auto img = *ev.read({"m"});
    double maxA = 0;
    for (int y = 0; y < 40; ++y)
        for (int x = 0; x < 40; ++x) maxA = std::max(maxA, double(img.at(x, y)[3]));
    EXPECT_GT(maxA, 1.0) << "clamp: false keeps sums above 1";
}

// Boyer & Sobczyk's weight on the GPU, exactly: one key point at pixel centre (0.5, 0.5) puts pixel x of
// row 0 at distance x, so a white rendering shows v(x) itself.
GPU_TEST(RenderMixGpu, WeightRampOnOneRowIsTheSeedsPiecewiseFormula) {
    Graph g(registry());
    g.settings().size = {64, 1};
    addWhite(g, "w");
    must(g.addNode("render_mix", "m"));
    must(g.connect({"w"}, "m", "in0"));
    must(g.setParam("m", "space", std::string("pixels")));
    must(g.setParam("m", "points", std::vector<double>{0.5, 0.5, 0}));
    must(g.setParam("m", "dist0", std::vector<double>{10, 20, 30, 40}));
    must(g.setParam("m", "wb_distances", std::vector<double>{10, 10, 30, 30}));
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        g.settings().format = fmt;
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {{"m"}, {"m", "wb_dist"}}));
        auto out = *ev.read({"m"});
        auto wb = *ev.read({"m", "wb_dist"});
        const double tol = fmt == gpu::Format::RGBA32F ? 1e-7 : 1e-3;
        for (int x = 0; x < 64; ++x) {
            const double v = rm::weight(x, {10, 20, 30, 40});
            for (int c = 0; c < 4; ++c) EXPECT_NEAR(out.at(x, 0)[c], v, tol) << "x " << x;
            const double w = rm::weight(x, {10, 10, 30, 30});
            EXPECT_NEAR(wb.at(x, 0)[0], w * w, tol) << "x " << x;
            EXPECT_NEAR(wb.at(x, 0)[3], w, tol) << "x " << x;
        }
        EXPECT_EQ(out.at(10, 0)[0], 0.0f);
        EXPECT_EQ(out.at(15, 0)[0], 0.5f);
        EXPECT_EQ(out.at(20, 0)[0], 1.0f);
        EXPECT_EQ(out.at(30, 0)[0], 1.0f);
        EXPECT_EQ(out.at(35, 0)[0], 0.5f);
        EXPECT_EQ(out.at(40, 0)[0], 0.0f);
        EXPECT_EQ(wb.at(10, 0)[3], 1.0f);
        EXPECT_EQ(wb.at(9, 0)[3], 0.0f);
        EXPECT_EQ(wb.at(31, 0)[3], 0.0f);
    }
}

// wb_dist: opaque white inside [dr1, dr2], premultiplied (v², v², v², v) on the ramps, clear outside.
GPU_TEST(RenderMixGpu, WbDistIsWhiteInsideAndAnAchromaticRampOutside) {
    Graph g(registry());
    g.settings().size = {48, 1};
    must(g.addNode("render_mix", "m"));
    must(g.setParam("m", "space", std::string("pixels")));
    must(g.setParam("m", "points", std::vector<double>{0.5, 0.5, 0}));
    must(g.setParam("m", "wb_distances", std::vector<double>{8, 16, 20, 40}));
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"m", "wb_dist"}}));
    auto wb = *ev.read({"m", "wb_dist"});
    EXPECT_EQ(wb.size(), (Size{48, 1})) << "nothing connected: the graph size";
    auto px = [&](int x) { return wb.at(x, 0); };
    for (int c = 0; c < 4; ++c) {
        EXPECT_EQ(px(16)[c], 1.0f);
        EXPECT_EQ(px(20)[c], 1.0f);
        EXPECT_EQ(px(4)[c], 0.0f);
        EXPECT_EQ(px(45)[c], 0.0f);
    }
    EXPECT_FLOAT_EQ(px(12)[3], 0.5f);
    EXPECT_FLOAT_EQ(px(12)[0], 0.25f);
    EXPECT_FLOAT_EQ(px(12)[1], px(12)[2]);
    EXPECT_FLOAT_EQ(px(30)[3], 0.5f);
    EXPECT_FLOAT_EQ(px(35)[0], 0.0625f);
    for (int x = 0; x < 48; ++x) {
        EXPECT_EQ(px(x)[0], px(x)[1]);
        EXPECT_EQ(px(x)[0], px(x)[2]);
        EXPECT_LE(px(x)[0], px(x)[3]) << "premultiplied";
        if (x < 16 || x > 20) EXPECT_LT(px(x)[3], 1.0f) << "alpha in [0, 1) outside [dr1, dr2]";
    }
}

// wb_mix: the wb dist rendering is one term of the mix, equal to the wb_dist output, and its
// weight hides the background like any rendering's (Boyer & Sobczyk's Figure 3); against the
// reference in every space.
GPU_TEST(RenderMixGpu, WbDistTakesPartInTheMixWhenAsked) {
    Graph g(registry());
    g.settings().size = {48, 1};
    addPattern(g, "bg", 4);
    must(g.addNode("render_mix", "m"));
    must(g.connect({"bg"}, "m", "background"));
    must(g.setParam("m", "space", std::string("pixels")));
    must(g.setParam("m", "points", std::vector<double>{0.5, 0.5, 0}));
    must(g.setParam("m", "wb_distances", std::vector<double>{8, 16, 20, 40}));
    must(g.setParam("m", "wb_mix", true));
    must(g.setParam("m", "clamp", false));
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"m"}, {"m", "wb_dist"}, {"bg"}}));
    const ImageF out = *ev.read({"m"}), wb = *ev.read({"m", "wb_dist"}), bg = *ev.read({"bg"});
    for (int x = 0; x < 48; ++x) {
        const float v = wb.at(x, 0)[3];
        for (int c = 0; c < 4; ++c)
            EXPECT_NEAR(out.at(x, 0)[c], wb.at(x, 0)[c] + bg.at(x, 0)[c] * (1.0f - v), 1e-6) << x << " " << c;
    }
    EXPECT_EQ(out.at(18, 0)[0], 1.0f) << "white inside [dr1, dr2], the background hidden";
    EXPECT_EQ(out.at(45, 0)[0], bg.at(45, 0)[0]) << "the background alone beyond dr3";
    for (const char* space : {"pixels", "normalized", "world"}) {
        const double unit = std::string(space) == "pixels" ? 1.0 : std::string(space) == "world" ? 0.1 : 1.0 / 64;
        const std::vector<double> pts = std::string(space) == "world" ? std::vector<double>{-2, 0.2, -1, 1, 0.5, 1.5}
                                        : std::string(space) == "pixels"
                                            ? std::vector<double>{10, 10, 0, 50, 20, 0}
                                            : std::vector<double>{0.2, 0.3, 0, 0.8, 0.2, 0};
        Graph m = mixGraph({64, 48}, space, "polyline", pts, unit);
        must(m.setParam("m", "wb_mix", true));
        checkBoth(m, space);
    }
}

// Polyline and loop differ only where the closing segment is nearer than the polyline.
GPU_TEST(RenderMixGpu, PolylineAndLoopDifferOnlyNearTheClosingSegment) {
    const std::vector<double> pts{10, 10, 0, 54, 12, 0, 40, 54, 0};
    auto render = [&](const char* mode) {
        Graph g(registry());
        g.settings().size = {64, 64};
        addWhite(g, "w");
        must(g.addNode("render_mix", "m"));
        must(g.connect({"w"}, "m", "in0"));
        must(g.setParam("m", "space", std::string("pixels")));
        must(g.setParam("m", "mode", std::string(mode)));
        must(g.setParam("m", "points", pts));
        must(g.setParam("m", "dist0", std::vector<double>{0, 0, 3, 8}));
        Evaluator ev(test::testBackend());
        EXPECT_TRUE(ev.evaluate(g, {{"m"}}).ok());
        return *ev.read({"m"});
    };
    ImageF poly = render("polyline"), loop = render("loop");
    std::vector<rm::P3> p3{{10, 10, 0}, {54, 12, 0}, {40, 54, 0}};
    auto polyEls = rm::elements(p3, rm::Mode::Polyline);
    int differing = 0, farFromClosing = 0;
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x) {
            const rm::P3 f{x + 0.5, y + 0.5, 0};
            const double dPoly = rm::keyDistance(polyEls, f);
            const double dClose = rm::segmentDistance(p3[2], p3[0], f);
            const bool differs = poly.at(x, y)[3] != loop.at(x, y)[3];
            if (differs) {
                ++differing;
                EXPECT_LT(dClose, dPoly + 1e-4) << x << "," << y;
                EXPECT_LE(dClose, 8.0 + 1e-4) << x << "," << y;
            }
            if (dClose > 8.0 + 1e-3 || dClose >= dPoly) {
                ++farFromClosing;
                for (int c = 0; c < 4; ++c) EXPECT_EQ(poly.at(x, y)[c], loop.at(x, y)[c]) << x << "," << y;
            }
        }
    EXPECT_GT(differing, 300) << "the closing segment adds a band of weight";
    EXPECT_GT(farFromClosing, 2000);
}

// World space on the committed scene: the P layer drives the mix (256×160, one pass).
GPU_TEST(RenderMixGpu, WorldSpaceOnTheSceneAssetMatchesReference) {
    const std::string scene = std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/scene.exr";
    Graph g(registry());
    auto read = [&](const std::string& id, const std::string& channels) {
        must(g.addNode("read", id));
        must(g.setParam(id, "path", scene));
        must(g.setParam(id, "channels", channels));
    };
    read("beauty", "beauty.R,beauty.G,beauty.B,beauty.A");
    read("diffuse", "diffuse.R,diffuse.G,diffuse.B");
    read("P", "P.X,P.Y,P.Z");
    must(g.addNode("render_mix", "m"));
    must(g.connect({"beauty"}, "m", "in0"));
    must(g.connect({"diffuse"}, "m", "in1"));
    must(g.connect({"P"}, "m", "position"));
    must(g.setParam("m", "space", std::string("world")));
    must(g.setParam("m", "mode", std::string("polyline")));
    must(g.setParam("m", "points", std::vector<double>{-2.3, 0.75, -0.6, 0.8, 1.0, -1.0, 2.5, 0.5, 0.7}));
    must(g.setParam("m", "dist0", std::vector<double>{0, 0, 0.8, 1.2}));
    must(g.setParam("m", "dist1", std::vector<double>{0.8, 1.2, 100, 100}));
    must(g.setParam("m", "wb_distances", std::vector<double>{0.6, 0.9, 0.95, 1.3}));
    checkBoth(g, "scene");
    // The red sphere's centre is a key point: its pixels are nearer than 0.8 → pure beauty.
    auto ref = evaluateReference(g, {{"m"}, {"beauty"}});
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"m"}, {"beauty"}}));
    auto out = *ev.read({"m"});
    auto beauty = *ev.read({"beauty"});
    EXPECT_EQ(out.size(), (Size{scene::kWidth, scene::kHeight}));
    int pure = 0;
    for (int y = 0; y < out.height; ++y)
        for (int x = 0; x < out.width; ++x)
            if (out.at(x, y)[0] == beauty.at(x, y)[0] && beauty.at(x, y)[0] > 0.3f && out.at(x, y)[1] < 0.2f) ++pure;
    EXPECT_GT(pure, 200) << "red sphere pixels show the beauty unchanged";
}

// ---------------------------------------------------------------------------------------------
// Renderings that weigh nothing are never evaluated.

GPU_TEST(RenderMixPlan, ZeroWeightRenderingNeverExecutesAndPartlyWeightedOneDoes) {
    Graph g(registry());
    g.settings().size = {64, 64};
    addPattern(g, "near", 1);
    addPattern(g, "never", 2);
    addPattern(g, "corners", 3);
    addPattern(g, "P", 4);
    must(g.addNode("render_mix", "m"));
    must(g.connect({"near"}, "m", "in0"));
    must(g.connect({"never"}, "m", "in1"));
    must(g.connect({"corners"}, "m", "in2"));
    must(g.connect({"P"}, "m", "position"));
    must(g.setParam("m", "space", std::string("pixels")));
    must(g.setParam("m", "points", std::vector<double>{32, 32, 0}));
    must(g.setParam("m", "dist0", std::vector<double>{0, 0, 10, 20}));
    // The farthest pixel centre is sqrt(2)·31.5 ≈ 44.5 px from (32, 32).
    must(g.setParam("m", "dist1", std::vector<double>{45, 50, 60, 70}));
    must(g.setParam("m", "dist2", std::vector<double>{40, 42, 50, 60}));
    {
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {{"m"}}));
        EXPECT_EQ(ev.executionCounts().count("never"), 0u) << "zero weight everywhere: never evaluated";
        EXPECT_EQ(ev.executionCounts().count("P"), 0u) << "position is unused in image space";
        EXPECT_EQ(ev.executionCounts().at("near"), 1);
        EXPECT_EQ(ev.executionCounts().at("corners"), 1) << "weighted near the corners only, still needed";
    }
    test::checkAgainstReference(g, "m", "render_mix");
    // The skipped rendering is left out of the hash too.
    auto h1 = *computeNodeHashes(g);
    must(g.setParam("never", "seed", std::int64_t(99)));
    EXPECT_EQ((*computeNodeHashes(g))[g.indexOf("m")], h1[g.indexOf("m")]);
    must(g.setParam("corners", "seed", std::int64_t(99)));
    EXPECT_NE((*computeNodeHashes(g))[g.indexOf("m")], h1[g.indexOf("m")]);

    // A key point off the image: everything within 20 px of it lies outside → in0 skipped too.
    must(g.setParam("m", "points", std::vector<double>{-30, 32, 0}));
    {
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {{"m"}}));
        EXPECT_EQ(ev.executionCounts().count("near"), 0u);
        EXPECT_EQ(ev.executionCounts().at("never"), 1) << "now 75..94 px away: weighted";
    }
    // World space: the distance depends on P's pixels, so everything connected runs.
    must(g.setParam("m", "space", std::string("world")));
    {
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {{"m"}}));
        for (const char* id : {"near", "never", "corners", "P"}) EXPECT_EQ(ev.executionCounts().at(id), 1) << id;
    }
}

// ---------------------------------------------------------------------------------------------
// Sizes and params.

TEST(RenderMixGraph, InputSizeMismatchIsAnInvalidGraphNamingThePorts) {
    Graph g(registry());
    g.settings().size = {32, 32};
    addPattern(g, "a", 1);
    addPattern(g, "b", 2);
    must(g.setParam("b", "width", std::int64_t(16)));
    must(g.addNode("render_mix", "m"));
    must(g.connect({"a"}, "m", "in0"));
    must(g.connect({"b"}, "m", "in2"));
    g.addOutput({"m"});
    auto plan = Plan::build(g);
    ASSERT_FALSE(plan.ok());
    EXPECT_EQ(plan.error().kind, ErrorKind::InvalidGraph);
    EXPECT_NE(plan.error().message.find("'in2' is 16x32"), std::string::npos) << plan.geterror();
    EXPECT_NE(plan.error().message.find("'in0' is 32x32"), std::string::npos) << plan.geterror();

    must(g.disconnect("m", "in2"));
    must(g.setParam("m", "space", std::string("world")));
    auto world = Plan::build(g);
    ASSERT_FALSE(world.ok());
    EXPECT_NE(world.error().message.find("'position'"), std::string::npos) << world.geterror();
}

TEST(RenderMixGraph, DistanceOrderAndPointCountAreCheckedAtTheirPointer) {
    auto load = [](const std::string& params) {
        return loadGraphString(R"({"format": "gouache-graph", "version": 1, "nodes": {"m": {"type": "render_mix", )"
                               R"("params": )" +
                                   params + R"(}}, "outputs": ["m"]})",
                               registry());
    };
    auto good = load(R"({"mode": "loop", "points": [[1, 2, 0], [3, 4, 0]], "dist1": [0, 1, 1, 2]})");
    EXPECT_TRUE(good.ok()) << good.message();
    auto order = load(R"({"dist1": [0, 2, 1, 3]})");
    ASSERT_FALSE(order.ok());
    EXPECT_EQ(order.problems.at(0).where, "/nodes/m/params/dist1");
    EXPECT_NE(order.problems[0].message.find("dr0 <= dr1 <= dr2 <= dr3"), std::string::npos) << order.message();
    auto count = load(R"({"wb_distances": [0, 1, 2, 3, 4, 5, 6, 7]})");
    ASSERT_FALSE(count.ok());
    EXPECT_EQ(count.problems.at(0).where, "/nodes/m/params/wb_distances");
    auto none = load(R"({"points": []})");
    ASSERT_FALSE(none.ok());
    EXPECT_EQ(none.problems.at(0).where, "/nodes/m/params/points");
    std::string many = "[";
    for (int i = 0; i < 257; ++i) many += std::string(i ? "," : "") + "[1,2,3]";
    auto tooMany = load(R"({"points": )" + many + "]}");
    ASSERT_FALSE(tooMany.ok());
    EXPECT_NE(tooMany.problems.at(0).message.find("at most 256"), std::string::npos) << tooMany.message();
    std::string max = "[";
    for (int i = 0; i < 256; ++i) max += std::string(i ? "," : "") + "[1,2,3]";
    EXPECT_TRUE(load(R"({"points": )" + max + "]}").ok());
}

// 256 key points (the limit) render like the reference: the uniform array is used to its end.
GPU_TEST(RenderMixGpu, TwoHundredFiftySixKeyPointsMatchReference) {
    std::vector<double> pts;
    for (int i = 0; i < 256; ++i) {
        double t = i / 256.0 * 2 * 3.14159265358979;
        pts.insert(pts.end(), {32 + 24 * std::cos(t) * (1 + 0.2 * std::sin(5 * t)), 32 + 20 * std::sin(t), 0});
    }
    Graph g = mixGraph({64, 64}, "pixels", "loop", pts, 0.5);
    checkBoth(g, "256 points");
}

// Random key geometry and distances in every space and mode (tiles, runs of 8 and the search cut
// all take part): the GPU still matches the reference.
GPU_TEST(RenderMixGpu, RandomGeometryMatchesReference) {
    std::mt19937 rng(2024);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const char* spaces[] = {"pixels", "normalized", "world"};
    const char* modes[] = {"points", "polyline", "loop"};
    for (int trial = 0; trial < 6; ++trial) {
        const std::string space = spaces[trial % 3], mode = modes[(trial / 3 + trial) % 3];
        // Units: pixels on 48 x 40, normalized [0, 1], world the synthetic P (x in [-3, 3]).
        const double unit = space == "pixels" ? 48.0 : space == "normalized" ? 1.0 : 6.0;
        const double off = space == "world" ? -3.0 : 0.0;
        std::vector<double> pts;
        const int n = 2 + int(u(rng) * 40);
        for (int i = 0; i < n; ++i)
            pts.insert(pts.end(), {off + u(rng) * unit * 1.2 - 0.1 * unit, off + u(rng) * unit, u(rng)});
        Graph g = mixGraph({48, 40}, space, mode, pts, unit / 48);
        for (const char* d : {"dist0", "dist1", "dist3", "wb_distances"}) {
            // Ramps at least 5% of the unit wide: an fp32 distance error δ moves v by δ / ramp.
            std::vector<double> dr{u(rng) * 0.5};
            for (int k = 1; k < 4; ++k) dr.push_back(dr.back() + (k == 2 ? u(rng) * 0.5 : 0.05 + u(rng) * 0.3));
            std::sort(dr.begin(), dr.end());
            must(g.setParam("m", d, scaled(dr, unit * 0.3)));
        }
        checkBoth(g, (space + " " + mode + " " + std::to_string(n)).c_str());
    }
}

// A long polyline of many short segments, with the key geometry's far field inside every dr3
// (the bench's case): the sharper tile culling (gradient-spread bound, shared-vertex rule) keeps
// about one element per tile there, and every pixel still gets its true nearest element.
GPU_TEST(RenderMixGpu, ManyShortSegmentsFarFieldMatchesReference) {
    for (int n : {4, 64, 200}) {
        std::vector<double> pts;
        for (int k = 0; k < n; ++k) {
            const double x = double(k) / (n - 1);
            pts.insert(pts.end(), {x, 0.5 + 0.3 * std::sin(6.2831853 * x), 0.0});
        }
        Graph g = mixGraph({96, 80}, "normalized", "polyline", pts, 1.0 / 48);
        must(g.setParam("m", "dist3", std::vector<double>{0.2, 0.3, 0.4, 0.9}));  // the far field counts
        checkBoth(g, (std::to_string(n) + " points").c_str());
        must(g.setParam("m", "mode", std::string("loop")));
        checkBoth(g, (std::to_string(n) + " points, loop").c_str());
    }
}

// An output nobody reads is neither allocated nor drawn (NodeType::optionalOutputs): asking for
// `out` alone runs one pass fewer than asking for both, and the plan's peak counts one texture less.
GPU_TEST(RenderMixPlan, UnreadWbDistIsNotDrawn) {
    Graph g = mixGraph({48, 40}, "pixels", "polyline", {5, 5, 0, 40, 30, 0}, 1.0);
    struct Run {
        std::uint64_t passes;
        int planPeak, measuredPeak;
        std::vector<ImageF> images;
    };
    // One evaluator at a time, so that the backend's live count is this evaluation's alone.
    auto run = [&](const std::vector<PortRef>& outs) {
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, outs));
        Run r{ev.lastStats().passes, ev.lastPlan()->peakLiveTextures, ev.lastStats().peakLiveTextures, {}};
        for (const auto& o : outs) r.images.push_back(*ev.read(o));
        return r;
    };
    const Run both = run({{"m"}, {"m", "wb_dist"}});
    const Run out = run({{"m"}});
    const Run wb = run({{"m", "wb_dist"}});
    EXPECT_EQ(out.passes + 1, both.passes);
    EXPECT_EQ(wb.passes + 1, both.passes);
    EXPECT_EQ(out.planPeak + 1, both.planPeak);
    for (const Run* r : {&both, &out, &wb}) EXPECT_EQ(r->measuredPeak, r->planPeak) << "plan peak == measured peak";
    // Each alone equals the same output of the run that drew both.
    EXPECT_EQ(out.images[0].pixels, both.images[0].pixels);
    EXPECT_EQ(wb.images[0].pixels, both.images[1].pixels);
}

// With a region of interest the zero-weight test runs over the region only: a rendering that
// weighs something elsewhere in the frame but nothing inside the region is not evaluated.
GPU_TEST(RenderMixPlan, ZeroWeightOverTheRegionOfInterestIsNotEvaluated) {
    Graph g(registry());
    g.settings().size = {64, 64};
    addPattern(g, "near", 1);
    addPattern(g, "far", 2);
    must(g.addNode("render_mix", "m"));
    must(g.connect({"near"}, "m", "in0"));
    must(g.connect({"far"}, "m", "in1"));
    must(g.setParam("m", "space", std::string("pixels")));
    must(g.setParam("m", "points", std::vector<double>{8, 8, 0}));
    must(g.setParam("m", "dist0", std::vector<double>{0, 0, 10, 20}));
    must(g.setParam("m", "dist1", std::vector<double>{30, 35, 80, 90}));  // only far from (8, 8)
    {
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {{"m"}}));
        EXPECT_EQ(ev.executionCounts().at("far"), 1) << "weighted in the far corner of the full frame";
    }
    {
        Evaluator ev(test::testBackend());
        ev.setRegionOfInterest(Rect{0, 0, 16, 16});  // centres at most ~10.6 px from (8, 8)
        must(ev.evaluate(g, {{"m"}}));
        EXPECT_EQ(ev.executionCounts().count("far"), 0u) << "weight 0 everywhere in the region";
        EXPECT_EQ(ev.executionCounts().at("near"), 1);
        const Plan* plan = ev.lastPlan();
        ASSERT_NE(plan, nullptr);
        bool said = false;
        for (const auto& sk : plan->skipped) said = said || g.nodes()[sk.node].id == "far";
        EXPECT_TRUE(said) << "the plan names the skipped rendering";
    }
}

// 256 coincident points: every tile would list all 256, so the pass falls back to the plain
// loop over every point; same result.
GPU_TEST(RenderMixGpu, CoincidentPointsFallBackToThePlainLoop) {
    std::vector<double> pts;
    for (int i = 0; i < 256; ++i) pts.insert(pts.end(), {30.0 + (i % 2) * 1e-3, 20.0, 0});
    Graph g = mixGraph({64, 64}, "pixels", "points", pts, 1.0);
    checkBoth(g, "coincident points");
}

// ---------------------------------------------------------------------------------------------
// World space: the candidate grid (nodes/rendermix/RenderMix.cpp, buildGrid).

namespace {

float toHalf(float v) { return float(Imath::half(v)); }

// Key points along a closed curve of `n` points: in the plane where axis `flat` is 0.25 (y: the
// ground), or not in a plane (flat = -1).
std::vector<double> worldCurve(int n, int flat) {
    std::vector<double> pts;
    for (int i = 0; i < n; ++i) {
        const double t = double(i) / n * 2 * 3.14159265358979;
        const double h = flat >= 0 ? 0.25 : 0.4 + 0.3 * std::sin(2 * t);
        const double u = 2.6 * std::cos(t) + 0.3 * std::sin(3 * t), v = 1.7 * std::sin(t);
        if (flat == 0) pts.insert(pts.end(), {h, u, v});
        else if (flat == 2) pts.insert(pts.end(), {u, v, h});
        else pts.insert(pts.end(), {u, h, v});
    }
    return pts;
}

// The elements as the GPU orders them (points sorted along the longest extent: the layout and
// counts of the grid do not depend on it, the tests only read those).
std::vector<rm::Element> worldElements(const std::vector<double>& pts, rm::Mode mode) {
    std::vector<rm::P3> p;
    for (std::size_t i = 0; i + 2 < pts.size(); i += 3) p.push_back({pts[i], pts[i + 1], pts[i + 2]});
    return rm::elements(p, mode);
}

rm::Mode modeNamed(const std::string& m) {
    return m == "loop" ? rm::Mode::Loop : m == "polyline" ? rm::Mode::Polyline : rm::Mode::Points;
}

// Hard positions for the grid of `els` at `cut`: on the elements (ends, middles, random), near
// them at distances up to past the cut, on the grid's cell faces (the fp32 face values: the
// shader's index may round either way there), on and just past its outer faces, and far away.
// `half`: every coordinate exact in half (both working formats then see the same P).
std::vector<std::array<float, 3>> hardPositions(const std::vector<rm::Element>& els, const rm::WorldGridInfo& grid,
                                                double cut, bool half, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<std::array<float, 3>> out;
    auto add = [&](double x, double y, double z) {
        std::array<float, 3> q{float(x), float(y), float(z)};
        if (half)
            for (float& v : q) v = toHalf(v);
        out.push_back(q);
    };
    for (const auto& e : els) {
        for (double t : {0.0, 0.5, 1.0, u(rng)})
            add(e.a[0] + t * (e.b[0] - e.a[0]), e.a[1] + t * (e.b[1] - e.a[1]), e.a[2] + t * (e.b[2] - e.a[2]));
        for (int k = 0; k < 3; ++k) {
            const double r = u(rng) * 1.3 * cut, th = u(rng) * 6.2831853, ph = std::acos(2 * u(rng) - 1);
            add(e.a[0] + r * std::sin(ph) * std::cos(th), e.a[1] + r * std::cos(ph),
                e.a[2] + r * std::sin(ph) * std::sin(th));
        }
    }
    // A face coordinate along axis k (fp32, like the shader's) at the finest sub-cells of refined
    // cells (every cell face is one too), and a random coordinate inside.
    const int split = grid.split;
    auto face = [&](int k, int i) { return double(grid.origin[k]) + double(i) / (double(grid.scale[k]) * split); };
    auto inside = [&](int k) {  // on a flat axis: around the plane 0.25
        return grid.scale[k] == 0.0f ? 0.25 + (u(rng) - 0.5) * cut
                                     : face(k, 0) + u(rng) * grid.cells[k] / double(grid.scale[k]);
    };
    for (int n = 0; n < 400; ++n) {
        std::array<double, 3> q{inside(0), inside(1), inside(2)};
        const int k = n % 3;
        if (grid.scale[k] != 0.0f) {
            const int last = grid.cells[k] * split;
            const int i = n % 7 == 0 ? 0 : n % 7 == 1 ? last : int(u(rng) * (last + 1));
            q[k] = face(k, i);
            if (n % 11 == 0) q[k] = std::nextafter(float(q[k]), n % 2 ? 1e30f : -1e30f);
        }
        add(q[0], q[1], q[2]);
    }
    for (double f : {-1000.0, 1000.0, 60.0}) add(f, 0.25, -f), add(0.25, f, f), add(-f, f, 0.25);
    return out;
}

// The GPU's out and wb_dist in RGBA32F against the fp64 reference, with render_mix's float
// tolerance (for positions that are not exact in half).
void checkFloat(Graph& g, const char* what) {
    SCOPED_TRACE(what);
    const double tol = registry().find("render_mix")->toleranceFloat;
    for (const char* out : {"m", "m.wb_dist"}) {
        auto ref = evaluateReference(g, {PortRef::parse(out)});
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        g.settings().format = gpu::Format::RGBA32F;
        Evaluator ev(test::testBackend());
        must(ev.evaluate(g, {PortRef::parse(out)}));
        auto img = ev.read(PortRef::parse(out));
        ASSERT_TRUE(img.ok());
        const auto err = test::compare(*img, (*ref)[0]);
        EXPECT_TRUE(err.finite);
        EXPECT_LE(err.maxRel, tol) << out;
    }
}

// mixGraph with P from a registered list; the cuts of its two passes.
Graph listedGraph(const std::string& mode, const std::vector<double>& pts, double unit,
                  std::vector<std::array<float, 3>> ps) {
    Graph g = mixGraph({64, 48}, "pixels", mode, pts, unit);
    must(g.setParam("m", "space", std::string("world")));
    positionLists().push_back(std::move(ps));
    must(g.addNode("rm_listed_positions", "P"));
    must(g.setParam("P", "set", std::int64_t(positionLists().size() - 1)));
    must(g.connect({"P"}, "m", "position"));
    return g;
}
constexpr double kUnit = 0.02;          // mixGraph's distances in world units
constexpr double kMixCut = 60 * kUnit;  // dist3's dr3 (the largest of in0, in1, in3)
constexpr double kWbCut = 14 * kUnit;   // wb_distances' dr3

}  // namespace

// Many elements in every mode, on the ground plane (a 2-D grid) and not (3-D), and one polyline
// in each other axis plane (the table's other layouts): the grid is used for both passes, and P
// on the elements, near them, on cell faces (rounding either way in the shader), on the grid's
// outer faces and outside it render like the reference.
GPU_TEST(RenderMixGrid, ManyElementsOnHardPositionsMatchReference) {
    for (int flat : {1, -1, 0, 2})
        for (const char* mode : {"points", "polyline", "loop"})
            for (int n : {64, 200}) {
                if ((flat == 0 || flat == 2) && (std::string(mode) != "polyline" || n != 64)) continue;
                const auto pts = worldCurve(n, flat);
                const auto els = worldElements(pts, modeNamed(mode));
                const auto mixGrid = rm::worldGridInfo(els, kMixCut), wbGrid = rm::worldGridInfo(els, kWbCut);
                ASSERT_TRUE(mixGrid && wbGrid) << mode << " " << n;
                for (int k = 0; k < 3; ++k)
                    EXPECT_EQ(mixGrid->scale[k] == 0.0f, k == flat) << "a planar path gets a 2-D grid in its plane";
                // Not planar, the 200-point cases' cells are larger than their elements: refined
                // cells (and P on their sub-cell faces, see hardPositions) for both passes.
                if (flat < 0 && n == 200) {
                    EXPECT_GT(mixGrid->refinedCells, 0u) << mode;
                    EXPECT_GT(wbGrid->refinedCells, 0u) << mode;
                }
                std::printf("[grid] flat %d %s %d: split %d / %d, %zu / %zu refined cells\n", flat, mode, n,
                            mixGrid->split, wbGrid->split, mixGrid->refinedCells, wbGrid->refinedCells);
                const std::string what = "flat axis " + std::to_string(flat) + " " + mode + " " + std::to_string(n);
                // Exact in half: both formats.
                std::vector<std::array<float, 3>> ps = hardPositions(els, *mixGrid, kMixCut, true, 7);
                for (const auto& q : hardPositions(els, *wbGrid, kWbCut, true, 8)) ps.push_back(q);
                Graph g = listedGraph(mode, pts, kUnit, ps);
                checkBoth(g, what.c_str());
                // fp32 face values (not exact in half): RGBA32F only.
                ps = hardPositions(els, *mixGrid, kMixCut, false, 9);
                for (const auto& q : hardPositions(els, *wbGrid, kWbCut, false, 10)) ps.push_back(q);
                Graph f = listedGraph(mode, pts, kUnit, ps);
                checkFloat(f, (what + " fp32 faces").c_str());
            }
}

// The culling keeps about one element per listed cell on a path on the ground cut into many
// short segments (what makes 64 key points cost what 4 do), and the grid's box ends past the
// cut: cells of a pass with a smaller cut are fewer.
TEST(RenderMixGrid, PlanarPathKeepsAboutOneElementPerCell) {
    for (int n : {4, 64, 200}) {
        std::vector<double> pts;
        for (int k = 0; k < n; ++k) {
            const double x = -3.0 + 6.0 * k / (n - 1);
            pts.insert(pts.end(), {x, 0.0, 1.5 * std::sin(x)});
        }
        const auto els = worldElements(pts, rm::Mode::Polyline);
        const auto grid = rm::worldGridInfo(els, 3.4);
        ASSERT_TRUE(grid) << n;
        EXPECT_EQ(grid->scale[1], 0.0f);
        EXPECT_EQ(grid->cells[1], 1);
        EXPECT_GT(grid->listedCells, 0u);
        // 200 points: segments of 0.03, below the finest cells the texel budget allows (0.04).
        const double perCell = double(grid->entries) / grid->listedCells;
        EXPECT_LT(perCell, n <= 64 ? 1.5 : 2.5)
            << n << " points: " << grid->entries << " entries in " << grid->listedCells << " cells";
        std::printf("[grid] %d points: %dx%dx%d cells, %.3f elements per listed cell\n", n, grid->cells[0],
                    grid->cells[1], grid->cells[2], perCell);
    }
}

// The path of the bench's "world 3-D" case (its corners at heights 0.2 to 1: not planar), as 4
// key points or the same path cut into 64.
std::vector<double> benchPath3D(int n) {
    const double path[4][3] = {{-3.4, 0.2, 3.2}, {-0.1, 0.8, 1.6}, {1.9, 0.3, -0.2}, {4.5, 1.0, -1.8}};
    std::vector<double> pts;
    const int per = n == 4 ? 1 : 21;
    for (int s = 0; s < 3; ++s)
        for (int k = 0; k < per; ++k)
            for (int j = 0; j < 3; ++j) pts.push_back(path[s][j] + (path[s + 1][j] - path[s][j]) * k / per);
    pts.insert(pts.end(), {path[3][0], path[3][1], path[3][2]});
    return pts;
}

// Not in a plane, the 64k-cell budget makes cells (0.27 here) larger than the segments
// (0.13-0.17), and the coarse cells alone kept ~5 elements each (2.8 with the chains of the
// shared-vertex rule): the cells near the path are refined into sub-cells, so a P on the ground
// (where the bench's pixels are) or in the air around the path loops over fewer than 2 elements,
// close to what the 4-point path's coarse cells give.
TEST(RenderMixGrid, NonPlanarPathRefinedToAboutOneElementPerLookup) {
    for (int n : {4, 64}) {
        const auto els = worldElements(benchPath3D(n), rm::Mode::Polyline);
        const double cut = 3.4;
        const auto grid = rm::worldGridInfo(els, cut);
        ASSERT_TRUE(grid) << n;
        EXPECT_NE(grid->scale[1], 0.0f) << "a 3-D grid";
        std::mt19937 rng(n);
        std::uniform_real_distribution<double> u(0.0, 1.0);
        std::vector<std::array<float, 3>> ps;
        for (int i = 0; i < 20000; ++i)
            ps.push_back({float(-7.0 + 15.0 * u(rng)), i % 2 == 0 ? 0.0f : float(-1.0 + 3.0 * u(rng)),
                          float(-5.0 + 12.0 * u(rng))});
        const auto cs = rm::worldGridCandidates(els, cut, ps);
        ASSERT_TRUE(cs);
        std::size_t lookups = 0, candidates = 0, nearLookups = 0, nearCandidates = 0;
        for (std::size_t i = 0; i < ps.size(); ++i) {
            const auto& c = (*cs)[i];
            if (c.empty()) continue;
            ++lookups;
            candidates += c.size();
            if (rm::keyDistance(els, {ps[i][0], ps[i][1], ps[i][2]}) < 1.1) ++nearLookups, nearCandidates += c.size();
        }
        const double mean = double(candidates) / lookups, nearMean = double(nearCandidates) / nearLookups;
        std::printf(
            "[grid 3-D] %d points: %dx%dx%d cells, %zu refined (split up to %d); %.3f elements per listed coarse "
            "cell, %.3f per leaf (by volume); lookups: %.3f elements, %.3f within 1.1 of the path\n",
            n, grid->cells[0], grid->cells[1], grid->cells[2], grid->refinedCells, grid->split,
            double(grid->entries) / grid->listedCells, grid->leafVolumeMean, mean, nearMean);
        if (n == 64) {
            EXPECT_GT(grid->split, 1);
            EXPECT_GT(grid->refinedCells, 1000u);
        }
        EXPECT_LT(mean, 1.8) << n;
        EXPECT_LT(nearMean, 2.1) << n;
        EXPECT_LT(grid->leafVolumeMean, 1.8) << n;
    }
}

// The grid on the host (the shader's fp32 cell and sub-cell index, worldGridCandidates) lists the
// nearest element of every P within the cut: P random, on and next to the elements, and on the
// cell and sub-cell faces (hardPositions), for the bench's 3-D path and a 3-D closed curve of 200
// points in every mode, both passes' cuts. Many more positions than the GPU tests can render.
TEST(RenderMixGrid, RefinedCellsListTheNearestElement) {
    struct Case {
        std::vector<double> pts;
        const char* mode;
        double cut;
    };
    std::vector<Case> cases;
    for (double cut : {3.4, 0.35}) cases.push_back({benchPath3D(64), "polyline", cut});
    for (const char* mode : {"points", "polyline", "loop"})
        for (double cut : {kMixCut, kWbCut}) cases.push_back({worldCurve(200, -1), mode, cut});
    for (const auto& c : cases) {
        const auto els = worldElements(c.pts, modeNamed(c.mode));
        const auto grid = rm::worldGridInfo(els, c.cut);
        ASSERT_TRUE(grid);
        EXPECT_GT(grid->refinedCells, 0u) << c.mode << " " << c.cut;
        std::vector<std::array<float, 3>> ps;
        for (std::uint32_t seed = 0; seed < 20; ++seed)
            for (const auto& q : hardPositions(els, *grid, c.cut, false, seed)) ps.push_back(q);
        std::mt19937 rng(5);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        for (int i = 0; i < 20000; ++i) {
            const auto& e = els[std::size_t(i) % els.size()];
            const double r = c.cut * 1.1;
            ps.push_back({float(e.a[0] + r * u(rng)), float(e.a[1] + r * u(rng)), float(e.a[2] + r * u(rng))});
        }
        const auto cs = rm::worldGridCandidates(els, c.cut, ps);
        ASSERT_TRUE(cs);
        std::size_t within = 0, missed = 0;
        for (std::size_t i = 0; i < ps.size(); ++i) {
            const rm::P3 f{ps[i][0], ps[i][1], ps[i][2]};
            const double d = rm::keyDistance(els, f);
            if (!(d <= c.cut)) continue;
            ++within;
            double best = std::numeric_limits<double>::infinity();
            for (int e : (*cs)[i]) best = std::min(best, rm::elementDistance(els[std::size_t(e)], f));
            if (!(best <= d * (1 + 1e-12) + 1e-12)) {
                if (++missed <= 5)
                    ADD_FAILURE() << c.mode << " cut " << c.cut << ": P (" << f[0] << ", " << f[1] << ", " << f[2]
                                  << ") d " << d << ", listed best " << best << " of " << (*cs)[i].size();
            }
        }
        EXPECT_EQ(missed, 0u) << c.mode << " " << c.cut;
        EXPECT_GT(within, ps.size() / 4) << c.mode << " " << c.cut;
    }
}

// Where the lists would only add work the pass falls back to the runs of 8 (one element; many
// coincident points), with the same result. (A polyline through the same points keeps few per
// cell: its segments share ends, and the shared-vertex rule drops most.)
GPU_TEST(RenderMixGrid, GivesUpAndFallsBackToTheRunsOfEight) {
    std::vector<double> one{0.5, 0.3, -0.2};
    EXPECT_FALSE(rm::worldGridInfo(worldElements(one, rm::Mode::Points), kMixCut)) << "one element";
    std::vector<double> same;
    for (int i = 0; i < 100; ++i) same.insert(same.end(), {0.5 + (i % 2) * 1e-4, 0.3, -0.2});
    EXPECT_FALSE(rm::worldGridInfo(worldElements(same, rm::Mode::Points), kMixCut));
    EXPECT_FALSE(rm::worldGridInfo(worldElements(same, rm::Mode::Points), kWbCut));
    for (const char* mode : {"points", "polyline"}) {
        Graph g = mixGraph({64, 48}, "world", mode, same, kUnit);
        checkBoth(g, (std::string("coincident, ") + mode).c_str());
    }
    Graph g = mixGraph({64, 48}, "world", "points", one, kUnit);
    checkBoth(g, "one point");
}

// ---------------------------------------------------------------------------------------------
// The scene asset is what tools/SceneGen.cpp makes.

TEST(RenderMixScene, RegeneratedSceneEqualsTheCommittedAsset) {
    const std::string dir = test::makeTempDir("rendermix-scene");
    const std::string fresh = dir + "/scene.exr";
    ASSERT_EQ(scene::writeSceneExr(fresh), "");
    const std::string committed = std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/scene.exr";
    auto load = [](const std::string& path, OIIO::ImageSpec& spec, std::vector<float>& px) {
        auto in = OIIO::ImageInput::open(path);
        ASSERT_TRUE(in) << path << ": " << OIIO::geterror();
        spec = in->spec();
        px.resize(std::size_t(spec.width) * spec.height * spec.nchannels);
        ASSERT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, px.data())) << in->geterror();
    };
    OIIO::ImageSpec a, b;
    std::vector<float> pa, pb;
    load(fresh, a, pa);
    load(committed, b, pb);
    ASSERT_EQ(a.width, scene::kWidth);
    ASSERT_EQ(a.height, scene::kHeight);
    ASSERT_EQ(b.width, a.width);
    ASSERT_EQ(b.height, a.height);
    ASSERT_EQ(a.channelnames, b.channelnames);
    EXPECT_EQ(a.format, OIIO::TypeDesc::HALF);
    EXPECT_EQ(a.get_string_attribute("compression"), "zip");
    for (const char* ch : {"beauty.R", "beauty.A", "diffuse.B", "N.X", "P.Z", "Z"})
        EXPECT_GE(a.channelindex(ch), 0) << ch;
    std::size_t differing = 0;
    double worst = 0;
    for (std::size_t i = 0; i < pa.size(); ++i) {
        // Within half precision: one half ulp (2^-10 relative), or the smallest subnormal.
        double tol = std::max(std::abs(double(pb[i])) * std::ldexp(1.0, -10), std::ldexp(1.0, -24));
        double e = std::abs(double(pa[i]) - double(pb[i]));
        worst = std::max(worst, e / std::max(1.0, std::abs(double(pb[i]))));
        if (e > tol) ++differing;
    }
    EXPECT_EQ(differing, 0u) << "worst relative difference " << worst;
    EXPECT_LT(std::filesystem::file_size(committed), 600u * 1024u);
    std::filesystem::remove_all(dir);
}

// The layers hold what SceneGen.h says: unit normals on geometry, 0 on the sky; Z = depth; A = 1;
// motion 0 on the sky and the ground, bounded on the spheres.
TEST(RenderMixScene, LayersFollowTheirDefinition) {
    scene::SceneLayers s = scene::renderScene(64, 40);
    auto ch = [&](const std::string& n) {
        for (std::size_t i = 0; i < s.channels.size(); ++i)
            if (s.channels[i] == n) return int(i);
        return -1;
    };
    const std::size_t nch = s.channels.size();
    int sky = 0, ground = 0, darkSky = 0, moving = 0;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const float* p = &s.data[(std::size_t(y) * s.width + x) * nch];
            EXPECT_EQ(p[ch("beauty.A")], 1.0f);
            double n2 = p[ch("N.X")] * p[ch("N.X")] + p[ch("N.Y")] * p[ch("N.Y")] + p[ch("N.Z")] * p[ch("N.Z")];
            if (p[ch("Z")] == float(scene::kFar)) {
                ++sky;
                EXPECT_EQ(n2, 0.0);
                // diffuse is supersampled: only sky pixels off the horizon are fully sky.
                if (p[ch("diffuse.R")] == 0.0f) ++darkSky;
                EXPECT_EQ(p[ch("motion.X")], 0.0f);
                EXPECT_EQ(p[ch("motion.Y")], 0.0f);
            } else {
                // Motion in pixels per frame: the ground stands still, a moving sphere's points
                // move by less than its velocity's projection at the nearest depth (~0.45 m at 4 m).
                const double m = std::hypot(p[ch("motion.X")], p[ch("motion.Y")]);
                EXPECT_LT(m, 0.45 / 4.0 * 40 / std::tan(20.0 * M_PI / 180.0));
                moving += m > 0.1;
                EXPECT_NEAR(n2, 1.0, 1e-5);
                EXPECT_GT(p[ch("Z")], 0.0f);
                if (p[ch("N.Y")] == 1.0f) {
                    ++ground;
                    EXPECT_EQ(m, 0.0);
                    EXPECT_NEAR(p[ch("P.Y")], 0.0, 1e-6);
                }
            }
        }
    EXPECT_GT(sky, 100);
    EXPECT_GT(darkSky, sky * 8 / 10);
    EXPECT_GT(ground, 500);
    EXPECT_GT(moving, 100);
}
