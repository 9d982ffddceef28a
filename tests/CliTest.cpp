// The `gouache` command end to end: exit codes, one-line messages naming JSON pointers, renders
// of every shipped graph, -o and --set.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <OpenImageIO/imageio.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"
#include "tests/TestSupport.h"

namespace fs = std::filesystem;

namespace {

struct CliRun {
    int code = -1;
    std::string out;  // stdout and stderr together
};

CliRun runCli(const std::string& args) {
    CliRun r;
    std::string cmd = std::string(GOUACHE_CLI) + " " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
    int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::string writeFile(const std::string& dir, const std::string& name, const std::string& text) {
    std::string path = dir + "/" + name;
    std::ofstream(path) << text;
    return path;
}

int countLines(const std::string& s) {
    int n = 0;
    for (char c : s) n += c == '\n';
    return n;
}

const char* kHeader = R"("format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},)";

}  // namespace

TEST(Cli, ValidateReportsEachProblemOnItsOwnLineWithItsPointer) {
    std::string dir = gouache::test::makeTempDir("cli-validate");
    std::string g = writeFile(dir, "bad.json", std::string("{") + kHeader + R"(
      "nodes": {
        "a": {"type": "over", "inputs": {"fg": "b", "bg": "c"}},
        "b": {"type": "over", "inputs": {"fg": "a", "bg": "c"}},
        "c": {"type": "constant", "params": {"width": 100000}},
        "d": {"type": "blurr"},
        "w": {"type": "write", "inputs": {"in": "a"}, "params": {"path": "x.exr"}}
      }})");
    CliRun r = runCli("validate " + g);
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("/nodes/c/params/width"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("/nodes/d/type"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("cycle"), std::string::npos) << r.out;
    EXPECT_EQ(countLines(r.out), 3) << "one line per problem:\n" << r.out;
    for (const auto& line : {std::string("bad.json: /nodes/c/params/width"), std::string("bad.json: /nodes/d/type")})
        EXPECT_NE(r.out.find(line), std::string::npos) << r.out;
}

TEST(Cli, CycleProblemNamesTheNodesOfTheCycle) {
    std::string dir = gouache::test::makeTempDir("cli-cycle");
    std::string g = writeFile(dir, "cycle.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant"},
        "a": {"type": "over", "inputs": {"fg": "b", "bg": "c"}},
        "b": {"type": "over", "inputs": {"fg": "a", "bg": "c"}}
      }, "outputs": ["a"]})");
    CliRun r = runCli("validate " + g);
    EXPECT_EQ(r.code, 3);
    EXPECT_NE(r.out.find("a -> b -> a"), std::string::npos) << r.out;
}

