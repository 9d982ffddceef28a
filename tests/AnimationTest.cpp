// Animated params (keyframes, expressions of the frame) and time dependence (issues #6, #7).
#include <gtest/gtest.h>

#include <cmath>

#include "graph/Evaluator.h"
#include "graph/ParamAnimation.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

ParamAnimation keyed(std::vector<std::pair<double, ParamValue>> keys, Interpolation interp) {
    ParamAnimation a;
    for (auto& [f, v] : keys) a.keys.push_back({f, v});
    a.interp = interp;
    return a;
}

double at(const ParamSpec& spec, const ParamAnimation& a, double frame) {
    auto r = resolveAnimation(spec, a, frame);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    if (!r.ok()) return NAN;
    if (auto* i = std::get_if<std::int64_t>(&*r)) return double(*i);
    return std::get<double>(*r);
}

double eval(const std::string& text, double frame) {
    auto e = FrameExpression::parse(text);
    EXPECT_TRUE(e.ok()) << text << ": " << (e.ok() ? "" : e.geterror());
    if (!e.ok()) return NAN;
    auto v = e->evaluate(frame);
    EXPECT_TRUE(v.ok()) << text << ": " << (v.ok() ? "" : v.geterror());
    return v.ok() ? *v : NAN;
}

// Uniform Catmull-Rom on the segment p1..p2 (the textbook matrix form).
double catmullRom(double p0, double p1, double p2, double p3, double t) {
    return 0.5 * (2 * p1 + (-p0 + p2) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t * t +
                  (-p0 + 3 * p1 - 3 * p2 + p3) * t * t * t);
}

// Cubic Hermite with tangents per frame over a segment of length h.
double hermite(double a, double b, double m0, double m1, double h, double t) {
    double t2 = t * t, t3 = t2 * t;
    return (2 * t3 - 3 * t2 + 1) * a + (t3 - 2 * t2 + t) * h * m0 + (-2 * t3 + 3 * t2) * b + (t3 - t2) * h * m1;
}

std::string graphWithParams(const std::string& noiseParams) {
    return R"({"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 32},
      "nodes": {"n1": {"type": "noise", "params": )" +
           noiseParams + R"(}}, "outputs": ["n1"]})";
}

std::string firstProblem(const GraphLoad& l) { return l.problems.empty() ? "" : l.problems[0].line(); }

}  // namespace

TEST(AnimationTest, LinearInterpolatesAndHoldsOutsideTheKeys) {
    ParamSpec s = floatParam("x", 0, -100, 100, "");
    auto a = keyed({{0, 0.0}, {10, 10.0}, {20, 4.0}}, Interpolation::Linear);
    EXPECT_DOUBLE_EQ(at(s, a, -5), 0.0);  // held before the first key
    EXPECT_DOUBLE_EQ(at(s, a, 0), 0.0);
    EXPECT_DOUBLE_EQ(at(s, a, 2.5), 2.5);
    EXPECT_DOUBLE_EQ(at(s, a, 10), 10.0);
    EXPECT_DOUBLE_EQ(at(s, a, 15), 7.0);
    EXPECT_DOUBLE_EQ(at(s, a, 20), 4.0);
    EXPECT_DOUBLE_EQ(at(s, a, 99), 4.0);  // held after the last key
}

TEST(AnimationTest, StepHoldsTheLastKeyAtOrBefore) {
    ParamSpec s = floatParam("x", 0, std::nullopt, std::nullopt, "");
    auto a = keyed({{1, 1.0}, {5, 2.0}, {9, 3.0}}, Interpolation::Step);
    EXPECT_DOUBLE_EQ(at(s, a, 0), 1.0);
    EXPECT_DOUBLE_EQ(at(s, a, 4.99), 1.0);
    EXPECT_DOUBLE_EQ(at(s, a, 5), 2.0);
    EXPECT_DOUBLE_EQ(at(s, a, 8), 2.0);
    EXPECT_DOUBLE_EQ(at(s, a, 9), 3.0);
    ParamSpec e = enumParam("mode", "a", {"a", "b"}, "");
    auto m = keyed({{1, std::string("a")}, {3, std::string("b")}}, Interpolation::Step);
    EXPECT_EQ(std::get<std::string>(*resolveAnimation(e, m, 2)), "a");
    EXPECT_EQ(std::get<std::string>(*resolveAnimation(e, m, 3)), "b");
}

