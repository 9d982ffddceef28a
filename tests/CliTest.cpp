// The `gouache` command end to end: exit codes, one-line messages naming JSON pointers, renders
// of every shipped graph, -o and --set.
#include <gtest/gtest.h>
#include <iterator>
#include <sys/wait.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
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

using CliRun = gouache::test::ShellRun;  // stdout and stderr together

CliRun runCli(const std::string& args) { return gouache::test::runShell(std::string(GOUACHE_CLI) + " " + args); }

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

GPU_TEST(Cli, ExitCodesTellTheKindOfFailure) {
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

GPU_TEST(Cli, RenderWithOutputSetAndSize) {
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
    EXPECT_FLOAT_EQ(px[0], 1.0f);                      // fg at the top-left
    EXPECT_FLOAT_EQ(px[(5 * 24 + 20) * 4 + 1], 1.0f);  // bg turned green by --set
    for (const auto& e : fs::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().find(".gouache-tmp-"), std::string::npos) << "temporary left behind";
}

GPU_TEST(Cli, NodesAndInfo) {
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
GPU_TEST(Cli, ShippedGraphsRender) {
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

// Determinism: every shipped graph, rendered twice (two processes, the same inputs), writes the
// same bytes in every file it writes, headers included.
GPU_TEST(Cli, ShippedGraphsRenderTheSameBytesTwice) {
    const std::string dir = gouache::test::makeTempDir("cli-graphs-twice");
    fs::copy(std::string(GOUACHE_SOURCE_DIR) + "/graphs", dir, fs::copy_options::recursive);
    auto bytesOf = [](const std::string& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    };
    auto written = [](const std::string& out) {
        std::vector<std::string> files;
        std::istringstream lines(out);
        for (std::string line; std::getline(lines, line);)
            if (line.rfind("wrote ", 0) == 0) files.push_back(line.substr(6));
        return files;
    };
    int compared = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        if (e.path().extension() != ".json") continue;
        CliRun first = runCli("render " + e.path().string());
        ASSERT_EQ(first.code, 0) << e.path() << ": " << first.out;
        std::vector<std::pair<std::string, std::string>> files;
        for (const std::string& f : written(first.out)) files.emplace_back(f, bytesOf(f));
        EXPECT_FALSE(files.empty()) << e.path();
        // The second render reads back into plain host memory, the first into mapped pixel
        // buffers (gpu::Backend::acquireStaging): the same bytes either way.
        CliRun second = gouache::test::runShell("GOUACHE_READBACK=host " + std::string(GOUACHE_CLI) + " render " +
                                                e.path().string());
        ASSERT_EQ(second.code, 0) << e.path() << ": " << second.out;
        EXPECT_EQ(written(second.out).size(), files.size()) << e.path();
        for (const auto& [f, bytes] : files) {
            EXPECT_TRUE(bytesOf(f) == bytes) << f << " differs between two renders";
            ++compared;
        }
    }
    EXPECT_GE(compared, 10);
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

// plan --dot: a Graphviz picture of the plan, no GPU needed. Every node with its type and set
// params, links labelled by port, the fused unit as a cluster, skipped nodes with their reason;
// ids that need escaping stay valid DOT; Graphviz's dot draws it where it is installed.
TEST(Cli, PlanDrawsTheGraphAsDot) {
    const std::string dir = gouache::test::makeTempDir("plan-dot");
    CliRun r = gouache::test::runShell(std::string(GOUACHE_CLI) + " plan " + GOUACHE_SOURCE_DIR +
                                       "/graphs/hello-over.json --dot > " + dir + "/p.dot");
    ASSERT_EQ(r.code, 0) << r.out;
    std::ifstream f(dir + "/p.dot");
    std::stringstream text;
    text << f.rdbuf();
    const std::string dot = text.str();
    EXPECT_EQ(dot.rfind("digraph \"hello-over.json\" {", 0), 0u) << dot;
    for (const char* id : {"\"paper\" [", "\"spot\" [", "\"unused\" [", "\"png\" [", "subgraph cluster_fused_1"})
        EXPECT_NE(dot.find(id), std::string::npos) << id << "\n" << dot;
    EXPECT_NE(dot.find("skipped: unreachable"), std::string::npos) << dot;
    EXPECT_NE(dot.find("skipped: folded to constant"), std::string::npos) << dot;
    EXPECT_NE(dot.find("[label=\"fg\""), std::string::npos) << "links name their port";
    EXPECT_NE(dot.find("320x200 float"), std::string::npos) << "sizes and format";
    // Param text with quotes, backslashes and HTML characters (node ids cannot have them).
    const std::string odd = writeFile(dir, "odd.json", R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 8, "height": 8},
        "nodes": {"a": {"type": "constant", "params": {"color": [1, 0, 0, 1]}},
                  "w": {"type": "write", "inputs": {"in": "a"}, "params": {"path": "o \"q\" \\ <b>&.png"}}}})");
    CliRun o = gouache::test::runShell(std::string(GOUACHE_CLI) + " plan " + odd + " --dot > " + dir + "/odd.dot");
    ASSERT_EQ(o.code, 0) << o.out;
    if (gouache::test::runShell("command -v dot").code != 0) {
        std::printf("[dot] graphviz not installed: the pictures are not drawn\n");
        return;
    }
    for (const char* name : {"p", "odd"}) {
        CliRun d = gouache::test::runShell("dot -Tsvg " + dir + "/" + name + ".dot -o " + dir + "/" + name + ".svg");
        EXPECT_EQ(d.code, 0) << name << ": " << d.out;
        std::ifstream svg(dir + "/" + name + ".svg");
        std::stringstream s;
        s << svg.rdbuf();
        EXPECT_NE(s.str().find("<svg"), std::string::npos) << name;
        EXPECT_NE(s.str().find(std::string(name) == "p" ? "spot" : "&lt;b&gt;&amp;"), std::string::npos) << name;
    }
}

namespace {
std::string fileText(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::stringstream text;
    text << f.rdbuf();
    return text.str();
}
}  // namespace

GPU_TEST(Cli, RenderWritesAReportAndTheCostedPicture) {
    const std::string dir = gouache::test::makeTempDir("report");
    const std::string g = writeFile(dir, "r.json", R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 96, "height": 64},
        "nodes": {"grain": {"type": "noise", "params": {"scale": [6, 4]}},
                  "soft": {"type": "blur", "inputs": {"in": "grain"}, "params": {"sigma": 2}},
                  "tint": {"type": "constant", "params": {"color": [0.5, 0.1, 0.0, 0.5]}},
                  "comp": {"type": "over", "inputs": {"fg": "tint", "bg": "soft"}},
                  "unused": {"type": "gamma", "inputs": {"in": "grain"}},
                  "out": {"type": "write", "inputs": {"in": "comp"}, "params": {"path": "r<b>&.png"}}},
        "outputs": ["out"]})");
    CliRun r = runCli("render " + g + " --report " + dir + "/r.html --dot " + dir + "/r.dot");
    ASSERT_EQ(r.code, 0) << r.out;
    const std::string page = fileText(dir + "/r.html");
    // The command line is escaped too (a file name with HTML and quote characters).
    CliRun odd = runCli("render " + g + " -q --report '" + dir + "/x<pre><script>\"'\\''.html'");
    ASSERT_EQ(odd.code, 0) << odd.out;
    const std::string oddPage = fileText(dir + "/x<pre><script>\"'.html");
    EXPECT_EQ(oddPage.find("<script>\""), std::string::npos);
    EXPECT_NE(oddPage.find("x&lt;pre&gt;&lt;script&gt;&quot;&#39;\\&#39;&#39;.html"), std::string::npos)
        << oddPage.substr(0, 3000);
    EXPECT_EQ(page.rfind("<!DOCTYPE html>", 0), 0u);
    for (const char* id : {"grain", "soft", "tint", "comp", "unused", "out"})
        EXPECT_NE(page.find("data-node=\"" + std::string(id) + "\""), std::string::npos) << id << ": a card per node";
    // Thumbnails of the values computed (noise, blur, the fused over) as embedded PNGs.
    std::size_t thumbs = 0;
    for (std::size_t at = 0; (at = page.find("src=\"data:image/png;base64,iVBORw0KGgo", at)) != std::string::npos; ++at)
        ++thumbs;
    EXPECT_GE(thumbs, 3u) << page;
    EXPECT_NE(page.find("skipped: unreachable from the requested outputs"), std::string::npos) << "unused";
    EXPECT_NE(page.find("r&lt;b&gt;&amp;.png"), std::string::npos) << "param text is escaped";
    EXPECT_EQ(page.find("r<b>"), std::string::npos) << "param text is escaped";
    EXPECT_NE(page.find("ms GPU"), std::string::npos);
    EXPECT_NE(page.find("id=\"tolerances\""), std::string::npos);
    EXPECT_NE(page.find(" --report " + dir + "/r.html"), std::string::npos) << "the command line";
    // Self-contained: nothing fetched from anywhere.
    for (const char* fetch : {"src=\"http", "href=\"http", "<link", "@import", "url(http"})
        EXPECT_EQ(page.find(fetch), std::string::npos) << fetch;
    const std::string dot = fileText(dir + "/r.dot");
    EXPECT_EQ(dot.rfind("digraph \"r.json\" {", 0), 0u) << dot;
    EXPECT_NE(dot.find("ms GPU"), std::string::npos) << "render --dot has the costs" << dot;
    // No Graphviz on PATH: the page says so and still lists every node.
    CliRun bare = gouache::test::runShell("PATH=/nonexistent " + std::string(GOUACHE_CLI) + " render " + g +
                                          " -q --report " + dir + "/bare.html");
    ASSERT_EQ(bare.code, 0) << bare.out;
    const std::string barePage = fileText(dir + "/bare.html");
    EXPECT_NE(barePage.find("no picture: Graphviz&#39;s dot was not found"), std::string::npos);
    EXPECT_NE(barePage.find("data-node=\"soft\""), std::string::npos);
    // A report that cannot be written fails the render with the write code, and leaves nothing.
    CliRun bad = runCli("render " + g + " -q --report " + dir + "/no/such/dir/r.html");
    EXPECT_EQ(bad.code, 6) << bad.out;
    EXPECT_NE(bad.out.find("--report: "), std::string::npos) << bad.out;
    EXPECT_FALSE(std::filesystem::exists(dir + "/no"));
}

