// Sequences: the frame-range syntax, frame patterns in paths, and `gouache render --frames` /
// `gouache batch` end to end (pattern expansion in read and write nodes, I/O threads,
// --skip-existing, --progress json, deterministic reruns, manifests, exit codes).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <OpenImageIO/imageio.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "core/FramePattern.h"
#include "core/FrameRange.h"
#include "core/Hash.h"
#include "tests/TestSupport.h"

namespace fs = std::filesystem;
using namespace gouache;

namespace {

std::vector<int> framesOf(const std::string& text) {
    auto r = parseFrameRanges(text);
    EXPECT_TRUE(r.ok()) << text << ": " << (r.ok() ? "" : r.geterror());
    return r.ok() ? r->frames : std::vector<int>{};
}

std::string frameError(const std::string& text) {
    auto r = parseFrameRanges(text);
    EXPECT_FALSE(r.ok()) << "'" << text << "' should be refused";
    if (r.ok()) return {};
    EXPECT_EQ(r.error().kind, ErrorKind::Usage);
    return r.geterror();
}

struct CliResult {
    int code = -1;
    std::string out;
};

// stdout only, or stdout + stderr.
CliResult cli(const std::string& args, bool withStderr = true) {
    CliResult r;
    std::string cmd = std::string(GOUACHE_CLI) + " " + args + (withStderr ? " 2>&1" : " 2>/dev/null");
    FILE* p = popen(cmd.c_str(), "r");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
    int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::string writeText(const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
    return path;
}

// A 16x8 half EXR filled with (v, v/2, 0, 1).
void writeExr(const std::string& path, float v) {
    const int w = 16, h = 8;
    std::vector<float> px(std::size_t(w) * h * 4);
    for (std::size_t i = 0; i < px.size(); i += 4) px[i] = v, px[i + 1] = v / 2, px[i + 2] = 0, px[i + 3] = 1;
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out);
    OIIO::ImageSpec spec(w, h, 4, OIIO::TypeDesc::HALF);
    ASSERT_TRUE(out->open(path, spec));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
    out->close();
}

float firstRed(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) return -1.0f;
    std::vector<float> px(std::size_t(in->spec().width) * in->spec().height * in->spec().nchannels);
    if (!in->read_image(0, 0, 0, in->spec().nchannels, OIIO::TypeDesc::FLOAT, px.data())) return -1.0f;
    return px[0];
}

std::string fileBytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

// The file's bytes, hashed: every byte counts, the header's DateTime included (Gouache writes a
// deterministic one, core/DateStamp.h).
std::uint64_t fileHash(const std::string& path) {
    Hasher h;
    h.str(fileBytes(path));
    return h.digest();
}

std::string headerDateTime(const std::string& path) {
    auto in = OIIO::ImageInput::open(path);
    return in ? in->spec().get_string_attribute("DateTime") : "(unreadable)";
}

// in.0001.exr .. in.000N.exr with red = frame / 10, and a read -> srgb-free passthrough graph.
std::string makeSequence(const std::string& dir, int first, int last) {
    for (int f = first; f <= last; ++f) writeExr(dir + "/" + expandFramePattern("in.####.exr", f), float(f) / 10.0f);
    return writeText(dir + "/seq.json", R"({"format": "gouache-graph", "version": 1,
      "settings": {"width": 16, "height": 8},
      "nodes": {"r": {"type": "read", "params": {"path": "in.####.exr"}},
                "bg": {"type": "constant", "params": {"color": [0, 0, 0, 1]}},
                "o": {"type": "over", "inputs": {"fg": "r", "bg": "bg"}},
                "w": {"type": "write", "inputs": {"in": "o"}, "params": {"path": "out/o.####.exr"}}}})");
}

}  // namespace