TEST(AnimationTest, SmoothIsCatmullRom) {
    ParamSpec s = floatParam("x", 0, -100, 100, "");
    // Uniform keys: the interior segment is the textbook Catmull-Rom through p0..p3.
    const double p[] = {0, 1, 3, 2};
    auto a = keyed({{0, p[0]}, {10, p[1]}, {20, p[2]}, {30, p[3]}}, Interpolation::Smooth);
    for (double t : {0.0, 0.25, 0.5, 0.75})
        EXPECT_NEAR(at(s, a, 10 + 10 * t), catmullRom(p[0], p[1], p[2], p[3], t), 1e-12) << t;
    EXPECT_NEAR(at(s, a, 15), 2.125, 1e-12);  // by hand: 0.5 (2 + 1.5 + 1.25 − 0.5)
    // End segments use one-sided tangents: m0 = (1 − 0)/10, m1 = (3 − 0)/20.
    EXPECT_NEAR(at(s, a, 5), hermite(0, 1, 0.1, 0.15, 10, 0.5), 1e-12);
    EXPECT_NEAR(at(s, a, 5), 0.4375, 1e-12);
    for (int k = 0; k < 4; ++k) EXPECT_DOUBLE_EQ(at(s, a, 10.0 * k), p[k]);  // through every key

    // Uneven spacing: tangents are differences over the neighbours' frame distance.
    auto u = keyed({{0, 0.0}, {4, 2.0}, {16, 5.0}, {18, 1.0}}, Interpolation::Smooth);
    double m1 = (5.0 - 0.0) / 16.0, m2 = (1.0 - 2.0) / 14.0;
    EXPECT_NEAR(at(s, u, 7), hermite(2, 5, m1, m2, 12, 0.25), 1e-12);

    // Overshoot is clamped to the schema range: between two 1s the curve bulges to 1.125.
    ParamSpec unit = floatParam("o", 0, 0, 1, "");
    auto bump = keyed({{0, 0.0}, {10, 1.0}, {20, 1.0}, {30, 0.0}}, Interpolation::Smooth);
    ParamSpec open = floatParam("o", 0, std::nullopt, std::nullopt, "");
    EXPECT_NEAR(at(open, bump, 15), 1.125, 1e-12);
    EXPECT_DOUBLE_EQ(at(unit, bump, 15), 1.0);
}

TEST(AnimationTest, IntsRoundAndVectorsInterpolatePerComponent) {
    ParamSpec i = intParam("n", 0, 0, 10, "");
    auto a = keyed({{0, std::int64_t(0)}, {4, std::int64_t(3)}}, Interpolation::Linear);
    EXPECT_EQ(std::get<std::int64_t>(*resolveAnimation(i, a, 1)), 1);  // 0.75
    EXPECT_EQ(std::get<std::int64_t>(*resolveAnimation(i, a, 2)), 2);  // 1.5 rounds away from zero
    EXPECT_EQ(std::get<std::int64_t>(*resolveAnimation(i, a, 3)), 2);  // 2.25

    ParamSpec c = colorParam("c", {0, 0, 0, 1}, "");
    auto col =
        keyed({{0, std::vector<double>{0, 0, 1, 1}}, {10, std::vector<double>{1, 0.5, 0, 1}}}, Interpolation::Linear);
    auto v = std::get<std::vector<double>>(*resolveAnimation(c, col, 4));
    ASSERT_EQ(v.size(), 4u);
    EXPECT_DOUBLE_EQ(v[0], 0.4);
    EXPECT_DOUBLE_EQ(v[1], 0.2);
    EXPECT_DOUBLE_EQ(v[2], 0.6);
    EXPECT_DOUBLE_EQ(v[3], 1.0);
}