// One line per problem, naming the file: a top level that is not an object, and names with
// control characters (a colour space, a path) escaped rather than breaking the line.
TEST(Cli, ProblemsNameTheFileAndStayOnOneLine) {
    const std::string dir = gouache::test::makeTempDir("one-line");
    const std::string five = writeFile(dir, "five.json", "5");
    CliRun r = runCli("validate " + five);
    EXPECT_EQ(r.code, 3);
    EXPECT_EQ(r.out, "gouache: " + five + ": expected a JSON object at the top level, found number 5\n");
    const std::string cs = writeFile(dir, "cs.json",
                                     R"({"format": "gouache-graph", "version": 1,
        "nodes": {"r": {"type": "read", "params": {"path": ")" +
                                         std::string(GOUACHE_SOURCE_DIR) +
                                         R"(/graphs/assets/checker.png", "colorspace": "a\nb"}},
                  "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "o.png"}}}})");
    CliRun c = gouache::test::runShell("env -u OCIO " + std::string(GOUACHE_CLI) + " validate " + cs);
    EXPECT_NE(c.code, 0);
    EXPECT_EQ(std::count(c.out.begin(), c.out.end(), '\n'), 1) << c.out;
    EXPECT_NE(c.out.find("colorspace \"a\\x0ab\""), std::string::npos) << c.out;
}

TEST(Cli, PlanCutsALargeFrameIntoTilesForAMemoryLimit) {
    const std::string dir = gouache::test::makeTempDir("plan-tiles");
    const std::string g = writeFile(dir, "huge.json", R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 32768, "height": 32768},
        "nodes": {"n": {"type": "noise"}, "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 8}},
                  "c": {"type": "constant", "params": {"color": [0.2, 0.1, 0, 0.3]}},
                  "o": {"type": "over", "inputs": {"fg": "c", "bg": "b"}},
                  "g": {"type": "grade", "inputs": {"in": "o"}},
                  "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "huge.exr"}}},
        "outputs": ["w"]})");
    // Untiled it does not fit: plan shows the tiles render cuts it into without asking, those
    // of --tile auto; --tile off refuses it as render --tile off does.
    CliRun untiled = runCli("plan " + g + " --memory-limit 2GiB");
    EXPECT_EQ(untiled.code, 0) << untiled.out;
    EXPECT_NE(untiled.out.find("tiles: 8x4 of 4096x8192 over 32768x32768 (render runs them: untiled, the plan needs "),
              std::string::npos)
        << untiled.out;
    CliRun off = runCli("plan " + g + " --memory-limit 2GiB --tile off");
    EXPECT_EQ(off.code, 3) << off.out;
    EXPECT_NE(off.out.find("more than the 2.0 GiB of --memory-limit 2GiB"), std::string::npos) << off.out;
    CliRun r = runCli("plan " + g + " --memory-limit 2GiB --tile auto");
    ASSERT_EQ(r.code, 0) << r.out;
    // The README's example: noise, blur σ 8, over and grade in 2 GiB.
    EXPECT_NE(r.out.find("tiles: 8x4 of 4096x8192 over 32768x32768 (render --tile runs them)"), std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("  halo overhead "), std::string::npos) << r.out;
    CliRun j = runCli("plan " + g + " --tile 8192x8192 --json");
    ASSERT_EQ(j.code, 0) << j.out;
    auto json = nlohmann::json::parse(j.out);
    EXPECT_EQ(json["tiling"]["columns"], 4);
    EXPECT_EQ(json["tiling"]["rows"], 4);
    EXPECT_GT(json["tiling"]["halo_overhead"].get<double>(), 0.0);
    EXPECT_LT(json["tiling"]["halo_overhead"].get<double>(), 0.01);
    EXPECT_LT(json["tiling"]["peak_bytes_per_tile"].get<double>(), json["peak_live_bytes"].get<double>() / 8);
    EXPECT_EQ(runCli("plan " + g + " --tile 12").code, 2);
    CliRun tooSmall = runCli("plan " + g + " --tile 64x64");
    EXPECT_EQ(tooSmall.code, 2) << "a grid of 262144 tiles is refused";
    EXPECT_NE(tooSmall.out.find("take larger ones"), std::string::npos) << tooSmall.out;
    CliRun over = runCli("plan " + g + " --tile 32768x32768 --memory-limit 2GiB");
    EXPECT_EQ(over.code, 3) << "a given tile beyond the limit is refused" << over.out;
    EXPECT_NE(over.out.find("try --tile auto"), std::string::npos) << over.out;
    // auto without --memory-limit: 90% of the host's memory where passes run on the CPU; elsewhere
    // the device's, which plan (no device started) does not know.
    CliRun unlimited = runCli("plan " + g + " --tile auto");
    EXPECT_TRUE(unlimited.code == 0
                    ? unlimited.out.find("tiles: ") != std::string::npos
                    : unlimited.code == 2 && unlimited.out.find("give --memory-limit") != std::string::npos)
        << unlimited.out;
    CliRun tiny = runCli("plan " + g + " --memory-limit 1K --tile auto");
    EXPECT_EQ(tiny.code, 2) << tiny.out;
    EXPECT_NE(tiny.out.find("no tile fits"), std::string::npos) << tiny.out;
}

