// The channel family (nodes/channel/): shuffle, premultiply, unpremultiply, clamp, mix and switch.
// Every type is also in the registry-wide suites (tests/StressFormatsTest.cpp: both formats at
// 512², the edges of its params, subnormal, NaN and Inf inputs); here are the rules of each node
// on known values, its errors, and its skips: what it does not evaluate.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <tuple>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// One pixel image per value list, w × h, every pixel the same RGBA.
ImageF flat(Size s, std::array<float, 4> v) {
    ImageF img(s.width, s.height);
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) std::copy(v.begin(), v.end(), img.at(x, y));
    return img;
}

void addPixels(Graph& g, const std::string& id, ImageF img) {
    must(g.addNode("pixels", id));
    must(g.setParam(id, "index", test::addPixelsImage(std::move(img))));
}

void addPattern(Graph& g, const std::string& id, std::int64_t seed) {
    must(g.addNode("pattern", id));
    must(g.setParam(id, "seed", seed));
}

struct Rendered {
    ImageF image;
    std::map<std::string, int> executions;
    Plan plan;
};

Rendered render(const Graph& g, const std::string& output, EvaluatorOptions options = {}) {
    Evaluator ev(test::testBackend(), options);
    Status st = ev.evaluate(g, {PortRef::parse(output)});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (!st.ok()) return {};
    auto img = ev.read(PortRef::parse(output));
    EXPECT_TRUE(img.ok());
    return {img.ok() ? *img : ImageF(), ev.executionCounts(), *ev.lastPlan()};
}

int nodeIndex(const Graph& g, const std::string& id) {
    for (std::size_t i = 0; i < g.nodes().size(); ++i)
        if (g.nodes()[i].id == id) return int(i);
    return -1;
}

std::optional<SkipReason> skipReasonOf(const Plan& p, const Graph& g, const std::string& id) {
    for (const auto& s : p.skipped)
        if (s.node == nodeIndex(g, id)) return s.reason;
    return std::nullopt;
}

// The plan's error for `g` (empty when it plans).
std::string planError(const Graph& g, const std::string& output) {
    PlanOptions o;
    o.outputs = {PortRef::parse(output)};
    auto p = Plan::build(g, o);
    return p.ok() ? std::string() : p.error().message;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// shuffle

GPU_TEST(ChannelShuffle, RoutesEveryChannelFromEitherInputOrAConstant) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {8, 6};
    addPixels(g, "a", flat({8, 6}, {0.1f, 0.2f, 0.3f, 0.4f}));
    addPixels(g, "b", flat({4, 3}, {0.5f, 0.6f, 0.7f, 0.8f}));  // smaller: transparent beyond (4, 3)
    must(g.addNode("shuffle", "n"));
    must(g.connect({"a"}, "n", "a"));
    must(g.connect({"b"}, "n", "b"));
    must(g.setParam("n", "red", std::string("b.a")));
    must(g.setParam("n", "green", std::string("a.r")));
    must(g.setParam("n", "blue", std::string("1")));
    must(g.setParam("n", "alpha", std::string("0")));
    const Rendered r = render(g, "n");
    ASSERT_EQ(r.image.size(), (Size{8, 6}));
    for (auto [x, y, red] :
         {std::tuple{0, 0, 0.8f}, std::tuple{3, 2, 0.8f}, std::tuple{4, 2, 0.0f}, std::tuple{7, 5, 0.0f}}) {
        const float* p = r.image.at(x, y);
        EXPECT_EQ(p[0], red) << x << "," << y;
        EXPECT_EQ(p[1], 0.1f);
        EXPECT_EQ(p[2], 1.0f);
        EXPECT_EQ(p[3], 0.0f);
    }
    test::checkAgainstReference(g, "n", "shuffle");
}

GPU_TEST(ChannelShuffle, AnInputNoChannelReadsIsNotEvaluatedAndTheIdentityIsAFold) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {16, 16};
    addPattern(g, "a", 1);
    addPattern(g, "b", 2);
    must(g.addNode("shuffle", "n"));
    must(g.connect({"a"}, "n", "a"));
    must(g.connect({"b"}, "n", "b"));
    must(g.setParam("n", "red", std::string("a.g")));  // nothing from b
    Rendered r = render(g, "n", test::unfused());
    EXPECT_EQ(r.executions.count("b"), 0u);
    EXPECT_EQ(r.executions.at("n"), 1);

    must(g.setParam("n", "red", std::string("a.r")));  // the identity on a
    r = render(g, "n", test::unfused());
    EXPECT_EQ(r.executions.count("n"), 0u) << "the identity is a itself: no pass";
    EXPECT_EQ(r.executions.count("b"), 0u);
    EXPECT_EQ(skipReasonOf(r.plan, g, "n"), SkipReason::Folded);
}