TEST(Cli, ExitCodesTellTheKindOfFailure) {
    std::string dir = gouache::test::makeTempDir("cli-codes");
    EXPECT_EQ(runCli("").code, 2);
    EXPECT_EQ(runCli("render").code, 2);
    EXPECT_EQ(runCli("render x.json --format quarter").code, 2);
    EXPECT_EQ(runCli("--help").code, 0);
    EXPECT_EQ(runCli("render --help").code, 0);

    CliRun missing = runCli("render " + dir + "/nope.json");
    EXPECT_EQ(missing.code, 4) << missing.out;
    EXPECT_NE(missing.out.find("nope.json"), std::string::npos);

    std::string syntax = writeFile(dir, "syntax.json", "{ \"format\": \"gouache-graph\", \n \"version\": 1,, }");
    CliRun s = runCli("validate " + syntax);
    EXPECT_EQ(s.code, 3) << s.out;
    EXPECT_NE(s.out.find("syntax.json:2:"), std::string::npos) << s.out;

    std::string readMissing = writeFile(dir, "readmissing.json", std::string("{") + kHeader + R"(
      "nodes": {"r": {"type": "read", "params": {"path": "no-such-image.exr"}},
                "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "out.exr"}}}})");
    CliRun rm = runCli("render " + readMissing);
    EXPECT_EQ(rm.code, 4) << rm.out;
    EXPECT_NE(rm.out.find("no-such-image.exr"), std::string::npos) << rm.out;
    EXPECT_NE(rm.out.find("/nodes/r"), std::string::npos) << rm.out;

    std::string badWrite = writeFile(dir, "badwrite.json", std::string("{") + kHeader + R"(
      "nodes": {"c": {"type": "constant"},
                "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "no/such/folder/out.exr"}}}})");
    CliRun bw = runCli("render " + badWrite);
    EXPECT_EQ(bw.code, 6) << bw.out;
    EXPECT_NE(bw.out.find("node 'w'"), std::string::npos) << bw.out;

    CliRun badSet = runCli("render " + badWrite + " --set c.colour=1");
    EXPECT_EQ(badSet.code, 2) << badSet.out;
    CliRun badGpu = runCli("render " + badWrite + " --gpu device:99");
    EXPECT_EQ(badGpu.code, 5) << badGpu.out;
    CliRun badSize = runCli("render " + badWrite + " --size 12");
    EXPECT_EQ(badSize.code, 2) << badSize.out;
}

TEST(Cli, RenderWithOutputSetAndSize) {
    std::string dir = gouache::test::makeTempDir("cli-render");
    std::string g = writeFile(dir, "g.json", std::string("{") + kHeader + R"(
      "nodes": {"bg": {"type": "constant", "params": {"color": [0, 0, 1, 1]}},
                "fg": {"type": "constant", "params": {"color": [1, 0, 0, 1], "width": 4, "height": 4}},
                "o":  {"type": "over", "inputs": {"fg": "fg", "bg": "bg"}}},
      "outputs": ["o"]})");
    std::string out = dir + "/result.exr";
    CliRun r = runCli("render " + g + " -o " + out + " --size 24x10 --set bg.color=[0,1,0,1] --format float");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("wrote"), std::string::npos);
    auto in = OIIO::ImageInput::open(out);
    ASSERT_TRUE(in);
    EXPECT_EQ(in->spec().width, 24);
    EXPECT_EQ(in->spec().height, 10);
    std::vector<float> px(24 * 10 * 4);
    ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, px.data()));
    EXPECT_FLOAT_EQ(px[0], 1.0f);                // fg at the top-left
    EXPECT_FLOAT_EQ(px[(5 * 24 + 20) * 4 + 1], 1.0f);  // bg turned green by --set
    for (const auto& e : fs::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().find(".gouache-tmp-"), std::string::npos) << "temporary left behind";
}

TEST(Cli, NodesAndInfo) {
    CliRun n = runCli("nodes");
    EXPECT_EQ(n.code, 0);
    for (const char* t : {"constant", "over", "read", "write"}) EXPECT_NE(n.out.find(t), std::string::npos) << t;
    CliRun j = runCli("nodes --json over");
    EXPECT_EQ(j.code, 0);
    EXPECT_NE(j.out.find("\"name\": \"over\""), std::string::npos) << j.out;
    EXPECT_EQ(runCli("nodes nosuch").code, 2);
    CliRun i = runCli("info");
    EXPECT_EQ(i.code, 0) << i.out;
    EXPECT_NE(i.out.find("EGL platform:"), std::string::npos);
    EXPECT_NE(i.out.find("GL renderer:"), std::string::npos);
}

// Every graph under graphs/ renders out of the box (in a copy, so the tree stays clean), and
// every file it writes opens in OpenImageIO.
TEST(Cli, ShippedGraphsRender) {
    std::string dir = gouache::test::makeTempDir("cli-graphs");
    fs::copy(std::string(GOUACHE_SOURCE_DIR) + "/graphs", dir, fs::copy_options::recursive);
    int graphs = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        if (e.path().extension() != ".json") continue;
        ++graphs;
        auto before = fs::directory_iterator(dir);
        CliRun r = runCli("render " + e.path().string());
        EXPECT_EQ(r.code, 0) << e.path() << "\n" << r.out;
        std::istringstream lines(r.out);
        int written = 0;
        for (std::string line; std::getline(lines, line);)
            if (line.rfind("wrote ", 0) == 0) {
                ++written;
                auto in = OIIO::ImageInput::open(line.substr(6));
                EXPECT_TRUE(in) << line;
            }
        EXPECT_GT(written, 0) << e.path();
    }
    EXPECT_GE(graphs, 2);
}

