// Hostile input through the command line: what a bad graph, file or path gets is one clear line
// with its own exit code, never a hang, a crash or an allocation failure (exit 1). Each case here
// was one of those before.
#include <gtest/gtest.h>

#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

#include "core/DeepStack.h"
#include "core/ImageFile.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestSupport.h"

namespace {

using CliRun = gouache::test::ShellRun;

// `timeout` turns a hang into exit 124, which no case expects.
CliRun runCli(const std::string& args) {
    return gouache::test::runShell(gouache::test::timeoutFor(20) + std::string(GOUACHE_CLI) + " " + args);
}

std::string writeFile(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
    return path;
}

std::string readGraph(const std::string& path) {
    return R"({"format": "gouache-graph", "version": 1, "nodes": {
        "r": {"type": "read", "params": {"path": ")" +
           path + R"("}},
        "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "out.exr"}}}})";
}

TEST(HostileInput, GraphFilesThatAreNotRegularFilesAreRefusedAtOnce) {
    const std::string dir = gouache::test::makeTempDir("hostile-graph");
    const std::string fifo = dir + "/graph.json";
    ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
    for (const std::string& path : {std::string("/dev/zero"), std::string("/dev/urandom"), fifo}) {
        for (const char* cmd : {"validate", "plan", "render"}) {
            CliRun r = runCli(std::string(cmd) + " " + path);
            EXPECT_EQ(r.code, 4) << cmd << " " << path << ": " << r.out;
            EXPECT_NE(r.out.find("not a regular file"), std::string::npos) << r.out;
        }
    }
}

TEST(HostileInput, ReadPathsThatAreNotRegularFilesAreRefusedAtValidation) {
    const std::string dir = gouache::test::makeTempDir("hostile-read");
    const std::string fifo = dir + "/in.exr";
    ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
    for (const std::string& path : {std::string("/dev/zero"), std::string("/dev/urandom"), fifo}) {
        const std::string graph = writeFile(dir + "/g.json", readGraph(path));
        for (const char* cmd : {"validate", "render"}) {
            CliRun r = runCli(std::string(cmd) + " " + graph);
            EXPECT_EQ(r.code, 4) << cmd << " " << path << ": " << r.out;
            EXPECT_NE(r.out.find("/nodes/r"), std::string::npos) << r.out;
            EXPECT_NE(r.out.find("not a regular file"), std::string::npos) << r.out;
        }
    }
}

TEST(HostileInput, DeepNestingIsRefusedWithItsPlace) {
    const std::string dir = gouache::test::makeTempDir("hostile-deep");
    for (int depth : {300, 100000, 1000000}) {
        // Inside a comment, where nothing else would look at it.
        const std::string text = R"({"format": "gouache-graph", "version": 1, "comment": )" + std::string(depth, '[') +
                                 std::string(depth, ']') + R"(, "nodes": {}})";
        const std::string graph = writeFile(dir + "/deep.json", text);
        CliRun r = runCli("validate " + graph);
        EXPECT_EQ(r.code, 3) << depth << ": " << r.out;
        EXPECT_NE(r.out.find("deep.json:1:"), std::string::npos) << r.out;
        EXPECT_NE(r.out.find("refused: nested deeper than 256"), std::string::npos) << r.out;
    }
    // Brackets inside strings do not count.
    const std::string ok =
        writeFile(dir + "/strings.json", R"({"format": "gouache-graph", "version": 1, "comment": ")" +
                                             std::string(1000, '[') + R"(", "nodes": {
        "c": {"type": "constant"}, "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o.exr"}}}})");
    CliRun r = runCli("validate " + ok);
    EXPECT_EQ(r.code, 0) << r.out;
    // --set values too.
    CliRun s = runCli("validate " + ok + " --set 'c.color=" + std::string(400, '[') + std::string(400, ']') + "'");
    EXPECT_EQ(s.code, 2) << s.out;
    EXPECT_NE(s.out.find("refused: nested deeper than 256"), std::string::npos) << s.out;
}

// Long chains validate, plan and render (their traversals used to overflow the stack at ~15,000
// nodes); graphs beyond the node limit are refused with a message, not parsed for hours.
GPU_TEST(HostileInput, LongChainsWorkAndHugeGraphsAreRefused) {
    const std::string dir = gouache::test::makeTempDir("hostile-chain");
    auto chain = [&](int n, const std::string& name) {
        std::string text = R"({"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
            "nodes": {"c": {"type": "constant"}, )";
        std::string prev = "c";
        for (int i = 0; i < n; ++i) {
            const std::string id = "g" + std::to_string(i);
            text += "\"" + id + "\": {\"type\": \"gamma\", \"inputs\": {\"in\": \"" + prev + "\"}}, ";
            prev = id;
        }
        text += R"("w": {"type": "write", "inputs": {"in": ")" + prev + R"("}, "params": {"path": "out.exr"}}}})";
        return writeFile(dir + "/" + name, text);
    };
    const std::string longChain = chain(20000, "chain.json");
    for (const char* cmd : {"validate", "plan", "render"}) {
        CliRun r = runCli(std::string(cmd) + " " + longChain);
        EXPECT_EQ(r.code, 0) << cmd << ": " << r.out.substr(0, 400);
    }
    CliRun huge = runCli("validate " + chain(50001, "huge.json"));
    EXPECT_EQ(huge.code, 3) << huge.out.substr(0, 400);
    EXPECT_NE(huge.out.find("an object with more than 50000 members"), std::string::npos) << huge.out.substr(0, 400);
}