GPU_TEST(Cli, PlanExplainsWithoutAGpu) {
    CliRun r = runCli("plan " + std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("skip unused"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("unreachable"), std::string::npos) << r.out;
    // The four constants fold (their colours printed) into the one pass of the three overs, which
    // is the only texture.
    EXPECT_NE(r.out.find("skip spot             folded to constant (0.8, 0.68, 0.16, 0.8)"), std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("peak: 1 live texture(s)"), std::string::npos) << r.out;
    CliRun j = runCli("plan --json " + std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json");
    ASSERT_EQ(j.code, 0) << j.out;
    EXPECT_NE(j.out.find("\"peak_live_textures\": 1"), std::string::npos) << j.out;
    EXPECT_NE(j.out.find("\"reason\": \"folded to constant\""), std::string::npos) << j.out;
    // And render does what plan says: one pass.
    const std::string dir = gouache::test::makeTempDir("plan-fold");  // the graph has no inputs: a copy renders there
    std::filesystem::copy_file(std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json", dir + "/hello-over.json");
    CliRun rr = runCli("render " + dir + "/hello-over.json --stats");
    ASSERT_EQ(rr.code, 0) << rr.out;
    EXPECT_NE(rr.out.find("1 pass(es)"), std::string::npos) << rr.out;
}

// plan --frames: the first frame's plan, then what frames 2..N run and what comes from the result
// cache. Checked against what a range render does: the same graphs rendered frame by frame in
// process as `render` runs a range (cache budget, cacheTimeDependent off), by execution counts.
GPU_TEST(Cli, PlanFramesSaysWhatLaterFramesRunAndWhatTheCacheHolds) {
    using namespace gouache;
    const std::string dir = test::makeTempDir("cli-plan-frames");
    const std::string animated = std::string(GOUACHE_SOURCE_DIR) + "/graphs/animated-noise.json";
    // A static b that no frame needs until the blend's opacity leaves 0 on frame 2.
    const std::string late = dir + "/late.json";
    std::ofstream(late) << R"({ "format": "gouache-graph", "version": 1, "settings": { "width": 64, "height": 64 },
  "nodes": { "a": { "type": "noise", "params": { "seed": 1 } }, "b": { "type": "noise", "params": { "seed": 2 } },
    "comp": { "type": "blend", "inputs": { "fg": "b", "bg": "a" },
              "params": { "opacity": { "keys": [[1, 0.0], [2, 1.0]], "interp": "linear" } } },
    "w": { "type": "write", "inputs": { "in": "comp" }, "params": { "path": "late.####.exr" } } } })";
    const std::string pattern = " --set png.path=" + dir + "/an.####.png";
    // A static 8-bit read kept as its bytes (64 KiB; 256 KiB as floats) under a 0.1 MiB cache: it
    // fits only as bytes, so the model must count it as the evaluator's cache does.
    const std::string bytes8 = dir + "/bytes8.json";
    std::ofstream(bytes8) << R"({ "format": "gouache-graph", "version": 1, "settings": { "width": 128, "height": 128 },
  "nodes": { "plate": { "type": "read", "params": { "path": ")"
                          << GOUACHE_SOURCE_DIR << R"(/graphs/assets/checker.png" } },
    "n": { "type": "noise", "params": { "z": { "expr": "frame * 0.05" } } },
    "comp": { "type": "blend", "inputs": { "fg": "n", "bg": "plate" }, "params": { "opacity": 0.5 } },
    "w": { "type": "write", "inputs": { "in": "comp" }, "params": { "path": "k8.####.exr" } } } })";

    CliRun r = runCli("plan " + animated + pattern + " --frames 1-10");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("10 frames (first 1, last 10), with a 512 MiB result cache: on the 9 frames after the first"),
              std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("run on every one: flow, comp, png"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("from the result cache: plate, soft (0.75 MiB"), std::string::npos) << r.out;
    EXPECT_EQ(runCli("plan " + animated + " --frames 1-3").code, 2) << "a range needs a frame pattern, as in render";
    EXPECT_EQ(runCli("plan " + animated + pattern + " --frames 1-3 --start 1 --end 3").code, 2);
    EXPECT_EQ(runCli("plan " + animated).out.find("after the first"), std::string::npos) << "one frame: no such part";

    struct Case {
        std::string graph, args;
        int first, count;
        double cacheMb;
    };
    for (const Case& c :
         {Case{animated, pattern + " --start 5 --end 13 --step 2", 5, 5, 512},
          Case{animated, pattern + " --frames 1-4 --cache-size 0.3", 1, 4, 0.3},  // < one value
          Case{late, " --frames 1-4", 1, 4, 512}, Case{bytes8, " --frames 1-4 --cache-size 0.1", 1, 4, 0.1}}) {
        SCOPED_TRACE(c.graph + c.args);
        CliRun j = runCli("plan --json " + c.graph + c.args);
        ASSERT_EQ(j.code, 0) << j.out;
        auto doc = nlohmann::json::parse(j.out.substr(j.out.find('{')));
        ASSERT_EQ(doc["frames"]["count"], c.count);
        const auto& lf = doc["later_frames"];
        EXPECT_EQ(lf["frames"], c.count - 1);

        GraphLoad load = loadGraphFile(c.graph, builtinNodes());
        ASSERT_TRUE(load.ok());
        Graph g = std::move(*load.graph);
        for (const auto& n : g.nodes())
            if (n.type->name == "write") ASSERT_TRUE(g.setParam(n.id, "path", dir + "/" + n.id + ".####.exr").ok());
        EvaluatorOptions o;
        o.cacheBytes = std::size_t(c.cacheMb * 1024 * 1024);
        o.cacheTimeDependent = false;  // as render runs a range
        Evaluator ev(test::testBackend(), o);
        std::map<std::string, int> afterFirst;
        const int step = c.args.find("--step 2") != std::string::npos ? 2 : 1;
        for (int i = 0; i < c.count; ++i) {
            g.settings().frame = c.first + i * step;
            ASSERT_TRUE(ev.evaluate(g).ok());
            if (i == 0) afterFirst = ev.executionCounts();
        }
        for (const auto& n : g.nodes()) {
            auto count = [&](const std::map<std::string, int>& m) {
                auto it = m.find(n.id);
                return it == m.end() ? 0 : it->second;
            };
            const int later = count(ev.executionCounts()) - count(afterFirst);
            EXPECT_EQ(lf["runs"].value(n.id, 0), later) << n.id << ": frames 2..N, plan vs render";
        }
        if (c.graph == bytes8) EXPECT_EQ(lf["runs"].value("plate", 0), 0) << "the 8-bit plate stays cached, as bytes";
    }
    std::filesystem::remove_all(dir);
}

