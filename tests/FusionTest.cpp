// Pixel-op fusion (graph/Fusion.h): which steps form units, that a unit is one pass whose program
// compiles once, that the plan's peak stays the measured peak, and that fused results equal the
// unfused evaluation up to the working format's rounding of the links.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Fusion.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.error().message; }

// The plan an evaluator with default options (fused, in place, no cache) makes.
Plan fusedPlan(const Graph& g) {
    PlanOptions po;
    po.fuse = true;
    po.inPlace = inPlaceRule(EvaluatorOptions{});
    auto p = Plan::build(g, po);
    EXPECT_TRUE(p.ok()) << p.geterror();
    return p.ok() ? std::move(*p) : Plan{};
}

// pattern p → gamma → blend(multiply, fg = pattern q, mask = pattern m) → srgb → over(fg = constant,
// opacity) → porter_duff(xor, bg = pattern q) → blend_equation(subtract) → degamma: eight
// pixel-wise nodes after the pattern, with masks, opacity, straight flags, shared side inputs.
Graph mixedChain(int size = 64) {
    Graph g(test::testNodes());
    g.settings().size = {size, size};
    auto pattern = [&](const std::string& id, int seed) {
        EXPECT_TRUE(g.addNode("pattern", id).ok());
        EXPECT_TRUE(g.setParam(id, "seed", std::int64_t(seed)).ok());
    };
    pattern("p", 1);
    pattern("q", 2);
    pattern("m", 3);
    auto node = [&](const std::string& type, const std::string& id) { EXPECT_TRUE(g.addNode(type, id).ok()); };
    auto link = [&](const std::string& from, const std::string& to, const std::string& port) {
        EXPECT_TRUE(g.connect({from}, to, port).ok());
    };
    node("gamma", "n1");
    EXPECT_TRUE(g.setParam("n1", "gamma", std::vector<double>{2.2, 1.8, 0.45}).ok());
    link("p", "n1", "in");
    node("blend", "n2");
    EXPECT_TRUE(g.setParam("n2", "mode", std::string("multiply")).ok());
    EXPECT_TRUE(g.setParam("n2", "opacity", 0.8).ok());
    link("q", "n2", "fg");
    link("n1", "n2", "bg");
    link("m", "n2", "mask");
    node("srgb", "n3");
    EXPECT_TRUE(g.setParam("n3", "direction", std::string("to-srgb")).ok());
    link("n2", "n3", "in");
    node("constant", "n4");
    EXPECT_TRUE(g.setParam("n4", "color", std::vector<double>{0.9, 0.4, 0.1, 0.5}).ok());
    node("over", "n5");
    EXPECT_TRUE(g.setParam("n5", "opacity", 0.7).ok());
    EXPECT_TRUE(g.setParam("n5", "bg_straight", true).ok());
    link("n4", "n5", "fg");
    link("n3", "n5", "bg");
    node("porter_duff", "n6");
    EXPECT_TRUE(g.setParam("n6", "operator", std::string("xor")).ok());
    link("n5", "n6", "fg");
    link("q", "n6", "bg");
    link("m", "n6", "mask");
    node("blend_equation", "n7");
    EXPECT_TRUE(g.setParam("n7", "equation", std::string("subtract")).ok());
    EXPECT_TRUE(g.setParam("n7", "dst_factor", std::string("constant_color")).ok());
    EXPECT_TRUE(g.setParam("n7", "constant", std::vector<double>{0.2, 0.3, 0.4, 0.5}).ok());
    link("n6", "n7", "fg");
    link("q", "n7", "bg");
    node("degamma", "n8");
    link("n7", "n8", "in");
    g.addOutput({"n8"});
    return g;
}