GPU_TEST(ChannelShuffle, ReadingAnUnconnectedBNamesTheParam) {
    Graph g(test::testNodesWithPixels());
    addPattern(g, "a", 1);
    must(g.addNode("shuffle", "n"));
    must(g.connect({"a"}, "n", "a"));
    must(g.setParam("n", "green", std::string("b.r")));
    const std::string e = planError(g, "n");
    EXPECT_NE(e.find("/nodes/n/params/green"), std::string::npos) << e;
    EXPECT_NE(e.find("input 'b' is not connected"), std::string::npos) << e;
}

// ---------------------------------------------------------------------------------------------
// premultiply, unpremultiply

GPU_TEST(ChannelPremultiply, RoundTripsAndLeavesAlphaZeroAlone) {
    // Straight colour over a range of alphas, one column of alpha 0 holding colour, one of a
    // subnormal alpha, one of a negative alpha.
    ImageF img(64, 64);
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x) {
            float* p = img.at(x, y);
            for (int k = 0; k < 3; ++k) p[k] = float(std::fmod(0.013 * x + 0.3 * k, 1.7) - 0.2);
            p[3] = float(y + 1) / 64.0f;
            if (x == 5) p[3] = 0.0f;
            if (x == 6) p[3] = std::numeric_limits<float>::denorm_min() * 1000.0f;
            if (x == 7) p[3] = -0.5f;
        }
    Graph g(test::testNodesWithPixels());
    addPixels(g, "src", img);
    must(g.addNode("premultiply", "pre"));
    must(g.connect({"src"}, "pre", "in"));
    must(g.addNode("unpremultiply", "un"));
    must(g.connect({"pre"}, "un", "in"));
    test::checkAgainstReference(g, "pre", "premultiply");
    test::checkAgainstReference(g, "un", "unpremultiply");
    const Rendered r = render(g, "un");
    for (int y = 0; y < 64; y += 7)
        for (int x = 0; x < 64; ++x) {
            const float* in = img.at(x, y);
            const float* out = r.image.at(x, y);
            for (int k = 0; k < 3; ++k) {
                if (x == 5 || x == 7) {
                    // alpha ≤ 2^-32: premultiply makes c·α, unpremultiply leaves it as stored
                    EXPECT_EQ(out[k], in[k] * in[3]) << x << "," << y;
                } else if (x == 6) {  // c·α is subnormal, which the GPU may flush to 0
                    EXPECT_LE(std::abs(out[k] - in[k] * in[3]), 1e-38f) << x << "," << y;
                } else {
                    EXPECT_NEAR(out[k], in[k], 4e-7 * std::max(1.0f, std::abs(in[k]))) << x << "," << y;
                }
            }
            EXPECT_EQ(out[3], in[3]);
        }
}

// unpremultiply's half bound where alpha is a normal half (its stated bound is 1: below 2^-14
// alpha is a half subnormal, and c/alpha carries its rounding).
GPU_TEST(ChannelPremultiply, UnpremultiplyInHalfIsWithin3e3WhereAlphaIsANormalHalf) {
    ImageF img = test::patternImage({512, 512}, 11);
    double smallest = 1;
    for (std::size_t i = 0; i < img.pixels.size(); i += 4) {
        float& a = img.pixels[i + 3];
        if (a < 0x1p-14f) {  // every alpha a normal half: raised to the smallest one, colour under it
            a = 0x1p-14f;
            for (std::size_t k = 0; k < 3; ++k) img.pixels[i + k] = std::min(img.pixels[i + k], a);
        }
        smallest = std::min(smallest, double(a));
    }
    ASSERT_EQ(smallest, 0x1p-14);
    Graph g(test::testNodesWithPixels());
    addPixels(g, "src", img);
    must(g.addNode("unpremultiply", "n"));
    must(g.connect({"src"}, "n", "in"));
    for (const auto& r : test::checkAgainstReference(g, "n", "unpremultiply"))
        if (r.format == gpu::Format::RGBA16F) EXPECT_LE(r.error.maxRel, 3e-3);
        else EXPECT_LE(r.error.maxRel, 3e-7);
}

GPU_TEST(ChannelPremultiply, FusesWithItsNeighboursIntoOnePass) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {32, 32};
    addPattern(g, "src", 3);
    must(g.addNode("unpremultiply", "un"));
    must(g.connect({"src"}, "un", "in"));
    must(g.addNode("gamma", "gam"));
    must(g.setParam("gam", "premultiplied", false));
    must(g.connect({"un"}, "gam", "in"));
    must(g.addNode("premultiply", "pre"));
    must(g.connect({"gam"}, "pre", "in"));
    PlanOptions po;
    po.outputs = {PortRef::parse("pre")};
    po.fuse = true;  // as the evaluator plans by default
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.error().message;
    const auto units = test::fusedUnitIds(g, *plan);
    ASSERT_EQ(units.size(), 1u);
    EXPECT_EQ(units[0], (std::vector<std::string>{"un", "gam", "pre"}));
    test::checkAgainstReference(g, "pre", "gamma");
}