TEST(HostileInput, OversizedGraphFilesAreRefused) {
    const std::string dir = gouache::test::makeTempDir("hostile-size");
    const std::string path = dir + "/big.json";
    {
        std::ofstream f(path);
        f << R"({"format": "gouache-graph", "version": 1, "comment": ")";
    }
    ASSERT_EQ(truncate(path.c_str(), (65ll << 20)), 0);  // a sparse 65 MiB file
    CliRun r = runCli("validate " + path);
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("at most 64 MiB"), std::string::npos) << r.out;
}

// Subnormal numbers are finite numbers JSON allows (they used to end in "unexpected: stod").
TEST(HostileInput, SubnormalNumbersAreNumbers) {
    const std::string dir = gouache::test::makeTempDir("hostile-subnormal");
    const std::string graph = writeFile(dir + "/g.json", R"({"format": "gouache-graph", "version": 1, "nodes": {
        "c": {"type": "constant", "params": {"color": [1e-310, 4.9e-324, 0.5, 1]}},
        "g": {"type": "gamma", "inputs": {"in": "c"}, "params": {"gamma": [1e-310, 1, 1]}},
        "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "o.exr"}}}})");
    CliRun r = runCli("validate " + graph);
    // gamma must be > 0 or in its range: either ok or a range message, never exit 1.
    EXPECT_TRUE(r.code == 0 || r.code == 3) << r.out;
    EXPECT_EQ(r.out.find("unexpected"), std::string::npos) << r.out;
    CliRun s = runCli("plan " + graph + " --set c.color=[1e-310,0,0,1]");
    EXPECT_TRUE(s.code == 0 || s.code == 3) << s.out;
    EXPECT_EQ(s.out.find("unexpected"), std::string::npos) << s.out;
}

// A header that claims more pixels than any texture can hold is refused before anything is
// allocated, by validate too (it used to pass validate and end render in std::bad_alloc).
TEST(HostileInput, ImageHeadersClaimingHugeSizesAreRefused) {
    const std::string dir = gouache::test::makeTempDir("hostile-header");
    std::ifstream in(std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/scene.exr", std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string key = std::string("dataWindow") + '\0' + "box2i" + '\0';
    const std::size_t at = bytes.find(key);
    ASSERT_NE(at, std::string::npos);
    const std::size_t box = at + key.size() + 4;  // after the attribute's size
    const int claims[][4] = {{0, 0, 100663296, 0}, {0, 0, 262660, 15104}, {0, 0, 590747, 5119}};
    for (const auto& c : claims) {
        std::string damaged = bytes;
        std::memcpy(&damaged[box], c, sizeof c);
        std::ofstream(dir + "/damaged.exr", std::ios::binary) << damaged;
        const std::string graph = writeFile(dir + "/g.json", readGraph(dir + "/damaged.exr"));
        for (const char* cmd : {"validate", "render"}) {
            CliRun r = runCli(std::string(cmd) + " " + graph);
            EXPECT_EQ(r.code, 4) << cmd << ": " << r.out;
            EXPECT_NE(r.out.find("at most 65536 on a side"), std::string::npos) << r.out;
        }
    }
}

// A write that runs out of room (here a file-size limit, as a full disk or a quota) fails with
// exit 6 for every format and leaves neither the final file nor a temporary. PNG used to be
// left truncated under its final name with exit 0 (OpenImageIO drops libpng's write errors), and
// the size limit's signal killed the process with the temporary left behind.
GPU_TEST(HostileInput, WritesThatRunOutOfRoomFailCleanly) {
    const std::string dir = gouache::test::makeTempDir("hostile-full");
    // Tiled EXR and TIFF (render --tile: tiles encoded as they come), PNG and JPEG (through a
    // staged TIFF) too.
    for (const std::string run : {"png", "jpg", "exr", "tif", "exr --tile 128x128", "tif --tile 128x128",
                                  "png --tile 128x128", "jpg --tile 128x128"}) {
        SCOPED_TRACE(run);
        const std::string ext = run.substr(0, 3), tile = run.substr(3);
        const std::string graph =
            writeFile(dir + "/g.json",
                      std::string(R"({"format": "gouache-graph", "version": 1,
            "settings": {"width": 512, "height": 512}, "nodes": {
            "n": {"type": "noise", "params": {"octaves": 4}},
            "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.)") +
                          ext + "\"" +
                          (tile.empty() || ext == "png" || ext == "jpg" ? "" : R"(, "datatype": "float")") + R"(}}}})");
        CliRun r = gouache::test::runShell("cd " + dir + " && ulimit -f 16 && " + gouache::test::timeoutFor(20) +
                                           std::string(GOUACHE_CLI) + " render g.json" + tile);
        EXPECT_EQ(r.code, 6) << r.out;
        EXPECT_NE(r.out.find("File too large"), std::string::npos) << r.out;
        EXPECT_FALSE(std::ifstream(dir + "/out." + ext).good()) << "nothing under the final name";
        std::size_t temporaries = 0;
        for (const auto& e : std::filesystem::directory_iterator(dir))
            temporaries += e.path().filename().string().find("gouache-tmp") != std::string::npos;
        EXPECT_EQ(temporaries, 0u);
    }
}

std::size_t temporariesIn(const std::string& dir) {
    std::size_t n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir))
        n += e.path().filename().string().find("gouache-tmp") != std::string::npos;
    return n;
}