// constant → 7 colour / blend nodes, each reading the previous value and constants only.
Graph eightChain(Size size) {
    Graph g(test::testNodes());
    g.settings().size = size;
    EXPECT_TRUE(g.addNode("constant", "c").ok());
    EXPECT_TRUE(g.setParam("c", "color", std::vector<double>{0.6, 0.3, 0.2, 0.9}).ok());
    const char* types[] = {"gamma", "blend", "srgb", "over", "degamma", "porter_duff", "gamma"};
    std::string prev = "c";
    for (int i = 0; i < 7; ++i) {
        std::string id = "s" + std::to_string(i);
        EXPECT_TRUE(g.addNode(types[i], id).ok());
        const NodeType* t = g.nodes().back().type;
        if (t->findInput("in") >= 0) EXPECT_TRUE(g.connect({prev}, id, "in").ok());
        else {
            EXPECT_TRUE(g.connect({prev}, id, "bg").ok());
            EXPECT_TRUE(g.connect({prev}, id, "fg").ok());
        }
        prev = id;
    }
    g.addOutput({prev});
    return g;
}

// Fused (one pass per unit) and unfused evaluation of the same graph.
struct Both {
    ImageF fused, unfused;
    std::uint64_t fusedPasses = 0, unfusedPasses = 0;
};
Both renderBoth(const Graph& g, const std::string& out) {
    Both b;
    {
        EvaluatorOptions o;
        o.fuse = true;
        Evaluator ev(test::testBackend(), o);
        EXPECT_TRUE(ev.evaluate(g).ok());
        b.fused = *ev.read({out});
        b.fusedPasses = ev.lastStats().passes;
    }
    {
        Evaluator ev(test::testBackend(), test::unfused());
        EXPECT_TRUE(ev.evaluate(g).ok());
        b.unfused = *ev.read({out});
        b.unfusedPasses = ev.lastStats().passes;
    }
    return b;
}

// max |a − b| / max(1, |b|) and the count of values that differ at all.
std::pair<double, std::size_t> diff(const ImageF& a, const ImageF& b) {
    double m = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
        double d = std::abs(double(a.pixels[i]) - double(b.pixels[i])) / std::max(1.0, std::abs(double(b.pixels[i])));
        if (!(d <= m)) m = d;  // NaN propagates
        if (a.pixels[i] != b.pixels[i]) ++n;
    }
    return {m, n};
}

// ---- grouping (no GPU) ----

TEST(Fusion, MixedChainIsOneUnitWithItsSideInputsSampled) {
    Graph g = mixedChain();
    Plan p = fusedPlan(g);
    ASSERT_EQ(p.fused.size(), 1u);
    EXPECT_EQ(test::fusedUnitIds(g, p)[0], (std::vector<std::string>{"n1", "n2", "n3", "n4", "n5", "n6", "n7", "n8"}));
    std::set<std::string> sampled;
    for (auto k : p.fused[0].inputs) sampled.insert(g.nodes()[k.node].id);
    EXPECT_EQ(sampled, (std::set<std::string>{"p", "q", "m"})) << "patterns are not pixel-wise: sampled once each";
    EXPECT_EQ(p.fused[0].internal.size(), 7u);
    EXPECT_EQ(g.nodes()[p.fused[0].output.node].id, "n8");
}

TEST(Fusion, EightChainRunsAsOnePassAndCountsEveryMember) {
    Graph g = eightChain({16, 16});
    test::NullBackend backend;
    EvaluatorOptions o;
    o.fuse = true;
    Evaluator ev(backend, o);
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 1u);
    EXPECT_EQ(ev.lastStats().executedNodes.size(), 8u);
    for (const auto& n : g.nodes()) EXPECT_EQ(ev.executionCounts().at(n.id), 1) << n.id;
    ASSERT_EQ(backend.labels.size(), 1u);
    EXPECT_EQ(backend.labels[0], "s6/fused[c+s0+s1+s2+s3+s4+s5+s6]");

    Evaluator byDefault(backend);
    must(byDefault.evaluate(g));
    EXPECT_EQ(byDefault.lastStats().passes, 1u) << "the evaluator fuses by default";

    Evaluator plain(backend, test::unfused());
    must(plain.evaluate(g));
    EXPECT_EQ(plain.lastStats().passes, 8u) << "fuse = false runs a pass per node";
}