TEST(AnimationTest, Expressions) {
    EXPECT_DOUBLE_EQ(eval("frame * 0.05 + 2", 10), 2.5);
    EXPECT_DOUBLE_EQ(eval("2 + 3 * 4", 0), 14);
    EXPECT_DOUBLE_EQ(eval("(2 + 3) * 4", 0), 20);
    EXPECT_DOUBLE_EQ(eval("2 * -3", 0), -6);
    EXPECT_DOUBLE_EQ(eval("-(frame - 3) / 2", 7), -2);
    EXPECT_DOUBLE_EQ(eval("10 - 4 - 3", 0), 3);  // left associative
    EXPECT_DOUBLE_EQ(eval("8 / 4 / 2", 0), 1);
    EXPECT_DOUBLE_EQ(eval("mod(frame, 4)", -1), 3);  // a − b·floor(a/b)
    EXPECT_DOUBLE_EQ(eval("min(frame, 5) + max(frame, 5)", 9), 14);
    EXPECT_DOUBLE_EQ(eval("floor(2.7) + ceil(0.2) + round(2.5) + abs(-1)", 0), 7);
    EXPECT_NEAR(eval("sin(pi / 2) + cos(0)", 0), 2, 1e-15);
    EXPECT_DOUBLE_EQ(eval("1e-2 * frame", 100), 1);

    EXPECT_TRUE(FrameExpression::parse("frame * 2")->usesFrame());
    EXPECT_FALSE(FrameExpression::parse("sin(2)")->usesFrame());

    auto problem = [](const std::string& text) {
        auto e = FrameExpression::parse(text);
        return e.ok() ? std::string("(parsed)") : e.geterror();
    };
    EXPECT_EQ(problem("frame +"), "at column 8: expected a number, 'frame', a function or '(', found the end");
    EXPECT_EQ(problem("(1 + 2"), "at column 7: expected ')', found the end");
    EXPECT_NE(problem("foo(1)").find("unknown name 'foo'"), std::string::npos);
    EXPECT_NE(problem("min(1)").find("min takes 2 arguments"), std::string::npos);
    EXPECT_NE(problem("1 2").find("at column 3"), std::string::npos);
    EXPECT_EQ(problem(""), "empty expression");
    EXPECT_NE(problem(std::string(200, '(') + "1" + std::string(200, ')')).find("nested too deeply"),
              std::string::npos);

    auto div = FrameExpression::parse("1 / (frame - 3)");
    ASSERT_TRUE(div.ok());
    EXPECT_TRUE(div->evaluate(4).ok());
    auto bad = div->evaluate(3);
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.geterror().find("division by zero"), std::string::npos);
}

TEST(AnimationTest, JsonKeysAndExpressionsLoad) {
    auto l = loadGraphString(graphWithParams(R"({"z": {"keys": [[1, 0], [11, 2]], "interp": "linear"},
        "offset": {"expr": ["frame", "0", "frame * 2"]}, "mode": {"keys": [[1, "fbm"], [5, "turbulence"]]},
        "octaves": {"expr": "1 + frame / 2"}})"),
                             test::testNodes());
    ASSERT_TRUE(l.ok()) << l.message();
    Graph& g = *l.graph;
    const Node* n = g.findNode("n1");
    ASSERT_TRUE(n->animation("z"));
    EXPECT_TRUE(n->isAnimated());
    ParamSet p6 = n->paramSet(6);
    EXPECT_DOUBLE_EQ(p6.getFloat("z"), 1.0);
    EXPECT_EQ(p6.getVector("offset"), (std::vector<double>{6, 0, 12}));
    EXPECT_EQ(p6.getString("mode"), "turbulence");  // enums default to step
    EXPECT_EQ(p6.getInt("octaves"), 4);             // 1 + 3 rounds to 4
    EXPECT_EQ(n->paramSet(1).getString("mode"), "fbm");
    EXPECT_EQ(n->paramSet(40).getInt("octaves"), n->type->findParam("octaves")->max.value());  // clamped
    // The frame-less view reads the stand-in: the first key.
    EXPECT_DOUBLE_EQ(n->paramSet().getFloat("z"), 0.0);
}