// --stats and the end event of --progress json say where the process's time went, phase by phase
// (core/Phases.h): the main thread's phases and what is left add up to the wall time.
GPU_TEST(Cli, RenderReportsWallTimePerPhase) {
    std::string dir = gouache::test::makeTempDir("cli-phases");
    std::string g = writeFile(dir, "g.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant", "params": {"color": [0.2, 0.4, 0.6, 1.0]}},
        "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.####.exr"}}
      }})");
    CliRun s = runCli("render " + g + " --stats -q");
    ASSERT_EQ(s.code, 0) << s.out;
    for (const char* phase : {"startup", "gpu_init", "prefault", "load_plan", "decode", "upload", "passes", "readback",
                              "encode_write", "unaccounted", "wall"})
        EXPECT_NE(s.out.find(std::string("phase ") + phase + " "), std::string::npos) << phase << "\n" << s.out;
    EXPECT_NE(s.out.find("openimageio module not loaded"), std::string::npos) << s.out;  // an EXR-only render

    CliRun j = runCli("render " + g + " --frames 1-2 --progress json 2>/dev/null");
    ASSERT_EQ(j.code, 0) << j.out;
    const std::string last = j.out.substr(j.out.rfind("{\"event\":\"end\""));
    auto end = nlohmann::json::parse(last);
    ASSERT_TRUE(end.contains("phases")) << last;
    const auto& ph = end["phases"];
    double sum = 0;
    for (const char* phase :
         {"startup", "gpu_init", "prefault", "load_plan", "decode", "upload", "passes", "readback", "encode_write"}) {
        ASSERT_TRUE(ph.contains(phase)) << phase;
        EXPECT_GE(ph[phase].get<double>(), 0.0) << phase;
        sum += ph[phase].get<double>();
    }
    EXPECT_GT(ph["startup"].get<double>(), 0.0);
    EXPECT_GT(ph["gpu_init"].get<double>(), 0.0);
    EXPECT_GT(ph["passes"].get<double>(), 0.0);
    EXPECT_GT(ph["readback"].get<double>(), 0.0);
    // Two EXR frames written: on the I/O threads (the range writes asynchronously) or the main one.
    const double encode = ph["encode_write"].get<double>() +
                          (end.contains("io_thread_phases") ? end["io_thread_phases"].value("encode_write", 0.0) : 0.0);
    EXPECT_GT(encode, 0.0);
    EXPECT_NEAR(sum + ph["unaccounted"].get<double>(), ph["wall"].get<double>(), 2e-6 * 10);
    EXPECT_GE(ph["unaccounted"].get<double>(), -1e-5);
}