TEST(Fusion, UnitsStopAtFilters) {
    Graph g(test::testNodes());
    g.settings().size = {32, 32};
    must(g.addNode("pattern", "p"));
    must(g.addNode("gamma", "a"));
    must(g.connect({"p"}, "a", "in"));
    must(g.addNode("srgb", "b"));
    must(g.connect({"a"}, "b", "in"));
    must(g.addNode("blur", "f"));
    must(g.connect({"b"}, "f", "in"));
    must(g.addNode("degamma", "c"));
    must(g.connect({"f"}, "c", "in"));
    must(g.addNode("gamma", "d"));
    must(g.connect({"c"}, "d", "in"));
    g.addOutput({"d"});
    Plan p = fusedPlan(g);
    EXPECT_EQ(test::fusedUnitIds(g, p), (std::vector<std::vector<std::string>>{{"a", "b"}, {"c", "d"}}));
}

TEST(Fusion, UnitsStopAtValuesReadTwiceAndAtRequestedOutputs) {
    Graph g(test::testNodes());
    g.settings().size = {32, 32};
    must(g.addNode("pattern", "p"));
    must(g.addNode("gamma", "a"));
    must(g.connect({"p"}, "a", "in"));
    must(g.addNode("srgb", "shared"));  // read by two nodes: materialised
    must(g.connect({"a"}, "shared", "in"));
    must(g.addNode("degamma", "x"));
    must(g.connect({"shared"}, "x", "in"));
    must(g.addNode("gamma", "y"));
    must(g.connect({"shared"}, "y", "in"));
    must(g.addNode("over", "o"));
    must(g.connect({"x"}, "o", "fg"));
    must(g.connect({"y"}, "o", "bg"));
    must(g.addNode("srgb", "tail"));
    must(g.connect({"o"}, "tail", "in"));
    g.addOutput({"tail"});
    g.addOutput({"o"});  // requested as well: materialised, so `tail` starts a new unit
    Plan p = fusedPlan(g);
    auto units = test::fusedUnitIds(g, p);
    EXPECT_EQ(units.size(), 2u);
    EXPECT_TRUE(std::count(units.begin(), units.end(), std::vector<std::string>{"a", "shared"}));
    bool found = false;
    for (const auto& u : units)
        if (std::set<std::string>(u.begin(), u.end()) == std::set<std::string>{"x", "y", "o"}) found = true;
    EXPECT_TRUE(found) << "x and y (each read once) fuse into o";
    for (const auto& u : units) EXPECT_EQ(std::count(u.begin(), u.end(), "tail"), 0);
    for (const auto& u : p.fused) {
        const ValueInfo* shared = p.value({g.indexOf("shared"), 0});
        ASSERT_NE(shared, nullptr);
        EXPECT_FALSE(shared->fused);
        EXPECT_FALSE(p.value(u.output)->fused);
    }
}

GPU_TEST(Fusion, UnitsStopAtSizeChanges) {
    Graph g(test::testNodes());
    g.settings().size = {32, 32};
    must(g.addNode("pattern", "p"));
    must(g.addNode("constant", "small"));  // 8×8 fg placed at the top-left of a 32×32 bg
    must(g.setParam("small", "width", std::int64_t(8)));
    must(g.setParam("small", "height", std::int64_t(8)));
    must(g.setParam("small", "color", std::vector<double>{1, 0, 0, 1}));
    must(g.addNode("gamma", "sg"));
    must(g.connect({"small"}, "sg", "in"));
    must(g.addNode("over", "o"));
    must(g.connect({"sg"}, "o", "fg"));
    must(g.connect({"p"}, "o", "bg"));
    must(g.addNode("srgb", "t"));
    must(g.connect({"o"}, "t", "in"));
    g.addOutput({"t"});
    Plan p = fusedPlan(g);
    EXPECT_EQ(test::fusedUnitIds(g, p), (std::vector<std::vector<std::string>>{{"small", "sg"}, {"o", "t"}}));
    // And the result is the unfused one: the 8×8 value is sampled with the placement rule.
    Both b = renderBoth(g, "t");
    EXPECT_EQ(b.fusedPasses, 2u);
    EXPECT_EQ(b.unfusedPasses, 4u);
    EXPECT_EQ(diff(b.fused, b.unfused).first, 0.0);
}