// SIGTERM, SIGINT and SIGHUP at varied points of a large render: exit 8 and no temporary left;
// an output under its final name is always complete (it was renamed into place whole).
GPU_TEST(HostileInput, SignalsRemoveTheTemporariesAndExit8) {
    const std::string dir = gouache::test::makeTempDir("hostile-signal");
    writeFile(dir + "/g.json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": 2048, "height": 2048},
        "nodes": {"n": {"type": "noise", "params": {"octaves": 2}},
                  "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.exr", "datatype": "float"}},
                  "t": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.tif", "compression": "zip"}}}})");
    int stopped = 0;
    const char* signals[] = {"TERM", "INT", "HUP"};
    for (int i = 0; i < 9; ++i) {
        std::filesystem::remove(dir + "/out.exr");
        std::filesystem::remove(dir + "/out.tif");
        const std::string delay = std::to_string(0.15 + 0.1 * i);
        const std::string out = gouache::test::runShell("cd " + dir + " && (" + std::string(GOUACHE_CLI) +
                                                        " render g.json >/dev/null 2>&1 & pid=$!; sleep " + delay +
                                                        "; kill -" + signals[i % 3] + " $pid; wait $pid; echo rc=$?)")
                                    .out;
        const bool finished = out.find("rc=0") != std::string::npos;
        EXPECT_TRUE(finished || out.find("rc=8") != std::string::npos) << "after " << delay << " s: " << out;
        stopped += !finished;
        EXPECT_EQ(temporariesIn(dir), 0u) << "after " << delay << " s";
    }
    EXPECT_GT(stopped, 0) << "no run was stopped: the delays are too long for this machine";
}

// SIGKILL (which nothing can catch) at varied points of a large render with EXR, TIFF and PNG
// outputs: whatever is under a final name opens and decodes completely (it was renamed into
// place whole), and the next run of the same command removes the killed run's temporaries.
GPU_TEST(HostileInput, KilledRendersLeaveOnlyCompleteFilesAndTheNextRunCleansUp) {
    const std::string dir = gouache::test::makeTempDir("hostile-kill");
    writeFile(dir + "/g.json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": 2048, "height": 2048},
        "nodes": {"n": {"type": "noise", "params": {"octaves": 2}},
                  "e": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.exr", "datatype": "float"}},
                  "t": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.tif", "compression": "zip"}},
                  "p": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out.png"}}}})");
    auto decodesWhole = [](const std::string& file) {
        std::string err;
        auto in = gouache::imagefile::openImage(file, err);
        if (!in) return false;
        const auto& part = in->parts().at(0);
        std::vector<float> px(std::size_t(part.width) * std::size_t(part.height) * part.channels.size());
        return part.width == 2048 && part.height == 2048 &&
               in->read(0, 0, int(part.channels.size()), gouache::imagefile::PixelType::Float, px.data());
    };
    int killed = 0;
    for (int i = 0; i < 6; ++i) {
        const std::string delay = std::to_string(0.1 + 0.15 * i);
        const std::string out = gouache::test::runShell("cd " + dir + " && (" + std::string(GOUACHE_CLI) +
                                                        " render g.json >/dev/null 2>&1 & pid=$!; sleep " + delay +
                                                        "; kill -KILL $pid; wait $pid; echo rc=$?)")
                                    .out;
        killed += out.find("rc=137") != std::string::npos;
        for (const char* name : {"out.exr", "out.tif", "out.png"}) {
            const std::string file = dir + "/" + name;
            if (std::filesystem::exists(file))
                EXPECT_TRUE(decodesWhole(file)) << name << " after a kill at " << delay << " s";
        }
        // The same command again, to the end: every output whole, no temporary of either run left.
        CliRun again = runCli("render -q " + dir + "/g.json");
        EXPECT_EQ(again.code, 0) << again.out;
        EXPECT_EQ(temporariesIn(dir), 0u) << "after a kill at " << delay << " s and a rerun";
        for (const char* name : {"out.exr", "out.tif", "out.png"}) EXPECT_TRUE(decodesWhole(dir + "/" + name)) << name;
        for (const char* name : {"out.exr", "out.tif", "out.png"}) std::filesystem::remove(dir + "/" + name);
    }
    EXPECT_GT(killed, 0) << "no run was killed: the delays are too long for this machine";
}

