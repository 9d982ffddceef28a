// Constant folding (PlanOptions::foldConstants): pixel-wise nodes whose inputs are all constants
// are evaluated at plan time by their fp64 reference on one pixel. Checked by what the plan
// schedules (no step, `folded to constant`), by pass and texture counts, and on the GPU against
// the same graph unfolded and against the fp64 reference, which never folds.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.error().message; }

Plan foldedPlan(const Graph& g, bool fold = true, bool fuse = true) {
    PlanOptions po;
    po.fuse = fuse;
    po.foldConstants = fold;
    auto p = Plan::build(g, po);
    EXPECT_TRUE(p.ok()) << p.geterror();
    return p.ok() ? std::move(*p) : Plan{};
}

bool skippedAs(const Graph& g, const Plan& p, const std::string& id, SkipReason why) {
    for (const auto& s : p.skipped)
        if (g.nodes()[std::size_t(s.node)].id == id) return s.reason == why;
    return false;
}

// constant → gamma → blend(multiply, fg = constant2) → srgb: every node folds. Then over(fg = that,
// bg = a pattern) uses it as an operand, and a blur of it needs a texture.
Graph constantChain(Size size) {
    Graph g(test::testNodes());
    g.settings().size = size;
    auto node = [&](const std::string& type, const std::string& id) { EXPECT_TRUE(g.addNode(type, id).ok()); };
    node("constant", "c");
    EXPECT_TRUE(g.setParam("c", "color", std::vector<double>{0.6, 0.3, 0.2, 0.9}).ok());
    node("constant", "c2");
    EXPECT_TRUE(g.setParam("c2", "color", std::vector<double>{0.5, 0.7, 0.9, 0.8}).ok());
    node("gamma", "g1");
    EXPECT_TRUE(g.setParam("g1", "gamma", std::vector<double>{2.2, 1.8, 0.45}).ok());
    EXPECT_TRUE(g.connect({"c"}, "g1", "in").ok());
    node("blend", "b1");
    EXPECT_TRUE(g.setParam("b1", "mode", std::string("multiply")).ok());
    EXPECT_TRUE(g.connect({"c2"}, "b1", "fg").ok());
    EXPECT_TRUE(g.connect({"g1"}, "b1", "bg").ok());
    node("srgb", "s1");
    EXPECT_TRUE(g.connect({"b1"}, "s1", "in").ok());
    node("pattern", "p");
    node("over", "o");
    EXPECT_TRUE(g.setParam("o", "opacity", 0.7).ok());
    EXPECT_TRUE(g.connect({"s1"}, "o", "fg").ok());
    EXPECT_TRUE(g.connect({"p"}, "o", "bg").ok());
    node("blur", "bl");
    EXPECT_TRUE(g.setParam("bl", "sigma", 2.0).ok());
    EXPECT_TRUE(g.connect({"s1"}, "bl", "in").ok());
    return g;
}

TEST(Fold, PixelNodesOfConstantsFoldAndTheirConsumersReadTheColour) {
    Graph g = constantChain({64, 48});
    g.addOutput({"o"});
    Plan p = foldedPlan(g);
    for (const char* id : {"c", "c2", "g1", "b1", "s1"})
        EXPECT_TRUE(skippedAs(g, p, id, SkipReason::FoldedToConstant)) << id;
    ASSERT_EQ(p.steps.size(), 2u);  // the pattern and the over
    EXPECT_TRUE(p.steps[1].materialize.empty()) << "over reads the colour as an operand";
    // The colour is the fp64 chain on one pixel: gamma, multiply, sRGB encode (un-premultiplied).
    const ValueInfo* s1 = p.value({g.indexOf("s1"), 0});
    ASSERT_TRUE(s1 && s1->constant);
    auto ref = evaluateReference(g, {{"s1"}});
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    for (int k = 0; k < 4; ++k) EXPECT_EQ((*s1->constant)[std::size_t(k)], (*ref)[0].pixels[std::size_t(k)]) << k;
    // Unfolded (and unfused), the same graph runs every node, each in a texture of its own.
    Plan q = foldedPlan(g, false, false);
    EXPECT_EQ(q.steps.size(), 7u);
    EXPECT_LT(foldedPlan(g, true, false).peakLiveTextures, q.peakLiveTextures);
}

TEST(Fold, ANonPixelConsumerGetsATextureFilledWithTheColour) {
    Graph g = constantChain({64, 48});
    g.addOutput({"bl"});
    Plan p = foldedPlan(g);
    ASSERT_EQ(p.steps.size(), 1u);  // the blur
    EXPECT_EQ(p.steps[0].materialize, (std::vector<ValueKey>{{g.indexOf("s1"), 0}}));
    // A folded requested output is filled at the end.
    Graph r = constantChain({64, 48});
    r.addOutput({"s1"});
    Plan pr = foldedPlan(r);
    EXPECT_TRUE(pr.steps.empty());
    EXPECT_EQ(pr.materializeOutputs, (std::vector<ValueKey>{{r.indexOf("s1"), 0}}));
    EXPECT_EQ(pr.peakLiveTextures, 1);
}