TEST(Fusion, CacheHitsAreSampledNotFused) {
    Graph g = eightChain({16, 16});
    test::NullBackend backend;
    EvaluatorOptions o;
    o.fuse = true;
    o.cacheBytes = 1 << 20;
    Evaluator ev(backend, o);
    // Render s2 first: its value is cached; then the whole chain fuses only what follows it.
    must(ev.evaluate(g, {{"s2"}}));
    EXPECT_EQ(ev.lastStats().passes, 1u);
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().cacheHits, 1);
    EXPECT_EQ(ev.lastStats().passes, 1u);
    auto units = test::fusedUnitIds(g, *ev.lastPlan());
    EXPECT_EQ(units, (std::vector<std::vector<std::string>>{{"s3", "s4", "s5", "s6"}}));
}

TEST(Fusion, PlanPeakIsTheMeasuredPeak) {
    for (const Graph& g : {mixedChain(16), eightChain({16, 16})}) {
        Plan p = fusedPlan(g);
        test::NullBackend backend;
        EvaluatorOptions o;
        o.fuse = true;
        Evaluator ev(backend, o);
        must(ev.evaluate(g));
        EXPECT_EQ(ev.lastStats().peakLiveTextures, p.peakLiveTextures);
        EXPECT_EQ(ev.lastStats().peakLiveBytes, p.peakLiveBytes);
        Plan unfused = *Plan::build(g);
        EXPECT_LE(p.peakLiveBytes, unfused.peakLiveBytes) << "fusion never needs more memory";
        EXPECT_LE(p.peakLiveTextures, unfused.peakLiveTextures);
    }
    // Side inputs made between the members stay alive until the unit runs.
    Graph g = mixedChain(16);
    Plan p = fusedPlan(g);
    int last = p.fused[0].steps.back();
    for (auto k : p.fused[0].inputs) {
        int releasedAt = -1;
        for (std::size_t s = 0; s < p.steps.size(); ++s)
            for (auto r : p.steps[s].releaseAfter)
                if (r == k) releasedAt = int(s);
        EXPECT_GE(releasedAt, last) << g.nodes()[k.node].id;
    }
}

// Side inputs made between the members stay alive until the unit runs: where that would need more
// textures at once than the unfused plan, the unit stops short (graphs/hello-over.json: three
// placed constants over a paper).
TEST(Fusion, UnitsStopWhereSideInputsWouldRaiseThePeak) {
    Graph g(test::testNodes());
    g.settings().size = {32, 32};
    must(g.addNode("constant", "paper"));
    std::string prev = "paper";
    for (int i = 0; i < 3; ++i) {
        std::string f = "f" + std::to_string(i), o = "o" + std::to_string(i);
        must(g.addNode("constant", f));
        must(g.setParam(f, "width", std::int64_t(16 - 4 * i)));  // smaller than the paper: sampled
        must(g.setParam(f, "height", std::int64_t(16)));
        must(g.addNode("over", o));
        must(g.connect({f}, o, "fg"));
        must(g.connect({prev}, o, "bg"));
        prev = o;
    }
    g.addOutput({prev});
    Plan unfused = *Plan::build(g);
    Plan p = fusedPlan(g);
    EXPECT_EQ(unfused.peakLiveTextures, 3);
    EXPECT_EQ(p.peakLiveTextures, 3);
    EXPECT_LE(p.peakLiveBytes, unfused.peakLiveBytes);
    EXPECT_EQ(test::fusedUnitIds(g, p), (std::vector<std::vector<std::string>>{{"paper", "o0", "o1"}}));
}

TEST(Fusion, HashesDoNotChange) {
    Graph g = mixedChain(16);
    Plan fused = fusedPlan(g);
    Plan plain = *Plan::build(g);
    EXPECT_EQ(fused.nodeHashes, plain.nodeHashes);
}