// ---------------------------------------------------------------------------------------------
// clamp

GPU_TEST(ChannelClamp, ClampsTheChosenChannelsAndKeepsNaN) {
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
    ImageF img(4, 1);
    const std::array<std::array<float, 4>, 4> px = {
        {{-1.0f, 0.5f, 2.0f, 1.5f}, {nan, 0.1f, inf, -inf}, {0.25f, 0.75f, 0.2f, 0.8f}, {0.0f, 1.0f, -0.0f, 0.5f}}};
    for (int x = 0; x < 4; ++x) std::copy(px[x].begin(), px[x].end(), img.at(x, 0));
    Graph g(test::testNodesWithPixels());
    addPixels(g, "src", img);
    must(g.addNode("clamp", "n"));
    must(g.connect({"src"}, "n", "in"));
    must(g.setParam("n", "min", 0.2));
    must(g.setParam("n", "max", 0.8));
    for (const char* channels : {"rgba", "rgb", "alpha"})
        for (bool lo : {true, false}) {
            SCOPED_TRACE(std::string(channels) + (lo ? " min and max" : " max only"));
            must(g.setParam("n", "channels", std::string(channels)));
            must(g.setParam("n", "clamp_min", lo));
            const Rendered r = render(g, "n");
            for (int x = 0; x < 4; ++x)
                for (int k = 0; k < 4; ++k) {
                    const float v = px[x][k];
                    const bool chosen = std::string(channels) == "rgba" || (k < 3) == (std::string(channels) == "rgb");
                    float want = v;
                    if (chosen && lo && v < 0.2f) want = 0.2f;
                    if (chosen && v > 0.8f) want = 0.8f;
                    const float got = r.image.at(x, 0)[k];
                    if (std::isnan(want)) EXPECT_TRUE(std::isnan(got)) << x << " " << k;
                    else EXPECT_EQ(got, want) << x << " " << k;
                }
        }
}

GPU_TEST(ChannelClamp, MaxBelowMinNamesTheParamAndNoBoundIsAFold) {
    Graph g(test::testNodesWithPixels());
    addPattern(g, "src", 1);
    must(g.addNode("clamp", "n"));
    must(g.connect({"src"}, "n", "in"));
    must(g.setParam("n", "min", 0.6));
    must(g.setParam("n", "max", 0.4));
    const std::string e = planError(g, "n");
    EXPECT_NE(e.find("/nodes/n/params/max"), std::string::npos) << e;
    must(g.setParam("n", "clamp_min", false));  // one side only: any max will do
    EXPECT_EQ(planError(g, "n"), "");
    must(g.setParam("n", "clamp_max", false));
    const Rendered r = render(g, "n", test::unfused());
    EXPECT_EQ(r.executions.count("n"), 0u) << "clamping nothing is the input itself";
}

// ---------------------------------------------------------------------------------------------
// mix

GPU_TEST(ChannelMix, DissolvesUnderTheMaskAndIsExactAtItsEnds) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {64, 48};
    addPattern(g, "a", 1);
    addPattern(g, "b", 2);
    addPattern(g, "m", 3);
    must(g.addNode("mix", "n"));
    must(g.connect({"a"}, "n", "a"));
    must(g.connect({"b"}, "n", "b"));
    must(g.connect({"m"}, "n", "mask"));
    for (double k : {0.0, 0.3, 1.0}) {
        SCOPED_TRACE(k);
        must(g.setParam("n", "mix", k));
        test::checkAgainstReference(g, "n", "mix");
    }
    // Without the mask: mix 0 is a and mix 1 is b, bit for bit, and the other is not evaluated.
    Graph h(test::testNodesWithPixels());
    h.settings().size = {64, 48};
    addPattern(h, "a", 1);
    addPattern(h, "b", 2);
    must(h.addNode("mix", "n"));
    must(h.connect({"a"}, "n", "a"));
    must(h.connect({"b"}, "n", "b"));
    const ImageF a = render(h, "a").image, b = render(h, "b").image;
    must(h.setParam("n", "mix", 0.0));
    Rendered r = render(h, "n", test::unfused());
    EXPECT_EQ(r.image.pixels, a.pixels);
    EXPECT_EQ(r.executions.count("b"), 0u);
    EXPECT_EQ(r.executions.count("n"), 0u);
    must(h.setParam("n", "mix", 1.0));
    r = render(h, "n", test::unfused());
    EXPECT_EQ(r.image.pixels, b.pixels);
    EXPECT_EQ(r.executions.count("a"), 0u);
}