// Temporaries of processes that are gone (a SIGKILL) are removed by the next write into the
// folder; those of a live process are not.
GPU_TEST(HostileInput, StaleTemporariesOfDeadProcessesAreRemoved) {
    const std::string dir = gouache::test::makeTempDir("hostile-stale");
    pid_t dead = fork();
    if (dead == 0) _exit(0);
    waitpid(dead, nullptr, 0);  // a pid that is gone (not reused this soon)
    const std::string stale = dir + "/.out.gouache-tmp-" + std::to_string(dead) + "-0.exr";
    const std::string live = dir + "/.other.gouache-tmp-" + std::to_string(getpid()) + "-3.exr";
    writeFile(stale, "half-written");
    writeFile(live, "being written");
    writeFile(dir + "/g.json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
        "nodes": {"c": {"type": "constant"}, "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.exr"}}}})");
    CliRun r = runCli("render " + dir + "/g.json");
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_FALSE(std::filesystem::exists(stale));
    EXPECT_TRUE(std::filesystem::exists(live));
}

// Options that are nonsense are usage errors naming the option (they used to render, exit 0).
TEST(HostileInput, NonsenseOptionsAreUsageErrors) {
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json";
    struct Case {
        std::string args, says;
    };
    const std::vector<Case> cases = {
        {"render " + graph + " --frames ''", "--frames: must not be empty"},
        {"plan " + graph + " --frames ''", "--frames: must not be empty"},
        {"render " + graph + " -o ''", "--output: must not be empty"},
        {"render " + graph + " --gpu device:99999999999999999999", "N must be 0..65535"},
        {"render " + graph + " --gpu device:-1", "--gpu"},
        {"render " + graph + " --cache-size nan", "must be a finite number"},
        {"render " + graph + " --cache-size inf", "must be a finite number"},
        {"plan " + graph + " --cache-size -1", "must be a finite number"},
        {"render " + graph + " --roi 5000,5000,10,10", "lies wholly outside the 320x200 frame"},
        {"render " + graph + " --roi -50,-50,20,20", "lies wholly outside"},
        // An argument CLI11 did not expect, with a newline in it (the campaign's finding): quoted
        // on the message's one line.
        {"info --job-name 'a\nb'", "not expected: a\\x0ab"},
    };
    for (const Case& c : cases) {
        CliRun r = runCli(c.args);
        EXPECT_EQ(r.code, 2) << c.args << ": " << r.out;
        EXPECT_NE(r.out.find(c.says), std::string::npos) << c.args << ": " << r.out;
        std::istringstream lines(r.out);
        for (std::string line; std::getline(lines, line);)
            EXPECT_EQ(line.rfind("gouache: ", 0), 0u) << "every line is a message of its own: " << r.out;
    }
}

// A compression its file's format does not have, or a level out of range, is refused at validation.
TEST(HostileInput, CompressionsMustBeTheFormatsOwn) {
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json";
    for (const char* set : {"png.compression=piz", "exr.compression=lzw", "png.compression=zip:99",
                            "exr.compression=zip:0", "exr.compression=zips:4.5"}) {
        CliRun r = runCli("validate " + graph + " --set " + set);
        EXPECT_EQ(r.code, 3) << set << ": " << r.out;
        EXPECT_NE(r.out.find("compression"), std::string::npos) << r.out;
    }
    for (const char* set :
         {"png.compression=zip:6", "exr.compression=dwaa:45", "exr.compression=piz", "png.compression=zip"}) {
        CliRun r = runCli("validate " + graph + " --set " + set);
        EXPECT_EQ(r.code, 0) << set << ": " << r.out;
    }
}