TEST(Fusion, GeneratedSourcePrefixesEveryMember) {
    PixelFunction f{"uniform float u_$k;\nvec4 $apply(vec4 a) { return a * u_$k; }\n", {}, {}};
    fusion::Member a{&f, "scale", {gpu::Uniform::scalar("u_$k", 2.0)}, {{fusion::Operand::Kind::Sampled, 0, {}}}};
    fusion::Member b{&f, "scale", {gpu::Uniform::scalar("u_$k", 3.0)}, {{fusion::Operand::Kind::Member, 0, {}}}};
    auto gen = fusion::generate({a, b}, 1);
    EXPECT_EQ(gen.source.find('$'), std::string::npos);
    EXPECT_NE(gen.source.find("uniform float u_m0_k;"), std::string::npos);
    EXPECT_NE(gen.source.find("uniform float u_m1_k;"), std::string::npos);
    EXPECT_NE(gen.source.find("vec4 v1 = m1_apply(v0);"), std::string::npos);
    ASSERT_EQ(gen.uniforms.size(), 2u);
    EXPECT_EQ(gen.uniforms[0].name, "u_m0_k");
    EXPECT_EQ(gen.uniforms[1].name, "u_m1_k");
    EXPECT_EQ(gen.samplers, (std::vector<std::string>{"fx_in0"}));
}

// ---- on the GPU ----

GPU_TEST(Fusion, FusedEqualsUnfusedInFloat) {
    Graph g = mixedChain(64);
    Both b = renderBoth(g, "n8");
    EXPECT_EQ(b.fusedPasses, 1u);
    EXPECT_EQ(b.unfusedPasses, 8u);  // the patterns upload, the 8 nodes run a pass each
    auto [rel, differing] = diff(b.fused, b.unfused);
    std::printf("fp32 mixed chain: fused vs unfused max rel %.3g, %zu of %zu values differ\n", rel, differing,
                b.fused.pixels.size());
    // The links are fp32 in both; only the compiler's freedom across inlined calls may differ.
    EXPECT_LE(rel, 4e-7);

    Graph e = eightChain({64, 64});
    Both c = renderBoth(e, "s6");
    EXPECT_EQ(c.fusedPasses, 1u);
    EXPECT_EQ(c.unfusedPasses, 8u);
    auto [rel2, differing2] = diff(c.fused, c.unfused);
    std::printf("fp32 eight chain: fused vs unfused max rel %.3g, %zu values differ\n", rel2, differing2);
    EXPECT_LE(rel2, 4e-7);
}

// The mixed chain made well conditioned for half: the plate is opaque (p over an opaque constant)
// and n6/n7 keep alpha at 1, so no link is un-premultiplied by a tiny alpha. (On the raw chain,
// porter_duff xor makes alphas near 0 that half flushes to 0 and fp32 keeps, so later
// un-premultiplying turns the difference into anything: fused and unfused there differ by the
// chain's conditioning, not by fusion.)
Graph conditionedChain(int size) {
    Graph g = mixedChain(size);
    EXPECT_TRUE(g.addNode("constant", "plate").ok());
    EXPECT_TRUE(g.setParam("plate", "color", std::vector<double>{0.3, 0.5, 0.7, 1.0}).ok());
    EXPECT_TRUE(g.addNode("over", "po").ok());
    EXPECT_TRUE(g.connect({"p"}, "po", "fg").ok());
    EXPECT_TRUE(g.connect({"plate"}, "po", "bg").ok());
    EXPECT_TRUE(g.disconnect("n1", "in").ok());
    EXPECT_TRUE(g.connect({"po"}, "n1", "in").ok());
    EXPECT_TRUE(g.setParam("n6", "operator", std::string("src_over")).ok());
    EXPECT_TRUE(g.setParam("n7", "equation", std::string("add")).ok());
    return g;
}

