// JSON <-> Graph: round trips, every problem with its JSON pointer, --set overrides. No GL.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

const char* kExample = R"({
  "format": "gouache-graph",
  "version": 1,
  "settings": { "width": 320, "height": 200, "working_format": "float" },
  "comment": "the over example",
  "nodes": {
    "bg":   { "type": "constant", "params": { "color": [0.1, 0.2, 0.3, 1.0] } },
    "fg":   { "type": "constant", "comment": "half-size, half-transparent",
              "params": { "color": [1, 0.5, 0, 0.5], "width": 128, "height": 128, "premultiplied": true } },
    "comp": { "type": "over", "inputs": { "fg": "fg", "bg": "bg" } },
    "save": { "type": "write", "inputs": { "in": "comp" },
              "params": { "path": "over.exr", "datatype": "half" } }
  },
  "outputs": ["save", "comp.out"]
})";

// A minimal valid graph around one extra node snippet (which may be broken on purpose).
std::string graphWith(const std::string& nodes, const std::string& extraTop = "") {
    return R"({ "format": "gouache-graph", "version": 1, )" + extraTop + R"( "nodes": { )" + nodes +
           R"( }, "outputs": [] })";
}

GraphLoad load(const std::string& text) { return loadGraphString(text, builtinNodes(), ".", "test.json"); }

const Problem* findProblem(const GraphLoad& r, const std::string& where) {
    for (const Problem& p : r.problems)
        if (p.where == where) return &p;
    return nullptr;
}

bool contains(const std::string& haystack, const std::string& needle) {
    return haystack.find(needle) != std::string::npos;
}

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
    return s;
}

// A folder of its own per test, removed afterwards.
class TempDir {
public:
    TempDir() {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        path_ = fs::temp_directory_path() /
                ("gouache-ser-" + std::to_string(::getpid()) + "-" + std::string(info ? info->name() : "x"));
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path_, ec);
    }
    const fs::path& path() const { return path_; }

private:
    fs::path path_;
};

void writeText(const fs::path& p, const std::string& text) {
    std::ofstream f(p, std::ios::binary);
    f << text;
}

TEST(Serialization, LoadsTheExample) {
    GraphLoad r = load(kExample);
    ASSERT_TRUE(r.ok()) << r.message();
    const Graph& g = *r.graph;
    ASSERT_EQ(g.nodes().size(), 4u);
    EXPECT_EQ(g.nodes()[0].id, "bg");  // file order is graph order
    EXPECT_EQ(g.nodes()[3].id, "save");
    EXPECT_EQ(g.settings().size, (Size{320, 200}));
    EXPECT_EQ(g.settings().format, gpu::Format::RGBA32F);

    const Node* fg = g.findNode("fg");
    ASSERT_NE(fg, nullptr);
    EXPECT_EQ(fg->type->name, "constant");
    EXPECT_EQ(fg->paramSet().getInt("width"), 128);
    EXPECT_TRUE(fg->paramSet().getBool("premultiplied"));
    auto color = fg->paramSet().getColor("color");
    EXPECT_EQ(color[1], 0.5);
    EXPECT_EQ(color[3], 0.5);

    const Node* comp = g.findNode("comp");
    ASSERT_NE(comp, nullptr);
    ASSERT_NE(comp->inputFor("fg"), nullptr);
    EXPECT_EQ(comp->inputFor("fg")->node, "fg");
    ASSERT_EQ(g.markedOutputs().size(), 2u);
    EXPECT_EQ(g.markedOutputs()[1], (PortRef{"comp", "out"}));
}

TEST(Serialization, RoundTripIsStable) {
    GraphLoad first = load(kExample);
    ASSERT_TRUE(first.ok()) << first.message();
    std::string saved = saveGraphString(*first.graph);

    GraphLoad second = load(saved);
    ASSERT_TRUE(second.ok()) << second.message() << "\n" << saved;
    EXPECT_TRUE(*first.graph == *second.graph) << saved;
    EXPECT_EQ(saveGraphString(*second.graph), saved);
}