TEST(AnimationTest, JsonErrorsNameThePointer) {
    struct Case {
        const char* params;
        const char* where;
        const char* words;
    };
    const Case cases[] = {
        {R"({"z": {"keys": [[1, 0], [1, 2]]}})", "/nodes/n1/params/z/keys/1/0", "must increase"},
        {R"({"z": {"keys": [[1, 0], [2, 1], ["x", 2]]}})", "/nodes/n1/params/z/keys/2/0", "frame number"},
        {R"({"alpha": {"keys": [[1, 2], [2, 1], [3, 99]]}})", "/nodes/n1/params/alpha/keys/2/1", "in [0.1, 16]"},
        {R"({"octaves": {"keys": [[1, 2.5]]}})", "/nodes/n1/params/octaves/keys/0/1", "expected int"},
        {R"({"z": {"keys": [[1, 0]], "interp": "cubic"}})", "/nodes/n1/params/z/interp", "\"smooth\""},
        {R"({"wrap": {"keys": [[1, true], [2, false]], "interp": "linear"}})", "/nodes/n1/params/wrap/interp", "step"},
        {R"({"z": {"expr": "frame * (2"}})", "/nodes/n1/params/z/expr", "at column 11"},
        {R"({"z": {"expr": 3}})", "/nodes/n1/params/z/expr", "expected an expression"},
        {R"({"offset": {"expr": ["frame", "1"]}})", "/nodes/n1/params/offset/expr", "array of 3 expressions"},
        {R"({"offset": {"expr": ["frame", "1", "sin("]}})", "/nodes/n1/params/offset/expr/2", "expression"},
        {R"({"z": {"keys": [[1, 0]], "expr": "1"}})", "/nodes/n1/params/z", "not both"},
        {R"({"z": {"kees": [[1, 0]]}})", "/nodes/n1/params/z/kees", "unknown key"},
        {R"({"z": {"keys": []}})", "/nodes/n1/params/z/keys", "non-empty"},
        {R"({"z": {"keys": [[1, 0, 3]]}})", "/nodes/n1/params/z/keys/0", "[frame, value]"},
        {R"({"mode": {"expr": "1"}})", "/nodes/n1/params/mode/expr", "cannot be driven by an expression"},
    };
    for (const Case& c : cases) {
        auto l = loadGraphString(graphWithParams(c.params), test::testNodes());
        ASSERT_FALSE(l.ok()) << c.params;
        ASSERT_EQ(l.problems.size(), 1u) << l.message();
        EXPECT_EQ(l.problems[0].where, c.where) << c.params << " → " << l.message();
        EXPECT_NE(l.problems[0].message.find(c.words), std::string::npos) << c.params << " → " << l.message();
    }
}

TEST(AnimationTest, RoundTripKeepsKeysAndExpressions) {
    auto l = loadGraphString(graphWithParams(R"J({"seed": 3, "z": {"keys": [[1, 0], [2.5, 0.125], [11, 2]],
        "interp": "smooth"}, "offset": {"expr": ["frame", "0", "sin(frame * 0.1)"]},
        "scale": {"keys": [[1, [1, 2]], [4, [3, 4]]]}, "wrap": {"keys": [[1, false], [3, true]]},
        "alpha": {"expr": "2 + mod(frame, 3)"}})J"),
                             test::testNodes());
    ASSERT_TRUE(l.ok()) << l.message();
    std::string saved = saveGraphString(*l.graph);
    EXPECT_NE(saved.find(R"("interp": "smooth")"), std::string::npos) << saved;
    EXPECT_NE(saved.find(R"([2.5, 0.125])"), std::string::npos) << saved;
    EXPECT_NE(saved.find(R"J("expr": "2 + mod(frame, 3)")J"), std::string::npos) << saved;
    auto again = loadGraphString(saved, test::testNodes());
    ASSERT_TRUE(again.ok()) << again.message() << "\n" << saved;
    EXPECT_TRUE(*again.graph == *l.graph);
    EXPECT_EQ(saveGraphString(*again.graph), saved);
    // Setting a static value drops the animation.
    Graph g = *l.graph;
    ASSERT_TRUE(g.setParam("n1", "z", 0.5).ok());
    EXPECT_EQ(g.findNode("n1")->animation("z"), nullptr);
    EXPECT_DOUBLE_EQ(g.findNode("n1")->paramSet(7).getFloat("z"), 0.5);
    EXPECT_FALSE(g == *l.graph);
}