GPU_TEST(Fusion, FusedEqualsUnfusedInHalfWithinTheLinksRounding) {
    Graph g = conditionedChain(64);
    {
        Both f = renderBoth(g, "n8");
        EXPECT_EQ(f.fusedPasses, 1u);
        EXPECT_EQ(diff(f.fused, f.unfused).first, 0.0) << "fp32: identical";
    }
    g.settings().format = gpu::Format::RGBA16F;
    Both b = renderBoth(g, "n8");
    auto ref = evaluateReference(g);
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    auto [rel, differing] = diff(b.fused, b.unfused);
    double fusedErr = test::compare(b.fused, (*ref)[0]).maxRel;
    double unfusedErr = test::compare(b.unfused, (*ref)[0]).maxRel;
    std::printf(
        "fp16 mixed chain: fused vs unfused max rel %.3g (%zu values differ); vs fp64: fused %.3g, "
        "unfused %.3g\n",
        rel, differing, fusedErr, unfusedErr);
    // Unfused rounds each of the 7 links to half (2^-11 relative), amplified by the curves
    // (gamma, sRGB encode/decode up to ~2.4×); fused keeps them in fp32.
    EXPECT_LE(rel, 7 * 2.5 * std::ldexp(1.0, -11));
    EXPECT_LE(fusedErr, unfusedErr + std::ldexp(1.0, -11)) << "fused is no worse than unfused";
}

GPU_TEST(Fusion, GeneratedProgramCompilesOnceAcrossEvaluations) {
    auto* gl = dynamic_cast<gpu::GlBackend*>(&test::testBackend());
    ASSERT_NE(gl, nullptr);
    Graph g = eightChain({32, 32});
    EvaluatorOptions o;
    o.fuse = true;
    Evaluator ev(*gl, o);
    must(ev.evaluate(g));
    const auto compiles = gl->programs().compiles();
    auto first = *ev.read({"s6"});
    // Different float params, same structure and modes: the same source, so no new program.
    must(g.setParam("s0", "gamma", std::vector<double>{1.5, 1.5, 1.5}));
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 1u);
    EXPECT_EQ(gl->programs().compiles(), compiles) << "generated programs are cached by their source";
    EXPECT_NE(ev.read({"s6"})->pixels, first.pixels) << "the params did reach the pass";
    // A mode is written into the source as a constant: a new mode compiles once, and going back
    // to an earlier one finds its program in the cache.
    const auto second = *ev.read({"s6"});
    must(g.setParam("s1", "mode", std::string("screen")));
    must(ev.evaluate(g));
    EXPECT_EQ(gl->programs().compiles(), compiles + 1) << "a new mode is a new specialised program";
    EXPECT_NE(ev.read({"s6"})->pixels, second.pixels) << "the mode did reach the pass";
    must(g.setParam("s1", "mode", std::string("normal")));  // the default: s1's first program
    must(ev.evaluate(g));
    must(g.setParam("s1", "mode", std::string("screen")));
    must(ev.evaluate(g));
    EXPECT_EQ(gl->programs().compiles(), compiles + 1) << "each mode's program compiles once";
    // And it is the unfused result.
    Both b = renderBoth(g, "s6");
    EXPECT_LE(diff(b.fused, b.unfused).first, 4e-7);
}

