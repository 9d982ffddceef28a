// The persistent disk cache (graph/DiskCache.h): two Evaluators with fresh result caches share
// one folder, as two processes would; the second computes nothing of the static branch and gives
// bit-identical output. Unusable files are ignored with a warning and recomputed; other versions
// and formats never hit; the budget prunes oldest first; and two real `gouache render` processes.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <OpenImageIO/imageio.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "graph/DiskCache.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/ParamAnimation.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

class CacheDir {
public:
    CacheDir() {
        static std::atomic<int> counter{0};
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        path_ = fs::temp_directory_path() / (std::string("gouache-diskcache-") + (info ? info->name() : "x") + "-" +
                                             std::to_string(::getpid()) + "-" + std::to_string(counter++));
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~CacheDir() {
        std::error_code ec;
        fs::remove_all(path_, ec);
    }
    std::string str() const { return path_.string(); }
    std::vector<std::string> cacheFiles() const {
        std::vector<std::string> v;
        for (const auto& e : fs::directory_iterator(path_))
            if (e.path().extension() == ".exr" && e.path().filename().string()[0] != '.')
                v.push_back(e.path().string());
        std::sort(v.begin(), v.end());
        return v;
    }

private:
    fs::path path_;
};

gpu::Backend& backend() { return test::testBackend(); }

// A static branch p → b1 (blur) → b2 (blur), composited by `comp` (over a constant) whose opacity
// stands for what changes between renders.
Graph branchGraph(double opacity, gpu::Format format = gpu::Format::RGBA32F) {
    Graph g(test::testNodes());
    g.settings().format = format;
    EXPECT_TRUE(g.addNode("pattern", "p").ok());
    EXPECT_TRUE(g.setParam("p", "width", std::int64_t(32)).ok());
    EXPECT_TRUE(g.setParam("p", "height", std::int64_t(24)).ok());
    EXPECT_TRUE(g.addNode("blur", "b1").ok());
    EXPECT_TRUE(g.setParam("b1", "sigma", 1.5).ok());
    EXPECT_TRUE(g.connect({"p"}, "b1", "in").ok());
    EXPECT_TRUE(g.addNode("blur", "b2").ok());
    EXPECT_TRUE(g.setParam("b2", "sigma", 1.0).ok());
    EXPECT_TRUE(g.connect({"b1"}, "b2", "in").ok());
    EXPECT_TRUE(g.addNode("constant", "bg").ok());
    EXPECT_TRUE(g.setParam("bg", "color", std::vector<double>{0.2, 0.3, 0.4, 1.0}).ok());
    EXPECT_TRUE(g.addNode("over", "comp").ok());
    EXPECT_TRUE(g.setParam("comp", "opacity", opacity).ok());
    EXPECT_TRUE(g.connect({"b2"}, "comp", "fg").ok());
    EXPECT_TRUE(g.connect({"bg"}, "comp", "bg").ok());
    g.addOutput({"comp"});
    return g;
}

struct Rendered {
    ImageF image;
    std::map<std::string, int> counts;
    EvaluationStats stats;
};

// One "process": a fresh Evaluator (fresh result cache) and a fresh DiskCache on `dir` ("" = none).
Rendered render(const Graph& g, const std::string& dir, std::vector<std::string>* warnings = nullptr) {
    Rendered r;
    std::unique_ptr<DiskCache> disk;
    if (!dir.empty()) {
        auto d = DiskCache::open(dir);
        EXPECT_TRUE(d.ok()) << (d.ok() ? "" : d.geterror());
        if (d.ok()) disk = std::move(*d);
        disk->setWarningSink([](const std::string&) {});
    }
    EvaluatorOptions eo;
    eo.cacheBytes = 64 << 20;
    eo.diskCache = disk.get();
    Evaluator ev(backend(), eo);
    Status st = ev.evaluate(g);
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (!st.ok()) return r;
    auto img = ev.read({"comp"});
    EXPECT_TRUE(img.ok());
    if (img.ok()) r.image = *img;
    r.counts = ev.executionCounts();
    r.stats = ev.lastStats();
    if (warnings && disk) *warnings = disk->takeWarnings();
    return r;
}

void expectBitIdentical(const ImageF& a, const ImageF& b) {
    ASSERT_EQ(a.size(), b.size());
    ASSERT_EQ(a.pixels.size(), b.pixels.size());
    EXPECT_EQ(std::memcmp(a.pixels.data(), b.pixels.data(), a.pixels.size() * sizeof(float)), 0);
}

int count(const Rendered& r, const std::string& id) {
    auto it = r.counts.find(id);
    return it == r.counts.end() ? 0 : it->second;
}

GPU_TEST(DiskCache, SecondProcessRunsNothingOfTheStaticBranchAndIsBitIdentical) {
    for (gpu::Format format : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        SCOPED_TRACE(gpu::formatName(format));
        CacheDir dir;
        const Rendered plain = render(branchGraph(0.5, format), "");
        const Rendered first = render(branchGraph(0.5, format), dir.str());
        EXPECT_EQ(first.stats.diskHits, 0);
        // b1, b2 and comp are stored; the leaves (pattern, constant) are not.
        EXPECT_EQ(first.stats.diskStores, 3);
        EXPECT_EQ(dir.cacheFiles().size(), 3u);
        expectBitIdentical(first.image, plain.image);

        // Same graph, new process: nothing runs at all.
        const Rendered same = render(branchGraph(0.5, format), dir.str());
        EXPECT_TRUE(same.stats.executedNodes.empty());
        EXPECT_EQ(same.stats.diskHits, 1);
        expectBitIdentical(same.image, plain.image);

        // The composite changed: only it runs; the static branch comes from disk.
        const Rendered plainB = render(branchGraph(0.75, format), "");
        const Rendered second = render(branchGraph(0.75, format), dir.str());
        EXPECT_EQ(count(second, "p"), 0);
        EXPECT_EQ(count(second, "b1"), 0);
        EXPECT_EQ(count(second, "b2"), 0);
        EXPECT_EQ(count(second, "comp"), 1);
        EXPECT_EQ(second.stats.diskHits, 1);
        expectBitIdentical(second.image, plainB.image);

        // The files are named as documented.
        const std::string want = std::string("-") + gpu::formatName(format) + "-v" + GOUACHE_VERSION + ".exr";
        for (const auto& f : dir.cacheFiles()) EXPECT_NE(f.find(want), std::string::npos) << f;
    }
}

GPU_TEST(DiskCache, CorruptOrTruncatedFilesAreIgnoredWithAWarningAndRecomputed) {
    CacheDir dir;
    const Rendered plain = render(branchGraph(0.75), "");
    (void)render(branchGraph(0.5), dir.str());
    // Damage b2's file (what the opacity-0.75 render needs): truncate it to half.
    auto plan = Plan::build(branchGraph(0.75));
    ASSERT_TRUE(plan.ok());
    auto d = DiskCache::open(dir.str());
    ASSERT_TRUE(d.ok());
    const std::uint64_t b2 = valueHash(plan->nodeHashes[std::size_t(branchGraph(0.75).indexOf("b2"))], 0);
    const std::uint64_t b1 = valueHash(plan->nodeHashes[std::size_t(branchGraph(0.75).indexOf("b1"))], 0);
    const std::string b2File = (*d)->fileFor(b2, gpu::Format::RGBA32F);
    ASSERT_TRUE(fs::exists(b2File));
    fs::resize_file(b2File, fs::file_size(b2File) / 2);

    std::vector<std::string> warnings;
    const Rendered again = render(branchGraph(0.75), dir.str(), &warnings);
    ASSERT_FALSE(warnings.empty());
    EXPECT_NE(warnings[0].find(b2File), std::string::npos) << warnings[0];
    EXPECT_EQ(count(again, "b2"), 1);  // recomputed (from b1, which came from disk)
    EXPECT_EQ(count(again, "b1"), 0);
    expectBitIdentical(again.image, plain.image);
    // ... and stored again, whole.
    (*d)->setWarningSink([](const std::string&) {});
    EXPECT_TRUE((*d)->load(b2, gpu::Format::RGBA32F).has_value());

    // Garbage bytes, and a valid file under another value's name: both refused (a new opacity,
    // so that the composite itself is not on disk yet).
    { std::ofstream(b2File, std::ios::binary | std::ios::trunc) << "not an exr at all"; }
    const std::string b1File = (*d)->fileFor(b1, gpu::Format::RGBA32F);
    fs::copy_file((*d)->fileFor(valueHash(plan->nodeHashes[std::size_t(branchGraph(0.75).indexOf("comp"))], 0),
                                gpu::Format::RGBA32F),
                  b1File, fs::copy_options::overwrite_existing);
    warnings.clear();
    const Rendered plain9 = render(branchGraph(0.9), "");
    const Rendered third = render(branchGraph(0.9), dir.str(), &warnings);
    EXPECT_EQ(warnings.size(), 2u);
    bool namesOther = false;
    for (const auto& w : warnings) namesOther = namesOther || w.find("another value") != std::string::npos;
    EXPECT_TRUE(namesOther);
    EXPECT_EQ(count(third, "b1"), 1);
    EXPECT_EQ(count(third, "b2"), 1);
    expectBitIdentical(third.image, plain9.image);
}

GPU_TEST(DiskCache, OtherVersionOrFormatNeverHits) {
    CacheDir dir;
    (void)render(branchGraph(0.5, gpu::Format::RGBA32F), dir.str());
    // Another working format: another hash and another name; nothing hits.
    const Rendered half = render(branchGraph(0.5, gpu::Format::RGBA16F), dir.str());
    EXPECT_EQ(half.stats.diskHits, 0);
    EXPECT_EQ(count(half, "b1"), 1);

    // A file from another engine version: renamed to this version's name, its header refuses it.
    CacheDir other;
    (void)render(branchGraph(0.5), other.str());
    auto files = other.cacheFiles();
    ASSERT_FALSE(files.empty());
    for (const auto& f : files) {
        // Rewrite each file's header version, keeping name and pixels.
        auto in = OIIO::ImageInput::open(f);
        ASSERT_TRUE(in);
        OIIO::ImageSpec spec = in->spec();
        std::vector<float> px(std::size_t(spec.width) * spec.height * 4);
        ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, px.data()));
        in->close();
        spec.attribute("gouache/version", "0.0.0-elsewhere");
        auto out = OIIO::ImageOutput::create(f);
        ASSERT_TRUE(out->open(f, spec));
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
        ASSERT_TRUE(out->close());
    }
    std::vector<std::string> warnings;
    const Rendered r = render(branchGraph(0.5), other.str(), &warnings);
    EXPECT_EQ(r.stats.diskHits, 0);
    EXPECT_EQ(count(r, "comp"), 1);
    ASSERT_FALSE(warnings.empty());
    EXPECT_NE(warnings[0].find("another engine version"), std::string::npos) << warnings[0];
}