// In a batch, an item whose output runs out of room is that item's failure (exit 6): the later
// items still run and the summary is printed (a JPEG on a full disk used to end the process).
GPU_TEST(HostileInput, AnItemThatCannotWriteNeverEndsABatch) {
    const std::string dir = gouache::test::makeTempDir("hostile-batch");
    writeFile(dir + "/big.json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": 512, "height": 512},
        "nodes": {"n": {"type": "noise", "params": {"octaves": 4}},
                  "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "big.jpg"}}}})");
    writeFile(dir + "/small.json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
        "nodes": {"c": {"type": "constant"}, "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "small.exr"}}}})");
    const std::string out =
        gouache::test::runShell("cd " + dir + " && ulimit -f 16 && " + gouache::test::timeoutFor(30) +
                                std::string(GOUACHE_CLI) + " batch big.json small.json; echo rc=$?")
            .out;
    EXPECT_NE(out.find("batch 1/2 big.json: failed, exit 6"), std::string::npos) << out;
    EXPECT_NE(out.find("batch 2/2 small.json: ok"), std::string::npos) << out;
    EXPECT_NE(out.find("1 of 2 item(s) ok"), std::string::npos) << out;
    EXPECT_NE(out.find("rc=6"), std::string::npos) << out;
    EXPECT_FALSE(std::filesystem::exists(dir + "/big.jpg"));
    EXPECT_TRUE(std::filesystem::exists(dir + "/small.exr"));
    EXPECT_EQ(temporariesIn(dir), 0u);
}

// Problems with a param's content name the param, not just its node.
TEST(HostileInput, MessagesNameTheParam) {
    const std::string dir = gouache::test::makeTempDir("hostile-pointer");
    const std::string missing = writeFile(dir + "/missing.json", readGraph(dir + "/nope.exr"));
    CliRun r = runCli("validate " + missing);
    EXPECT_EQ(r.code, 4) << r.out;
    EXPECT_NE(r.out.find("/nodes/r/params/path: "), std::string::npos) << r.out;
    const std::string layers = std::string(GOUACHE_SOURCE_DIR) + "/graphs/exr-layers.json";
    CliRun l = runCli("validate " + layers + " --set diffuse.layer=nosuch");
    EXPECT_NE(l.out.find("/nodes/diffuse/params/layer: "), std::string::npos) << l.out;
    CliRun c = runCli("validate " + layers + " --set diffuse.channels=R,nosuch");
    EXPECT_NE(c.out.find("/nodes/diffuse/params/channels: "), std::string::npos) << c.out;
    const std::string graph = std::string(GOUACHE_SOURCE_DIR) + "/graphs/hello-over.json";
    CliRun w = runCli("validate " + graph + " --set png.compression=piz");
    EXPECT_NE(w.out.find("/nodes/png/params/compression: "), std::string::npos) << w.out;
    // Content errors of other nodes' params.
    const std::string content = writeFile(dir + "/content.json", R"({"format": "gouache-graph", "version": 1, "nodes": {
        "n": {"type": "noise"},
        "k": {"type": "convolve", "inputs": {"in": "n"}, "params": {"kernel": "1 2 x"}},
        "g": {"type": "grade", "inputs": {"in": "n"}, "params": {"blackpoint": [0.5, 0, 0], "whitepoint": [0.5, 1, 1]}},
        "o": {"type": "ocio", "inputs": {"in": "n"}, "params": {"mode": "file", "file": "nope.cube"}}},
        "outputs": ["k", "g", "o"]})");
    CliRun k = runCli("validate " + content);
    EXPECT_EQ(k.code, 4) << k.out;  // the missing LUT file outranks the bad params
    for (const char* pointer : {"/nodes/k/params/kernel: ", "/nodes/g/params/whitepoint: ", "/nodes/o/params/file: "})
        EXPECT_NE(k.out.find(pointer), std::string::npos) << pointer << "\n" << k.out;
}

TEST(HostileInput, ManifestsThatAreNotRegularFilesAreRefused) {
    CliRun r = runCli("batch --manifest /dev/zero");
    EXPECT_EQ(r.code, 4) << r.out;
    EXPECT_NE(r.out.find("not a regular file"), std::string::npos) << r.out;
}

}  // namespace

namespace gouache {
namespace {

// The node limit holds for graphs built in code too.
TEST(HostileInput, GraphsBuiltInCodeBeyondTheNodeLimitAreRefused) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("constant", "c").ok());
    std::string prev = "c";
    for (std::size_t i = 0; i < kMaxGraphNodes; ++i) {
        const std::string id = "g" + std::to_string(i);
        ASSERT_TRUE(g.addNode("gamma", id).ok());
        ASSERT_TRUE(g.connect({prev}, id, "in").ok());
        prev = id;
    }
    g.addOutput({prev});
    const auto problems = g.validate();
    ASSERT_EQ(problems.size(), 1u);
    EXPECT_EQ(problems[0].where, "/nodes");
    EXPECT_NE(problems[0].message.find("at most 50000"), std::string::npos) << problems[0].message;
    EXPECT_FALSE(Plan::build(g).ok());
}