TEST(AnimationTest, SetOverrideAcceptsKeysAndExpressions) {
    auto l = loadGraphString(graphWithParams("{}"), test::testNodes());
    ASSERT_TRUE(l.ok()) << l.message();
    Graph g = *l.graph;
    ASSERT_TRUE(applyParamOverride(g, R"(n1.z={"expr": "frame * 0.1"})").ok());
    EXPECT_DOUBLE_EQ(g.findNode("n1")->paramSet(20).getFloat("z"), 2.0);
    ASSERT_TRUE(applyParamOverride(g, R"(n1.alpha={"keys": [[0, 1], [10, 3]]})").ok());
    EXPECT_DOUBLE_EQ(g.findNode("n1")->paramSet(5).getFloat("alpha"), 2.0);
    auto bad = applyParamOverride(g, R"(n1.alpha={"keys": [[0, 1], [10, 300]]})");
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().kind, ErrorKind::Usage);
    EXPECT_NE(bad.geterror().find("/keys/1/1: expected"), std::string::npos) << bad.geterror();
}

TEST(AnimationTest, ExpressionFailingAtAFrameFailsThePlan) {
    auto l = loadGraphString(graphWithParams(R"J({"z": {"expr": "1 / (frame - 3)"}})J"), test::testNodes());
    ASSERT_TRUE(l.ok()) << l.message();
    Graph g = *l.graph;
    g.settings().frame = 2;
    EXPECT_TRUE(Plan::build(g).ok());
    g.settings().frame = 3;
    auto p = Plan::build(g);
    ASSERT_FALSE(p.ok());
    EXPECT_NE(p.geterror().find("/nodes/n1/params/z/expr: expression \"1 / (frame - 3)\" at frame 3: division by zero"),
              std::string::npos)
        << p.geterror();
}

namespace {

// noise → blur (static) blended under an animated constant: the shape of a typical shot.
Graph sequenceGraph(const NodeRegistry& reg) {
    Graph g(reg);
    g.settings().size = {32, 32};
    auto must = [](Status s) { ASSERT_TRUE(s.ok()) << s.geterror(); };
    must(g.addNode("noise", "tex"));
    must(g.setParam("tex", "seed", std::int64_t(7)));
    must(g.addNode("blur", "soft"));
    must(g.connect({"tex", ""}, "soft", "in"));
    must(g.addNode("constant", "fade"));
    ParamAnimation a;
    a.keys = {{1, std::vector<double>{1, 0, 0, 0.2}}, {10, std::vector<double>{0, 0, 1, 0.9}}};
    must(g.setAnimation("fade", "color", a));
    must(g.addNode("blend", "comp"));
    must(g.connect({"fade", ""}, "comp", "fg"));
    must(g.connect({"soft", ""}, "comp", "bg"));
    g.addOutput({"comp", ""});
    return g;
}

}  // namespace