namespace {
// Whether the dynamic loader opened OpenImageIO while running `args` (LD_DEBUG=files logs every
// shared object it loads, on stderr); `code` gets the command's exit code.
bool loadsOpenImageIO(const std::string& args, int& code) {
    const std::string cmd = "bash -c 'LD_DEBUG=files " + std::string(GOUACHE_CLI) + " " + args +
                            " 2>&1 >/dev/null | grep -c \"file=.*libOpenImageIO\\.so\"; exit ${PIPESTATUS[0]}'";
    FILE* p = popen(cmd.c_str(), "r");
    char buf[256];
    std::string out;
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    int status = pclose(p);
    code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return std::atoi(out.c_str()) > 0;
}
}  // namespace

// A 32×32 tiled RGBA float TIFF (16×16 tiles): a layout libtiff's direct path leaves to the module.
// A TIFF of separate planes: a layout the native reader declines (the module reads it).
void writePlanarTiff(const std::string& file) {
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    OIIO::ImageSpec spec(32, 32, 4, OIIO::TypeDesc::FLOAT);
    spec.attribute("planarconfig", "separate");
    ASSERT_TRUE(out->open(file, spec)) << out->geterror();
    std::vector<float> px(32 * 32 * 4, 0.5f);
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data())) << out->geterror();
    ASSERT_TRUE(out->close());
}

