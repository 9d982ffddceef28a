// resize (nodes/transform/Resize.cpp): its geometry (sizes, fit, fill), every filter against the
// fp64 reference at downscales and upscales in both formats, flat images staying flat to the
// edges, and the identity fold. The registry-wide suites cover it at 512², its params' edges,
// subnormal and NaN input.
#include <gtest/gtest.h>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

Graph resizeGraph(Size in, const std::vector<std::pair<std::string, ParamValue>>& params, std::int64_t seed = 3) {
    Graph g(test::testNodes());
    g.settings().size = in;
    EXPECT_TRUE(g.addNode("pattern", "p").ok());
    EXPECT_TRUE(g.setParam("p", "seed", seed).ok());
    EXPECT_TRUE(g.addNode("resize", "n").ok());
    EXPECT_TRUE(g.connect({"p"}, "n", "in").ok());
    for (const auto& [k, v] : params) {
        Status s = g.setParam("n", k, v);
        EXPECT_TRUE(s.ok()) << k << ": " << (s.ok() ? "" : s.geterror());
    }
    return g;
}

Size sizeOf(const Graph& g) {
    PlanOptions po;
    po.outputs = {PortRef::parse("n")};
    auto plan = Plan::build(g, po);
    EXPECT_TRUE(plan.ok()) << (plan.ok() ? "" : plan.error().message);
    if (!plan.ok()) return {};
    return plan->value(plan->outputs.at(0))->size;
}

}  // namespace

TEST(Resize, SizesFromWidthHeightScaleAndTheAspect) {
    EXPECT_EQ(sizeOf(resizeGraph({400, 300}, {{"width", std::int64_t(200)}})), (Size{200, 150}));
    EXPECT_EQ(sizeOf(resizeGraph({400, 300}, {{"height", std::int64_t(100)}})), (Size{133, 100}));
    EXPECT_EQ(sizeOf(resizeGraph({400, 300}, {{"scale", 0.25}})), (Size{100, 75}));
    EXPECT_EQ(sizeOf(resizeGraph({400, 300}, {{"width", std::int64_t(64)}, {"height", std::int64_t(64)}})),
              (Size{64, 64}));
}

GPU_TEST(Resize, EveryFilterMatchesTheReferenceDownAndUp) {
    for (const char* filter : {"box", "triangle", "gaussian", "catmull-rom", "mitchell", "lanczos3"})
        for (const auto& [in, out] : std::vector<std::pair<Size, Size>>{{{512, 384}, {64, 48}},
                                                                        {{300, 200}, {150, 100}},
                                                                        {{80, 60}, {120, 90}},
                                                                        {{40, 30}, {160, 120}},
                                                                        {{200, 100}, {77, 131}}}) {
            SCOPED_TRACE(std::string(filter) + " " + std::to_string(in.width) + "x" + std::to_string(in.height) +
                         " -> " + std::to_string(out.width) + "x" + std::to_string(out.height));
            Graph g = resizeGraph(in, {{"width", std::int64_t(out.width)},
                                       {"height", std::int64_t(out.height)},
                                       {"filter", std::string(filter)}});
            test::checkAgainstReference(g, "n", "resize");
        }
}

GPU_TEST(Resize, AFlatImageStaysFlatToItsEdges) {
    for (const char* filter : {"box", "gaussian", "catmull-rom", "lanczos3"}) {
        SCOPED_TRACE(filter);
        Graph g(test::testNodes());
        g.settings().size = {90, 70};
        must(g.addNode("constant", "c"));
        must(g.setParam("c", "color", std::vector<double>{0.25, 0.5, 0.75, 1.0}));
        must(g.addNode("resize", "n"));
        must(g.connect({"c"}, "n", "in"));
        must(g.setParam("n", "width", std::int64_t(41)));
        must(g.setParam("n", "height", std::int64_t(160)));
        must(g.setParam("n", "filter", std::string(filter)));
        Evaluator ev(test::testBackend(), test::unfused());
        must(ev.evaluate(g, {PortRef::parse("n")}));
        auto img = ev.read(PortRef::parse("n"));
        ASSERT_TRUE(img.ok());
        for (int y = 0; y < 160; y += 53)
            for (int x : {0, 20, 40})
                for (int k = 0; k < 4; ++k)
                    EXPECT_NEAR(img->at(x, y)[k], 0.25 * (k + 1), 2e-7) << x << "," << y << " " << k;
    }
}