// docs/nodes.md is generated from the schema; regenerate with
//   build/gouache nodes --markdown > docs/nodes.md
TEST(Cli, NodeReferenceDocIsUpToDate) {
    CliRun r = runCli("nodes --markdown");
    ASSERT_EQ(r.code, 0);
    std::ifstream f(std::string(GOUACHE_SOURCE_DIR) + "/docs/nodes.md");
    std::stringstream doc;
    doc << f.rdbuf();
    EXPECT_EQ(doc.str(), r.out) << "docs/nodes.md is stale: run `build/gouache nodes --markdown > docs/nodes.md`";
}

TEST(Cli, PlanExplainsWithoutAGpu) {
    CliRun r = runCli("plan " + std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("skip unused"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("unreachable"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("peak: 3 live texture(s)"), std::string::npos) << r.out;
    CliRun j = runCli("plan --json " + std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json");
    ASSERT_EQ(j.code, 0) << j.out;
    EXPECT_NE(j.out.find("\"peak_live_textures\": 3"), std::string::npos) << j.out;
}

// plan --frames: the first frame's plan, then what frames 2..N run again and what comes from the
// result cache, which is what a range render does (checked by execution counts in process).
TEST(Cli, PlanFramesSaysWhatLaterFramesRunAndWhatTheCacheHolds) {
    using namespace gouache;
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/animated-noise.json";
    CliRun r = runCli("plan " + graph + " --frames 1-10");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("frames 1..10 (10 frames): from frame 2 on, 3 node(s) run again: flow, comp, png"),
              std::string::npos) << r.out;
    EXPECT_NE(r.out.find("plate, soft"), std::string::npos) << r.out;
    CliRun j = runCli("plan --json " + graph + " --start 5 --end 9 --step 2");
    ASSERT_EQ(j.code, 0) << j.out;
    auto doc = nlohmann::json::parse(j.out.substr(j.out.find('{')));
    EXPECT_EQ(doc["frame"], 5);
    EXPECT_EQ(doc["frames"]["count"], 3);
    EXPECT_EQ(doc["later_frames"]["frame"], 7);
    EXPECT_EQ(doc["later_frames"]["runs"], (nlohmann::json{"flow", "comp", "png"}));
    EXPECT_EQ(doc["later_frames"]["from_cache"], (nlohmann::json{"plate", "soft"}));
    EXPECT_EQ(doc["later_frames"]["cached_bytes"], 2 * 192 * 128 * 16);
    EXPECT_EQ(runCli("plan " + graph + " --frames 1-3 --start 1 --end 3").code, 2) << "one way of giving frames";
    CliRun one = runCli("plan " + graph);
    EXPECT_EQ(one.out.find("from frame"), std::string::npos) << "one frame: no later-frames section";

    // The render the plan describes: 10 frames, the static branch once, the rest every frame.
    GraphLoad load = loadGraphFile(graph, builtinNodes());
    ASSERT_TRUE(load.ok());
    Graph g = std::move(*load.graph);
    EvaluatorOptions o;
    o.cacheBytes = 512u << 20;
    o.cacheTimeDependent = false;  // as render runs a range
    Evaluator ev(test::testBackend(), o);
    for (int f = 1; f <= 10; ++f) {
        g.settings().frame = f;
        ASSERT_TRUE(ev.evaluate(g, {{"comp"}}).ok());
    }
    EXPECT_EQ(ev.executionCounts().at("plate"), 1);
    EXPECT_EQ(ev.executionCounts().at("soft"), 1);
    EXPECT_EQ(ev.executionCounts().at("flow"), 10);
    EXPECT_EQ(ev.executionCounts().at("comp"), 10);
}