// Glaze (the watercolor layer maths) is pixel-wise: it fuses with the colour and blend nodes after
// it, in every result mode, with absent layers and with or without a paper input, and the fused
// pass gives the unfused result, which is the fp64 reference's within glaze's tolerance.
GPU_TEST(Fusion, GlazeFusesWithTheColourAndBlendNodesAfterIt) {
    struct Config {
        const char* result;
        bool paperInput;
    };
    for (Config cfg : {Config{"over_paper", true}, Config{"over_paper", false}, Config{"stack_reflectance", false},
                       Config{"stack_transmittance", true}}) {
        SCOPED_TRACE(std::string(cfg.result) + (cfg.paperInput ? " with a paper input" : " on paper_color"));
        Graph g(test::testNodes());
        g.settings().size = {48, 40};
        for (auto [id, seed] : {std::pair{"t0", 4}, std::pair{"t2", 5}, std::pair{"paper", 6}}) {
            must(g.addNode("pattern", id));
            must(g.setParam(id, "seed", std::int64_t(seed)));
        }
        must(g.addNode("glaze", "gl"));
        must(g.connect({"t0"}, "gl", "thickness0"));  // layers 1 and 3 are absent
        must(g.connect({"t2"}, "gl", "thickness2"));
        if (cfg.paperInput) must(g.connect({"paper"}, "gl", "paper"));
        must(g.setParam("gl", "scale0", 3.0));
        must(g.setParam("gl", "thickness_channel", std::string("g")));
        must(g.setParam("gl", "result", std::string(cfg.result)));
        must(g.addNode("srgb", "enc"));
        must(g.setParam("enc", "direction", std::string("to-srgb")));
        must(g.connect({"gl"}, "enc", "in"));
        must(g.addNode("constant", "tint"));
        must(g.setParam("tint", "color", std::vector<double>{0.2, 0.1, 0.05, 0.3}));
        must(g.addNode("over", "o"));
        must(g.connect({"tint"}, "o", "fg"));
        must(g.connect({"enc"}, "o", "bg"));
        g.addOutput({"o"});

        Plan p = fusedPlan(g);
        ASSERT_EQ(p.fused.size(), 1u);
        EXPECT_EQ(test::fusedUnitIds(g, p)[0], (std::vector<std::string>{"gl", "enc", "tint", "o"}));
        Both b = renderBoth(g, "o");
        EXPECT_EQ(b.fusedPasses, 1u);
        EXPECT_EQ(b.unfusedPasses, 4u);
        auto [rel, differing] = diff(b.fused, b.unfused);
        EXPECT_LE(rel, 4e-7) << differing << " values differ";
        auto ref = evaluateReference(g);
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        // glaze's own bound, carried through the sRGB curve's slope (≤ 12.92) and the over.
        EXPECT_LE(test::compare(b.fused, (*ref)[0]).maxAbs, 12.92 * 2e-6 + 1e-6);
    }
}

// With a region of interest the unit's pass is scissored to its output's region, and inside it the
// result is the unfused one.
GPU_TEST(Fusion, RegionOfInterestIsRespected) {
    Graph g = mixedChain(64);
    const Rect roi{10, 20, 30, 17};
    EvaluatorOptions o;
    o.fuse = true;
    Evaluator fused(test::testBackend(), o), plain(test::testBackend());
    fused.setRegionOfInterest(roi);
    plain.setRegionOfInterest(roi);
    must(fused.evaluate(g));
    must(plain.evaluate(g));
    ASSERT_EQ(fused.lastPlan()->fused.size(), 1u);
    EXPECT_EQ(fused.lastStats().passes, 1u);
    ImageF a = *fused.read({"n8"}), b = *plain.read({"n8"});
    std::size_t differ = 0;
    for (int y = roi.y; y < roi.y1(); ++y)
        for (int x = roi.x; x < roi.x1(); ++x)
            for (int k = 0; k < 4; ++k)
                if (a.at(x, y)[k] != b.at(x, y)[k]) ++differ;
    EXPECT_EQ(differ, 0u);
}

GPU_TEST(Fusion, PlanPeakIsTheMeasuredPeakOnTheGpu) {
    Graph g = mixedChain(32);
    Plan p = fusedPlan(g);
    auto& backend = test::testBackend();
    EvaluatorOptions o;
    o.fuse = true;
    Evaluator ev(backend, o);
    int before = backend.stats().liveTextures;
    std::size_t beforeBytes = backend.stats().liveBytes;
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().peakLiveTextures - before, p.peakLiveTextures);
    EXPECT_EQ(ev.lastStats().peakLiveBytes - beforeBytes, p.peakLiveBytes);
}

}  // namespace
}  // namespace gouache

// ---- in place (PlanOptions::inPlace) ----