// Passes: unfused, folding leaves the over's one pass (the blur's: a fill and its two); fused, the
// unfolded chain is one generated pass already, and folding keeps it so. The results match the
// unfolded evaluation within float rounding of the fold, and the fp64 reference within tolerance.
GPU_TEST(Fold, GpuResultsMatchTheUnfoldedGraphAndTheReference) {
    for (const char* out : {"o", "bl", "s1"}) {
        SCOPED_TRACE(out);
        Graph g = constantChain({96, 80});
        g.addOutput({out});
        ImageF results[2];
        std::uint64_t passes[2] = {0, 0}, fusedPasses[2] = {0, 0};
        for (int fold = 0; fold < 2; ++fold) {
            EvaluatorOptions o;
            o.foldConstants = fold == 1;
            o.fuse = false;
            Evaluator ev(test::testBackend(), o);
            must(ev.evaluate(g));
            passes[fold] = ev.lastStats().passes;
            results[fold] = *ev.read({out});
            o.fuse = true;
            Evaluator fused(test::testBackend(), o);
            must(fused.evaluate(g));
            fusedPasses[fold] = fused.lastStats().passes;
        }
        const std::uint64_t expected = std::string(out) == "o" ? 1 : std::string(out) == "bl" ? 3 : 1;
        EXPECT_EQ(passes[1], expected);  // over; fill + blur's two; the fill of the requested output
        EXPECT_EQ(passes[0], expected + (std::string(out) == "bl" ? 4u : std::string(out) == "o" ? 5u : 4u));
        EXPECT_LE(fusedPasses[1], fusedPasses[0]);
        double worst = 0;
        for (std::size_t i = 0; i < results[0].pixels.size(); ++i)
            worst = std::max(worst, double(std::abs(results[1].pixels[i] - results[0].pixels[i])));
        std::printf(
            "[fold] %s: passes %llu folded vs %llu unfolded (fused: %llu vs %llu), max |folded - unfolded| %.3g\n", out,
            (unsigned long long)passes[1], (unsigned long long)passes[0], (unsigned long long)fusedPasses[1],
            (unsigned long long)fusedPasses[0], worst);
        EXPECT_LE(worst, 2e-6);
    }
    // Against the fp64 reference, through the CLI's evaluator options (test::checkAgainstReference
    // uses the library defaults, so the folded path is checked here directly).
    Graph g = constantChain({96, 80});
    g.addOutput({"o"});
    EvaluatorOptions o;
    o.foldConstants = true;
    Evaluator ev(test::testBackend(), o);
    must(ev.evaluate(g));
    auto ref = evaluateReference(g, {{"o"}});
    ASSERT_TRUE(ref.ok());
    const test::ImageError e = test::compare(*ev.read({"o"}), (*ref)[0]);
    EXPECT_LE(e.maxRel, 1e-5) << "max rel " << e.maxRel;
}

// A constant smaller than the output is placed at the top-left, transparent outside, as a
// texture input would be.
GPU_TEST(Fold, ASmallerConstantIsPlacedAtTheTopLeft) {
    Graph g(test::testNodes());
    g.settings().size = {40, 30};
    ASSERT_TRUE(g.addNode("constant", "small").ok());
    ASSERT_TRUE(g.setParam("small", "color", std::vector<double>{0.25, 0.5, 0.75, 1.0}).ok());
    ASSERT_TRUE(g.setParam("small", "width", std::int64_t(13)).ok());
    ASSERT_TRUE(g.setParam("small", "height", std::int64_t(7)).ok());
    ASSERT_TRUE(g.addNode("pattern", "p").ok());
    ASSERT_TRUE(g.addNode("over", "o").ok());
    ASSERT_TRUE(g.connect({"small"}, "o", "fg").ok());
    ASSERT_TRUE(g.connect({"p"}, "o", "bg").ok());
    g.addOutput({"o"});
    ImageF results[2];
    for (int fold = 0; fold < 2; ++fold) {
        EvaluatorOptions o;
        o.foldConstants = fold == 1;
        Evaluator ev(test::testBackend(), o);
        must(ev.evaluate(g));
        results[fold] = *ev.read({"o"});
    }
    EXPECT_TRUE(results[0].pixels == results[1].pixels) << "an exact colour: the same bits folded or not";
    EXPECT_EQ(results[1].at(12, 6)[0], 0.25f);
    EXPECT_NE(results[1].at(13, 6)[0], 0.25f) << "outside the constant: the pattern shows";
}