GPU_TEST(DiskCache, TimeDependentValuesAreNotStored) {
    CacheDir dir;
    Graph g = branchGraph(0.5);
    ParamAnimation anim;
    anim.keys = {{1.0, 0.25}, {10.0, 1.0}};
    ASSERT_TRUE(g.setAnimation("comp", "opacity", anim).ok());
    const Rendered r = render(g, dir.str());
    EXPECT_EQ(r.stats.diskStores, 2);  // b1 and b2; comp changes with the frame
    EXPECT_EQ(dir.cacheFiles().size(), 2u);
}

TEST(DiskCache, BudgetPrunesOldestFirst) {
    CacheDir dir;
    auto d = DiskCache::open(dir.str());
    ASSERT_TRUE(d.ok());
    DiskCache& cache = **d;
    ImageF img(16, 16, 0.5f);
    for (std::uint64_t h = 1; h <= 3; ++h) {
        ASSERT_TRUE(cache.store(h, gpu::Format::RGBA32F, img).ok());
        // Distinct, increasing ages.
        fs::last_write_time(cache.fileFor(h, gpu::Format::RGBA32F),
                            fs::file_time_type::clock::now() - std::chrono::hours(10 - h));
    }
    const std::size_t one = fs::file_size(cache.fileFor(1, gpu::Format::RGBA32F));
    EXPECT_EQ(cache.bytesOnDisk(), 3 * one);
    // Reading 1 makes it the youngest, so 2 goes first.
    EXPECT_TRUE(cache.load(1, gpu::Format::RGBA32F, Size{16, 16}).has_value());
    cache.pruneTo(2 * one);
    EXPECT_TRUE(cache.has(1, gpu::Format::RGBA32F));
    EXPECT_FALSE(cache.has(2, gpu::Format::RGBA32F));
    EXPECT_TRUE(cache.has(3, gpu::Format::RGBA32F));
    // Files that are not cache files are never touched.
    { std::ofstream(dir.str() + "/notes.txt") << "keep me"; }
    cache.pruneTo(0);
    EXPECT_EQ(cache.bytesOnDisk(), 0u);
    EXPECT_TRUE(fs::exists(dir.str() + "/notes.txt"));
    // A size the value does not have is refused.
    ASSERT_TRUE(cache.store(7, gpu::Format::RGBA32F, img).ok());
    cache.setWarningSink([](const std::string&) {});
    EXPECT_FALSE(cache.load(7, gpu::Format::RGBA32F, Size{8, 8}).has_value());
}

