// Graph logic with no GL context: validation, pruning, ordering, lifetimes, hashes and the
// result cache, run against the recording NullBackend.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

void addConstant(Graph& g, const std::string& id, double r) {
    must(g.addNode("constant", id));
    must(g.setParam(id, "color", std::vector<double>{r, 0.5, 0.25, 1.0}));
}

void addOver(Graph& g, const std::string& id, const std::string& fg, const std::string& bg) {
    must(g.addNode("over", id));
    must(g.connect({fg}, id, "fg"));
    must(g.connect({bg}, id, "bg"));
}

// A chain of `n` over nodes, each with its own constant foreground: c0 → o1 → o2 → … → o<n>.
Graph chain(int n, bool sharedForeground = false) {
    Graph g(builtinNodes());
    g.settings().size = {8, 8};
    addConstant(g, "c0", 0.1);
    if (sharedForeground) addConstant(g, "fg", 0.9);
    std::string prev = "c0";
    for (int i = 1; i <= n; ++i) {
        std::string fg = sharedForeground ? "fg" : "f" + std::to_string(i);
        if (!sharedForeground) addConstant(g, fg, 0.01 * i);
        std::string id = "o" + std::to_string(i);
        addOver(g, id, fg, prev);
        prev = id;
    }
    g.addOutput({prev});
    return g;
}

std::vector<std::string> stepIds(const Graph& g, const Plan& p) {
    std::vector<std::string> ids;
    for (const auto& s : p.steps) ids.push_back(g.nodes()[s.node].id);
    return ids;
}

}  // namespace

TEST(Validation, ReportsCycleNamingEveryNode) {
    Graph g(builtinNodes());
    addConstant(g, "c", 0.5);
    must(g.addNode("over", "a"));
    must(g.addNode("over", "b"));
    must(g.addNode("over", "d"));
    must(g.connect({"b"}, "a", "fg"));
    must(g.connect({"c"}, "a", "bg"));
    must(g.connect({"d"}, "b", "fg"));
    must(g.connect({"c"}, "b", "bg"));
    must(g.connect({"a"}, "d", "fg"));
    must(g.connect({"c"}, "d", "bg"));
    g.addOutput({"a"});
    auto problems = g.validate();
    ASSERT_EQ(problems.size(), 1u);
    const std::string& m = problems[0].message;
    EXPECT_NE(m.find("cycle"), std::string::npos) << m;
    for (const char* id : {"a", "b", "d"}) EXPECT_NE(m.find(id), std::string::npos) << m;
    EXPECT_EQ(m.find("c ->"), std::string::npos) << "c is not on the cycle: " << m;
    EXPECT_EQ(problems[0].where.rfind("/nodes/", 0), 0u);
    EXPECT_FALSE(Plan::build(g).ok());
}

TEST(Validation, ReportsEveryStructuralProblemWithItsPointer) {
    Graph g(builtinNodes());
    must(g.addNode("over", "comp"));
    must(g.connect({"ghost"}, "comp", "fg"));  // dangling; bg missing
    must(g.addNode("constant", "c"));
    must(g.addNode("over", "bad_port"));
    must(g.connect({"c", "nope"}, "bad_port", "fg"));
    must(g.connect({"c"}, "bad_port", "bg"));
    g.addOutput({"comp"});
    g.addOutput({"missing"});
    auto problems = g.validate();
    std::set<std::string> where;
    for (const auto& p : problems) where.insert(p.where);
    EXPECT_TRUE(where.count("/nodes/comp/inputs/fg"));
    EXPECT_TRUE(where.count("/nodes/comp/inputs"));
    EXPECT_TRUE(where.count("/nodes/bad_port/inputs/fg"));
    EXPECT_TRUE(where.count("/outputs/1"));
    EXPECT_EQ(problems.size(), 4u);
}

TEST(Validation, ApiRejectsBadParamsNamingThem) {
    Graph g(builtinNodes());
    must(g.addNode("constant", "c"));
    auto s = g.setParam("c", "width", std::int64_t(-5));
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.geterror().find("/nodes/c/params/width"), std::string::npos) << s.geterror();
    EXPECT_NE(s.geterror().find("found"), std::string::npos);
    EXPECT_FALSE(g.setParam("c", "colour", std::vector<double>{1, 1, 1, 1}).ok());
    EXPECT_FALSE(g.setParam("c", "color", std::string("red")).ok());
    EXPECT_FALSE(g.addNode("blurr", "b").ok());
    EXPECT_FALSE(g.addNode("constant", "c").ok()) << "duplicate id";
    EXPECT_FALSE(g.addNode("constant", "a.b").ok()) << "dots are reserved for node.port";
    EXPECT_FALSE(g.connect({"c"}, "c", "nope").ok());
}

