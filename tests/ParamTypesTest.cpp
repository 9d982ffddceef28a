// The list and structured param types (key points, brush strokes) through the schema and JSON.
#include <gtest/gtest.h>

#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

using namespace gouache;

namespace {

const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        NodeType t;
        t.name = "points_test";
        t.family = "test";
        t.params = {floatListParam("points", {}, 2, -100, 100, "2-D points"),
                    jsonParam("strokes", "[]", "strokes", [](const ParamValue& v) -> std::optional<std::string> {
                        const auto& text = std::get<JsonText>(v).text;
                        if (text.empty() || text[0] != '[') return std::string("expected an array of strokes");
                        return std::nullopt;
                    })};
        reg.add(std::move(t));
        NodeType grown;  // a vec3 that was a vec2: [x, y] reads as [x, y, 1]
        grown.name = "grown_test";
        grown.family = "test";
        ParamSpec v = vec3Param("v", {2, 3, 1}, 0, 10, "a vec3 that was a vec2");
        v.trailingDefaults = {1.0};
        grown.params = {v};
        reg.add(std::move(grown));
        return reg;
    }();
    return r;
}

std::string graphWith(const std::string& params) {
    return R"({"format": "gouache-graph", "version": 1, "nodes": {"p": {"type": "points_test", "params": )" + params +
           R"(}, "c": {"type": "constant"}}, "outputs": ["c"]})";
}

}  // namespace

TEST(ParamTypes, FloatListAcceptsFlatOrGroupedAndSavesGrouped) {
    auto flat = loadGraphString(graphWith(R"({"points": [1, 2, 3, 4]})"), registry());
    auto grouped = loadGraphString(graphWith(R"({"points": [[1, 2], [3, 4]]})"), registry());
    ASSERT_TRUE(flat.ok()) << flat.message();
    ASSERT_TRUE(grouped.ok()) << grouped.message();
    EXPECT_TRUE(*flat.graph == *grouped.graph);
    std::string saved = saveGraphString(*flat.graph);
    EXPECT_NE(saved.find("[[1.0, 2.0], [3.0, 4.0]]"), std::string::npos) << saved;
    auto again = loadGraphString(saved, registry());
    ASSERT_TRUE(again.ok()) << again.message();
    EXPECT_TRUE(*again.graph == *flat.graph);
    EXPECT_EQ(saveGraphString(*again.graph), saved);
}

TEST(ParamTypes, FloatListProblemsNameThePointer) {
    auto odd = loadGraphString(graphWith(R"({"points": [1, 2, 3]})"), registry());
    ASSERT_FALSE(odd.ok());
    EXPECT_EQ(odd.problems.at(0).where, "/nodes/p/params/points");
    EXPECT_NE(odd.problems[0].message.find("groups of 2"), std::string::npos) << odd.message();
    auto range = loadGraphString(graphWith(R"({"points": [[1, 200]]})"), registry());
    ASSERT_FALSE(range.ok());
    auto wrongItem = loadGraphString(graphWith(R"({"points": [[1, 2, 3]]})"), registry());
    ASSERT_FALSE(wrongItem.ok());
}

TEST(ParamTypes, JsonParamRoundTripsKeepingKeyOrderAndRunsTheNodesCheck) {
    std::string strokes = R"({"strokes": [{"radius": 4, "points": [[1, 2], [3, 4]], "color": [1, 0, 0, 1]}]})";
    auto g = loadGraphString(graphWith(strokes), registry());
    ASSERT_TRUE(g.ok()) << g.message();
    const Node* n = g.graph->findNode("p");
    EXPECT_EQ(n->paramSet().getJson("strokes"), R"([{"radius":4,"points":[[1,2],[3,4]],"color":[1,0,0,1]}])");
    std::string saved = saveGraphString(*g.graph);
    auto again = loadGraphString(saved, registry());
    ASSERT_TRUE(again.ok());
    EXPECT_TRUE(*again.graph == *g.graph);

    auto bad = loadGraphString(graphWith(R"({"strokes": {"radius": 4}})"), registry());
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.problems.at(0).where, "/nodes/p/params/strokes");
    EXPECT_NE(bad.problems[0].message.find("array of strokes"), std::string::npos) << bad.message();
}

