// constant and over: GPU against the fp64 reference, in both working formats, within the
// tolerance written beside each node (|gpu − ref| ≤ tol · max(1, |ref|)).
#include <gtest/gtest.h>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

}  // namespace

GPU_TEST(ConstantNode, MatchesReference) {
    Graph g(test::testNodes());
    g.settings().size = {32, 16};
    must(g.addNode("constant", "c"));
    must(g.setParam("c", "color", std::vector<double>{0.123456789, 0.987654321, 1e-5, 0.3}));
    test::checkAgainstReference(g, "c", "constant");
    must(g.setParam("c", "premultiplied", true));
    must(g.setParam("c", "color", std::vector<double>{4.0, -1.0, 1e3, 1.0}));  // HDR and negative
    test::checkAgainstReference(g, "c", "constant");
}

TEST(ConstantNode, PremultipliesStraightColour) {
    Graph g(test::testNodes());
    g.settings().size = {4, 4};
    must(g.addNode("constant", "c"));
    must(g.setParam("c", "color", std::vector<double>{1.0, 0.5, 0.25, 0.5}));
    auto ref = evaluateReference(g, {{"c"}});
    ASSERT_TRUE(ref.ok());
    const double* p = (*ref)[0].at(0, 0);
    EXPECT_DOUBLE_EQ(p[0], 0.5);
    EXPECT_DOUBLE_EQ(p[1], 0.25);
    EXPECT_DOUBLE_EQ(p[2], 0.125);
    EXPECT_DOUBLE_EQ(p[3], 0.5);
}

GPU_TEST(OverNode, MatchesReferenceOnPatterns) {
    Graph g(test::testNodes());
    g.settings().size = {64, 48};
    must(g.addNode("pattern", "fg"));
    must(g.setParam("fg", "seed", std::int64_t(3)));
    must(g.addNode("pattern", "bg"));
    must(g.setParam("bg", "seed", std::int64_t(4)));
    must(g.addNode("over", "o"));
    must(g.connect({"fg"}, "o", "fg"));
    must(g.connect({"bg"}, "o", "bg"));
    test::checkAgainstReference(g, "o", "over");
}

GPU_TEST(OverNode, SmallerForegroundSitsTopLeftAndBgSetsTheSize) {
    Graph g(test::testNodes());
    g.settings().size = {40, 30};
    must(g.addNode("pattern", "fg"));
    must(g.setParam("fg", "width", std::int64_t(13)));
    must(g.setParam("fg", "height", std::int64_t(50)));  // taller than bg: cropped
    must(g.addNode("pattern", "bg"));
    must(g.addNode("over", "o"));
    must(g.connect({"fg"}, "o", "fg"));
    must(g.connect({"bg"}, "o", "bg"));
    test::checkAgainstReference(g, "o", "over");
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"o"}}));
    auto img = *ev.read({"o"});
    EXPECT_EQ(img.size(), (Size{40, 30}));
    auto bg = test::patternImage({40, 30}, 1);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(img.at(20, 5)[k], bg.at(20, 5)[k]) << "outside fg: bg unchanged";
}

GPU_TEST(OverNode, OpaqueForegroundHidesBackgroundAndTransparentShowsIt) {
    Graph g(test::testNodes());
    g.settings().size = {8, 8};
    must(g.addNode("constant", "opaque"));
    must(g.setParam("opaque", "color", std::vector<double>{0.1, 0.2, 0.3, 1.0}));
    must(g.addNode("constant", "clear"));
    must(g.setParam("clear", "color", std::vector<double>{0.0, 0.0, 0.0, 0.0}));
    must(g.addNode("pattern", "bg"));
    must(g.addNode("over", "o1"));
    must(g.connect({"opaque"}, "o1", "fg"));
    must(g.connect({"bg"}, "o1", "bg"));
    must(g.addNode("over", "o2"));
    must(g.connect({"clear"}, "o2", "fg"));
    must(g.connect({"bg"}, "o2", "bg"));
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"o1"}, {"o2"}}));
    auto a = *ev.read({"o1"});
    auto b = *ev.read({"o2"});
    auto bg = test::patternImage({8, 8}, 1);
    EXPECT_FLOAT_EQ(a.at(3, 3)[0], 0.1f);
    EXPECT_FLOAT_EQ(a.at(3, 3)[3], 1.0f);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(b.at(3, 3)[k], bg.at(3, 3)[k]);
}

GPU_TEST(Evaluator, TwentyChainOnTheGpuPeaksAtThreeLiveTextures) {
    Graph g(builtinNodes());
    g.settings().size = {16, 16};
    must(g.addNode("constant", "c0"));
    std::string prev = "c0";
    for (int i = 1; i <= 20; ++i) {
        std::string f = "f" + std::to_string(i), o = "o" + std::to_string(i);
        must(g.addNode("constant", f));
        must(g.setParam(f, "color", std::vector<double>{0.05 * (i % 4), 0.1, 0.2, 0.1}));
        must(g.addNode("over", o));
        must(g.connect({f}, o, "fg"));
        must(g.connect({prev}, o, "bg"));
        prev = o;
    }
    g.addOutput({prev});
    auto& backend = test::testBackend();
    int liveBefore = backend.stats().liveTextures;
    {
        Evaluator ev(backend, test::unfused());  // lifetimes of 41 separate passes
        must(ev.evaluate(g));
        EXPECT_LE(ev.lastStats().peakLiveTextures - liveBefore, 3);
        EXPECT_EQ(ev.lastStats().passes, 41u);
        auto gpuImg = *ev.read({prev});
        auto ref = evaluateReference(g);
        ASSERT_TRUE(ref.ok());
        EXPECT_LE(test::compare(gpuImg, (*ref)[0]).maxRel, 20 * 1e-6) << "20 overs accumulate at most 20 × tolerance";
    }
    EXPECT_EQ(backend.stats().liveTextures, liveBefore) << "evaluator gives everything back";
}

GPU_TEST(Evaluator, CachedReevaluationOnTheGpuRunsNoPasses) {
    Graph g(test::testNodes());
    g.settings().size = {16, 16};
    must(g.addNode("pattern", "p"));
    must(g.addNode("constant", "c"));
    must(g.addNode("over", "o"));
    must(g.connect({"c"}, "o", "fg"));
    must(g.connect({"p"}, "o", "bg"));
    g.addOutput({"o"});
    Evaluator ev(test::testBackend(), EvaluatorOptions{16 << 20});
    must(ev.evaluate(g));
    auto first = *ev.read({"o"});
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 0u);
    EXPECT_EQ(ev.lastStats().executedNodes.size(), 0u);
    auto second = *ev.read({"o"});
    EXPECT_EQ(first.pixels, second.pixels);
}