// An animated colour folds on every frame to that frame's value.
TEST(Fold, AnimatedConstantsFoldToEachFramesValue) {
    Graph g(test::testNodes());
    g.settings().size = {8, 8};
    ASSERT_TRUE(g.addNode("constant", "c").ok());
    ParamAnimation a;
    a.keys = {{1, std::vector<double>{0, 0, 0, 1}}, {11, std::vector<double>{1, 0.5, 0.25, 1}}};
    ASSERT_TRUE(g.setAnimation("c", "color", a).ok());
    ASSERT_TRUE(g.addNode("gamma", "gm").ok());
    ASSERT_TRUE(g.setParam("gm", "gamma", std::vector<double>{2.0, 2.0, 2.0}).ok());
    ASSERT_TRUE(g.connect({"c"}, "gm", "in").ok());
    g.addOutput({"gm"});
    for (int frame : {1, 6, 11}) {
        g.settings().frame = frame;
        Plan p = foldedPlan(g);
        const ValueInfo* v = p.value({g.indexOf("gm"), 0});
        ASSERT_TRUE(v && v->constant) << frame;
        auto ref = evaluateReference(g, {{"gm"}});
        ASSERT_TRUE(ref.ok());
        EXPECT_EQ((*v->constant)[0], float((*ref)[0].pixels[0])) << frame;
    }
}

// Every fold and skip of the plan against the fp64 reference, which evaluates every node in full
// (evaluateReference shares none of the plan's decisions). Each case names the node the render
// plan skips and why; the GPU result with that skip (folding on, as the CLI renders) must be the
// node's own maths within its float tolerance (crop's 0 included), over the region evaluated.
struct SkipCase {
    const char* name;
    const char* skipped;  // the node the plan skips
    SkipReason reason;
    const char* nodes;  // JSON of the graph's nodes besides "n" and "n2" (two exact patterns)
    const char* output;
    const char* toleranceOf;  // the node type whose float tolerance applies
    std::optional<Rect> roi = std::nullopt;
};