TEST(Serialization, CanonicalForm) {
    GraphLoad r = load(kExample);
    ASSERT_TRUE(r.ok()) << r.message();
    std::string saved = saveGraphString(*r.graph);
    auto j = nlohmann::ordered_json::parse(saved);

    std::vector<std::string> top;
    for (const auto& [k, v] : j.items()) top.push_back(k);
    EXPECT_EQ(top, (std::vector<std::string>{"format", "version", "settings", "nodes", "outputs"}));
    EXPECT_EQ(j["format"], "gouache-graph");
    EXPECT_EQ(j["version"], 1);
    EXPECT_EQ(j["settings"]["width"], 320);
    EXPECT_EQ(j["settings"]["working_format"], "float");

    std::vector<std::string> ids;
    for (const auto& [k, v] : j["nodes"].items()) ids.push_back(k);
    EXPECT_EQ(ids, (std::vector<std::string>{"bg", "fg", "comp", "save"}));

    // Only explicitly set params, in set order; no empty sections; comments are not kept.
    std::vector<std::string> fgParams;
    for (const auto& [k, v] : j["nodes"]["fg"]["params"].items()) fgParams.push_back(k);
    EXPECT_EQ(fgParams, (std::vector<std::string>{"color", "width", "height", "premultiplied"}));
    EXPECT_FALSE(j["nodes"]["bg"].contains("inputs"));
    EXPECT_FALSE(j["nodes"]["comp"].contains("params"));
    EXPECT_FALSE(j["nodes"]["fg"].contains("comment"));
    EXPECT_FALSE(j.contains("comment"));
    EXPECT_EQ(j["nodes"]["comp"]["inputs"]["fg"], "fg");
    EXPECT_EQ(j["outputs"], nlohmann::ordered_json::parse(R"(["save", "comp.out"])"));
    // Colours stay on one line.
    EXPECT_TRUE(contains(saved, "[0.1, 0.2, 0.3, 1.0]")) << saved;
    EXPECT_EQ(saved.back(), '\n');
}

TEST(Serialization, SaveOmitsOutputsWhenNoneAreMarked) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("constant", "c").ok());
    ASSERT_TRUE(g.addNode("write", "w").ok());
    ASSERT_TRUE(g.connect(PortRef{"c", ""}, "w", "in").ok());
    ASSERT_TRUE(g.setParam("w", "path", std::string("x.exr")).ok());
    std::string saved = saveGraphString(g);
    auto j = nlohmann::ordered_json::parse(saved);
    EXPECT_FALSE(j.contains("outputs"));
    EXPECT_FALSE(j["nodes"]["c"].contains("params"));
    // Settings are always written in full.
    EXPECT_EQ(j["settings"]["width"], 256);
    EXPECT_EQ(j["settings"]["height"], 256);
    EXPECT_EQ(j["settings"]["working_format"], "float");

    GraphLoad back = load(saved);
    ASSERT_TRUE(back.ok()) << back.message();
    EXPECT_TRUE(g == *back.graph);
}

TEST(Serialization, DoublesRoundTripBitIdentically) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("constant", "c").ok());
    std::vector<double> color{0.1 + 0.2, 1.0 / 3.0, 1e-300, 0.999999999999999889};
    ASSERT_TRUE(g.setParam("c", "color", color).ok());
    g.settings().format = gpu::Format::RGBA16F;
    g.settings().size = {17, 9};
    g.addOutput(PortRef{"c", ""});

    std::string saved = saveGraphString(g);
    GraphLoad r = load(saved);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_TRUE(g == *r.graph) << saved;
    auto back = r.graph->findNode("c")->paramSet().getVector("color");
    ASSERT_EQ(back.size(), 4u);
    for (std::size_t i = 0; i < 4; ++i) EXPECT_EQ(std::memcmp(&back[i], &color[i], sizeof(double)), 0) << i;
    EXPECT_EQ(saveGraphString(*r.graph), saved);
}