// Plans no device can hold are refused by validate, plan and render before any work, each with
// its own line and exit 3, where render cannot tile them (a half TIFF is not written in tiles; render of a write tiles
// them: TiledRender.FramesBeyondTheDeviceAreTiledWithoutAsking);
// --memory-limit holds the peak to what the operator says (exit 2 for a size that is not one).
// Nothing is written.
GPU_TEST(HostileInput, PlansTooBigForTheDeviceAreRefusedBeforeWork) {
    const std::string dir = gouache::test::makeTempDir("hostile-size");
    writeFile(dir + "/n.json", R"({"format": "gouache-graph", "version": 1, "nodes": {"n": {"type": "noise"},
        "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 3}},
        "w": {"type": "write", "inputs": {"in": "b"}, "params": {"path": "n.tif", "datatype": "half"}}}})");
    const std::string g = dir + "/n.json";
    for (const char* cmd : {"validate", "plan", "render -q"}) {
        for (const char* size : {"65536x65536", "40000x8"}) {
            CliRun r = runCli(std::string(cmd) + " " + g + " --size " + size);
            EXPECT_EQ(r.code, 3) << cmd << " " << size << ": " << r.out;
            EXPECT_NE(r.out.find("/nodes/n: its image is"), std::string::npos) << r.out;
            EXPECT_NE(r.out.find("larger than the largest texture any current GPU takes (32768 a side)"),
                      std::string::npos)
                << r.out;
            EXPECT_NE(r.out.find("; it cannot be rendered in tiles: node 'w': render --tile writes EXR, TIFF, PNG and "
                                 "JPEG files only (a TIFF of 1, 3 or 4 channels, 8, 16-bit or float"),
                      std::string::npos)
                << r.out;
        }
        CliRun m = runCli(std::string(cmd) + " " + g + " --size 4096x4096 --memory-limit 64MiB");
        EXPECT_EQ(m.code, 3) << cmd << ": " << m.out;
        EXPECT_NE(m.out.find("of textures at its peak"), std::string::npos) << m.out;
        EXPECT_NE(m.out.find("more than the 64 MiB of --memory-limit 64MiB"), std::string::npos) << m.out;
        for (const char* bad : {"0", "12x", "-5G", "99999999999999999999", "1.5G", "G"}) {
            CliRun b = runCli(std::string(cmd) + " " + g + " --memory-limit " + bad);
            EXPECT_EQ(b.code, 2) << cmd << " --memory-limit " << bad << ": " << b.out;
        }
        EXPECT_EQ(runCli(std::string(cmd) + " " + g + " --size 64x64 --memory-limit 1G").code, 0) << cmd;
    }
    EXPECT_FALSE(std::filesystem::exists(dir + "/n.tif") && std::filesystem::file_size(dir + "/n.tif") == 0);
    // Beyond this device (llvmpipe takes 16384 a side) but not every GPU: the evaluator refuses
    // it before any pass.
    CliRun dev = runCli("render -q " + g + " --size 20000x64");
    EXPECT_EQ(dev.code, 3) << dev.out;
    EXPECT_NE(dev.out.find("larger than the largest texture this device takes"), std::string::npos) << dev.out;
}

// batch --memory-limit holds every item's plan to it: the item over it fails before any frame
// with the same line as render (exit 3), and the batch goes on with the next item.
GPU_TEST(HostileInput, BatchMemoryLimitFailsOnlyTheItemOverIt) {
    const std::string dir = gouache::test::makeTempDir("hostile-batch-memory");
    auto graph = [&](const std::string& name, int side) {
        writeFile(dir + "/" + name + ".json", R"({"format": "gouache-graph", "version": 1, "settings": {"width": )" +
                                                  std::to_string(side) + R"(, "height": )" + std::to_string(side) +
                                                  R"(}, "nodes": {"n": {"type": "noise"},
            "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 3}},
            "w": {"type": "write", "inputs": {"in": "b"}, "params": {"path": ")" +
                                                  name + R"(.exr"}}}})");
        return dir + "/" + name + ".json";
    };
    const std::string big = graph("big", 4096), small = graph("small", 32);
    CliRun r = runCli("batch -q --memory-limit 64MiB " + big + " " + small);
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_NE(r.out.find("more than the 64 MiB of --memory-limit 64MiB"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("batch: 1 of 2 item(s) ok"), std::string::npos) << r.out;
    EXPECT_FALSE(std::filesystem::exists(dir + "/big.exr"));
    EXPECT_TRUE(std::filesystem::exists(dir + "/small.exr"));
    EXPECT_EQ(runCli("batch -q --memory-limit 1G " + big + " " + small).code, 0);
    EXPECT_EQ(runCli("batch -q --memory-limit 12x " + small).code, 2);
}