TEST(SequenceFrames, NukeRangeSyntax) {
    EXPECT_EQ(framesOf("5"), (std::vector<int>{5}));
    EXPECT_EQ(framesOf("-3"), (std::vector<int>{-3}));
    EXPECT_EQ(framesOf("1-5"), (std::vector<int>{1, 2, 3, 4, 5}));
    EXPECT_EQ(framesOf("1-10x3"), (std::vector<int>{1, 4, 7, 10}));
    EXPECT_EQ(framesOf("1-10x2"), (std::vector<int>{1, 3, 5, 7, 9}));
    EXPECT_EQ(framesOf("1,5,10-12"), (std::vector<int>{1, 5, 10, 11, 12}));
    EXPECT_EQ(framesOf("1-4x1 8-10x1 12-14x1"), (std::vector<int>{1, 2, 3, 4, 8, 9, 10, 12, 13, 14}));
    EXPECT_EQ(framesOf("-10--5"), (std::vector<int>{-10, -9, -8, -7, -6, -5}));
    EXPECT_EQ(framesOf("-3-3"), (std::vector<int>{-3, -2, -1, 0, 1, 2, 3}));
    // Descending, as Nuke's FrameRange with a negative increment.
    EXPECT_EQ(framesOf("10-1x3"), (std::vector<int>{10, 7, 4, 1}));
    EXPECT_EQ(framesOf("3-1"), (std::vector<int>{3, 2, 1}));
    // Order kept, repeats rendered once at their first place.
    EXPECT_EQ(framesOf("5,1-3,2,5"), (std::vector<int>{5, 1, 2, 3}));
    EXPECT_EQ(framesOf(" 7 , 8 "), (std::vector<int>{7, 8}));
    EXPECT_EQ(framesOf("1-100").size(), 100u);
}

TEST(SequenceFrames, ErrorsNameTheBadToken) {
    EXPECT_NE(frameError("").find("empty"), std::string::npos);
    EXPECT_NE(frameError("1,a,3").find("'a'"), std::string::npos);
    EXPECT_NE(frameError("1-").find("'1-'"), std::string::npos);
    EXPECT_NE(frameError("1-10x0").find("'1-10x0'"), std::string::npos);
    EXPECT_NE(frameError("1-10x-2").find("positive"), std::string::npos);
    EXPECT_NE(frameError("5x2").find("needs a range"), std::string::npos);
    EXPECT_NE(frameError("1-2-3").find("'1-2-3'"), std::string::npos);
    EXPECT_NE(frameError("1..5").find("'1..5'"), std::string::npos);
    EXPECT_NE(frameError("1-99999999999").find("'1-99999999999'"), std::string::npos);
    EXPECT_NE(frameError("0-2000000").find("more than"), std::string::npos);
}

TEST(SequenceFrames, StartEndStep) {
    auto a = frameRangeFromStartEnd(1, 5, 2);
    ASSERT_TRUE(a.ok());
    EXPECT_EQ(a->frames, (std::vector<int>{1, 3, 5}));
    auto b = frameRangeFromStartEnd(-2, -4);
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(b->frames, (std::vector<int>{-2, -3, -4}));
    EXPECT_FALSE(frameRangeFromStartEnd(1, 5, 0).ok());
    EXPECT_EQ(describeFrames(*a), "frames 1,3,5");
}

TEST(SequencePattern, HashesAndPrintf) {
    EXPECT_TRUE(hasFramePattern("a.####.exr"));
    EXPECT_TRUE(hasFramePattern("a.%04d.exr"));
    EXPECT_TRUE(hasFramePattern("a.%d.exr"));
    EXPECT_FALSE(hasFramePattern("a.exr"));
    EXPECT_FALSE(hasFramePattern("100%.exr"));
    EXPECT_FALSE(hasFramePattern("a%s.exr"));
    EXPECT_EQ(expandFramePattern("a.####.exr", 42), "a.0042.exr");
    EXPECT_EQ(expandFramePattern("a.#.exr", 42), "a.42.exr");
    EXPECT_EQ(expandFramePattern("a.##.exr", 12345), "a.12345.exr");
    EXPECT_EQ(expandFramePattern("a.%04d.exr", 42), "a.0042.exr");
    EXPECT_EQ(expandFramePattern("a.%d.exr", 7), "a.7.exr");
    EXPECT_EQ(expandFramePattern("a.%6d.exr", 7), "a.000007.exr");
    EXPECT_EQ(expandFramePattern("shot_##/a.####.exr", 3), "shot_03/a.0003.exr");
    EXPECT_EQ(expandFramePattern("a.####.exr", 0), "a.0000.exr");
    // Negative: the sign in front of the padded digits.
    EXPECT_EQ(expandFramePattern("a.####.exr", -5), "a.-0005.exr");
    EXPECT_EQ(expandFramePattern("a.%04d.exr", -5), "a.-0005.exr");
    EXPECT_EQ(expandFramePattern("a.exr", 5), "a.exr");
    EXPECT_EQ(expandFramePattern("50%.%03d%", 5), "50%.005%");
}