TEST(Serialization, CollectsEveryProblem) {
    // A cycle (loopA -> loopB -> loopA), an unknown type and an out-of-range param at once.
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant", "params": { "width": -5 } },
        "x": { "type": "blurr" },
        "loopA": { "type": "over", "inputs": { "fg": "loopB", "bg": "c" } },
        "loopB": { "type": "over", "inputs": { "fg": "loopA", "bg": "c" } })"));
    EXPECT_FALSE(r.ok());
    EXPECT_FALSE(r.graph.has_value());
    EXPECT_EQ(r.kind, ErrorKind::InvalidGraph);

    const Problem* type = findProblem(r, "/nodes/x/type");
    ASSERT_NE(type, nullptr) << r.message();
    EXPECT_TRUE(contains(type->message, "unknown node type 'blurr'")) << type->message;
    EXPECT_TRUE(contains(type->message, "known types:")) << type->message;
    EXPECT_TRUE(contains(type->message, "constant")) << type->message;

    const Problem* width = findProblem(r, "/nodes/c/params/width");
    ASSERT_NE(width, nullptr) << r.message();
    EXPECT_TRUE(contains(width->message, "expected")) << width->message;
    EXPECT_TRUE(contains(width->message, "-5")) << width->message;

    bool cycle = false;
    for (const Problem& p : r.problems)
        if (contains(lower(p.message), "cycle") && contains(p.line(), "loopA") && contains(p.line(), "loopB"))
            cycle = true;
    EXPECT_TRUE(cycle) << r.message();

    // message() is one line per problem.
    const std::string message = r.message();
    EXPECT_EQ(std::count(message.begin(), message.end(), '\n') + 1, std::ptrdiff_t(r.problems.size()));
}

TEST(Serialization, OutOfRangeAbove) {
    GraphLoad r = load(graphWith(R"("c": { "type": "constant", "params": { "width": 100000 } })"));
    ASSERT_NE(findProblem(r, "/nodes/c/params/width"), nullptr) << r.message();
}

TEST(Serialization, WrongValueTypeSaysExpectedAndFound) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant", "params": { "color": "red", "width": 2.5, "premultiplied": 1 } })"));
    EXPECT_FALSE(r.ok());
    const Problem* color = findProblem(r, "/nodes/c/params/color");
    ASSERT_NE(color, nullptr) << r.message();
    EXPECT_TRUE(contains(color->message, "expected")) << color->message;
    EXPECT_TRUE(contains(color->message, "found")) << color->message;
    EXPECT_EQ(color->message, "expected color (array of 3 or 4 numbers), found string \"red\"");
    ASSERT_NE(findProblem(r, "/nodes/c/params/width"), nullptr) << r.message();
    ASSERT_NE(findProblem(r, "/nodes/c/params/premultiplied"), nullptr) << r.message();

    GraphLoad wrongLength = load(graphWith(R"("c": { "type": "constant", "params": { "color": [1, 2] } })"));
    ASSERT_NE(findProblem(wrongLength, "/nodes/c/params/color"), nullptr) << wrongLength.message();
    GraphLoad notNumbers = load(graphWith(R"("c": { "type": "constant", "params": { "color": [1, 0, "x", 1] } })"));
    ASSERT_NE(findProblem(notNumbers, "/nodes/c/params/color"), nullptr) << notNumbers.message();
}

TEST(Serialization, LenientConversions) {
    // An integral float is an int, and an RGB colour gets alpha 1.
    GraphLoad r = load(R"({ "format": "gouache-graph", "version": 1,
                            "nodes": { "c": { "type": "constant", "params": { "width": 3.0, "color": [1, 0.5, 0] } } },
                            "outputs": ["c"] })");
    ASSERT_TRUE(r.ok()) << r.message();
    const Node* c = r.graph->findNode("c");
    EXPECT_EQ(c->paramSet().getInt("width"), 3);
    auto color = c->paramSet().getColor("color");
    EXPECT_EQ(color[0], 1.0);
    EXPECT_EQ(color[3], 1.0);
}