TEST(AnimationTest, HashesChangeOnlyWhereValuesDo) {
    Graph g = sequenceGraph(test::testNodes());
    int tex = g.indexOf("tex"), soft = g.indexOf("soft"), fade = g.indexOf("fade"), comp = g.indexOf("comp");
    g.settings().frame = 1;
    auto h1 = computeNodeHashes(g);
    g.settings().frame = 5;
    auto h5 = computeNodeHashes(g);
    ASSERT_TRUE(h1.ok() && h5.ok());
    EXPECT_EQ((*h1)[tex], (*h5)[tex]);
    EXPECT_EQ((*h1)[soft], (*h5)[soft]);
    EXPECT_NE((*h1)[fade], (*h5)[fade]);
    EXPECT_NE((*h1)[comp], (*h5)[comp]);
    // Past the last key the value holds, and so does the hash: those frames share cache entries.
    g.settings().frame = 10;
    auto h10 = computeNodeHashes(g);
    g.settings().frame = 30;
    auto h30 = computeNodeHashes(g);
    EXPECT_EQ((*h10)[fade], (*h30)[fade]);
    EXPECT_EQ((*h10)[comp], (*h30)[comp]);
    // An animated node at a frame hashes like the same node with that value set statically.
    Graph s = sequenceGraph(test::testNodes());
    ASSERT_TRUE(s.setParam("fade", "color", std::vector<double>{0, 0, 1, 0.9}).ok());
    EXPECT_EQ((*computeNodeHashes(s))[fade], (*h10)[fade]);

    auto td = computeTimeDependence(g);
    ASSERT_TRUE(td.ok());
    EXPECT_FALSE((*td)[tex]);
    EXPECT_FALSE((*td)[soft]);
    EXPECT_TRUE((*td)[fade]);
    EXPECT_TRUE((*td)[comp]);
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    EXPECT_EQ(plan->timeDependent, (std::vector<bool>{false, false, true, true}));
    // Keys that never change the value are not animation.
    ParamAnimation flat;
    flat.keys = {{1, 0.5}, {9, 0.5}};
    ASSERT_TRUE(s.setAnimation("tex", "z", flat).ok());
    EXPECT_FALSE((*computeTimeDependence(s))[tex]);
}

TEST(AnimationTest, TimeVaryingTypesHashTheFrame) {
    NodeRegistry reg;
    NodeType clock;
    clock.name = "clock";
    clock.family = "test";
    clock.params = {boolParam("running", true, "")};
    clock.timeVarying = [](const ParamSet& p) { return p.getBool("running"); };
    ASSERT_TRUE(reg.add(clock));
    NodeType still;
    still.name = "still";
    still.family = "test";
    still.inputs = {{"in", false, ""}};
    ASSERT_TRUE(reg.add(still));
    Graph g(reg);
    ASSERT_TRUE(g.addNode("clock", "c").ok());
    ASSERT_TRUE(g.addNode("still", "s").ok());
    ASSERT_TRUE(g.connect({"c", ""}, "s", "in").ok());
    g.addOutput({"s", ""});
    auto h1 = computeNodeHashes(g);
    g.settings().frame = 2;
    auto h2 = computeNodeHashes(g);
    EXPECT_NE((*h1)[0], (*h2)[0]);
    EXPECT_NE((*h1)[1], (*h2)[1]);
    EXPECT_EQ(*computeTimeDependence(g), (std::vector<bool>{true, true}));
    ASSERT_TRUE(g.setParam("c", "running", false).ok());
    auto s2 = computeNodeHashes(g);
    g.settings().frame = 3;
    EXPECT_EQ((*s2)[0], (*computeNodeHashes(g))[0]);
    EXPECT_EQ(*computeTimeDependence(g), (std::vector<bool>{false, false}));
}

TEST(AnimationTest, CachedSequenceRunsTheStaticBranchOnce) {
    Graph g = sequenceGraph(test::testNodes());
    test::NullBackend backend;
    EvaluatorOptions cached;
    cached.cacheBytes = 64u << 20;
    Evaluator ev(backend, cached);
    for (int f = 1; f <= 10; ++f) {
        g.settings().frame = f;
        ASSERT_TRUE(ev.evaluate(g).ok());
    }
    const auto& counts = ev.executionCounts();
    EXPECT_EQ(counts.at("tex"), 1);
    EXPECT_EQ(counts.at("soft"), 1);
    EXPECT_EQ(counts.at("fade"), 10);
    EXPECT_EQ(counts.at("comp"), 10);

    // Without a cache everything runs every frame (what the cache saves).
    Evaluator off(backend);
    for (int f = 1; f <= 10; ++f) {
        g.settings().frame = f;
        ASSERT_TRUE(off.evaluate(g).ok());
    }
    EXPECT_EQ(off.executionCounts().at("tex"), 10);
}