// ---------------------------------------------------------------------------------------------
// Two real processes.

struct CliRun {
    int code = -1;
    std::string out;
};

CliRun runCli(const std::string& args, const std::string& env = {}) {
    CliRun r;
    std::string cmd = env + " " + std::string(GOUACHE_CLI) + " " + args + " 2>&1";
    FILE* p = popen(cmd.c_str(), "r");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
    int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::vector<float> exrPixels(const std::string& file) {
    auto in = OIIO::ImageInput::open(file);
    EXPECT_TRUE(in) << file;
    if (!in) return {};
    std::vector<float> px(std::size_t(in->spec().width) * in->spec().height * in->spec().nchannels);
    EXPECT_TRUE(in->read_image(0, 0, 0, in->spec().nchannels, OIIO::TypeDesc::FLOAT, px.data()));
    return px;
}

GPU_TEST(DiskCacheCli, SecondProcessReadsTheStaticBranchBack) {
    CacheDir work;
    const std::string cache = work.str() + "/cache";
    const std::string graph = work.str() + "/g.json";
    std::ofstream(graph) << R"({
  "format": "gouache-graph", "version": 1,
  "settings": { "width": 48, "height": 32, "working_format": "float" },
  "nodes": {
    "n":    { "type": "noise", "params": { "scale": [6, 4] } },
    "blur": { "type": "blur", "params": { "sigma": 2.0 }, "inputs": { "in": "n" } },
    "out":  { "type": "write", "inputs": { "in": "blur" }, "params": { "path": "out.exr", "datatype": "float" } }
  },
  "outputs": ["out"]
})";
    CliRun first = runCli("render " + graph + " --disk-cache " + cache);
    ASSERT_EQ(first.code, 0) << first.out;
    EXPECT_NE(first.out.find("rendered 3 node(s)"), std::string::npos) << first.out;
    EXPECT_NE(first.out.find("disk cache: 0 hit(s), 1 stored"), std::string::npos) << first.out;
    const std::vector<float> a = exrPixels(work.str() + "/out.exr");

    CliRun second = runCli("render " + graph + " --disk-cache " + cache + " --stats");
    ASSERT_EQ(second.code, 0) << second.out;
    EXPECT_NE(second.out.find("rendered 1 node(s)"), std::string::npos) << second.out;  // only the write
    EXPECT_NE(second.out.find("disk cache: 1 hit(s), 0 stored"), std::string::npos) << second.out;
    const std::vector<float> b = exrPixels(work.str() + "/out.exr");
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(float)), 0);

    // The folder can come from the environment too.
    CliRun env = runCli("render " + graph, "env GOUACHE_DISK_CACHE=" + cache);
    ASSERT_EQ(env.code, 0) << env.out;
    EXPECT_NE(env.out.find("disk cache: 1 hit(s), 0 stored"), std::string::npos) << env.out;
    // Two processes at once on an empty folder: both succeed and leave whole files only.
    const std::string cache2 = work.str() + "/cache2";
    std::thread t([&] { EXPECT_EQ(runCli("render -q " + graph + " --disk-cache " + cache2).code, 0); });
    CliRun mine = runCli("render -q " + graph + " --disk-cache " + cache2);
    t.join();
    EXPECT_EQ(mine.code, 0) << mine.out;
    int files = 0;
    for (const auto& e : fs::directory_iterator(cache2)) {
        EXPECT_EQ(e.path().filename().string().find(".gouache-tmp-"), std::string::npos) << e.path();
        ++files;
    }
    EXPECT_EQ(files, 1);
    CliRun third = runCli("render " + graph + " --disk-cache " + cache2);
    EXPECT_NE(third.out.find("disk cache: 1 hit(s)"), std::string::npos) << third.out;
}

}  // namespace
}  // namespace gouache