// Expressions are bounded (1000 characters, 64 levels of nesting) and a message never echoes a
// hostile string whole: one readable line however long the expression or the duplicated key.
TEST(HostileInput, LongStringsInMessagesAreCut) {
    const std::string dir = gouache::test::makeTempDir("hostile-long");
    const std::string deep = std::string(200000, '(') + "1" + std::string(200000, ')');
    const std::string key(100000, 'k');
    for (const std::string& body :
         {R"("n": {"type": "noise", "params": {"z": {"expr": ")" + deep + R"("}}})",
          R"("n": {"type": "noise", "params": {"z": {"expr": ")" + std::string(70, '(') + "1" + std::string(70, ')') +
              R"("}}})",
          R"("n": {"type": "noise", "params": {"z": {"expr": ")" + std::string(100000, '-') + R"(1"}}})",
          R"("n": {"type": "noise", "comment": {")" + key + R"(": 1, ")" + key + R"(": 2}})"}) {
        writeFile(dir + "/g.json", R"({"format": "gouache-graph", "version": 1, "nodes": {)" + body + "}}");
        CliRun r = runCli("validate " + dir + "/g.json");
        EXPECT_EQ(r.code, 3) << r.out.substr(0, 300);
        EXPECT_LT(r.out.size(), 1200u) << r.out.substr(0, 300);
        EXPECT_NE(r.out.find("/nodes/n/"), std::string::npos) << r.out.substr(0, 300);
    }
}

// An animated param holds at most 100,000 keys (a brush node at most 20,000 dabs): one line with
// the pointer, exit 3.
TEST(HostileInput, KeyCountsAreBounded) {
    const std::string dir = gouache::test::makeTempDir("hostile-keys");
    for (int n : {100000, 100001}) {
        std::string keys;
        for (int i = 0; i < n; ++i) keys += (i ? "," : "") + std::string("[") + std::to_string(i) + ", [4, 4]]";
        writeFile(dir + "/g.json",
                  R"({"format": "gouache-graph", "version": 1, "nodes": {"n": {"type": "noise",
            "params": {"scale": {"keys": [)" +
                      keys + R"(]}}}, "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "o.exr"}}}})");
        CliRun r = runCli("validate " + dir + "/g.json");
        if (n == 100000) {
            EXPECT_EQ(r.code, 0) << r.out.substr(0, 300);
        } else {
            EXPECT_EQ(r.code, 3) << r.out.substr(0, 300);
            EXPECT_NE(r.out.find("/nodes/n/params/scale/keys: more than 100000 keys"), std::string::npos)
                << r.out.substr(0, 300);
        }
    }
}

}  // namespace
}  // namespace gouache

