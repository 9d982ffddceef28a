// The sandbox for graphs from elsewhere (core/PathPolicy.h, --allow-read / --allow-write): every
// path a graph names is judged by where it resolves — `..`, absolute paths, symlinked files and
// folders — and refused with exit 9 and the param's JSON pointer before it is opened, by
// validate, plan, render and batch alike (manifests carry their own folders). Without the
// options nothing is restricted.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "core/PathPolicy.h"
#include "tests/TestSupport.h"

namespace {

namespace fs = std::filesystem;
using gouache::PathPolicy;
using CliRun = gouache::test::ShellRun;

CliRun inDir(const std::string& dir, const std::string& args) {
    return gouache::test::runShell("cd " + dir + " && " + gouache::test::timeoutFor(30) + std::string(GOUACHE_CLI) +
                                   " " + args);
}

void writeFile(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

bool has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// root/in (a graph, an image, links out), root/out, root/secret, root/in2 (a name that shares
// in's prefix).
struct Tree {
    std::string root;
    Tree() {
        root = gouache::test::makeTempDir("sandbox");
        for (const char* d : {"in", "out", "secret", "in2"}) fs::create_directories(root + "/" + d);
        fs::copy_file(std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/checker.png", root + "/in/checker.png");
        fs::copy_file(root + "/in/checker.png", root + "/secret/s.png");
        fs::copy_file(root + "/in/checker.png", root + "/in2/p.png");
        fs::create_symlink("../secret/s.png", root + "/in/link.png");  // a file link out
        fs::create_symlink("../secret", root + "/in/secretdir");       // a folder link out
        fs::create_symlink("../secret", root + "/out/escape");         // a write folder link out
        fs::copy_file(std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio", root + "/secret/config.ocio");
        fs::copy_file(std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/film-stock.cube", root + "/secret/film.cube");
        writeFile(root + "/in/g.json",
                  R"({"format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},
            "nodes": {"r": {"type": "read", "params": {"path": "checker.png"}},
                      "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "../out/o.png"}}}})");
    }
    std::string sandbox() const { return " --allow-read in --allow-write out"; }
};

GPU_TEST(Sandbox, WithoutOptionsNothingIsRestricted) {
    Tree t;
    CliRun r = inDir(t.root, "render in/g.json -q --set r.path=../secret/s.png");
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(fs::exists(t.root + "/out/o.png"));
}

GPU_TEST(Sandbox, InsideTheFoldersRenders) {
    Tree t;
    CliRun r = inDir(t.root, "render in/g.json -q" + t.sandbox());
    EXPECT_EQ(r.code, 0) << r.out;
    EXPECT_TRUE(fs::exists(t.root + "/out/o.png"));
}

TEST(Sandbox, ReadsThatResolveOutsideAreRefusedByEveryCommand) {
    Tree t;
    const std::string abs = t.root + "/secret/s.png";
    for (const std::string& path :
         {std::string("../secret/s.png"), abs, std::string("link.png"), std::string("secretdir/s.png"),
          std::string("../in2/p.png"), std::string("./../in/../secret/s.png"), std::string("/etc/passwd")}) {
        for (const char* cmd : {"validate", "plan", "render -q"}) {
            CliRun r = inDir(t.root, std::string(cmd) + " in/g.json" + t.sandbox() + " --set r.path=" + path);
            EXPECT_EQ(r.code, 9) << cmd << " " << path << ": " << r.out;
            EXPECT_TRUE(has(r.out, "/nodes/r/params/path: ")) << r.out;
            EXPECT_TRUE(has(r.out, "outside the folders this run may read")) << r.out;
        }
    }
    EXPECT_FALSE(fs::exists(t.root + "/out/o.png"));  // refused before anything ran
}

GPU_TEST(Sandbox, WritesOutsideTheWriteFoldersAreRefused) {
    Tree t;
    for (const std::string& path : {std::string("../secret/x.png"), t.root + "/secret/x.png",
                                    std::string("../out/escape/x.png"), std::string("x.png")}) {
        CliRun r = inDir(t.root, "render in/g.json -q" + t.sandbox() + " --set w.path=" + path);
        EXPECT_EQ(r.code, 9) << path << ": " << r.out;
        EXPECT_TRUE(has(r.out, "/nodes/w/params/path: ")) << r.out;
        EXPECT_TRUE(has(r.out, "outside the folders this run may write")) << r.out;
    }
    // -o is checked as the write's path; with --allow-read alone nothing may be written.
    CliRun o = inDir(t.root, "render in/g.json -q" + t.sandbox() + " -o secret/y.png");
    EXPECT_EQ(o.code, 9) << o.out;
    CliRun none = inDir(t.root, "render in/g.json -q --allow-read in");
    EXPECT_EQ(none.code, 9) << none.out;
    EXPECT_TRUE(has(none.out, "no --allow-write folder given")) << none.out;
    for (const auto& e : fs::directory_iterator(t.root + "/secret"))
        EXPECT_TRUE(e.path().filename() == "s.png" || e.path().extension() == ".ocio" ||
                    e.path().extension() == ".cube")
            << "written outside: " << e.path();
    // What may be written may be read.
    ASSERT_EQ(inDir(t.root, "render in/g.json -q" + t.sandbox()).code, 0);
    CliRun back =
        inDir(t.root, "render in/g.json -q --allow-write out --set r.path=../out/o.png --set w.path=../out/p.png");
    EXPECT_EQ(back.code, 0) << back.out;
}

TEST(Sandbox, OcioConfigsAndLutFilesAreJudgedToo) {
    Tree t;
    writeFile(t.root + "/in/lut.json",
              R"({"format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},
        "nodes": {"r": {"type": "read", "params": {"path": "checker.png"}},
                  "c": {"type": "ocio", "inputs": {"in": "r"}, "params": {"mode": "file", "file": "../secret/film.cube"}},
                  "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "../out/o.png"}}}})");
    CliRun lut = inDir(t.root, "validate in/lut.json" + t.sandbox());
    EXPECT_EQ(lut.code, 9) << lut.out;
    EXPECT_TRUE(has(lut.out, "/nodes/c/params/file: ")) << lut.out;
    writeFile(t.root + "/in/cfg.json", R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 16, "height": 16, "ocio_config": "../secret/config.ocio"},
        "nodes": {"r": {"type": "read", "params": {"path": "checker.png", "colorspace": "linear"}},
                  "w": {"type": "write", "inputs": {"in": "r"}, "params": {"path": "../out/o.png"}}}})");
    CliRun cfg = inDir(t.root, "validate in/cfg.json" + t.sandbox());
    EXPECT_EQ(cfg.code, 9) << cfg.out;
    EXPECT_TRUE(has(cfg.out, "/settings/ocio_config: ")) << cfg.out;
    // The operator's own --ocio is theirs to choose.
    CliRun op = inDir(t.root, "validate in/cfg.json" + t.sandbox() + " --ocio secret/config.ocio");
    EXPECT_EQ(op.code, 0) << op.out;
    // Unrestricted, both are fine.
    EXPECT_EQ(inDir(t.root, "validate in/lut.json").code, 0);
    EXPECT_EQ(inDir(t.root, "validate in/cfg.json").code, 0);
}

// A config the graph names, inside the sandbox, may still read LUT files only from inside it:
// its search path leading out is refused (exit 9, the param's pointer, the colour space and the
// file), even for a colour space the graph does not use; its own folder's LUTs are fine.
GPU_TEST(Sandbox, AConfigTheGraphNamesReadsLutsOnlyInsideTheSandbox) {
    Tree t;
    const std::string data = std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/";
    fs::create_directories(t.root + "/in/cfg");
    for (const char* lut : {"film-stock.cube", "log-curve.spi1d", "tint-rgb.spi1d"}) {
        fs::copy_file(data + lut, t.root + "/secret/" + lut);
        fs::copy_file(data + lut, t.root + "/in/cfg/" + lut);
    }
    std::ifstream in(data + "config.ocio");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    writeFile(t.root + "/in/cfg/config.ocio", text);
    const std::string dot = "search_path: \".\"";
    ASSERT_NE(text.find(dot), std::string::npos);
    writeFile(t.root + "/in/cfg/outside.ocio",
              text.replace(text.find(dot), dot.size(), "search_path: \"../../secret\""));
    auto graph = [&](const std::string& config) {
        writeFile(t.root + "/in/c.json",
                  R"({"format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},
            "nodes": {"r": {"type": "read", "params": {"path": "checker.png"}},
                      "c": {"type": "ocio", "inputs": {"in": "r"},
                            "params": {"config": ")" +
                      config + R"(", "src": "linear", "dst": "sRGB"}},
                      "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "../out/o.png"}}}})");
    };
    graph("cfg/outside.ocio");
    for (const char* cmd : {"validate", "render -q"}) {
        CliRun r = inDir(t.root, std::string(cmd) + " in/c.json" + t.sandbox());
        EXPECT_EQ(r.code, 9) << cmd << ": " << r.out;
        EXPECT_TRUE(has(r.out, "/nodes/c/params/config: ")) << r.out;
        EXPECT_TRUE(has(r.out, "reads a LUT file outside the sandbox")) << r.out;
        EXPECT_TRUE(has(r.out, "secret/")) << r.out;
    }
    EXPECT_FALSE(fs::exists(t.root + "/out/o.png"));
    EXPECT_EQ(inDir(t.root, "validate in/c.json").code, 0);  // unrestricted: fine
    graph("cfg/config.ocio");
    CliRun inside = inDir(t.root, "render -q in/c.json" + t.sandbox());
    EXPECT_EQ(inside.code, 0) << inside.out;
    EXPECT_TRUE(fs::exists(t.root + "/out/o.png"));
}

GPU_TEST(Sandbox, BatchManifestsCarryFoldersForEveryItemAndPerItem) {
    Tree t;
    writeFile(t.root + "/m.json", R"({"allow_read": ["in"], "items": [
        {"name": "fine", "graph": "in/g.json", "allow_write": ["out"]},
        {"name": "escape", "graph": "in/g.json", "allow_write": ["out"], "set": {"r.path": "../secret/s.png"}},
        {"name": "nowrite", "graph": "in/g.json", "set": {"w.path": "../out/q.png"}},
        {"name": "also", "graph": "in/g.json", "allow_write": ["out"], "set": {"w.path": "../out/r.png"}}]})");
    CliRun r = inDir(t.root, "batch --manifest m.json -q");
    EXPECT_EQ(r.code, 9) << r.out;
    EXPECT_TRUE(has(r.out, "escape")) << r.out;
    EXPECT_TRUE(fs::exists(t.root + "/out/o.png")) << r.out;   // item 1
    EXPECT_FALSE(fs::exists(t.root + "/out/q.png")) << r.out;  // item 3: no write folder
    EXPECT_TRUE(fs::exists(t.root + "/out/r.png")) << r.out;   // the batch went on to item 4
    // The command line's folders add to every item's.
    fs::remove(t.root + "/out/o.png");
    writeFile(t.root + "/m2.json", R"([{"graph": "in/g.json"}])");
    EXPECT_EQ(inDir(t.root, "batch --manifest m2.json -q --allow-read in").code, 9);
    EXPECT_EQ(inDir(t.root, "batch --manifest m2.json -q --allow-read in --allow-write out").code, 0);
    EXPECT_TRUE(fs::exists(t.root + "/out/o.png"));
    // A bad folder list is the manifest's error, with its pointer.
    writeFile(t.root + "/m3.json", R"({"allow_read": "in", "items": [{"graph": "in/g.json"}]})");
    CliRun bad = inDir(t.root, "batch --manifest m3.json -q");
    EXPECT_EQ(bad.code, 3) << bad.out;
    EXPECT_TRUE(has(bad.out, "/allow_read: expected a list of folders")) << bad.out;
}

TEST(Sandbox, FoldersMustExist) {
    Tree t;
    CliRun r = inDir(t.root, "validate in/g.json --allow-read nosuch");
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_TRUE(has(r.out, "--allow-read nosuch: not an existing folder")) << r.out;
    CliRun f = inDir(t.root, "validate in/g.json --allow-write in/checker.png");
    EXPECT_EQ(f.code, 2) << f.out;
}

TEST(Sandbox, PolicyJudgesResolvedPaths) {
    Tree t;
    auto p = PathPolicy::make({t.root + "/in"}, {t.root + "/out/"});
    ASSERT_TRUE(p.ok()) << p.error().message;
    EXPECT_FALSE(p->refuseRead(t.root + "/in/checker.png"));
    EXPECT_FALSE(p->refuseRead(t.root + "/in"));
    EXPECT_FALSE(p->refuseRead(t.root + "/in/not-yet/there.exr"));  // a file that does not exist yet
    EXPECT_FALSE(p->refuseRead(t.root + "/out/x.exr"));             // writable, so readable
    EXPECT_TRUE(p->refuseRead(t.root + "/in2/p.png"));              // a shared prefix is not inside
    EXPECT_TRUE(p->refuseRead(t.root + "/in/link.png"));
    EXPECT_TRUE(p->refuseRead(t.root + "/in/secretdir/s.png"));
    EXPECT_TRUE(p->refuseRead(t.root + "/in/nothere/../../secret/s.png"));
    EXPECT_TRUE(p->refuseWrite(t.root + "/in/x.png"));
    EXPECT_FALSE(p->refuseWrite(t.root + "/out/x.png"));
    EXPECT_TRUE(p->refuseWrite(t.root + "/out/escape/x.png"));
    PathPolicy q = *p;
    q.allowFile(t.root + "/secret/config.ocio", false);
    EXPECT_FALSE(q.refuseRead(t.root + "/secret/config.ocio"));
    EXPECT_TRUE(q.refuseRead(t.root + "/secret/s.png"));
    EXPECT_TRUE(q.refuseWrite(t.root + "/secret/config.ocio"));
}

}  // namespace