GPU_TEST(SequenceCli, RendersEveryFrameToItsPattern) {
    std::string dir = test::makeTempDir("seq-render");
    std::string g = makeSequence(dir, 1, 5);
    fs::create_directories(dir + "/out");
    CliResult r = cli("render " + g + " --frames 1-5 --progress none");
    ASSERT_EQ(r.code, 0) << r.out;
    for (int f = 1; f <= 5; ++f) {
        std::string out = dir + "/out/o." + expandFramePattern("####", f) + ".exr";
        ASSERT_TRUE(fs::exists(out)) << out << "\n" << r.out;
        // The read expanded its path at the same frame: red = frame / 10 (half precision).
        EXPECT_NEAR(firstRed(out), f / 10.0, 1e-3) << out;
        EXPECT_NE(r.out.find("wrote " + out), std::string::npos) << r.out;
    }
    // --start/--end with a step, and synchronous I/O give the same files.
    fs::create_directories(dir + "/out2");
    CliResult s = cli("render " + g + " --start 1 --end 5 --step 2 --no-io-threads --set w.path=out2/o.%04d.exr");
    ASSERT_EQ(s.code, 0) << s.out;
    for (int f : {1, 3, 5})
        EXPECT_EQ(fileHash(dir + "/out2/o." + expandFramePattern("####", f) + ".exr"),
                  fileHash(dir + "/out/o." + expandFramePattern("####", f) + ".exr"));
    EXPECT_FALSE(fs::exists(dir + "/out2/o.0002.exr"));
    for (const auto& e : fs::directory_iterator(dir + "/out"))
        EXPECT_EQ(e.path().filename().string().find(".gouache-tmp-"), std::string::npos) << "temporary left behind";
}

GPU_TEST(SequenceCli, NegativeFrames) {
    std::string dir = test::makeTempDir("seq-negative");
    for (int f = -2; f <= 0; ++f) writeExr(dir + "/" + expandFramePattern("in.####.exr", f), 0.5f);
    std::string g = makeSequence(dir, 1, 0);  // graph only
    fs::create_directories(dir + "/out");
    CliResult r = cli("render " + g + " --frames=-2-0 -q");
    ASSERT_EQ(r.code, 0) << r.out;
    for (const char* name : {"o.-0002.exr", "o.-0001.exr", "o.0000.exr"})
        EXPECT_TRUE(fs::exists(dir + "/out/" + name)) << name;
}

GPU_TEST(SequenceCli, PatternlessOutputOnSeveralFramesIsAUsageError) {
    std::string dir = test::makeTempDir("seq-nopattern");
    std::string g = makeSequence(dir, 1, 2);
    CliResult a = cli("render " + g + " --frames 1-2 -o " + dir + "/single.exr");
    EXPECT_EQ(a.code, 2) << a.out;
    EXPECT_NE(a.out.find("no frame pattern"), std::string::npos) << a.out;
    EXPECT_NE(a.out.find("single.exr"), std::string::npos) << a.out;
    CliResult b = cli("render " + g + " --frames 1,2 --set w.path=out/fixed.exr");
    EXPECT_EQ(b.code, 2) << b.out;
    EXPECT_NE(b.out.find("node 'w'"), std::string::npos) << b.out;
    EXPECT_FALSE(fs::exists(dir + "/single.exr"));
    // One frame with a fixed name is fine; bad syntax and mixed options are usage errors too.
    fs::create_directories(dir + "/out");
    EXPECT_EQ(cli("render " + g + " --frames 2 -q -o " + dir + "/single.exr").code, 0);
    CliResult c = cli("render " + g + " --frames 1-x");
    EXPECT_EQ(c.code, 2);
    EXPECT_NE(c.out.find("'1-x'"), std::string::npos) << c.out;
    EXPECT_EQ(cli("render " + g + " --frames 1-2 --start 1 --end 2").code, 2);
    EXPECT_EQ(cli("render " + g + " --start 1").code, 2);
}