TEST(Serialization, UnknownPort) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant" },
        "comp": { "type": "over", "inputs": { "fgg": "c", "bg": "c" } })"));
    const Problem* p = findProblem(r, "/nodes/comp/inputs/fgg");
    ASSERT_NE(p, nullptr) << r.message();
    EXPECT_TRUE(contains(p->message, "'fgg'")) << p->message;
    EXPECT_TRUE(contains(p->message, "fg, bg")) << p->message;
}

TEST(Serialization, UnknownParam) {
    GraphLoad r = load(graphWith(R"("c": { "type": "constant", "params": { "colour": [1, 1, 1, 1] } })"));
    const Problem* p = findProblem(r, "/nodes/c/params/colour");
    ASSERT_NE(p, nullptr) << r.message();
    EXPECT_TRUE(contains(p->message, "'colour'")) << p->message;
    EXPECT_TRUE(contains(p->message, "color")) << p->message;
}

TEST(Serialization, DanglingLink) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant" },
        "comp": { "type": "over", "inputs": { "fg": "nope", "bg": "c" } })"));
    const Problem* p = findProblem(r, "/nodes/comp/inputs/fg");
    ASSERT_NE(p, nullptr) << r.message();
    EXPECT_TRUE(contains(p->message, "nope")) << p->message;
}

TEST(Serialization, LinkToUnknownTypeIsNotAlsoDangling) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constnat" },
        "comp": { "type": "over", "inputs": { "fg": "c", "bg": "c" } })"));
    EXPECT_NE(findProblem(r, "/nodes/c/type"), nullptr) << r.message();
    EXPECT_EQ(findProblem(r, "/nodes/comp/inputs/fg"), nullptr) << r.message();
}

TEST(Serialization, BadLinkSyntax) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant" },
        "comp": { "type": "over", "inputs": { "fg": 3, "bg": "c." } })"));
    EXPECT_NE(findProblem(r, "/nodes/comp/inputs/fg"), nullptr) << r.message();
    EXPECT_NE(findProblem(r, "/nodes/comp/inputs/bg"), nullptr) << r.message();
}

TEST(Serialization, VersionAndFormat) {
    GraphLoad v2 = load(R"({ "format": "gouache-graph", "version": 2, "nodes": {} })");
    const Problem* p = findProblem(v2, "/version");
    ASSERT_NE(p, nullptr) << v2.message();
    EXPECT_EQ(p->message, "this Gouache reads version 1; found version 2");
    EXPECT_EQ(v2.problems.size(), 1u) << v2.message();

    GraphLoad missing = load(R"({ "nodes": {} })");
    EXPECT_NE(findProblem(missing, "/format"), nullptr) << missing.message();
    EXPECT_NE(findProblem(missing, "/version"), nullptr) << missing.message();

    GraphLoad other = load(R"({ "format": "something-else", "version": 1, "nodes": {} })");
    EXPECT_NE(findProblem(other, "/format"), nullptr) << other.message();

    GraphLoad notObject = load("[1, 2]");
    ASSERT_EQ(notObject.problems.size(), 1u);
    EXPECT_EQ(notObject.problems[0].where, "");
}

TEST(Serialization, SyntaxErrorNamesLineAndColumn) {
    GraphLoad r = load("{\n  \"format\": \"gouache-graph\",\n  \"version\": 1,,\n}\n");
    ASSERT_EQ(r.problems.size(), 1u) << r.message();
    EXPECT_EQ(r.problems[0].where, "");
    EXPECT_TRUE(contains(r.problems[0].message, "test.json:3:")) << r.problems[0].message;
    EXPECT_FALSE(r.ok());

    GraphLoad empty = load("");
    ASSERT_EQ(empty.problems.size(), 1u);
    EXPECT_TRUE(contains(empty.problems[0].message, "test.json:1:")) << empty.problems[0].message;
}