TEST(Plan, DeadBranchesNeverExecute) {
    Graph g(builtinNodes());
    g.settings().size = {8, 8};
    addConstant(g, "bg", 0.2);
    addConstant(g, "fg", 0.7);
    addOver(g, "live", "fg", "bg");
    addConstant(g, "dead_c", 0.3);
    addOver(g, "dead_over", "dead_c", "bg");  // shares bg with the live branch, but is not requested
    addOver(g, "dead_tail", "fg", "dead_over");
    g.addOutput({"live"});

    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    auto ids = stepIds(g, *plan);
    EXPECT_EQ(ids.size(), 3u);
    for (const char* dead : {"dead_c", "dead_over", "dead_tail"})
        EXPECT_EQ(std::count(ids.begin(), ids.end(), dead), 0) << dead;
    EXPECT_EQ(plan->skipped.size(), 3u);
    for (const auto& s : plan->skipped) EXPECT_EQ(s.reason, SkipReason::Unreachable);

    test::NullBackend backend;
    Evaluator ev(backend, test::unfused());
    must(ev.evaluate(g));
    EXPECT_EQ(ev.executionCounts().count("dead_c"), 0u);
    EXPECT_EQ(ev.executionCounts().count("dead_over"), 0u);
    EXPECT_EQ(ev.executionCounts().count("dead_tail"), 0u);
    EXPECT_EQ(ev.executionCounts().at("live"), 1);
    EXPECT_EQ(backend.stats().passes, 3u);
}

TEST(Plan, InputsComeBeforeTheirConsumers) {
    Graph g = chain(5);
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok());
    std::map<int, std::size_t> position;
    for (std::size_t s = 0; s < plan->steps.size(); ++s) position[plan->steps[s].node] = s;
    for (const auto& step : plan->steps)
        for (const auto& in : step.inputs)
            if (in) EXPECT_LT(position.at(in->node), position.at(step.node));
    EXPECT_EQ(plan->steps.size(), 11u);
}

TEST(Plan, TwentyChainPeaksAtThreeLiveTexturesWithoutCache) {
    for (bool shared : {false, true}) {
        Graph g = chain(20, shared);
        auto plan = Plan::build(g);
        ASSERT_TRUE(plan.ok()) << plan.geterror();
        EXPECT_LE(plan->peakLiveTextures, 3) << "shared=" << shared;

        test::NullBackend backend;
        Evaluator ev(backend, test::unfused());  // cache off
        must(ev.evaluate(g));
        EXPECT_LE(ev.lastStats().peakLiveTextures, 3) << "shared=" << shared;
        EXPECT_EQ(ev.lastStats().passes, shared ? 22u : 41u);
        // Everything but the requested output is back in the pool.
        EXPECT_EQ(backend.stats().liveTextures, 1);
        // The pool reuses: far fewer textures exist than values were made.
        EXPECT_LE(backend.stats().texturesCreated, 3u);
    }
}

TEST(Hash, ChangesWithWhatMattersOnly) {
    Graph g(builtinNodes());
    addConstant(g, "a", 0.1);
    addConstant(g, "b", 0.9);
    addOver(g, "ab", "a", "b");
    addConstant(g, "other", 0.4);
    g.addOutput({"ab"});
    auto base = computeNodeHashes(g);
    ASSERT_TRUE(base.ok()) << base.geterror();
    const int iab = g.indexOf("ab"), iother = g.indexOf("other"), ia = g.indexOf("a");

    Graph swapped = g;
    must(swapped.connect({"b"}, "ab", "fg"));
    must(swapped.connect({"a"}, "ab", "bg"));
    EXPECT_NE((*computeNodeHashes(swapped))[iab], (*base)[iab]) << "swap inputs → hash changes";

    Graph tweaked = g;
    must(tweaked.setParam("a", "color", std::vector<double>{0.1, 0.5, 0.25, 0.5}));
    auto th = *computeNodeHashes(tweaked);
    EXPECT_NE(th[ia], (*base)[ia]);
    EXPECT_NE(th[iab], (*base)[iab]) << "upstream change reaches downstream";
    EXPECT_EQ(th[iother], (*base)[iother]) << "unrelated node keeps its hash";

    Graph defaults = g;
    must(defaults.setParam("other", "premultiplied", false));  // the default value, set explicitly
    EXPECT_EQ((*computeNodeHashes(defaults))[iother], (*base)[iother]);

    Graph half = g;
    half.settings().format = gpu::Format::RGBA16F;
    EXPECT_NE((*computeNodeHashes(half))[ia], (*base)[ia]) << "working format is part of the hash";

    Graph bigger = g;
    bigger.settings().size = {512, 512};
    EXPECT_NE((*computeNodeHashes(bigger))[ia], (*base)[ia]) << "output size is part of the hash";
    EXPECT_EQ(*computeNodeHashes(g), *base) << "hashes are deterministic";
}