namespace gouache {
namespace {

Plan planWith(const Graph& g, const EvaluatorOptions& o) {
    PlanOptions po;
    po.fuse = o.fuse;
    po.inPlace = inPlaceRule(o);
    auto p = Plan::build(g, po);
    EXPECT_TRUE(p.ok()) << p.geterror();
    return p.ok() ? std::move(*p) : Plan{};
}

// node id → the id whose texture it writes into ("" where it allocates its own).
std::map<std::string, std::string> inPlaceOf(const Graph& g, const Plan& p) {
    std::map<std::string, std::string> m;
    for (const auto& st : p.steps) m[g.nodes()[st.node].id] = st.inPlaceOf ? g.nodes()[st.inPlaceOf->node].id : "";
    return m;
}

}  // namespace

// Unfused, every pixel-wise step writes into the first sampled input (in port order) that dies
// there; values still read later, requested outputs and cached values are never overwritten.
TEST(InPlace, PixelStepsWriteIntoAnInputThatDiesThere) {
    Graph g = mixedChain(16);
    EvaluatorOptions o;
    o.fuse = false;
    Plan p = planWith(g, o);
    auto m = inPlaceOf(g, p);
    EXPECT_EQ(m["p"], "");  // a source: nothing to write into
    EXPECT_EQ(m["n1"], "p");
    EXPECT_EQ(m["n2"], "n1");  // fg = q is read again by n6 and n7
    EXPECT_EQ(m["n3"], "n2");
    EXPECT_EQ(m["n5"], "n4");  // fg before bg
    EXPECT_EQ(m["n6"], "n5");
    EXPECT_EQ(m["n7"], "n6");
    EXPECT_EQ(m["n8"], "n7");
    EvaluatorOptions off = o;
    off.inPlace = false;
    Plan plain = planWith(g, off);
    for (const auto& st : plain.steps) EXPECT_FALSE(st.inPlaceOf.has_value());
    EXPECT_LT(p.peakLiveBytes, plain.peakLiveBytes);
    // The plan's peak is what the evaluator measures.
    test::NullBackend backend;
    Evaluator ev(backend, o);
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().peakLiveTextures, p.peakLiveTextures);
    EXPECT_EQ(ev.lastStats().peakLiveBytes, p.peakLiveBytes);

    // A requested intermediate is kept: n5 then writes into n4 still, and nothing into n3.
    Graph r = mixedChain(16);
    r.addOutput({"n3"});
    auto mr = inPlaceOf(r, planWith(r, o));
    EXPECT_EQ(mr["n5"], "n4");
    for (const auto& [id, into] : mr) EXPECT_NE(into, "n3") << id;

    // With a result cache, released values are kept: nothing is overwritten.
    EvaluatorOptions cached = o;
    cached.cacheBytes = 64 << 20;
    for (const auto& [id, into] : inPlaceOf(g, planWith(g, cached))) EXPECT_EQ(into, "") << id;
    // A range's cache keeps only what does not change with the frame, so time-dependent values
    // may still be overwritten: here nothing is time-dependent.
    cached.cacheTimeDependent = false;
    for (const auto& [id, into] : inPlaceOf(g, planWith(g, cached))) EXPECT_EQ(into, "") << id;

    // A fused unit writes into one of the values it samples.
    EvaluatorOptions fused;
    Plan f = planWith(g, fused);
    ASSERT_EQ(f.fused.size(), 1u);
    const auto& last = f.steps[std::size_t(f.fused[0].steps.back())];
    ASSERT_TRUE(last.inPlaceOf.has_value());
    EXPECT_NE(std::find(f.fused[0].inputs.begin(), f.fused[0].inputs.end(), *last.inPlaceOf), f.fused[0].inputs.end());
}

// In place gives the same pixels, bit for bit, fused and unfused, with requested intermediates.
GPU_TEST(InPlace, ResultsAreBitIdenticalOnTheGpu) {
    for (bool fuse : {false, true}) {
        Graph g = mixedChain(64);
        g.addOutput({"n3"});
        std::map<std::string, ImageF> out[2];
        for (int inPlace = 0; inPlace < 2; ++inPlace) {
            EvaluatorOptions o;
            o.fuse = fuse;
            o.inPlace = inPlace == 1;
            Evaluator ev(test::testBackend(), o);
            must(ev.evaluate(g));
            for (const char* id : {"n3", "n8"}) out[inPlace][id] = *ev.read({id});
        }
        for (const char* id : {"n3", "n8"}) {
            auto [rel, differing] = diff(out[1][id], out[0][id]);
            EXPECT_EQ(differing, 0u) << id << (fuse ? " fused" : " unfused") << ", max rel " << rel;
        }
    }
}

}  // namespace gouache