TEST(Serialization, Settings) {
    GraphLoad r = load(R"({ "format": "gouache-graph", "version": 1,
                            "settings": { "width": 640, "height": 360, "working_format": "half" },
                            "nodes": { "c": { "type": "constant" } }, "outputs": ["c"] })");
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r.graph->settings().size, (Size{640, 360}));
    EXPECT_EQ(r.graph->settings().format, gpu::Format::RGBA16F);
    EXPECT_TRUE(contains(saveGraphString(*r.graph), "\"working_format\": \"half\""));

    GraphLoad bad = load(R"({ "format": "gouache-graph", "version": 1,
                              "settings": { "width": 0, "height": "tall", "working_format": "double", "depth": 8 },
                              "nodes": { "c": { "type": "constant" } }, "outputs": ["c"] })");
    EXPECT_NE(findProblem(bad, "/settings/width"), nullptr) << bad.message();
    EXPECT_NE(findProblem(bad, "/settings/height"), nullptr) << bad.message();
    EXPECT_NE(findProblem(bad, "/settings/working_format"), nullptr) << bad.message();
    EXPECT_NE(findProblem(bad, "/settings/depth"), nullptr) << bad.message();

    GraphLoad tooBig = load(R"({ "format": "gouache-graph", "version": 1, "settings": { "width": 65537 },
                                 "nodes": { "c": { "type": "constant" } }, "outputs": ["c"] })");
    EXPECT_NE(findProblem(tooBig, "/settings/width"), nullptr) << tooBig.message();
}

TEST(Serialization, UnknownKeysAndBadIds) {
    GraphLoad r = load(graphWith(R"(
        "c": { "type": "constant", "param": {} },
        "a.b": { "type": "constant" },
        "s/t": { "type": "constant", "params": { "a/b": 1 } })",
                                 R"("extra": true,)"));
    EXPECT_NE(findProblem(r, "/extra"), nullptr) << r.message();
    EXPECT_NE(findProblem(r, "/nodes/c/param"), nullptr) << r.message();
    EXPECT_NE(findProblem(r, "/nodes/a.b"), nullptr) << r.message();
    // Pointers escape '/' as ~1 (RFC 6901).
    EXPECT_NE(findProblem(r, "/nodes/s~1t"), nullptr) << r.message();
    EXPECT_NE(findProblem(r, "/nodes/s~1t/params/a~1b"), nullptr) << r.message();

    GraphLoad missingType = load(graphWith(R"("c": { "params": {} })"));
    EXPECT_NE(findProblem(missingType, "/nodes/c/type"), nullptr) << missingType.message();

    GraphLoad missingNodes = load(R"({ "format": "gouache-graph", "version": 1 })");
    EXPECT_NE(findProblem(missingNodes, "/nodes"), nullptr) << missingNodes.message();
}

TEST(Serialization, DuplicateKeys) {
    GraphLoad r = load(R"({ "format": "gouache-graph", "version": 1,
                            "nodes": { "c": { "type": "constant" }, "c": { "type": "constant" } },
                            "outputs": ["c"] })");
    EXPECT_FALSE(r.ok());
    EXPECT_NE(findProblem(r, "/nodes/c"), nullptr) << r.message();
}

TEST(Serialization, OutputsAreChecked) {
    GraphLoad r = load(R"({ "format": "gouache-graph", "version": 1,
                            "nodes": { "c": { "type": "constant" } }, "outputs": ["c", 5, "c", "ghost"] })");
    EXPECT_NE(findProblem(r, "/outputs/1"), nullptr) << r.message();
    // Pointers count entries in the file, even after a bad or repeated entry.
    const Problem* ghost = findProblem(r, "/outputs/3");
    ASSERT_NE(ghost, nullptr) << r.message();
    EXPECT_TRUE(contains(ghost->message, "ghost")) << ghost->message;
}