// Start-up: only what the graph's files need is loaded. OpenImageIO (263 shared libraries on
// Debian) comes in for PNG/TIFF/JPEG files alone; EXR goes through OpenEXR directly.
GPU_TEST(Cli, OpenImageIOIsLoadedOnlyForTheFormatsThatNeedIt) {
    std::string dir = gouache::test::makeTempDir("cli-lazy-oiio");
    std::string exr = writeFile(dir, "exr.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant", "params": {"color": [0.2, 0.4, 0.6, 1.0]}},
        "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.exr"}}
      }})");
    std::string readExr = writeFile(dir, "read-exr.json", std::string("{") + kHeader + R"(
      "nodes": {
        "r": {"type": "read", "params": {"path": "out.exr"}},
        "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "copy.exr"}}
      }})");
    std::string png = writeFile(dir, "png.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant", "params": {"color": [0.2, 0.4, 0.6, 1.0]}},
        "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.png"}}
      }})");
    int code = -1;
    EXPECT_FALSE(loadsOpenImageIO("--version", code));
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("nodes", code));
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("validate " + png, code));
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("plan " + png, code));
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("render -q " + exr, code));
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("validate " + readExr, code));  // reads the EXR's header
    EXPECT_EQ(code, 0);
    EXPECT_FALSE(loadsOpenImageIO("render -q " + readExr, code));
    EXPECT_EQ(code, 0);
    EXPECT_TRUE(fs::exists(dir + "/copy.exr"));
    // PNG is read and written through libpng (core/PngFile.cpp), not the module.
    EXPECT_FALSE(loadsOpenImageIO("render -q " + png, code));
    EXPECT_EQ(code, 0);
    EXPECT_TRUE(fs::exists(dir + "/out.png"));
    std::string readPng = writeFile(dir, "read-png.json", std::string("{") + kHeader + R"(
      "nodes": {
        "r": {"type": "read", "params": {"path": "out.png"}},
        "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "copy.png"}}
      }})");
    EXPECT_FALSE(loadsOpenImageIO("render -q " + readPng, code));
    EXPECT_EQ(code, 0);
    // JPEG through libjpeg (core/JpegFile.cpp), not the module either.
    std::string jpg = writeFile(dir, "jpg.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant", "params": {"color": [0.2, 0.4, 0.6, 1.0]}},
        "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.jpg"}}
      }})");
    EXPECT_FALSE(loadsOpenImageIO("render -q " + jpg, code));
    EXPECT_EQ(code, 0);
    EXPECT_TRUE(fs::exists(dir + "/out.jpg"));
    // And the check can fail: a TIFF of separate planes (a layout libtiff's direct path declines)
    // needs OpenImageIO.
    writePlanarTiff(dir + "/tiled.tif");
    std::string tiled = writeFile(dir, "tiled.json", std::string("{") + kHeader + R"(
      "nodes": {
        "r": {"type": "read", "params": {"path": "tiled.tif"}},
        "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "from-tiled.exr"}}
      }})");
    EXPECT_TRUE(loadsOpenImageIO("render -q " + tiled, code));
    EXPECT_EQ(code, 0);
    EXPECT_TRUE(fs::exists(dir + "/from-tiled.exr"));
}