// What `gouache render` does for a range: frame-dependent values go back to the pool, so the
// cache holds only the static branch, which still runs once.
TEST(AnimationTest, SequenceCacheKeepsOnlyStaticValues) {
    Graph g = sequenceGraph(test::testNodes());
    test::NullBackend backend;
    EvaluatorOptions o;
    o.cacheBytes = 64u << 20;
    o.cacheTimeDependent = false;
    Evaluator ev(backend, o);
    EvaluatorOptions all = o;
    all.cacheTimeDependent = true;
    Evaluator keepsAll(backend, all);
    for (int f = 1; f <= 10; ++f) {
        g.settings().frame = f;
        ASSERT_TRUE(ev.evaluate(g).ok());
        ASSERT_TRUE(keepsAll.evaluate(g).ok());
    }
    const auto& counts = ev.executionCounts();
    EXPECT_EQ(counts.at("tex"), 1);
    EXPECT_EQ(counts.at("soft"), 1);
    EXPECT_EQ(counts.at("fade"), 10);
    EXPECT_EQ(counts.at("comp"), 10);
    ASSERT_TRUE(ev.read({"comp", ""}).ok()) << "the last frame's output stays readable";
    EXPECT_EQ(ev.cache().entries(), 2u) << "tex and soft only";
    EXPECT_GE(keepsAll.cache().entries(), 2u + 9u) << "every earlier frame's output too";
}

GPU_TEST(AnimationTest, NoiseDrivenByAnExpressionMatchesTheStaticValue) {
    // On the GPU and in the fp64 reference: z = frame·0.25 at frame 3 is the z = 0.75 slice.
    auto make = [](const std::string& z) {
        auto l = loadGraphString(graphWithParams(R"({"scale": [3, 3], "z": )" + z + "}"), test::testNodes());
        EXPECT_TRUE(l.ok()) << l.message();
        return *l.graph;
    };
    Graph animated = make(R"({"expr": "frame * 0.25"})");
    Graph fixed = make("0.75");
    animated.settings().frame = 3;
    Evaluator ev(test::testBackend());
    ASSERT_TRUE(ev.evaluate(animated).ok());
    ImageF a = *ev.read({"n1", ""});
    ASSERT_TRUE(ev.evaluate(fixed).ok());
    ImageF b = *ev.read({"n1", ""});
    ASSERT_EQ(a.pixels.size(), b.pixels.size());
    EXPECT_EQ(a.pixels, b.pixels);
    animated.settings().frame = 1;
    ASSERT_TRUE(ev.evaluate(animated).ok());
    EXPECT_NE((*ev.read({"n1", ""})).pixels, b.pixels);  // another slice

    animated.settings().frame = 3;
    auto ra = evaluateReference(animated);
    auto rb = evaluateReference(fixed);
    ASSERT_TRUE(ra.ok() && rb.ok());
    EXPECT_EQ((*ra)[0].pixels, (*rb)[0].pixels);
}

TEST(AnimationTest, ShippedExampleIsAnimated) {
    auto l = loadGraphFile(std::string(GOUACHE_SOURCE_DIR) + "/graphs/animated-noise.json", builtinNodes());
    ASSERT_TRUE(l.ok()) << l.message();
    auto td = computeTimeDependence(*l.graph);
    ASSERT_TRUE(td.ok()) << td.geterror();
    bool someStatic = false, someAnimated = false;
    for (bool t : *td) (t ? someAnimated : someStatic) = true;
    EXPECT_TRUE(someStatic);
    EXPECT_TRUE(someAnimated);
}