TEST(Serialization, ParamOverride) {
    GraphLoad r = load(kExample);
    ASSERT_TRUE(r.ok()) << r.message();
    Graph& g = *r.graph;

    ASSERT_TRUE(applyParamOverride(g, "fg.width=64").ok());
    EXPECT_EQ(g.findNode("fg")->paramSet().getInt("width"), 64);
    ASSERT_TRUE(applyParamOverride(g, "bg.color=[1,0,0]").ok());
    EXPECT_EQ(g.findNode("bg")->paramSet().getColor("color")[3], 1.0);
    ASSERT_TRUE(applyParamOverride(g, "save.path=renders/a=b.exr").ok());  // first '=' splits
    EXPECT_EQ(g.findNode("save")->paramSet().getString("path"), "renders/a=b.exr");
    ASSERT_TRUE(applyParamOverride(g, "save.path=\"quoted.exr\"").ok());
    EXPECT_EQ(g.findNode("save")->paramSet().getString("path"), "quoted.exr");
    ASSERT_TRUE(applyParamOverride(g, "save.path=123").ok());  // JSON of another kind: the text
    EXPECT_EQ(g.findNode("save")->paramSet().getString("path"), "123");
    ASSERT_TRUE(applyParamOverride(g, "fg.premultiplied=false").ok());
    EXPECT_FALSE(g.findNode("fg")->paramSet().getBool("premultiplied"));
}

TEST(Serialization, ParamOverrideErrors) {
    GraphLoad r = load(kExample);
    ASSERT_TRUE(r.ok()) << r.message();
    Graph& g = *r.graph;
    const Graph before = g;

    Status noNode = applyParamOverride(g, "nobody.width=3");
    ASSERT_FALSE(noNode.ok());
    EXPECT_EQ(noNode.error().kind, ErrorKind::Usage);
    EXPECT_TRUE(contains(noNode.geterror(), "'nobody'")) << noNode.geterror();

    Status noParam = applyParamOverride(g, "fg.widht=3");
    ASSERT_FALSE(noParam.ok());
    EXPECT_EQ(noParam.error().kind, ErrorKind::Usage);
    EXPECT_EQ(noParam.geterror(),
              "--set fg.widht=3: node 'fg' (constant) has no param 'widht'; params: color, width, height, "
              "premultiplied");

    Status badValue = applyParamOverride(g, "fg.width=abc");
    ASSERT_FALSE(badValue.ok());
    EXPECT_EQ(badValue.error().kind, ErrorKind::Usage);
    EXPECT_TRUE(contains(badValue.geterror(), "expected")) << badValue.geterror();
    EXPECT_TRUE(contains(badValue.geterror(), "found")) << badValue.geterror();

    Status outOfRange = applyParamOverride(g, "fg.width=-5");
    ASSERT_FALSE(outOfRange.ok());
    EXPECT_EQ(outOfRange.error().kind, ErrorKind::Usage);

    Status badEnum = applyParamOverride(g, "save.datatype=int7");
    ASSERT_FALSE(badEnum.ok());
    EXPECT_EQ(badEnum.error().kind, ErrorKind::Usage);

    for (const char* malformed : {"fg.width", "fgwidth=3", "=3", "fg=3.5"}) {
        Status s = applyParamOverride(g, malformed);
        ASSERT_FALSE(s.ok()) << malformed;
        EXPECT_EQ(s.error().kind, ErrorKind::Usage) << malformed;
    }
    EXPECT_TRUE(g == before);  // failed overrides change nothing
}