TEST(Cache, UnchangedGraphRunsZeroPassesAndAParamChangeRerunsOnlyDownstream) {
    Graph g(builtinNodes());
    g.settings().size = {8, 8};
    addConstant(g, "c0", 0.1);
    addConstant(g, "f1", 0.2);
    addOver(g, "o1", "f1", "c0");
    addConstant(g, "f2", 0.3);
    addOver(g, "o2", "f2", "o1");
    addConstant(g, "f3", 0.4);
    addOver(g, "o3", "f3", "o2");
    g.addOutput({"o3"});

    test::NullBackend backend;
    Evaluator ev(backend, test::unfused(64 << 20));
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 7u);

    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 0u) << "unchanged graph: everything from the cache";
    EXPECT_TRUE(ev.lastStats().executedNodes.empty());

    must(g.setParam("f2", "color", std::vector<double>{1, 0, 0, 1}));
    must(ev.evaluate(g));
    auto run = ev.lastStats().executedNodes;
    std::sort(run.begin(), run.end());
    EXPECT_EQ(run, (std::vector<std::string>{"f2", "o2", "o3"}));
    EXPECT_EQ(ev.lastStats().passes, 3u);
    auto plan = ev.lastPlan();
    ASSERT_NE(plan, nullptr);
    std::map<std::string, SkipReason> why;
    for (const auto& s : plan->skipped) why[g.nodes()[s.node].id] = s.reason;
    EXPECT_EQ(why, (std::map<std::string, SkipReason>{{"o1", SkipReason::CacheHit},
                                                      {"f3", SkipReason::CacheHit},
                                                      {"c0", SkipReason::CoveredByCache},
                                                      {"f1", SkipReason::CoveredByCache}}));

    // Changing it back finds the old results still cached.
    must(g.setParam("f2", "color", std::vector<double>{0.3, 0.5, 0.25, 1.0}));
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 0u);
}

TEST(Cache, BudgetEvictsLeastRecentlyUsed) {
    test::NullBackend backend;
    const std::size_t texBytes = 8 * 8 * 16;
    ResultCache cache(backend, 2 * texBytes);
    auto t1 = *backend.acquireTexture({8, 8}, gpu::Format::RGBA32F);
    auto t2 = *backend.acquireTexture({8, 8}, gpu::Format::RGBA32F);
    auto t3 = *backend.acquireTexture({8, 8}, gpu::Format::RGBA32F);
    cache.put(1, t1);
    cache.put(2, t2);
    auto again = cache.take(1);  // 1 becomes most recently used once put back
    ASSERT_TRUE(again);
    cache.put(1, *again);
    cache.put(3, t3);
    EXPECT_TRUE(cache.contains(1));
    EXPECT_FALSE(cache.contains(2));
    EXPECT_TRUE(cache.contains(3));
    EXPECT_EQ(cache.bytes(), 2 * texBytes);
    EXPECT_EQ(cache.evictions(), 1u);
    EXPECT_EQ(backend.stats().liveTextures, 2);
}

TEST(Cache, OffMeansEverythingReturnsToThePool) {
    Graph g = chain(3);
    test::NullBackend backend;
    Evaluator ev(backend, test::unfused());
    must(ev.evaluate(g));
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 7u) << "without a cache every evaluation runs";
    EXPECT_EQ(ev.cache().entries(), 0u);
}

TEST(Plan, SizeRules) {
    Graph g(test::testNodes());
    g.settings().size = {40, 30};
    must(g.addNode("constant", "gen"));  // graph size
    must(g.addNode("constant", "small"));
    must(g.setParam("small", "width", std::int64_t(10)));  // 10 x graph height
    addOver(g, "o", "gen", "small");                       // over takes bg's size
    g.addOutput({"o"});
    g.addOutput({"gen"});
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    EXPECT_EQ(plan->value({g.indexOf("gen"), 0})->size, (Size{40, 30}));
    EXPECT_EQ(plan->value({g.indexOf("small"), 0})->size, (Size{10, 30}));
    EXPECT_EQ(plan->value({g.indexOf("o"), 0})->size, (Size{10, 30}));
}