TEST(ParamTypes, OverrideSetsListsFromTheCommandLine) {
    auto g = loadGraphString(graphWith(R"({"points": []})"), registry());
    ASSERT_TRUE(g.ok());
    ASSERT_TRUE(applyParamOverride(*g.graph, "p.points=[[5,6],[7,8]]").ok());
    EXPECT_EQ(g.graph->findNode("p")->paramSet().getVector("points"), (std::vector<double>{5, 6, 7, 8}));
    EXPECT_FALSE(applyParamOverride(*g.graph, "p.points=[5]").ok());
}

// ParamSpec::trailingDefaults: a param that grew a component (noise's scale) still takes the
// shorter value, from C++, graph files, keys, expressions and the command line, and every one of
// them is stored with all its components, so that the node and the hash see one value.
TEST(ParamTypes, TrailingDefaultsFillAComponentAShorterValueLeavesOut) {
    const ParamSpec* spec = registry().find("grown_test")->findParam("v");
    ASSERT_NE(spec, nullptr);
    EXPECT_EQ(spec->minComponents(), 2u);
    const ParamValue two = std::vector<double>{4, 5}, three = std::vector<double>{4, 5, 1};
    EXPECT_FALSE(checkParamValue(*spec, two).has_value());
    EXPECT_FALSE(checkParamValue(*spec, three).has_value());
    EXPECT_EQ(normaliseParamValue(*spec, two), three);
    EXPECT_EQ(normaliseParamValue(*spec, ParamValue(std::vector<double>{4, 5, 6})),
              ParamValue(std::vector<double>{4, 5, 6}));
    for (const ParamValue& bad : {ParamValue(std::vector<double>{4}), ParamValue(std::vector<double>{1, 2, 3, 4}),
                                  ParamValue(std::vector<double>{4, 50})}) {
        auto problem = checkParamValue(*spec, bad);
        ASSERT_TRUE(problem.has_value()) << paramValueToString(bad);
        EXPECT_NE(problem->find("vec3 (array of 2 or 3 numbers in [0, "), std::string::npos) << *problem;
    }
    // Without trailing defaults a vec3 takes exactly three (the other vec3 params).
    const ParamSpec plain = vec3Param("w", {0, 0, 0}, std::nullopt, std::nullopt, "");
    EXPECT_EQ(plain.minComponents(), 3u);
    EXPECT_TRUE(checkParamValue(plain, two).has_value());

    Graph g(registry());
    ASSERT_TRUE(g.addNode("grown_test", "n").ok());
    ASSERT_TRUE(g.setParam("n", "v", two).ok());
    EXPECT_EQ(g.findNode("n")->paramSet().get("v"), three) << "setParam stores all three";

    auto file = [](const std::string& v) {
        return R"({"format": "gouache-graph", "version": 1, "nodes": {"n": {"type": "grown_test", "params": {"v": )" +
               v + R"(}}, "c": {"type": "constant"}}, "outputs": ["c"]})";
    };
    auto short_ = loadGraphString(file("[4, 5]"), registry()), full = loadGraphString(file("[4, 5, 1]"), registry());
    ASSERT_TRUE(short_.ok()) << short_.message();
    ASSERT_TRUE(full.ok()) << full.message();
    EXPECT_TRUE(*short_.graph == *full.graph);
    EXPECT_EQ(saveGraphString(*short_.graph), saveGraphString(*full.graph));
    auto one = loadGraphString(file("[4]"), registry());
    ASSERT_FALSE(one.ok());
    EXPECT_NE(one.message().find("vec3 (array of 2 or 3 numbers"), std::string::npos) << one.message();

    auto keys = loadGraphString(file(R"({"keys": [[1, [2, 2]], [3, [4, 4, 3]]]})"), registry());
    ASSERT_TRUE(keys.ok()) << keys.message();
    EXPECT_EQ(keys.graph->findNode("n")->paramSet(2).getVector("v"), (std::vector<double>{3, 3, 2}));
    auto expr = loadGraphString(file(R"({"expr": ["frame", "2"]})"), registry());
    ASSERT_TRUE(expr.ok()) << expr.message();
    EXPECT_EQ(expr.graph->findNode("n")->paramSet(3).getVector("v"), (std::vector<double>{3, 2, 1}));
    auto oneExpr = loadGraphString(file(R"({"expr": ["frame"]})"), registry());
    ASSERT_FALSE(oneExpr.ok());
    EXPECT_NE(oneExpr.message().find("2 to 3 expressions"), std::string::npos) << oneExpr.message();

    ASSERT_TRUE(applyParamOverride(*full.graph, "n.v=[7,8]").ok());
    EXPECT_EQ(full.graph->findNode("n")->paramSet().getVector("v"), (std::vector<double>{7, 8, 1}));
}