TEST(Serialization, Files) {
    TempDir dir;
    fs::path sub = dir.path() / "shots";
    fs::create_directories(sub);
    writeText(sub / "graph.json", kExample);

    GraphLoad r = loadGraphFile((sub / "graph.json").string(), builtinNodes());
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r.graph->baseDir(), sub.string());  // relative paths resolve against the file's folder

    fs::path out = dir.path() / "saved.json";
    ASSERT_TRUE(saveGraphFile(*r.graph, out.string()).ok());
    GraphLoad back = loadGraphFile(out.string(), builtinNodes());
    ASSERT_TRUE(back.ok()) << back.message();
    EXPECT_TRUE(*r.graph == *back.graph);
    // Nothing but the saved file: the temporary was renamed into place.
    EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 2);

    Status cannotWrite = saveGraphFile(*r.graph, (dir.path() / "no-such-folder" / "x.json").string());
    ASSERT_FALSE(cannotWrite.ok());
    EXPECT_EQ(cannotWrite.error().kind, ErrorKind::Write);
}

TEST(Serialization, MissingFile) {
    GraphLoad r = loadGraphFile("/nonexistent/gouache/graph.json", builtinNodes());
    EXPECT_FALSE(r.ok());
    EXPECT_EQ(r.kind, ErrorKind::Input);
    ASSERT_EQ(r.problems.size(), 1u);
    EXPECT_EQ(r.problems[0].where, "");
    EXPECT_TRUE(contains(r.problems[0].message, "/nonexistent/gouache/graph.json: cannot read graph file: "))
        << r.problems[0].message;

    GraphLoad folder = loadGraphFile(fs::temp_directory_path().string(), builtinNodes());
    EXPECT_EQ(folder.kind, ErrorKind::Input);
}

TEST(Serialization, BareFileNameUsesCurrentFolder) {
    TempDir dir;
    writeText(dir.path() / "g.json", kExample);
    fs::path old = fs::current_path();
    fs::current_path(dir.path());
    GraphLoad r = loadGraphFile("g.json", builtinNodes());
    fs::current_path(old);
    ASSERT_TRUE(r.ok()) << r.message();
    EXPECT_EQ(r.graph->baseDir(), ".");
}

// Every graph shipped in graphs/ must load cleanly.
TEST(Serialization, ShippedGraphsLoad) {
    fs::path folder = fs::path(GOUACHE_SOURCE_DIR) / "graphs";
    int checked = 0;
    if (fs::is_directory(folder)) {
        for (const auto& entry : fs::directory_iterator(folder)) {
            if (entry.path().extension() != ".json") continue;
            GraphLoad r = loadGraphFile(entry.path().string(), builtinNodes());
            EXPECT_TRUE(r.ok()) << entry.path() << ":\n" << r.message();
            if (r.ok()) {
                std::string saved = saveGraphString(*r.graph);
                GraphLoad back = loadGraphString(saved, builtinNodes(), r.graph->baseDir());
                ASSERT_TRUE(back.ok()) << entry.path() << ":\n" << back.message();
                EXPECT_TRUE(*r.graph == *back.graph) << entry.path();
            }
            ++checked;
        }
    }
    if (checked == 0) GTEST_SKIP() << "no graphs in " << folder;
}

}  // namespace
}  // namespace gouache

TEST(Serialization, OcioConfigSettingRoundTrips) {
    using namespace gouache;
    const std::string text = R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 8, "height": 8, "ocio_config": "ocio/config.ocio"},
        "nodes": {"c": {"type": "constant"}}, "outputs": ["c"]})";
    auto g = loadGraphString(text, builtinNodes());
    ASSERT_TRUE(g.ok()) << g.message();
    EXPECT_EQ(g.graph->settings().ocioConfig, "ocio/config.ocio");
    std::string saved = saveGraphString(*g.graph);
    EXPECT_NE(saved.find("\"ocio_config\": \"ocio/config.ocio\""), std::string::npos) << saved;
    auto again = loadGraphString(saved, builtinNodes());
    ASSERT_TRUE(again.ok());
    EXPECT_TRUE(*again.graph == *g.graph);
    auto bad = loadGraphString(R"({"format": "gouache-graph", "version": 1, "settings": {"ocio_config": 3},
        "nodes": {"c": {"type": "constant"}}, "outputs": ["c"]})",
                               builtinNodes());
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.problems.at(0).where, "/settings/ocio_config");
}