GPU_TEST(Resize, FitLetterboxesAndFillCrops) {
    // 200×100 into 100×100: fit scales by 0.5 (100×50, rows 25..74), fill by 1 (the centre 100×100).
    Graph fit = resizeGraph({200, 100}, {{"width", std::int64_t(100)},
                                         {"height", std::int64_t(100)},
                                         {"fit", std::string("fit")},
                                         {"filter", std::string("box")}});
    Evaluator ev(test::testBackend(), test::unfused());
    must(ev.evaluate(fit, {PortRef::parse("n")}));
    auto img = ev.read(PortRef::parse("n"));
    ASSERT_TRUE(img.ok());
    for (int x = 0; x < 100; x += 33) {
        EXPECT_EQ(img->at(x, 10)[3], 0.0f) << "above the image: transparent";
        EXPECT_EQ(img->at(x, 90)[3], 0.0f) << "below";
    }
    test::checkAgainstReference(fit, "n", "resize");
    Graph fill = resizeGraph({200, 100}, {{"width", std::int64_t(100)},
                                          {"height", std::int64_t(100)},
                                          {"fit", std::string("fill")},
                                          {"filter", std::string("box")}});
    Evaluator ev2(test::testBackend(), test::unfused());
    must(ev2.evaluate(fill, {PortRef::parse("n"), PortRef::parse("p")}));
    auto out = ev2.read(PortRef::parse("n"));
    auto in = ev2.read(PortRef::parse("p"));
    ASSERT_TRUE(out.ok() && in.ok());
    for (int y = 0; y < 100; y += 17)
        for (int x = 0; x < 100; x += 13)
            for (int k = 0; k < 4; ++k) EXPECT_EQ(out->at(x, y)[k], in->at(x + 50, y)[k]) << "the centre, unscaled";
}

GPU_TEST(Resize, TheSameSizeWithAnInterpolatingFilterFolds) {
    for (const char* filter : {"box", "triangle", "catmull-rom", "lanczos3", "mitchell"}) {
        Graph g = resizeGraph({64, 48}, {{"filter", std::string(filter)}});
        Evaluator ev(test::testBackend(), test::unfused());
        must(ev.evaluate(g, {PortRef::parse("n")}));
        const bool blurs = std::string(filter) == "mitchell";  // 1/18 at ±1: not the identity
        EXPECT_EQ(ev.executionCounts().count("n"), blurs ? 1u : 0u) << filter;
    }
}

// OpenImageIO's box is closed: an output centre exactly between two input centres (2 -> 3 puts
// output pixel 1 at u = 1) averages both, as `oiiotool --resize:filter=box` does.
GPU_TEST(Resize, ABoxTieAveragesTheTwoNeighbours) {
    Graph g =
        resizeGraph({2, 1}, {{"width", std::int64_t(3)}, {"height", std::int64_t(1)}, {"filter", std::string("box")}});
    Evaluator ev(test::testBackend(), test::unfused());
    must(ev.evaluate(g, {PortRef::parse("n"), PortRef::parse("p")}));
    const ImageF out = *ev.read(PortRef::parse("n")), in = *ev.read(PortRef::parse("p"));
    for (int k = 0; k < 4; ++k) {
        EXPECT_EQ(out.at(0, 0)[k], in.at(0, 0)[k]);
        EXPECT_FLOAT_EQ(out.at(1, 0)[k], 0.5f * (in.at(0, 0)[k] + in.at(1, 0)[k]));
        EXPECT_EQ(out.at(2, 0)[k], in.at(1, 0)[k]);
    }
}

// edge: clamp (oiiotool's rule) reads the edge pixel for taps beyond it: a flat image stays flat
// either way, and every filter matches the reference down and up.
GPU_TEST(Resize, ClampedEdgesMatchTheReference) {
    for (const char* filter : {"box", "triangle", "gaussian", "catmull-rom", "mitchell", "lanczos3"})
        for (const auto& [in, out] :
             std::vector<std::pair<Size, Size>>{{{300, 200}, {97, 61}}, {{60, 40}, {150, 100}}}) {
            SCOPED_TRACE(std::string(filter) + " -> " + std::to_string(out.width));
            Graph g = resizeGraph(in, {{"width", std::int64_t(out.width)},
                                       {"height", std::int64_t(out.height)},
                                       {"filter", std::string(filter)},
                                       {"edge", std::string("clamp")}});
            test::checkAgainstReference(g, "n", "resize");
        }
    // At the edge the two rules differ (for a filter wider than a pixel), inside they agree.
    Graph a = resizeGraph({60, 40}, {{"width", std::int64_t(150)}, {"height", std::int64_t(100)}});
    Graph b = resizeGraph(
        {60, 40}, {{"width", std::int64_t(150)}, {"height", std::int64_t(100)}, {"edge", std::string("clamp")}});
    Evaluator ea(test::testBackend()), eb(test::testBackend());
    must(ea.evaluate(a, {PortRef::parse("n")}));
    must(eb.evaluate(b, {PortRef::parse("n")}));
    const ImageF ra = *ea.read(PortRef::parse("n")), rb = *eb.read(PortRef::parse("n"));
    EXPECT_NE(ra.at(0, 50)[0], rb.at(0, 50)[0]);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(ra.at(75, 50)[k], rb.at(75, 50)[k]);
}