GPU_TEST(Fold, EveryFoldAndSkipGivesTheReferencesResult) {
    const SkipCase cases[] = {
        {"blend opacity 0", "x", SkipReason::Folded,
         R"("x": {"type": "blend", "params": {"mode": "color_dodge", "opacity": 0}, "inputs": {"fg": "n2", "bg": "n"}})",
         "x", "blend"},
        {"over opacity 0", "x", SkipReason::Folded,
         R"("x": {"type": "over", "params": {"opacity": 0}, "inputs": {"fg": "n2", "bg": "n"}})", "x", "over"},
        {"blur sigma 0", "x", SkipReason::Folded,
         R"("x": {"type": "blur", "params": {"sigma": 0}, "inputs": {"in": "n"}})", "x", "blur"},
        {"box_blur radius 0", "x", SkipReason::Folded,
         R"("x": {"type": "box_blur", "params": {"radius": 0}, "inputs": {"in": "n"}})", "x", "box_blur"},
        {"smooth 0 iterations", "x", SkipReason::Folded,
         R"("x": {"type": "smooth", "params": {"iterations": 0}, "inputs": {"in": "n"}})", "x", "smooth"},
        {"sharpen 0 iterations", "x", SkipReason::Folded,
         R"("x": {"type": "sharpen", "params": {"iterations": 0}, "inputs": {"in": "n"}})", "x", "sharpen"},
        {"unsharp_mask amount 0", "x", SkipReason::Folded,
         R"("x": {"type": "unsharp_mask", "params": {"amount": 0, "radius": 3}, "inputs": {"in": "n"}})", "x",
         "unsharp_mask"},
        {"unsharp_mask radius 0", "x", SkipReason::Folded,
         R"("x": {"type": "unsharp_mask", "params": {"amount": 2, "radius": 0}, "inputs": {"in": "n"}})", "x",
         "unsharp_mask"},
        {"convolve identity 5x5", "x", SkipReason::Folded,
         R"("x": {"type": "convolve", "params": {"kernel": "0 0 0 0 0  0 0 0 0 0  0 0 1 0 0  0 0 0 0 0  0 0 0 0 0"}, "inputs": {"in": "n"}})",
         "x", "convolve"},
        {"crop of the whole input", "x", SkipReason::Folded,
         R"("x": {"type": "crop", "params": {"x": 0, "y": 0}, "inputs": {"in": "n"}})", "x", "crop"},
        {"grade identity", "x", SkipReason::Folded,
         R"("x": {"type": "grade", "params": {"multiply": [1, 1, 1]}, "inputs": {"in": "n"}})", "x", "grade"},
        {"brush with every dab off the image", "x", SkipReason::Folded,
         R"("x": {"type": "brush", "params": {"strokes": [{"points": [[-500, -500], [-400, -520]], "radius": 8}]}, "inputs": {"in": "n"}})",
         "x", "brush"},
        {"brush with no dab in the region", "x", SkipReason::FoldedInRegion,
         R"("x": {"type": "brush", "params": {"strokes": [{"points": [[100, 70], [110, 75]], "radius": 4, "color": [1, 0, 0, 1]}]}, "inputs": {"in": "n"}})",
         "x", "brush", Rect{0, 0, 40, 30}},
        {"crop wholly outside its input", "x", SkipReason::OutsideRegion,
         R"("x": {"type": "crop", "params": {"x": 500, "y": 0, "width": 64, "height": 48}, "inputs": {"in": "n"}})",
         "x", "crop"},
        {"render_mix input of weight 0 everywhere", "n2", SkipReason::NotNeeded,
         R"("x": {"type": "render_mix", "params": {"space": "normalized", "points": [0.5, 0.5, 0], "dist0": [0, 0, 0.3, 0.6],
                                                   "dist1": [5, 5, 6, 6]}, "inputs": {"in0": "n", "in1": "n2"}})",
         "x", "render_mix"},
        {"watercolor without a perlin layer", "n2", SkipReason::NotNeeded,
         R"("x": {"type": "watercolor", "params": {"perlin": false}, "inputs": {"shading": "n", "noise": "n2"}})", "x",
         "watercolor"},
        {"glaze layer of scale 0", "n2", SkipReason::NotNeeded,
         R"("x": {"type": "glaze", "params": {"scale1": 0}, "inputs": {"thickness0": "n", "thickness1": "n2"}})", "x",
         "glaze"},
        {"gamma of a constant", "x", SkipReason::FoldedToConstant,
         R"("c": {"type": "constant", "params": {"color": [0.6, 0.3, 0.2, 0.9]}},
            "x": {"type": "gamma", "params": {"gamma": [2.2, 1.8, 0.45]}, "inputs": {"in": "c"}},
            "y": {"type": "over", "params": {"opacity": 0.7}, "inputs": {"fg": "x", "bg": "n"}})",
         "y", "over"},
    };
    for (const SkipCase& c : cases) {
        SCOPED_TRACE(c.name);
        const std::string text = std::string(R"({"format": "gouache-graph", "version": 1,
            "settings": {"width": 128, "height": 96, "working_format": "float"},
            "nodes": {"n": {"type": "pattern", "params": {"seed": 4}}, "n2": {"type": "pattern", "params": {"seed": 8}},
                      )") + c.nodes +
                                 R"(}, "outputs": [")" + c.output + R"("]})";
        auto loaded = loadGraphString(text, test::testNodes());
        ASSERT_TRUE(loaded.ok()) << loaded.message();
        Graph& g = *loaded.graph;

        PlanOptions po;
        po.foldConstants = true;
        po.roi = c.roi;
        auto plan = Plan::build(g, po);
        ASSERT_TRUE(plan.ok()) << plan.geterror();
        EXPECT_TRUE(skippedAs(g, *plan, c.skipped, c.reason)) << c.skipped << " is not skipped for the expected reason";

        EvaluatorOptions o;
        o.foldConstants = true;
        Evaluator ev(test::testBackend(), o);
        ev.setRegionOfInterest(c.roi);
        must(ev.evaluate(g));
        auto gpu = ev.read({c.output});
        ASSERT_TRUE(gpu.ok()) << gpu.geterror();
        auto ref = evaluateReference(g, {{c.output}});
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        const ImageD& r = (*ref)[0];
        ASSERT_EQ(gpu->width, r.width);
        ASSERT_EQ(gpu->height, r.height);
        const Rect area = c.roi ? *c.roi : Rect::of(Size{r.width, r.height});
        double worst = 0;
        for (int y = area.y; y < area.y1(); ++y)
            for (int x = area.x; x < area.x1(); ++x)
                for (int k = 0; k < 4; ++k) {
                    const std::size_t i = (std::size_t(y) * std::size_t(r.width) + std::size_t(x)) * 4 + std::size_t(k);
                    const double ref_v = r.pixels[i];
                    worst = std::max(worst, std::abs(double(gpu->pixels[i]) - ref_v) / std::max(1.0, std::abs(ref_v)));
                }
        const double tol = test::testNodes().find(c.toleranceOf)->toleranceFloat;
        std::printf("[skip] %-40s max rel %.3g (tolerance %.3g)\n", c.name, worst, tol);
        EXPECT_LE(worst, tol);
    }
}

}  // namespace
}  // namespace gouache