// Without the module, EXR, TIFF, PNG and JPEG still work, and what needs it (a tiled TIFF) fails
// with one line that says why.
GPU_TEST(Cli, MissingOpenImageIOModuleFailsOnlyTheFormatsThatNeedIt) {
    std::string dir = gouache::test::makeTempDir("cli-no-module");
    std::string g = writeFile(dir, "g.json", std::string("{") + kHeader + R"(
      "nodes": {
        "c": {"type": "constant", "params": {"color": [0.2, 0.4, 0.6, 1.0]}},
        "e": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.exr"}},
        "t": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.tif"}},
        "p": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.png"}},
        "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.jpg"}}
      }})");
    writePlanarTiff(dir + "/tiled.tif");
    std::string tiled = writeFile(dir, "tiled.json", std::string("{") + kHeader + R"(
      "nodes": {
        "r": {"type": "read", "params": {"path": "tiled.tif"}},
        "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "from-tiled.exr"}}
      }})");
    // $GOUACHE_OIIO_MODULE, when set, is the only place looked in.
    auto withoutModule = [&](const std::string& graph, int& code) {
        const std::string cmd =
            "GOUACHE_OIIO_MODULE=" + dir + "/none.so " + std::string(GOUACHE_CLI) + " render -q " + graph + " 2>&1";
        FILE* p = popen(cmd.c_str(), "r");
        char buf[4096];
        std::string out;
        while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
        const int status = pclose(p);
        code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
        return out;
    };
    int code = -1;
    std::string out = withoutModule(g, code);
    EXPECT_EQ(code, 0) << out;
    for (const char* f : {"out.exr", "out.tif", "out.png", "out.jpg"}) EXPECT_TRUE(fs::exists(dir + "/" + f)) << f;
    out = withoutModule(tiled, code);
    EXPECT_EQ(code, 4) << out;  // an input could not be read
    EXPECT_EQ(countLines(out), 1) << out;
    EXPECT_NE(out.find("tiled.tif"), std::string::npos) << out;
    EXPECT_NE(out.find("libgouache_oiio.so"), std::string::npos) << out;
    EXPECT_NE(out.find(dir + "/none.so"), std::string::npos) << out;
    EXPECT_FALSE(fs::exists(dir + "/from-tiled.exr"));
    // With the module found, it is read.
    CliRun ok = runCli("render -q " + tiled);
    EXPECT_EQ(ok.code, 0) << ok.out;
    EXPECT_TRUE(fs::exists(dir + "/from-tiled.exr"));
}