TEST(Plan, ReferenceEvaluatorRunsTheSameGraph) {
    Graph g(builtinNodes());
    g.settings().size = {4, 4};
    addConstant(g, "bg", 0.2);
    must(g.addNode("constant", "fg"));
    must(g.setParam("fg", "color", std::vector<double>{1, 0.5, 0, 0.5}));
    addOver(g, "o", "fg", "bg");
    g.addOutput({"o"});
    auto ref = evaluateReference(g);
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    ASSERT_EQ(ref->size(), 1u);
    const double* p = (*ref)[0].at(1, 1);
    EXPECT_DOUBLE_EQ(p[0], 0.5 + 0.2 * 0.5);
    EXPECT_DOUBLE_EQ(p[1], 0.25 + 0.5 * 0.5);
    EXPECT_DOUBLE_EQ(p[3], 1.0);
}

namespace {

// A test node: out = a (+ b when weight_b > 0); `fold` makes it forward `a` unchanged.
const NodeRegistry& foldingNodes() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        NodeType t;
        t.name = "mix_test";
        t.family = "test";
        t.inputs = {{"a", false, ""}, {"b", true, ""}};
        t.params = {floatParam("weight_b", 1, 0, 1, ""), boolParam("fold", false, "")};
        t.inputsNeeded = [](const SizeContext& c) {
            return std::vector<bool>{true, c.params.getFloat("weight_b") > 0};
        };
        t.passthrough = [](const SizeContext& c) -> std::optional<int> {
            if (c.params.getBool("fold")) return 0;
            return std::nullopt;
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            gpu::PassDesc p;
            p.fragmentSource = "void main() { o_color = vec4(0); }";
            p.target = c.output();
            return c.runPass(p);
        };
        reg.add(std::move(t));
        return reg;
    }();
    return r;
}

}  // namespace

TEST(Plan, InputsAConsumerDoesNotNeedNeverRunAndLeaveTheHash) {
    Graph g(foldingNodes());
    g.settings().size = {8, 8};
    addConstant(g, "a", 0.1);
    addConstant(g, "b", 0.2);
    must(g.addNode("mix_test", "m"));
    must(g.connect({"a"}, "m", "a"));
    must(g.connect({"b"}, "m", "b"));
    must(g.setParam("m", "weight_b", 0.0));
    g.addOutput({"m"});
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    EXPECT_EQ(stepIds(g, *plan), (std::vector<std::string>{"a", "m"}));
    ASSERT_EQ(plan->skipped.size(), 1u);
    EXPECT_EQ(plan->skipped[0].reason, SkipReason::NotNeeded);

    test::NullBackend backend;
    Evaluator ev(backend, test::unfused());
    must(ev.evaluate(g));
    EXPECT_EQ(ev.executionCounts().count("b"), 0u) << "zero weight: b never executes";

    // b does not reach m's hash while it is not needed.
    auto h1 = *computeNodeHashes(g);
    must(g.setParam("b", "color", std::vector<double>{1, 1, 1, 1}));
    auto h2 = *computeNodeHashes(g);
    EXPECT_EQ(h1[g.indexOf("m")], h2[g.indexOf("m")]);
    must(g.setParam("m", "weight_b", 0.5));
    EXPECT_NE((*computeNodeHashes(g))[g.indexOf("m")], h2[g.indexOf("m")]);
}