GPU_TEST(SequenceCli, MissingFrameAndFailedWriteExitCodes) {
    std::string dir = test::makeTempDir("seq-codes");
    std::string g = makeSequence(dir, 1, 2);
    fs::create_directories(dir + "/out");
    CliResult a = cli("render " + g + " --frames 1-3 -q");  // in.0003.exr is missing
    EXPECT_EQ(a.code, 4) << a.out;
    EXPECT_NE(a.out.find("in.0003.exr"), std::string::npos) << a.out;
    EXPECT_TRUE(fs::exists(dir + "/out/o.0002.exr"));  // frames before it were written
    CliResult b = cli("render " + g + " --frames 1-2 -q --set w.path=nofolder/o.####.exr");  // write on an I/O thread
    EXPECT_EQ(b.code, 6) << b.out;
    EXPECT_NE(b.out.find("folder does not exist"), std::string::npos) << b.out;
}

GPU_TEST(SequenceCli, SkipExistingLeavesFinishedFramesAlone) {
    std::string dir = test::makeTempDir("seq-skip");
    std::string g = makeSequence(dir, 1, 3);
    fs::create_directories(dir + "/out");
    ASSERT_EQ(cli("render " + g + " --frames 1-3 -q").code, 0);
    std::vector<fs::file_time_type> before;
    for (int f = 1; f <= 3; ++f) before.push_back(fs::last_write_time(dir + "/out/o.000" + std::to_string(f) + ".exr"));
    fs::remove(dir + "/out/o.0002.exr");
    writeText(dir + "/out/o.0003.exr", "not an image");  // a foreign, broken file is redone
    CliResult r = cli("render " + g + " --frames 1-3 --skip-existing --progress none");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_EQ(fs::last_write_time(dir + "/out/o.0001.exr"), before[0]);
    EXPECT_NE(r.out.find("skipped frame 1"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("skipped frame 2"), std::string::npos) << r.out;
    EXPECT_NEAR(firstRed(dir + "/out/o.0002.exr"), 0.2, 1e-3);
    EXPECT_NEAR(firstRed(dir + "/out/o.0003.exr"), 0.3, 1e-3);
    CliResult again = cli("render " + g + " --frames 1-3 --skip-existing --progress none");
    EXPECT_EQ(again.code, 0) << again.out;
    EXPECT_NE(again.out.find("skipped 3 frame(s)"), std::string::npos) << again.out;
}

// A frame cut short (good header, missing pixels: a crash or a full disk under another writer)
// is redone by --skip-existing, not skipped because it exists.
GPU_TEST(SequenceCli, SkipExistingRedoesFramesThatDoNotDecode) {
    std::string dir = test::makeTempDir("seq-skip-truncated");
    std::string g = makeSequence(dir, 1, 3);
    fs::create_directories(dir + "/out");
    ASSERT_EQ(cli("render " + g + " --frames 1-3 -q").code, 0);
    const std::string cut = dir + "/out/o.0002.exr";
    fs::resize_file(cut, fs::file_size(cut) * 2 / 3);
    CliResult r = cli("render " + g + " --frames 1-3 --skip-existing --progress none");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("skipped frame 1"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("skipped frame 2"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("skipped frame 3"), std::string::npos) << r.out;
    EXPECT_NEAR(firstRed(cut), 0.2, 1e-3);
}

// write_layers is a file-writing sink like write: its path gets the pattern check, the "wrote"
// lines and --skip-existing too.
GPU_TEST(SequenceCli, WriteLayersFollowsTheSequenceRules) {
    std::string dir = test::makeTempDir("seq-layers");
    makeSequence(dir, 1, 2);
    std::string g = writeText(dir + "/layers.json", R"({"format": "gouache-graph", "version": 1,
      "settings": {"width": 16, "height": 8},
      "nodes": {"r": {"type": "read", "params": {"path": "in.####.exr"}},
                "bg": {"type": "constant", "params": {"color": [0, 0, 0, 1]}},
                "o": {"type": "over", "inputs": {"fg": "r", "bg": "bg"}},
                "w": {"type": "write_layers", "inputs": {"in": "o", "layer1": "r"},
                      "params": {"path": "out/L.####.exr", "layers": ["plate"]}}}})");
    fs::create_directories(dir + "/out");
    CliResult fixed = cli("render " + g + " --frames 1-2 --set w.path=out/L.exr");
    EXPECT_EQ(fixed.code, 2) << fixed.out;
    EXPECT_NE(fixed.out.find("node 'w'"), std::string::npos) << fixed.out;
    EXPECT_FALSE(fs::exists(dir + "/out/L.exr"));
    CliResult r = cli("render " + g + " --frames 1-2 --progress none");
    ASSERT_EQ(r.code, 0) << r.out;
    for (int f = 1; f <= 2; ++f) {
        const std::string out = dir + "/out/L." + expandFramePattern("####", f) + ".exr";
        EXPECT_TRUE(fs::exists(out)) << out;
        EXPECT_NE(r.out.find("wrote " + out), std::string::npos) << r.out;
    }
    CliResult again = cli("render " + g + " --frames 1-2 --skip-existing --progress none");
    EXPECT_EQ(again.code, 0) << again.out;
    EXPECT_NE(again.out.find("skipped 2 frame(s)"), std::string::npos) << again.out;
    // Its writes run on the I/O threads too: the same bytes as synchronous I/O, and a failed
    // write is the write exit code.
    fs::create_directories(dir + "/sync");
    ASSERT_EQ(cli("render " + g + " --frames 1-2 -q --no-io-threads --set w.path=sync/L.####.exr").code, 0);
    for (int f = 1; f <= 2; ++f) {
        const std::string name = "L." + expandFramePattern("####", f) + ".exr";
        EXPECT_EQ(fileHash(dir + "/sync/" + name), fileHash(dir + "/out/" + name)) << name;
    }
    CliResult bad = cli("render " + g + " --frames 1-2 -q --set w.path=nofolder/L.####.exr");
    EXPECT_EQ(bad.code, 6) << bad.out;
    EXPECT_NE(bad.out.find("folder does not exist"), std::string::npos) << bad.out;
}

GPU_TEST(SequenceCli, ProgressJsonLinesParse) {
    std::string dir = test::makeTempDir("seq-json");
    std::string g = makeSequence(dir, 1, 3);
    fs::create_directories(dir + "/out");
    CliResult r = cli("render " + g + " --frames 1-3 --progress json", /*withStderr=*/false);
    ASSERT_EQ(r.code, 0) << r.out;
    std::istringstream lines(r.out);
    std::string line;
    int frames = 0, ends = 0;
    while (std::getline(lines, line)) {
        auto j = nlohmann::json::parse(line, nullptr, false);
        ASSERT_FALSE(j.is_discarded()) << "stdout must be JSON lines only: " << line;
        if (j["event"] == "frame") {
            ++frames;
            EXPECT_EQ(j["frame"].get<int>(), frames);
            EXPECT_EQ(j["node"], "w");
            EXPECT_EQ(j["status"], "rendered");
            EXPECT_TRUE(j["elapsed"].is_number());
            EXPECT_TRUE(j["eta"].is_number());
            EXPECT_EQ(j["total"].get<int>(), 3);
        } else if (j["event"] == "end") {
            ++ends;
            EXPECT_EQ(j["rendered"].get<int>(), 3);
            EXPECT_EQ(j["exit_code"].get<int>(), 0);
        }
    }
    EXPECT_EQ(frames, 3);
    EXPECT_EQ(ends, 1);
}

GPU_TEST(SequenceCli, RerunIsBitIdentical) {
    std::string dir = test::makeTempDir("seq-determinism");
    std::string g = makeSequence(dir, 1, 3);
    const char* saved = std::getenv("SOURCE_DATE_EPOCH");
    const std::string savedValue = saved ? saved : "";
    unsetenv("SOURCE_DATE_EPOCH");
    for (const char* sub : {"a", "b"}) {
        fs::create_directories(dir + "/" + sub);
        CliResult r = cli("render " + g + " --frames 1-3 -q --set w.path=" + sub + "/o.####.exr");
        ASSERT_EQ(r.code, 0) << r.out;
        // More than a second apart, so a wall-clock DateTime (OIIO's default) would differ.
        if (sub[0] == 'a') std::this_thread::sleep_for(std::chrono::milliseconds(1100));
    }
    // $SOURCE_DATE_EPOCH sets the stamp (86400 s = one day after the epoch).
    setenv("SOURCE_DATE_EPOCH", "86400", 1);
    fs::create_directories(dir + "/c");
    CliResult r = cli("render " + g + " --frames 1 -q --set w.path=c/o.####.exr");
    if (saved) setenv("SOURCE_DATE_EPOCH", savedValue.c_str(), 1);
    else unsetenv("SOURCE_DATE_EPOCH");
    ASSERT_EQ(r.code, 0) << r.out;
    for (int f = 1; f <= 3; ++f) {
        std::string name = "/o.000" + std::to_string(f) + ".exr";
        EXPECT_TRUE(fileBytes(dir + "/a" + name) == fileBytes(dir + "/b" + name)) << name << " differs between runs";
        EXPECT_EQ(headerDateTime(dir + "/a" + name), "1970:01:01 00:00:00") << name;
    }
    EXPECT_EQ(headerDateTime(dir + "/c/o.0001.exr"), "1970:01:02 00:00:00");
    EXPECT_NE(fileHash(dir + "/c/o.0001.exr"), fileHash(dir + "/a/o.0001.exr"));  // only the stamp differs
}

GPU_TEST(SequenceCli, BatchManifestRunsEveryItemAndReportsTheWorstFailure) {
    std::string dir = test::makeTempDir("seq-batch");
    std::string g = makeSequence(dir, 1, 2);
    fs::create_directories(dir + "/out");
    std::string manifest = writeText(dir + "/variants.json", R"([
      {"name": "plain", "output": "out/plain.####.exr", "frames": "1-2"},
      {"name": "red",   "set": {"bg.color": [1, 0, 0, 1]}, "output": "out/red.####.exr", "frames": "2"},
      {"name": "broken", "set": {"r.path": "missing.####.exr"}, "output": "out/broken.####.exr"}
    ])");
    CliResult r = cli("batch " + g + " --manifest " + manifest + " --frames 1 --progress none");
    EXPECT_EQ(r.code, 4) << r.out;  // the worst (here the only) failure: a missing input
    EXPECT_TRUE(fs::exists(dir + "/out/plain.0001.exr"));
    EXPECT_TRUE(fs::exists(dir + "/out/plain.0002.exr"));
    EXPECT_TRUE(fs::exists(dir + "/out/red.0002.exr"));
    EXPECT_FALSE(fs::exists(dir + "/out/red.0001.exr"));
    EXPECT_NE(r.out.find("broken: failed, exit 4"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("2 of 3 item(s) ok"), std::string::npos) << r.out;
    // Several graph files, JSON progress with one "item" line each.
    CliResult b = cli("batch " + g + " " + g + " --frames 1 --skip-existing --progress json", false);
    EXPECT_EQ(b.code, 0) << b.out;
    EXPECT_NE(b.out.find("\"event\":\"item\""), std::string::npos) << b.out;
    EXPECT_NE(b.out.find("\"status\":\"skipped\""), std::string::npos) << b.out;  // second item: already there
    CliResult bad = cli("batch " + g + " --manifest " + writeText(dir + "/bad.json", R"([{"sett": {}}])"));
    EXPECT_EQ(bad.code, 3) << bad.out;
    EXPECT_NE(bad.out.find("/0/sett"), std::string::npos) << bad.out;
}