GPU_TEST(ChannelMix, ANaNInTheInputAMaskHidesDoesNotShow) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    Graph g(test::testNodesWithPixels());
    addPixels(g, "a", flat({4, 4}, {0.2f, 0.3f, 0.4f, 1.0f}));
    addPixels(g, "b", flat({4, 4}, {nan, nan, nan, nan}));
    ImageF mask = flat({4, 4}, {0, 0, 0, 0});  // alpha 0 everywhere: k = 0
    addPixels(g, "m", mask);
    must(g.addNode("mix", "n"));
    must(g.connect({"a"}, "n", "a"));
    must(g.connect({"b"}, "n", "b"));
    must(g.connect({"m"}, "n", "mask"));
    must(g.setParam("n", "mix", 0.7));
    const Rendered r = render(g, "n");
    const std::array<float, 4> a{0.2f, 0.3f, 0.4f, 1.0f};
    for (int i = 0; i < 16; ++i)
        for (int k = 0; k < 4; ++k) EXPECT_EQ(r.image.pixels[std::size_t(4 * i + k)], a[std::size_t(k)]);
}

// ---------------------------------------------------------------------------------------------
// switch

GPU_TEST(ChannelSwitch, PassesTheChosenInputAndEvaluatesNoOther) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {16, 16};
    for (int k = 0; k < 3; ++k) {
        addPattern(g, "p" + std::to_string(k), k + 1);
        must(g.addNode("blur", "b" + std::to_string(k)));  // something that costs a pass
        must(g.setParam("b" + std::to_string(k), "sigma", 2.0));
        must(g.connect({"p" + std::to_string(k)}, "b" + std::to_string(k), "in"));
    }
    must(g.addNode("switch", "sw"));
    for (int k = 0; k < 3; ++k) must(g.connect({"b" + std::to_string(k)}, "sw", "in" + std::to_string(k)));
    must(g.setParam("sw", "which", std::int64_t(1)));
    const Rendered r = render(g, "sw", test::unfused());
    const ImageF chosen = render(g, "b1").image;
    EXPECT_EQ(r.image.pixels, chosen.pixels);
    EXPECT_EQ(r.executions.count("sw"), 0u) << "a fold: no pass";
    EXPECT_EQ(r.executions.at("b1"), 1);
    for (const char* other : {"p0", "b0", "p2", "b2"}) EXPECT_EQ(r.executions.count(other), 0u) << other;
    // The switch's content is its input's value: its hash is that value's hash.
    auto hashes = computeNodeHashes(g);
    ASSERT_TRUE(hashes.ok());
    EXPECT_EQ((*hashes)[std::size_t(nodeIndex(g, "sw"))], valueHash((*hashes)[std::size_t(nodeIndex(g, "b1"))], 0));
    test::checkAgainstReference(g, "sw", "blur");  // the chosen blur's own error, nothing added
}

GPU_TEST(ChannelSwitch, AnAnimatedChoiceRunsEachBranchOnceOverTheFrames) {
    Graph g(test::testNodesWithPixels());
    g.settings().size = {16, 16};
    for (int k = 0; k < 2; ++k) {
        addPattern(g, "p" + std::to_string(k), k + 1);
        must(g.addNode("blur", "b" + std::to_string(k)));
        must(g.setParam("b" + std::to_string(k), "sigma", 2.0));
        must(g.connect({"p" + std::to_string(k)}, "b" + std::to_string(k), "in"));
    }
    must(g.addNode("switch", "sw"));
    must(g.connect({"b0"}, "sw", "in0"));
    must(g.connect({"b1"}, "sw", "in1"));
    ParamAnimation a;  // frames 1–5: in0; 6–10: in1
    a.interp = Interpolation::Step;
    a.keys = {{1.0, std::int64_t(0)}, {6.0, std::int64_t(1)}};
    must(g.setAnimation("sw", "which", a));
    Evaluator ev(test::testBackend(), test::unfused(64 << 20));
    for (int f = 1; f <= 10; ++f) {
        g.settings().frame = f;
        must(ev.evaluate(g, {PortRef::parse("sw")}));
    }
    EXPECT_EQ(ev.executionCounts().at("b0"), 1);
    EXPECT_EQ(ev.executionCounts().at("b1"), 1);
    EXPECT_EQ(ev.executionCounts().count("sw"), 0u);
}

GPU_TEST(ChannelSwitch, ChoosingAnUnconnectedInputNamesTheParam) {
    Graph g(test::testNodesWithPixels());
    addPattern(g, "p", 1);
    must(g.addNode("switch", "sw"));
    must(g.connect({"p"}, "sw", "in0"));
    must(g.setParam("sw", "which", std::int64_t(3)));
    const std::string e = planError(g, "sw");
    EXPECT_NE(e.find("/nodes/sw/params/which"), std::string::npos) << e;
    EXPECT_NE(e.find("'in3', which is not connected"), std::string::npos) << e;
}