TEST(Plan, FoldedNodesRunNothingAndTheirConsumersReadTheInput) {
    Graph g(foldingNodes());
    g.settings().size = {8, 8};
    addConstant(g, "a", 0.1);
    addConstant(g, "b", 0.2);
    must(g.addNode("mix_test", "m"));
    must(g.connect({"a"}, "m", "a"));
    must(g.connect({"b"}, "m", "b"));
    must(g.setParam("m", "fold", true));
    addConstant(g, "fg", 0.7);
    addOver(g, "o", "fg", "m");
    g.addOutput({"o"});
    g.addOutput({"m"});  // a folded node can still be read as an output
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    auto ids = stepIds(g, *plan);
    EXPECT_EQ(std::count(ids.begin(), ids.end(), "m"), 0);
    EXPECT_EQ(std::count(ids.begin(), ids.end(), "b"), 0);
    std::map<std::string, SkipReason> why;
    for (const auto& s : plan->skipped) why[g.nodes()[s.node].id] = s.reason;
    EXPECT_EQ(why["m"], SkipReason::Folded);
    EXPECT_EQ(why["b"], SkipReason::NotNeeded);
    const PlanStep& over = plan->steps.back();
    ASSERT_TRUE(over.inputs[1].has_value());
    EXPECT_EQ(over.inputs[1]->node, g.indexOf("a")) << "o reads a directly";

    test::NullBackend backend;
    Evaluator ev(backend, test::unfused());
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 3u);  // a, fg, o
    EXPECT_TRUE(ev.read({"m"}).ok());
    EXPECT_TRUE(ev.read({"o"}).ok());
    EXPECT_EQ(backend.stats().liveTextures, 2) << "held: o and a (as m)";
}

TEST(Plan, ZeroOpacityBlendsFoldOntoTheirBackground) {
    for (const char* type : {"over", "blend", "porter_duff", "blend_equation"}) {
        Graph g(builtinNodes());
        g.settings().size = {8, 8};
        addConstant(g, "fg", 0.9);
        addConstant(g, "bg", 0.1);
        must(g.addNode(type, "b"));
        must(g.connect({"fg"}, "b", "fg"));
        must(g.connect({"bg"}, "b", "bg"));
        must(g.setParam("b", "opacity", 0.0));
        g.addOutput({"b"});
        test::NullBackend backend;
        Evaluator ev(backend, test::unfused());
        must(ev.evaluate(g));
        EXPECT_EQ(ev.lastStats().executedNodes, (std::vector<std::string>{"bg"})) << type;
        std::map<std::string, SkipReason> why;
        for (const auto& s : ev.lastPlan()->skipped) why[g.nodes()[s.node].id] = s.reason;
        EXPECT_EQ(why["b"], SkipReason::Folded) << type;
        EXPECT_EQ(why["fg"], SkipReason::NotNeeded) << type;
    }
}

// A plan the device cannot hold is refused before any pass: an image larger than its largest
// texture (naming the node), or a peak beyond its memory or the caller's limit.
TEST(Plan, PlansBeyondTheDeviceAreRefusedBeforeAnyPass) {
    Graph g = chain(5);
    g.settings().size = {300, 200};
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    EXPECT_TRUE(checkPlanFits(g, *plan, {}).ok());
    gpu::DeviceLimits small;
    small.maxTextureSide = 256;
    Status side = checkPlanFits(g, *plan, small);
    ASSERT_FALSE(side.ok());
    EXPECT_EQ(side.error().kind, ErrorKind::InvalidGraph);
    EXPECT_NE(side.error().message.find("is 300x200, larger than the largest texture this device takes (256 a side)"),
              std::string::npos)
        << side.error().message;
    EXPECT_EQ(side.error().message.rfind("/nodes/", 0), 0u) << side.error().message;
    small.maxTextureSide = 300;
    EXPECT_TRUE(checkPlanFits(g, *plan, small).ok());
    gpu::DeviceLimits memory;
    memory.memoryBytes = plan->peakLiveBytes;
    EXPECT_TRUE(checkPlanFits(g, *plan, memory).ok());
    memory.memoryBytes = plan->peakLiveBytes - 1;
    memory.memorySource = "the test's limit";
    Status over = checkPlanFits(g, *plan, memory);
    ASSERT_FALSE(over.ok());
    EXPECT_NE(over.error().message.find("more than the"), std::string::npos) << over.error().message;
    EXPECT_NE(over.error().message.find("the test's limit"), std::string::npos) << over.error().message;

    // Through the evaluator, held to its own plan's peak: over it, nothing runs.
    EvaluatorOptions eo = test::unfused();
    std::size_t peak = 0;
    {
        test::NullBackend probe;
        Evaluator ev(probe, eo);
        ASSERT_TRUE(ev.evaluate(g).ok());
        peak = ev.lastPlan()->peakLiveBytes;
    }
    test::NullBackend backend;
    eo.memoryLimit = peak - 1;
    Evaluator ev(backend, eo);
    Status st = ev.evaluate(g);
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
    EXPECT_EQ(backend.stats().passes, 0u);
    EXPECT_EQ(backend.stats().texturesCreated, 0u);
    eo.memoryLimit = peak;
    Evaluator fits(backend, eo);
    EXPECT_TRUE(fits.evaluate(g).ok());
}