// What a seeded hostile campaign (scripts/hostile_campaign.py, ~8000 cases) found, one case each.
GPU_TEST(HostileInput, CampaignFindingsAreRefusedCleanly) {
    const std::string dir = gouache::test::makeTempDir("hostile-campaign");
    auto graph = [&](const std::string& name, const std::string& nodes) {
        return writeFile(
            dir + "/" + name, R"({"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
            "nodes": {)" + nodes + "}}");
    };
    auto expect = [](const CliRun& r, int code, const std::string& says, const char* what) {
        EXPECT_EQ(r.code, code) << what << ": " << r.out;
        EXPECT_NE(r.out.find(says), std::string::npos) << what << ": " << r.out;
    };
    // A file of a format whose OpenImageIO reader is not hardened (a damaged IFF corrupted the
    // heap: SIGABRT) is refused by its first bytes, renamed or not; so is writing one (JPEG 2000
    // under 32 px wrote a file that does not open, exit 0).
    writeFile(dir + "/c.iff", std::string("FOR4\0\0\0\x40"
                                          "CIMG",
                                          12) +
                                  std::string(64, 'x'));
    writeFile(dir + "/c.png", std::string("FOR4\0\0\0\x40"
                                          "CIMG",
                                          12) +
                                  std::string(64, 'x'));
    for (const char* f : {"c.iff", "c.png"}) {
        const std::string g = graph(std::string("r-") + f + ".json",
                                    std::string(R"("r": {"type": "read", "params": {"path": ")") + f + R"("}},
            "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "o.png"}})");
        expect(runCli("render -q " + g), 4, "not a PNG, JPEG, TIFF or EXR file", f);
    }
    expect(runCli("validate " + graph("jp2.json", R"("c": {"type": "constant"},
            "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o.jp2"}})")),
           3, "/nodes/w/params/path: '.jp2' is not a format write stores", "jp2");
    // A NUL in a layer name (exit 1: "unexpected: Image channel name cannot be an empty string")
    // or in a path (o\0x.png wrote `o`), and in a node id (the message was cut at the NUL).
    expect(runCli("validate " + graph("nul-layer.json", R"("c": {"type": "constant"},
            "w": {"type": "write_layers", "inputs": {"in": "c", "layer1": "c"},
                  "params": {"path": "l.exr", "layers": ["\u0000"], "multipart": true}})")),
           3, "/nodes/w/params/layers: layers[0]: the name has a control character", "NUL layer");
    expect(runCli("validate " + graph("nul-path.json", R"("c": {"type": "constant"},
            "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o\u0000x.png"}})")),
           3, "/nodes/w/params/path: path contains a NUL character", "NUL path");
    expect(runCli("validate " + graph("nul-id.json", R"("c\u0000": {"type": "constant"})")), 3,
           "/nodes/c\\x00: invalid node id", "NUL id");
    // A finite colour beyond float (1e39 became `inf` in a shader: exit 7).
    expect(runCli("validate " + graph("inf.json", R"("c": {"type": "constant", "params": {"color": [0, 1e39, 0, 1]}},
            "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o.exr"}})")),
           3, "/nodes/c/params/color: color: 1e+39 is beyond the 32-bit float range", "1e39");
    // Key frames of ±1e308 (their distance overflowed to a NaN value).
    expect(
        runCli(
            "validate " +
            graph("keys.json",
                  R"("n": {"type": "noise", "params": {"z": {"keys": [[-1e308, 0], [1e308, 1]], "interp": "smooth"}}},
            "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "o.exr"}})")),
        3, "/nodes/n/params/z/keys/0/0: frame -1e+308 is outside [-1e9, 1e9]", "keys");
    // A constant larger than any texture (it passed validate; 16384x32768 took 17 GB, then exit 7):
    // validate says render tiles it (a PNG is written through tiles too).
    expect(runCli("validate " + graph("big.json", R"("c": {"type": "constant", "params": {"width": 40000, "height": 8}},
            "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o.png"}})")),
           0, "(render tiles it: untiled, /nodes/c: its image is 40000x8, larger than the largest texture",
           "big constant");
    // stdout is an output: a full one is exit 6 (it was 0 with the job script lost), and a reader
    // that goes away is a failed write, not SIGPIPE (which left temporaries).
    const std::string one = graph("one.json", R"("c": {"type": "constant"},
            "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "o.####.png"}})");
    expect(runCli("farm slurm " + one + " --frames 1-4 > /dev/full"), 6, "standard output: write failed", "/dev/full");
    expect(runCli("plan " + one + " > /dev/full"), 6, "standard output: write failed", "plan /dev/full");
    CliRun piped = gouache::test::runShell(
        "cd " + dir + " && (" + gouache::test::timeoutFor(20) + GOUACHE_CLI + " render " + one +
        " --frames 1-40 --progress json 2>err.txt; echo $? >rc.txt) | head -c 1 >/dev/null; cat rc.txt err.txt");
    EXPECT_EQ(piped.out.rfind("6\n", 0), 0u) << piped.out;
    EXPECT_NE(piped.out.find("standard output: write failed: Broken pipe"), std::string::npos) << piped.out;
    // Slurm options are lines of the script: a newline would be a shell command. A FIFO as the
    // script blocked forever.
    expect(runCli("farm slurm " + one + " --frames 1-2 --partition \"$(printf 'gpu\\ntouch " + dir + "/INJECTED')\""),
           2, "--partition may hold", "partition");
    EXPECT_FALSE(std::filesystem::exists(dir + "/INJECTED"));
    expect(runCli("farm slurm " + one + " --frames 1-2 --time '1:00;id'"), 2, "--time is Slurm's", "time");
    ASSERT_EQ(::mkfifo((dir + "/fifo").c_str(), 0600), 0);
    expect(runCli("farm slurm " + one + " --frames 1-4 --script " + dir + "/fifo"), 6, "is not a regular file", "fifo");
    // A texture whose side is allowed but whose bytes the driver refuses (llvmpipe: 16384² float
    // is 4 GiB, it takes 1.5) is refused before any pass, not GL_OUT_OF_MEMORY (exit 7).
    const std::size_t maxBytes = gouache::test::testBackend().limits().maxTextureBytes;
    if (maxBytes > 0 && maxBytes < (std::size_t(4) << 30)) {
        const std::string big = writeFile(dir + "/n16k.json", R"({"format": "gouache-graph", "version": 1,
            "settings": {"width": 16384, "height": 16384},
            "nodes": {"n": {"type": "noise", "params": {"octaves": 1}},
                      "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "o.exr"}}}})");
        expect(runCli("render -q --tile off " + big), 3,
               "/nodes/n: its image is 16384x16384 float (4.0 GiB), more than one texture", "16384^2 float");
    }
    for (const auto& e : std::filesystem::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().find("gouache-tmp"), std::string::npos) << e.path();
}
