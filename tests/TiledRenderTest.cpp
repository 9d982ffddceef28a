// `render --tile` (cli/TiledRender.cpp): a frame evaluated tile by tile with region-sized textures
// and written into a tiled EXR must be the untiled render's pixels. Texel-fetching filters match
// bit for bit across every seam; bilinear ones (texture() through the region's mapping) within a
// stated bound; whole-input nodes (recursive blur, pyramids) compute their input whole per tile.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "tests/LibpngFile.h"
#include "tests/TestSupport.h"

namespace {

using CliRun = gouache::test::ShellRun;

CliRun runCli(const std::string& args) { return gouache::test::runShell(std::string(GOUACHE_CLI) + " " + args); }

std::string writeGraph(const std::string& dir, const std::string& name, const std::string& blur, int w, int h,
                       const std::string& out, const std::string& datatype = "float") {
    const std::string path = dir + "/" + name;
    std::ofstream(path) << R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": )"
                        << w << R"(, "height": )" << h << R"(},
        "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                  "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 8, "algorithm": ")"
                        << blur << R"("}},
                  "c": {"type": "constant", "params": {"color": [0.2, 0.1, 0, 0.3]}},
                  "o": {"type": "over", "inputs": {"fg": "c", "bg": "b"}},
                  "g": {"type": "grade", "inputs": {"in": "o"}, "params": {"gain": [1.5, 1.2, 0.8]}},
                  "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": ")"
                        << out << R"(", "datatype": ")" << datatype << R"("}}},
        "outputs": ["w"]})";
    return path;
}

struct Exr {
    int width = 0, height = 0, tileWidth = 0;
    std::vector<float> pixels;
};

Exr readExr(const std::string& path) {
    Exr e;
    auto in = OIIO::ImageInput::open(path);
    EXPECT_TRUE(in) << path << ": " << OIIO::geterror();
    if (!in) return e;
    const OIIO::ImageSpec& spec = in->spec();
    e.width = spec.width;
    e.height = spec.height;
    e.tileWidth = spec.tile_width;
    e.pixels.resize(std::size_t(e.width) * e.height * 4);
    EXPECT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, e.pixels.data())) << in->geterror();
    return e;
}

// Pixels whose four floats differ bitwise, and the largest difference.
std::pair<int, double> compare(const Exr& a, const Exr& b) {
    int n = 0;
    double worst = 0;
    for (std::size_t i = 0; i < a.pixels.size(); i += 4) {
        if (std::memcmp(&a.pixels[i], &b.pixels[i], 4 * sizeof(float)) != 0) ++n;
        for (int c = 0; c < 4; ++c) worst = std::max(worst, std::abs(double(a.pixels[i + c]) - b.pixels[i + c]));
    }
    return {n, worst};
}

// Every part of a (multi-layer) EXR as OpenImageIO reads it: the part's name, its channels'
// names and types, its tile width, and every channel's values as float.
struct ExrPart {
    std::string name;
    std::vector<std::string> channels, types;
    int width = 0, height = 0, tileWidth = 0;
    std::vector<float> pixels;
};

std::vector<ExrPart> readParts(const std::string& path) {
    std::vector<ExrPart> parts;
    auto in = OIIO::ImageInput::open(path);
    EXPECT_TRUE(in) << path << ": " << OIIO::geterror();
    if (!in) return parts;
    for (int sub = 0; in->seek_subimage(sub, 0); ++sub) {
        const OIIO::ImageSpec& spec = in->spec();
        ExrPart p;
        p.name = spec.get_string_attribute("name");
        for (int c = 0; c < spec.nchannels; ++c) {
            p.channels.push_back(spec.channelnames[std::size_t(c)]);
            p.types.push_back(spec.channelformat(c).c_str());
        }
        p.width = spec.width;
        p.height = spec.height;
        p.tileWidth = spec.tile_width;
        p.pixels.resize(std::size_t(spec.width) * std::size_t(spec.height) * std::size_t(spec.nchannels));
        EXPECT_TRUE(in->read_image(sub, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, p.pixels.data()))
            << in->geterror();
        parts.push_back(std::move(p));
    }
    return parts;
}

// The two files' parts: the same layout, and the count of values that differ bitwise.
std::size_t compareParts(const std::string& a, const std::string& b) {
    const auto x = readParts(a), y = readParts(b);
    EXPECT_EQ(x.size(), y.size()) << a << " vs " << b;
    std::size_t differing = 0;
    for (std::size_t i = 0; i < std::min(x.size(), y.size()); ++i) {
        EXPECT_EQ(x[i].name, y[i].name) << a << " part " << i;
        EXPECT_EQ(x[i].channels, y[i].channels) << a << " part " << i;
        EXPECT_EQ(x[i].types, y[i].types) << a << " part " << i;
        EXPECT_EQ(x[i].pixels.size(), y[i].pixels.size()) << a << " part " << i;
        if (x[i].pixels.size() != y[i].pixels.size()) return ~std::size_t(0);
        for (std::size_t v = 0; v < x[i].pixels.size(); ++v)
            differing += std::memcmp(&x[i].pixels[v], &y[i].pixels[v], sizeof(float)) != 0;
    }
    return differing;
}

// The file's bytes.
std::string fileText(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::stringstream text;
    text << f.rdbuf();
    return text.str();
}

// A --report page's pictures and numbers per node card (cli/Report.cpp): from each thumbnail's
// <img> to the end of its table (the port, size, region, range, mean, non-finite and
// not-computed rows); the status line with its GPU times is left out.
std::map<std::string, std::string> reportCards(const std::string& page) {
    std::map<std::string, std::string> cards;
    const std::string open = "<div class=\"node", idAttr = "data-node=\"";
    for (std::size_t at = page.find(open); at != std::string::npos;) {
        const std::size_t next = page.find(open, at + 1);
        const std::string card = page.substr(at, next == std::string::npos ? std::string::npos : next - at);
        const std::size_t found = card.find(idAttr);
        EXPECT_NE(found, std::string::npos) << card.substr(0, 200);
        if (found == std::string::npos) break;
        const std::size_t id = found + idAttr.size();
        std::string& pictures = cards[card.substr(id, card.find('"', id) - id)];
        for (std::size_t img = card.find("<img"); img != std::string::npos; img = card.find("<img", img + 1))
            pictures += card.substr(img, card.find("</table>", img) - img);
        at = next;
    }
    return cards;
}

}  // namespace

GPU_TEST(TiledRender, TilesEqualTheUntiledRenderAcrossEverySeam) {
    const std::string dir = gouache::test::makeTempDir("tiled-render");
    // 400×272: the last column and row of tiles end short; 96×80 tiles cut the blur's reach (3σ)
    // many times over, with EXR tiles of 16.
    struct Case {
        std::string algorithm, tile;
        double bound;  // 0: bit for bit
    };
    for (const Case& c :
         {Case{"exact", "96x80", 0.0}, Case{"exact", "128x128", 0.0}, Case{"box3", "96x80", 0.0},
          Case{"linear", "96x80", 1e-5}, Case{"recursive", "128x64", 0.0}, Case{"pyramid", "128x64", 1e-5}}) {
        const std::string what = c.algorithm + " " + c.tile;
        const std::string whole = writeGraph(dir, "whole.json", c.algorithm, 400, 272, dir + "/whole.exr");
        CliRun a = runCli("render -q " + whole);
        ASSERT_EQ(a.code, 0) << what << ": " << a.out;
        const std::string tiled = writeGraph(dir, "tiled.json", c.algorithm, 400, 272, dir + "/tiled.exr");
        CliRun b = runCli("render " + tiled + " --tile " + c.tile);
        ASSERT_EQ(b.code, 0) << what << ": " << b.out;
        EXPECT_NE(b.out.find("wrote " + dir + "/tiled.exr"), std::string::npos) << b.out;
        const Exr x = readExr(dir + "/whole.exr"), y = readExr(dir + "/tiled.exr");
        ASSERT_EQ(x.width, 400);
        ASSERT_EQ(y.width, 400);
        ASSERT_EQ(y.height, 272);
        EXPECT_EQ(x.tileWidth, 0) << "the untiled render writes scanlines";
        EXPECT_EQ(y.tileWidth, c.tile == "128x128" ? 128 : c.tile == "128x64" ? 64 : 16) << what;
        const auto [differing, worst] = compare(x, y);
        if (c.bound == 0.0) EXPECT_EQ(differing, 0) << what << ": worst " << worst;
        EXPECT_LE(worst, c.bound) << what << " (" << differing << " pixels differ)";
        double sum = 0;
        for (float v : y.pixels) sum += v;
        EXPECT_GT(sum, 1000.0) << what << ": not an empty image";
    }
    // A graph (its JSON after the header, the write's path written OUT) rendered untiled and in
    // 96x80 tiles: how many pixels differ.
    auto tiledDiffers = [&](const std::string& name, const std::string& body) {
        for (const std::string kind : {"whole", "tiled"}) {
            std::string text = R"({"format": "gouache-graph", "version": 1, )" + body;
            text.replace(text.find("OUT"), 3, dir + "/" + name + "-" + kind + ".exr");
            const std::string path = dir + "/" + name + "-" + kind + ".json";
            std::ofstream(path) << text;
            CliRun r = runCli("render -q " + path + (kind == "tiled" ? " --tile 96x80" : ""));
            EXPECT_EQ(r.code, 0) << name << " " << kind << ": " << r.out;
        }
        return compare(readExr(dir + "/" + name + "-whole.exr"), readExr(dir + "/" + name + "-tiled.exr")).first;
    };
    // A file read back through a blur: each tile reads the rows its region needs (halo included).
    {
        auto readBlur = [&](const std::string& in) {
            return R"("nodes": {"r": {"type": "read", "params": {"path": ")" + dir + "/" + in + R"("}},
                          "b": {"type": "blur", "inputs": {"in": "r"}, "params": {"sigma": 5, "algorithm": "exact"}},
                          "w": {"type": "write", "inputs": {"in": "b"}, "params": {"path": "OUT", "datatype": "float"}}},
                "outputs": ["w"]})";
        };
        EXPECT_EQ(tiledDiffers("rb", readBlur("whole.exr")), 0) << "read, blur";
        // A float TIFF: each tile decodes only the strips holding its rows (TiffCodec checks the rows).
        ASSERT_EQ(runCli("render -q " + writeGraph(dir, "tif.json", "exact", 400, 272, dir + "/whole.tif")).code, 0);
        EXPECT_EQ(tiledDiffers("tb", readBlur("whole.tif")), 0) << "TIFF, blur";
        // A float TIFF written through tiles: a tiled TIFF of the untiled one's values.
        CliRun tt =
            runCli("render " + writeGraph(dir, "tt.json", "exact", 400, 272, dir + "/tiled.tif") + " --tile 96x80");
        ASSERT_EQ(tt.code, 0) << tt.out;
        const Exr tiffWhole = readExr(dir + "/whole.tif"), tiffTiled = readExr(dir + "/tiled.tif");
        EXPECT_EQ(tiffTiled.tileWidth, 16);
        EXPECT_EQ(compare(tiffWhole, tiffTiled).first, 0) << "tiled TIFF output";
    }
    // liquefy with an offset field: the field is read only over each tile's region (region-sized),
    // the plate wherever the offsets point (whole); the warp shader samples both.
    EXPECT_EQ(tiledDiffers("lq", R"("settings": {"width": 400, "height": 272},
                "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                          "f": {"type": "noise", "params": {"scale": [3, 2], "seed": 4}},
                          "l": {"type": "liquefy", "inputs": {"in": "n", "offset": "f"},
                                "params": {"scale": 6, "strokes": [{"points": [[40, 40], [300, 200]], "radius": 30}]}},
                          "w": {"type": "write", "inputs": {"in": "l"}, "params": {"path": "OUT", "datatype": "float"}}},
                "outputs": ["w"]})"),
              0)
        << "liquefy";
    // auto on a frame that is no power of two: the chosen tiles are multiples of 16.
    {
        const std::string hd = writeGraph(dir, "hd.json", "exact", 480, 270, dir + "/hd.exr");
        CliRun r = runCli("render " + hd + " --tile auto --memory-limit 3M");
        ASSERT_EQ(r.code, 0) << r.out;
        EXPECT_EQ(r.out.find("tiles: 1x1"), std::string::npos) << "the limit should cut it: " << r.out;
    }
    // Half files: the same rounding of the same floats.
    const std::string whole = writeGraph(dir, "whole.json", "exact", 400, 272, dir + "/whole.exr", "half");
    ASSERT_EQ(runCli("render -q " + whole).code, 0);
    const std::string tiled = writeGraph(dir, "tiled.json", "exact", 400, 272, dir + "/tiled.exr", "half");
    CliRun b = runCli("render -q " + tiled + " --tile 128x64");
    ASSERT_EQ(b.code, 0) << b.out;
    EXPECT_EQ(compare(readExr(dir + "/whole.exr"), readExr(dir + "/tiled.exr")).first, 0) << "half";
}

GPU_TEST(TiledRender, RefusesWhatItCannotTileAndLeavesNothing) {
    const std::string dir = gouache::test::makeTempDir("tiled-refuse");
    const std::string g = writeGraph(dir, "g.json", "exact", 256, 256, dir + "/out.exr");
    EXPECT_EQ(runCli("render " + g + " --tile 100x100").code, 2) << "sides must be multiples of 16";
    CliRun one = runCli("render " + g + " --tile 100x256");  // one row of tiles: the height is whole
    EXPECT_EQ(one.code, 2) << one.out;
    CliRun bigger =
        runCli("render " + writeGraph(dir, "odd.json", "exact", 300, 200, dir + "/odd.exr") + " --tile 4096x4096");
    EXPECT_EQ(bigger.code, 0) << "one tile larger than the frame is the frame: " << bigger.out;
    EXPECT_NE(bigger.out.find("tiles: 1x1 of 300x200"), std::string::npos) << bigger.out;
    std::filesystem::remove(dir + "/odd.exr");
    // auto without --memory-limit: the device's memory (90% of the host's on llvmpipe, less the process's needs).
    CliRun deviceSized = runCli("render " + g + " --tile auto");
    EXPECT_EQ(deviceSized.code, 0) << deviceSized.out;
    EXPECT_NE(deviceSized.out.find("tiles: 1x1 of 256x256"), std::string::npos) << deviceSized.out;
    EXPECT_NE(deviceSized.out.find(", each within "), std::string::npos) << deviceSized.out;
    std::filesystem::remove(dir + "/out.exr");
    CliRun over = runCli("render " + g + " --tile 256x256 --memory-limit 1M");
    EXPECT_EQ(over.code, 3) << over.out;
    // A PNG of floats is no PNG: refused before any tile, tiled or not.
    const std::string png = writeGraph(dir, "png.json", "exact", 256, 256, dir + "/out.png");
    for (const char* tile : {" --tile 64x64", ""}) {
        CliRun p = runCli("render " + png + tile);
        EXPECT_EQ(p.code, 3) << p.out;
        EXPECT_NE(p.out.find("PNG stores uint8 or uint16 samples, not datatype float"), std::string::npos) << p.out;
    }
    EXPECT_FALSE(std::filesystem::exists(dir + "/out.exr"));
    EXPECT_FALSE(std::filesystem::exists(dir + "/out.png"));
    for (const auto& e : std::filesystem::directory_iterator(dir))
        EXPECT_EQ(e.path().extension(), ".json") << "left behind: " << e.path();
    // A write that cannot be created: exit 6, nothing left.
    const std::string bad = writeGraph(dir, "bad.json", "exact", 128, 96, "/proc/gouache-no/out.exr");
    CliRun w = runCli("render " + bad + " --tile 64x32");
    EXPECT_EQ(w.code, 6) << w.out;
    // A range: each frame's file, tile by tile.
    const std::string seq = writeGraph(dir, "seq.json", "exact", 128, 96, dir + "/seq.####.exr");
    CliRun f = runCli("render " + seq + " --tile 64x32 --frames 1-2");
    ASSERT_EQ(f.code, 0) << f.out;
    EXPECT_EQ(readExr(dir + "/seq.0001.exr").width, 128);
    EXPECT_EQ(readExr(dir + "/seq.0002.exr").height, 96);
    EXPECT_NE(f.out.find("rendered 2 frame(s), 6 tile(s) each"), std::string::npos) << f.out;
    // A farm retry: the complete frame is skipped, a cut-short one rendered again.
    {
        const auto full = std::filesystem::file_size(dir + "/seq.0002.exr");
        std::filesystem::resize_file(dir + "/seq.0002.exr", full - 100);
        CliRun again = runCli("render " + seq + " --tile 64x32 --frames 1-2 --skip-existing");
        ASSERT_EQ(again.code, 0) << again.out;
        EXPECT_NE(again.out.find("skipped frame 1"), std::string::npos) << again.out;
        EXPECT_EQ(again.out.find("skipped frame 2"), std::string::npos) << again.out;
        EXPECT_EQ(std::filesystem::file_size(dir + "/seq.0002.exr"), full);
    }
    // --progress json (what farm tasks run): a line per frame, rendered or skipped, and the end;
    // a failure ends with its exit code.
    {
        std::filesystem::remove(dir + "/seq.0002.exr");
        CliRun j = runCli("render " + seq + " --tile 64x32 --frames 1-2 --skip-existing --progress json");
        ASSERT_EQ(j.code, 0) << j.out;
        std::istringstream lines(j.out);
        std::vector<nlohmann::json> events;
        for (std::string line; std::getline(lines, line);) events.push_back(nlohmann::json::parse(line));
        ASSERT_EQ(events.size(), 3u) << j.out;
        EXPECT_EQ(events[0]["status"], "skipped");
        EXPECT_EQ(events[1]["status"], "rendered");
        EXPECT_EQ(events[1]["path"], dir + "/seq.0002.exr");
        EXPECT_EQ(events[2]["event"], "end");
        EXPECT_EQ(events[2]["rendered"], 1);
        EXPECT_EQ(events[2]["skipped"], 1);
        CliRun bad = runCli("render " + writeGraph(dir, "bad2.json", "exact", 128, 96, "/proc/gouache-no/o.####.exr") +
                            " --tile 64x32 --frames 1-2 --progress json");
        EXPECT_EQ(bad.code, 6) << bad.out;
        const auto end = bad.out.find("{\"event\":\"end\"");
        ASSERT_NE(end, std::string::npos) << bad.out;
        const auto e = nlohmann::json::parse(bad.out.substr(end, bad.out.find('\n', end) - end));
        EXPECT_EQ(e["failed"], true);
        EXPECT_EQ(e["exit_code"], 6);
        // A refusal before the first frame (tile sides) ends the JSON lines too.
        CliRun early = runCli("render " + seq + " --tile 100x100 --frames 1-2 --progress json");
        EXPECT_EQ(early.code, 2) << early.out;
        EXPECT_NE(early.out.find("\"event\":\"end\""), std::string::npos) << early.out;
        EXPECT_NE(early.out.find("\"exit_code\":2"), std::string::npos) << early.out;
    }
    // auto with a limit renders: the largest tile that fits.
    CliRun a = runCli("render " + g + " --tile auto --memory-limit 2M");
    ASSERT_EQ(a.code, 0) << a.out;
    EXPECT_NE(a.out.find("tiles: "), std::string::npos) << a.out;
    EXPECT_TRUE(std::filesystem::exists(dir + "/out.exr"));
}

namespace {
// Peak RSS in MiB of one command, as the kernel counts it (a fresh parent: RUSAGE_CHILDREN).
double peakRssMiB(const std::string& args, std::string* out = nullptr) {
    CliRun r = gouache::test::runShell(
        "python3 -c 'import resource, subprocess, sys; "
        "p = subprocess.run(sys.argv[1:], stdout=subprocess.PIPE, stderr=subprocess.STDOUT); "
        "sys.stdout.write(p.stdout.decode()); "
        "print(\"rss\", resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, p.returncode)' " +
        std::string(GOUACHE_CLI) + " " + args);
    EXPECT_EQ(r.code, 0) << r.out;
    if (out) *out = r.out;
    const auto at = r.out.rfind("rss ");
    if (at == std::string::npos) return 0;
    std::istringstream in(r.out.substr(at + 4));
    double kib = 0;
    int rc = -1;
    in >> kib >> rc;
    EXPECT_EQ(rc, 0) << r.out;
    return kib / 1024.0;
}
}  // namespace

// The tiles' textures are region-sized: a tiled render holds what one tile needs above the
// process's own baseline (a 256² render of the same graph), not frame-sized textures.
GPU_TEST(TiledRender, PeakMemoryFollowsTheTileNotTheFrame) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "AddressSanitizer's shadow memory is not what a render holds";
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
    GTEST_SKIP() << "AddressSanitizer's shadow memory is not what a render holds";
#endif
#endif
    const std::string dir = gouache::test::makeTempDir("tiled-rss");
    const double baseline =
        peakRssMiB("render -q " + writeGraph(dir, "small.json", "exact", 256, 256, dir + "/small.exr", "half"));
    const std::string big = writeGraph(dir, "big.json", "exact", 3072, 3072, dir + "/big.exr", "half");
    const double untiled = peakRssMiB("render -q " + big);
    std::string out;
    const double tiled = peakRssMiB("render --stats " + big + " --tile 512x512", &out);
    const auto at = out.find("planned peak per tile ");
    ASSERT_NE(at, std::string::npos) << out;
    const double perTile = std::stod(out.substr(at + 22));
    std::printf("[tiled] 3072²: peak RSS untiled %.0f MiB, tiled %.0f MiB (baseline %.0f, per tile %.1f MiB)\n",
                untiled, tiled, baseline, perTile);
    EXPECT_LT(tiled, baseline + perTile + 64) << out;
    EXPECT_GT(untiled, tiled + 200) << "a 3072² float texture alone is 144 MiB";

    // Reading that file back, the tiles read only their rows: no 3072² image in memory (float:
    // 144 MiB). The result is the untiled read's, bit for bit.
    const std::string readGraph = dir + "/read.json";
    auto writeReadGraph = [&](const std::string& out) {
        std::ofstream(readGraph) << R"({"format": "gouache-graph", "version": 1,
            "nodes": {"r": {"type": "read", "params": {"path": ")"
                                 << dir << R"(/big.exr"}},
                      "g": {"type": "grade", "inputs": {"in": "r"}, "params": {"gain": [0.5, 0.7, 0.9]}},
                      "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": ")"
                                 << out << R"(", "datatype": "float"}}}, "outputs": ["w"]})";
    };
    writeReadGraph(dir + "/read-whole.exr");
    const double readWhole = peakRssMiB("render -q " + readGraph);
    writeReadGraph(dir + "/read-tiled.exr");
    const double readTiled = peakRssMiB("render --stats " + readGraph + " --tile 512x512", &out);
    std::printf("[tiled] reading 3072² back: peak RSS untiled %.0f MiB, tiled %.0f MiB\n", readWhole, readTiled);
    // Above the baseline: one tile's textures, its band of rows (decoded and as RGBA: 2 × 25 MiB
    // for 512 rows here) and OpenEXR's own buffers.
    EXPECT_LT(readTiled, baseline + 100) << out;
    EXPECT_LT(readTiled, readWhole - 144) << "the whole image was decoded";
    EXPECT_EQ(compare(readExr(dir + "/read-whole.exr"), readExr(dir + "/read-tiled.exr")).first, 0);
}

// Every shipped graph, its writes turned into float EXRs: tiled in 64×48 tiles (edge tiles short
// on every graph's size), the same pixels as untiled, bit for bit: every node family placed in
// region-sized textures, brushes, render_mix, watercolor, reads and transforms included.
GPU_TEST(TiledRender, EveryShippedGraphTilesToTheSamePixels) {
    namespace fs = std::filesystem;
    const std::string dir = gouache::test::makeTempDir("tiled-graphs");
    fs::create_directory_symlink(fs::path(GOUACHE_SOURCE_DIR) / "graphs" / "assets", fs::path(dir) / "assets");
    int compared = 0, thumbnails = 0;
    for (const auto& e : fs::directory_iterator(fs::path(GOUACHE_SOURCE_DIR) / "graphs")) {
        if (e.path().extension() != ".json") continue;
        const std::string name = e.path().stem().string();
        std::ifstream in(e.path());
        nlohmann::json g = nlohmann::json::parse(in);
        std::vector<std::string> writes;
        for (auto& [id, node] : g["nodes"].items())
            if (node["type"] == "write" || node["type"] == "write_layers") writes.push_back(id);
        if (writes.empty()) continue;
        for (const char* mode : {"whole", "tiled"}) {
            for (const auto& id : writes) {
                auto& p = g["nodes"][id]["params"];
                for (const char* drop : {"colorspace", "transfer", "compression", "channels"}) p.erase(drop);
                p["path"] = dir + "/" + name + "-" + id + "-" + mode + ".exr";
                if (g["nodes"][id]["type"] == "write") p["datatype"] = "float";
            }
            if (g.contains("outputs")) {  // only the writes: render --tile writes through them alone
                nlohmann::json kept = nlohmann::json::array();
                for (const auto& o : g["outputs"]) {
                    const std::string s = o.get<std::string>();
                    if (std::find(writes.begin(), writes.end(), s.substr(0, s.find('.'))) != writes.end())
                        kept.push_back(o);
                }
                g["outputs"] = kept;
            }
            const std::string path = dir + "/" + name + "-" + mode + ".json";
            std::ofstream(path) << g.dump();
            const std::string page = dir + "/" + name + "-" + mode + ".html";
            CliRun r = runCli("render -q " + path + " --report " + page +
                              (std::string(mode) == "tiled" ? " --tile 64x48" : ""));
            ASSERT_EQ(r.code, 0) << name << " " << mode << ": " << r.out;
        }
        // --report under tiles: each value's thumbnail and numbers assembled from the tiles are
        // the untiled page's, byte for byte (a brush folded where a tile has no stroke, a
        // transform outside some tiles' regions, values a tile computes whole).
        const std::string wholePage = fileText(dir + "/" + name + "-whole.html");
        const std::string tiledPage = fileText(dir + "/" + name + "-tiled.html");
        EXPECT_NE(tiledPage.find("id=\"tiling\">rendered in "), std::string::npos) << name;
        EXPECT_EQ(tiledPage.find("some thumbnails are missing"), std::string::npos) << name;
        const auto wholeCards = reportCards(wholePage), tiledCards = reportCards(tiledPage);
        EXPECT_EQ(wholeCards.size(), tiledCards.size()) << name;
        for (const auto& [id, pictures] : wholeCards) {
            EXPECT_EQ(pictures, tiledCards.count(id) ? tiledCards.at(id) : "") << name << " " << id;
            thumbnails += pictures.empty() ? 0 : 1;
        }
        for (const auto& id : writes) {
            const std::string whole = dir + "/" + name + "-" + id + "-whole.exr";
            const std::string tiled = dir + "/" + name + "-" + id + "-tiled.exr";
            if (g["nodes"][id]["type"] == "write_layers") {  // every part and channel
                EXPECT_EQ(compareParts(whole, tiled), 0u) << name << " " << id;
                ++compared;
                continue;
            }
            const Exr a = readExr(whole);
            const Exr b = readExr(tiled);
            ASSERT_EQ(a.pixels.size(), b.pixels.size()) << name << " " << id;
            EXPECT_EQ(compare(a, b).first, 0) << name << " " << id << ": worst " << compare(a, b).second;
            ++compared;
        }
    }
    EXPECT_GE(compared, 40);
    EXPECT_GE(thumbnails, 100);
}

// write_layers through tiles: the untiled file's parts, channels, types and values, bit for bit,
// one part (each block assembled from every layer's texture: rgba, rgb, xyz and mono, half and
// float) and one part per layer; a frame wide enough that a block of file tiles is narrower
// than the tile; tiled without --tile when it does not fit; through a colour space.
GPU_TEST(TiledRender, LayersTileToTheUntiledChannels) {
    const std::string dir = gouache::test::makeTempDir("tiled-layers");
    auto graph = [&](const std::string& name, int w, int h, bool multipart, const std::string& extra) {
        const std::string path = dir + "/" + name + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1,
            "settings": {"width": )"
                            << w << R"(, "height": )" << h << R"(},
            "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                      "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 5, "algorithm": "exact"}},
                      "f": {"type": "noise", "params": {"scale": [3, 2], "seed": 4}},
                      "g": {"type": "grade", "inputs": {"in": "f"}, "params": {"gain": [1.5, 1.2, 0.8]}},
                      "k": {"type": "blur", "inputs": {"in": "g"}, "params": {"sigma": 2, "algorithm": "exact"}},
                      "w": {"type": "write_layers",
                            "inputs": {"in": "b", "layer1": "f", "layer2": "g", "layer3": "k", "layer4": "b",
                                       "layer5": "n", "layer6": "k", "layer7": "f", "layer8": "g"},
                            "params": {"path": ")"
                            << dir << "/" << name << R"(.exr", "multipart": )" << (multipart ? "true" : "false")
                            << extra << R"(,
                                "layers": ["diffuse", {"name": "N", "channels": "xyz", "pixel_type": "float"},
                                           {"name": "spec", "channels": "rgb"},
                                           {"name": "Z", "channels": "mono", "pixel_type": "float"},
                                           {"name": "noise", "pixel_type": "float"}, "glow",
                                           {"name": "P", "channels": "xyz"}, {"name": "mask", "channels": "mono"}]}}},
            "outputs": ["w"]})";
        return path;
    };
    for (const bool multipart : {false, true}) {
        const std::string kind = multipart ? "multi" : "one";
        ASSERT_EQ(runCli("render -q " + graph(kind + "-whole", 400, 272, multipart, "")).code, 0);
        CliRun r = runCli("render " + graph(kind + "-tiled", 400, 272, multipart, "") + " --tile 96x80");
        ASSERT_EQ(r.code, 0) << r.out;
        EXPECT_EQ(compareParts(dir + "/" + kind + "-whole.exr", dir + "/" + kind + "-tiled.exr"), 0u) << kind;
        const auto parts = readParts(dir + "/" + kind + "-tiled.exr");
        ASSERT_EQ(parts.size(), multipart ? 9u : 1u) << kind;
        EXPECT_EQ(parts[0].tileWidth, 16) << kind;
        std::size_t channels = 0;
        for (const auto& p : parts) channels += p.channels.size();
        EXPECT_EQ(channels, 4u + 4 + 3 + 3 + 1 + 4 + 4 + 3 + 1) << kind;
    }
    // 4096 wide in tiles of 4096x64 with file tiles of 64: a block (~32 MiB of the five values'
    // 19 components read and the part's 27 channels: 44 file tiles, 2816 pixels) is narrower than
    // the tile.
    ASSERT_EQ(runCli("render -q " + graph("wide-whole", 4096, 128, false, "")).code, 0);
    CliRun wide = runCli("render " + graph("wide-tiled", 4096, 128, false, "") + " --tile 4096x64");
    ASSERT_EQ(wide.code, 0) << wide.out;
    EXPECT_NE(wide.out.find("file tiles of 64"), std::string::npos) << wide.out;
    EXPECT_EQ(compareParts(dir + "/wide-whole.exr", dir + "/wide-tiled.exr"), 0u) << "wide";
    // Beyond --memory-limit: tiled by itself.
    CliRun limited = runCli("render " + graph("limited", 400, 272, false, "") + " --memory-limit 3M");
    ASSERT_EQ(limited.code, 0) << limited.out;
    EXPECT_NE(limited.out.find(": rendering it in tiles"), std::string::npos) << limited.out;
    EXPECT_EQ(compareParts(dir + "/one-whole.exr", dir + "/limited.exr"), 0u) << "--memory-limit";
    // Through a colour space (an exponent, a 1-D LUT): the colour layers (in, rgba, rgb) converted
    // block by block as the untiled write converts them, the data layers (xyz, mono) not; one
    // part and one per layer, by --tile and by --memory-limit.
    const std::string ocio = " --ocio " + std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio";
    for (const char* space : {"sRGB", "log"}) {
        for (const bool multipart : {false, true}) {
            const std::string kind = std::string(space) + (multipart ? "-multi" : "-one");
            const std::string cs = std::string(R"(, "colorspace": ")") + space + "\"";
            ASSERT_EQ(runCli("render -q " + graph(kind + "-whole", 400, 272, multipart, cs) + ocio).code, 0) << kind;
            CliRun t = runCli("render " + graph(kind + "-tiled", 400, 272, multipart, cs) + ocio + " --tile 96x80");
            ASSERT_EQ(t.code, 0) << kind << ": " << t.out;
            EXPECT_NE(t.out.find("tiles"), std::string::npos) << t.out;
            EXPECT_EQ(compareParts(dir + "/" + kind + "-whole.exr", dir + "/" + kind + "-tiled.exr"), 0u) << kind;
            // The conversion is not a no-op: the untiled colour layers differ from linear ones.
            EXPECT_GT(
                compareParts(dir + "/" + kind + "-whole.exr", dir + "/" + (multipart ? "multi" : "one") + "-whole.exr"),
                0u)
                << kind;
        }
        const std::string kind = std::string(space) + "-limited";
        const std::string cs = std::string(R"(, "colorspace": ")") + space + "\"";
        CliRun m = runCli("render " + graph(kind, 400, 272, false, cs) + ocio + " --memory-limit 3M");
        ASSERT_EQ(m.code, 0) << m.out;
        EXPECT_NE(m.out.find(": rendering it in tiles"), std::string::npos) << m.out;
        EXPECT_EQ(compareParts(dir + "/" + space + "-one-whole.exr", dir + "/" + kind + ".exr"), 0u) << kind;
    }
    // Only the colour layers: the data layers equal the linear file's.
    {
        const auto linear = readParts(dir + "/multi-whole.exr"), log = readParts(dir + "/log-multi-tiled.exr");
        ASSERT_EQ(linear.size(), log.size());
        for (std::size_t p = 0; p < linear.size(); ++p) {
            ASSERT_FALSE(linear[p].channels.empty());
            const std::string& first = linear[p].channels[0];  // N.X, P.X, Z, mask: data
            const bool data = first == "N.X" || first == "P.X" || first == "Z" || first == "mask";
            EXPECT_EQ(data, linear[p].pixels == log[p].pixels) << first;
        }
    }
    // A colour space without a config fails before any pass, leaving nothing.
    CliRun noConfig = runCli("render " + graph("cs", 400, 272, false, R"(, "colorspace": "sRGB")") + " --tile 96x80");
    EXPECT_NE(noConfig.code, 0) << noConfig.out;
    EXPECT_NE(noConfig.out.find("needs an OCIO config"), std::string::npos) << noConfig.out;
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
        const std::string name = e.path().filename().string();
        EXPECT_TRUE(name.find("cs") == std::string::npos || name == "cs.json") << e.path();
        EXPECT_EQ(name.find("gouache-tmp"), std::string::npos) << e.path();
    }
}

// --roi under tiles: the rect (crops in front of the writes) cut into tiles, by --tile or by
// itself beyond --memory-limit, is the untiled --roi render's file: the same data and display
// windows, the same values bit for bit, for write and write_layers; plan shows the same tiles.
GPU_TEST(TiledRender, RoiRectsTileToTheUntiledRect) {
    const std::string dir = gouache::test::makeTempDir("tiled-roi");
    const std::string roi = " --roi 37,21,250,190";
    struct Window {
        int x = 0, y = 0, w = 0, h = 0, fullW = 0, fullH = 0, tile = 0;
    };
    auto window = [](const std::string& path) {
        Window w;
        auto in = OIIO::ImageInput::open(path);
        EXPECT_TRUE(in) << path;
        if (!in) return w;
        const OIIO::ImageSpec& s = in->spec();
        return Window{s.x, s.y, s.width, s.height, s.full_width, s.full_height, s.tile_width};
    };
    for (const std::string how : {"", " --tile 64x48", " --memory-limit 1M"}) {
        const std::string name = how.empty() ? "whole" : how.find("tile") != std::string::npos ? "tiled" : "auto";
        CliRun r = runCli("render " + writeGraph(dir, name + ".json", "exact", 400, 272, dir + "/" + name + ".exr") +
                          roi + how);
        ASSERT_EQ(r.code, 0) << name << ": " << r.out;
        if (name == "auto") EXPECT_NE(r.out.find(": rendering it in tiles"), std::string::npos) << r.out;
        if (name == "tiled") EXPECT_NE(r.out.find("tiles: 4x4 of 64x48 over 250x190"), std::string::npos) << r.out;
        const Window w = window(dir + "/" + name + ".exr");
        EXPECT_EQ(w.x, 37) << name;
        EXPECT_EQ(w.y, 21) << name;
        EXPECT_EQ(w.w, 250) << name;
        EXPECT_EQ(w.h, 190) << name;
        EXPECT_EQ(w.fullW, 400) << name;
        EXPECT_EQ(w.fullH, 272) << name;
        EXPECT_EQ(w.tile == 0, name == "whole") << name;
        if (name != "whole")
            EXPECT_EQ(compare(readExr(dir + "/whole.exr"), readExr(dir + "/" + name + ".exr")).first, 0) << name;
    }
    // write_layers: its inputs share one crop each; the parts keep the rect's place.
    auto layers = [&](const std::string& name) {
        const std::string path = dir + "/" + name + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 400, "height": 272},
            "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                      "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 5, "algorithm": "exact"}},
                      "w": {"type": "write_layers", "inputs": {"in": "b", "layer1": "n", "layer2": "b"},
                            "params": {"path": ")"
                            << dir << "/" << name << R"(.exr",
                                       "layers": ["noise", {"name": "Z", "channels": "mono"}]}}},
            "outputs": ["w"]})";
        return path;
    };
    ASSERT_EQ(runCli("render -q " + layers("lw") + roi).code, 0);
    CliRun lt = runCli("render -q " + layers("lt") + roi + " --tile 64x48");
    ASSERT_EQ(lt.code, 0) << lt.out;
    EXPECT_EQ(compareParts(dir + "/lw.exr", dir + "/lt.exr"), 0u);
    EXPECT_EQ(window(dir + "/lt.exr").x, 37);
    // plan: the rect's tiles, as render cut them.
    CliRun plan = runCli("plan " + dir + "/tiled.json" + roi + " --tile 64x48");
    ASSERT_EQ(plan.code, 0) << plan.out;
    EXPECT_NE(plan.out.find("tiles: 4x4 of 64x48 over 250x190"), std::string::npos) << plan.out;
    CliRun planAuto = runCli("plan " + dir + "/auto.json" + roi + " --memory-limit 1M");
    ASSERT_EQ(planAuto.code, 0) << planAuto.out;
    EXPECT_NE(planAuto.out.find("(render runs them: untiled"), std::string::npos) << planAuto.out;
}

// A value a tile computes whole (here the input of box3, a node that reads its input whole) is
// the same in every tile: the result cache keeps it (whole values only), so the first tile
// computes it and every later tile, and every later frame of a static branch, takes it from the
// cache: two whole values (the noise and its grade) per tile after the first. Within
// --memory-limit the cache only has what the tiles leave: with no room, nothing is kept, and
// every tile computes them again. The pixels are the untiled render's either way.
GPU_TEST(TiledRender, WholeValuesAreComputedOnceAcrossTiles) {
    const std::string dir = gouache::test::makeTempDir("tiled-cache");
    auto graph = [&](const std::string& name) {
        const std::string path = dir + "/" + name + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 400, "height": 272},
            "nodes": {"f": {"type": "noise", "params": {"scale": [3, 2], "seed": 4}},
                      "g": {"type": "grade", "inputs": {"in": "f"}, "params": {"gain": [1.5, 1.2, 0.8]}},
                      "k": {"type": "blur", "inputs": {"in": "g"}, "params": {"sigma": 2, "algorithm": "box3"}},
                      "o": {"type": "over", "inputs": {"fg": "k", "bg": "f"}},
                      "w": {"type": "write", "inputs": {"in": "o"},
                            "params": {"path": ")"
                            << dir << "/" << name << R"(.####.exr", "datatype": "float"}}},
            "outputs": ["w"]})";
        return path;
    };
    auto number = [](const std::string& out, const std::string& before) {
        const auto at = out.find(before);
        if (at == std::string::npos) return -1;
        const auto start = out.rfind(' ', at - 1);
        return std::stoi(out.substr(start + 1, at - start - 1));
    };
    ASSERT_EQ(runCli("render -q " + graph("whole")).code, 0);
    const std::string frame = ".0001.exr";
    struct Run {
        std::string name, args;
        int frames;
        bool cached;
    };
    std::map<std::string, int> passes, hitsOf;
    for (const Run& run :
         {Run{"cached", " --tile 64x48", 1, true}, Run{"off", " --tile 64x48 --cache-size 0", 1, false},
          Run{"frames", " --tile 64x48 --frames 1-3", 3, true},
          Run{"room", " --tile 64x48 --memory-limit 16M", 1, true},
          Run{"noroom", " --tile 64x48 --memory-limit 9M", 1, false},
          Run{"clamped", " --tile 64x48 --memory-limit 9M --cache-size 100", 1, false}}) {
        CliRun r = runCli("render " + graph(run.name) + run.args);
        ASSERT_EQ(r.code, 0) << run.name << ": " << r.out;
        const int tiles = number(r.out, " tile(s) each");
        ASSERT_EQ(tiles, 42) << r.out;
        const int hits = std::max(0, number(r.out, " whole value(s) from the cache"));
        // The first tile computes both; later tiles of the frame and every tile of a later frame take them.
        EXPECT_EQ(hits, run.cached ? 2 * (tiles * run.frames - 1) : 0) << run.name << ": " << r.out;
        EXPECT_EQ(compare(readExr(dir + "/whole" + frame), readExr(dir + "/" + run.name + frame)).first, 0) << run.name;
        passes[run.name] = number(r.out, " pass(es)");
        hitsOf[run.name] = hits;
    }
    // Each value from the cache is a pass not run (the noise and the grade: one pass each).
    EXPECT_EQ(passes["off"] - passes["cached"], hitsOf["cached"]);
    EXPECT_EQ(passes["off"], passes["noroom"]);
    EXPECT_EQ(passes["off"], passes["clamped"]) << "--cache-size within --memory-limit: what the tiles leave";
    // The box3 blur written as it is: its value is stored whole in every tile, and each tile
    // reads back only its own rectangle of it.
    {
        const std::string path = dir + "/k.json";
        std::ifstream in(graph("k-src"));
        std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        text.replace(text.find(R"("inputs": {"in": "o"})"), 21, R"("inputs": {"in": "k"})");
        for (const std::string kind : {"whole", "tiled"}) {
            std::string t = text;
            t.replace(t.find("k-src.####.exr"), 14, "k-" + kind + ".####.exr");
            std::ofstream(path) << t;
            CliRun r = runCli("render -q " + path + (kind == "tiled" ? " --tile 64x48" : ""));
            ASSERT_EQ(r.code, 0) << kind << ": " << r.out;
        }
        EXPECT_EQ(compare(readExr(dir + "/k-whole" + frame), readExr(dir + "/k-tiled" + frame)).first, 0);
    }
    CliRun plan = runCli("plan " + graph("plan") + " --tile 64x48");
    ASSERT_EQ(plan.code, 0) << plan.out;
    // o reads the noise, whole for g.
    EXPECT_NE(plan.out.find("in a tile: g, k, o (render computes those inputs once"), std::string::npos) << plan.out;
    // 42 tiles: the noise and its grade whole (2 × 108800 pixels) in each, or once; the blur and
    // the over tile the frame exactly (box3 has no halo: it reads the grade whole).
    EXPECT_NE(plan.out.find("the tiles compute 9356800 pixels, one untiled pass 435200; 0.00% (435200) with each "
                            "whole value computed once"),
              std::string::npos)
        << plan.out;
}

// A read in a tile decodes only the rows its region needs, whatever the file needs done to its
// values: 8-bit and 16-bit TIFFs (straight alpha, the sRGB curve), an EXR whose data window sits
// in a larger display window, an EXR read through an OCIO colour space. Tiled, each is the
// untiled render's bit for bit; and a display-window EXR whose last chunks are corrupt renders
// the rect of its first rows (tiled, and untiled under --roi, which no longer prefetches it
// whole) as the intact file does, where a whole read fails (exit 4).
GPU_TEST(TiledRender, ReadsDecodeOnlyTheRowsTheirTilesNeed) {
    const std::string dir = gouache::test::makeTempDir("tiled-reads");
    const std::string ocio = std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio";
    {
        const std::string make = dir + "/make.json";
        std::ofstream(make) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 400, "height": 272},
            "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                      "s": {"type": "shuffle", "inputs": {"a": "n"}, "params": {"alpha": "a.g"}},
                      "a": {"type": "premultiply", "inputs": {"in": "s"}},
                      "w8": {"type": "write", "inputs": {"in": "a"},
                             "params": {"path": "in8.tif", "datatype": "uint8", "compression": "zip"}},
                      "w16": {"type": "write", "inputs": {"in": "n"},
                              "params": {"path": "in16.tif", "datatype": "uint16", "channels": "rgb"}},
                      "we": {"type": "write", "inputs": {"in": "n"},
                             "params": {"path": "window.exr", "datatype": "half", "origin": [30, 20],
                                        "display_size": [460, 300], "compression": "zip"}},
                      "p8": {"type": "write", "inputs": {"in": "a"}, "params": {"path": "in8.png"}},
                      "p16": {"type": "write", "inputs": {"in": "n"},
                              "params": {"path": "in16.png", "datatype": "uint16", "channels": "rgb"}},
                      "j": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "in.jpg"}},
                      "g8": {"type": "write", "inputs": {"in": "a"}, "params": {"path": "grey.png", "channels": "y"}}},
            "outputs": ["w8", "w16", "we", "p8", "p16", "j", "g8"]})";
        ASSERT_EQ(runCli("render -q " + make).code, 0);
        // An 8-bit TIFF of associated alpha (OpenImageIO's default for RGBA TIFF): colour at most
        // alpha, some pixels transparent, some opaque.
        OIIO::ImageSpec spec(400, 272, 4, OIIO::TypeDesc::UINT8);
        std::vector<std::uint8_t> px(std::size_t(400) * 272 * 4);
        for (std::size_t i = 0; i < 400 * 272; ++i) {
            const auto a = std::uint8_t(i % 7 == 0 ? 0 : i % 5 == 0 ? 255 : (i * 37) % 256);
            for (int c = 0; c < 3; ++c) px[i * 4 + std::size_t(c)] = std::uint8_t(a ? (i * (11 + c)) % (a + 1) : 0);
            px[i * 4 + 3] = a;
        }
        auto out = OIIO::ImageOutput::create(dir + "/assoc8.tif");
        ASSERT_TRUE(out && out->open(dir + "/assoc8.tif", spec));
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, px.data()));
        out->close();
    }
    auto readGraph = [&](const std::string& name, const std::string& in, const std::string& readParams) {
        const std::string path = dir + "/" + name + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1,
            "nodes": {"r": {"type": "read", "params": {"path": ")"
                            << in << "\"" << readParams << R"(}},
                      "b": {"type": "blur", "inputs": {"in": "r"}, "params": {"sigma": 3, "algorithm": "exact"}},
                      "w": {"type": "write", "inputs": {"in": "b"},
                            "params": {"path": ")"
                            << name << R"(.exr", "datatype": "float"}}},
            "outputs": ["w"]})";
        return path;
    };
    struct Case {
        std::string name, file, params, options;
    };
    // 8-bit files without a colour space go up as bytes and are decoded on the GPU, untiled and
    // tiled alike (byteDecodeTable): straight and associated alpha, a grey file's missing channels,
    // in float and in half textures.
    for (const Case& c :
         {Case{"t8", "in8.tif", ""}, Case{"t16", "in16.tif", ""}, Case{"win", "window.exr", ""},
          Case{"cs", "window.exr", R"(, "colorspace": "ACEScg", "window": "data")"}, Case{"p8", "in8.png", ""},
          Case{"p16", "in16.png", ""}, Case{"jpg", "in.jpg", ""}, Case{"pcs", "in8.png", R"(, "colorspace": "ACEScg")"},
          Case{"grey", "grey.png", ""}, Case{"assoc8", "assoc8.tif", R"(, "transfer": "srgb")"},
          Case{"p8-half", "in8.png", "", " --format half"}, Case{"assoc8-half", "assoc8.tif", "", " --format half"},
          Case{"jpg-half", "in.jpg", "", " --format half"}}) {
        const std::string extra = (c.name == "cs" || c.name == "pcs" ? " --ocio " + ocio : "") + c.options;
        ASSERT_EQ(runCli("render -q " + readGraph(c.name + "-whole", c.file, c.params) + extra).code, 0) << c.name;
        CliRun r = runCli("render -q " + readGraph(c.name + "-tiled", c.file, c.params) + extra + " --tile 64x48");
        ASSERT_EQ(r.code, 0) << c.name << ": " << r.out;
        const Exr whole = readExr(dir + "/" + c.name + "-whole.exr"),
                  tiled = readExr(dir + "/" + c.name + "-tiled.exr");
        ASSERT_EQ(whole.pixels.size(), tiled.pixels.size()) << c.name;
        EXPECT_EQ(compare(whole, tiled).first, 0) << c.name << ": worst " << compare(whole, tiled).second;
    }
    // The display-window EXR with its last fifth corrupt (zip chunks that do not decompress).
    {
        std::ifstream in(dir + "/window.exr", std::ios::binary);
        std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        for (std::size_t i = bytes.size() * 4 / 5; i < bytes.size() * 4 / 5 + 64; ++i) bytes[i] = char(bytes[i] ^ 0x5a);
        std::ofstream(dir + "/corrupt.exr", std::ios::binary) << bytes;
    }
    const std::string rect = " --roi 0,0,460,40";
    ASSERT_EQ(runCli("render -q " + readGraph("intact", "window.exr", "") + rect).code, 0);
    EXPECT_EQ(runCli("render -q " + readGraph("broken", "corrupt.exr", "")).code, 4) << "a whole read fails";
    CliRun tiled = runCli("render -q " + readGraph("rows-tiled", "corrupt.exr", "") + rect + " --tile 96x48");
    ASSERT_EQ(tiled.code, 0) << tiled.out;
    CliRun untiled = runCli("render -q " + readGraph("rows", "corrupt.exr", "") + rect);
    ASSERT_EQ(untiled.code, 0) << untiled.out;
    EXPECT_EQ(compare(readExr(dir + "/intact.exr"), readExr(dir + "/rows-tiled.exr")).first, 0);
    EXPECT_EQ(compare(readExr(dir + "/intact.exr"), readExr(dir + "/rows.exr")).first, 0);
    // The same rows through an OCIO conversion (the converting path reads rows too). The TIFF
    // readers' row reads are TiffCodec's to check (its rows against whole reads).
    const std::string cs = R"(, "colorspace": "ACEScg")";
    ASSERT_EQ(runCli("render -q " + readGraph("intact-cs", "window.exr", cs) + rect + " --ocio " + ocio).code, 0);
    CliRun converted =
        runCli("render -q " + readGraph("rows-cs", "corrupt.exr", cs) + rect + " --tile 96x48 --ocio " + ocio);
    ASSERT_EQ(converted.code, 0) << converted.out;
    EXPECT_EQ(compare(readExr(dir + "/intact-cs.exr"), readExr(dir + "/rows-cs.exr")).first, 0);
    // An interlaced PNG has no rows until its last pass: decoded whole once a frame and kept for
    // the node's other tiles (one file per frame here: the next frame's is not the last's).
    for (int frame : {1, 2}) {
        const gouache::test::Layout l{"rgba8interlaced", PNG_COLOR_TYPE_RGB_ALPHA, 8, true};
        ASSERT_TRUE(
            gouache::test::writeLibpng(dir + "/laced." + std::to_string(frame) + ".png", l, 300, 200, unsigned(frame)));
        ASSERT_EQ(runCli("render -q " + readGraph("laced-whole-" + std::to_string(frame),
                                                  "laced." + std::to_string(frame) + ".png", ""))
                      .code,
                  0);
    }
    {
        CliRun laced =
            runCli("render -q " + readGraph("laced-tiled.#", "laced.#.png", "") + " --frames 1-2 --tile 64x48");
        ASSERT_EQ(laced.code, 0) << laced.out;
        for (int frame : {1, 2}) {
            const Exr whole = readExr(dir + "/laced-whole-" + std::to_string(frame) + ".exr");
            const Exr tiled = readExr(dir + "/laced-tiled." + std::to_string(frame) + ".exr");
            ASSERT_EQ(whole.pixels.size(), tiled.pixels.size()) << frame;
            EXPECT_EQ(compare(whole, tiled).first, 0) << "frame " << frame;
        }
    }
    // A PNG decodes in order from the top (core/RowWindow.h): one whose image data is damaged
    // three fifths in renders the rows above, tiled or through --roi, where a whole read fails.
    // (A damaged JPEG decodes whole with grey where its data went wrong: libjpeg warns only.)
    {
        std::ifstream in(dir + "/in8.png", std::ios::binary);
        std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        for (std::size_t i = bytes.size() * 3 / 5; i < bytes.size() * 3 / 5 + 64; ++i) bytes[i] = char(bytes[i] ^ 0x5a);
        std::ofstream(dir + "/damaged.png", std::ios::binary) << bytes;
        const std::string top = " --roi 0,0,400,40";
        ASSERT_EQ(runCli("render -q " + readGraph("intact-png", "in8.png", "") + top).code, 0);
        CliRun whole = runCli("render -q " + readGraph("damaged-whole", "damaged.png", ""));
        EXPECT_EQ(whole.code, 4) << whole.out;
        CliRun rows = runCli("render -q " + readGraph("damaged-tiled", "damaged.png", "") + top + " --tile 96x48");
        ASSERT_EQ(rows.code, 0) << rows.out;
        CliRun roi = runCli("render -q " + readGraph("damaged-roi", "damaged.png", "") + top);
        ASSERT_EQ(roi.code, 0) << roi.out;
        const Exr intact = readExr(dir + "/intact-png.exr");
        EXPECT_EQ(compare(intact, readExr(dir + "/damaged-tiled.exr")).first, 0);
        EXPECT_EQ(compare(intact, readExr(dir + "/damaged-roi.exr")).first, 0);
    }
}

// Writes whose files store other values than the texture's go through tiles too: the rule of
// the untiled write (straight alpha, the sRGB curve, an OCIO colour space) on each band, so an
// 8-bit straight sRGB TIFF, 16-bit RGB and RGBA TIFFs (one through a colour space) and a float
// EXR through a colour space hold the untiled file's stored values exactly; beyond
// --memory-limit such a frame is tiled by itself.
GPU_TEST(TiledRender, ConvertingWritesStoreTheUntiledValues) {
    const std::string dir = gouache::test::makeTempDir("tiled-convert");
    const std::string ocio = std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio";
    auto graph = [&](const std::string& name, const std::string& file, const std::string& writeParams) {
        const std::string path = dir + "/" + name + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1,
            "settings": {"width": 400, "height": 272, "ocio_config": ")"
                            << ocio << R"("},
            "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                      "s": {"type": "shuffle", "inputs": {"a": "n"}, "params": {"alpha": "a.g"}},
                      "a": {"type": "premultiply", "inputs": {"in": "s"}},
                      "b": {"type": "blur", "inputs": {"in": "a"}, "params": {"sigma": 3, "algorithm": "exact"}},
                      "w": {"type": "write", "inputs": {"in": "b"},
                            "params": {"path": ")"
                            << file << "\"" << writeParams << R"(}}},
            "outputs": ["w"]})";
        return path;
    };
    auto stored = [](const std::string& path, int& tileWidth) {
        std::vector<float> px;
        // The stored samples: OpenImageIO premultiplies a straight TIFF as it reads (and its 2.4
        // does it twice in a tiled file's partial edge tiles).
        OIIO::ImageSpec config;
        config.attribute("oiio:UnassociatedAlpha", 1);
        auto in = OIIO::ImageInput::open(path, &config);
        EXPECT_TRUE(in) << path;
        if (!in) return px;
        const OIIO::ImageSpec& spec = in->spec();
        tileWidth = spec.tile_width;
        px.resize(std::size_t(spec.width) * std::size_t(spec.height) * std::size_t(spec.nchannels));
        // As stored: integers scaled exactly into float (an 8 or 16-bit sample is exact in float).
        EXPECT_TRUE(in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, px.data())) << in->geterror();
        return px;
    };
    struct Case {
        std::string name, ext, params;
    };
    for (const Case& c : {Case{"s8", "tif", R"(, "datatype": "uint8", "compression": "zip")"},
                          Case{"rgb16", "tif", R"(, "datatype": "uint16", "channels": "rgb")"},
                          Case{"cs16", "tif", R"(, "datatype": "uint16", "colorspace": "ACEScg")"},
                          Case{"csexr", "exr", R"(, "datatype": "float", "colorspace": "ACEScg")"}}) {
        ASSERT_EQ(runCli("render -q " + graph(c.name + "-w", c.name + "-whole." + c.ext, c.params)).code, 0) << c.name;
        CliRun r = runCli("render -q " + graph(c.name + "-t", c.name + "-tiled." + c.ext, c.params) + " --tile 64x48");
        ASSERT_EQ(r.code, 0) << c.name << ": " << r.out;
        int wholeTile = -1, tiledTile = -1;
        const auto a = stored(dir + "/" + c.name + "-whole." + c.ext, wholeTile);
        const auto b = stored(dir + "/" + c.name + "-tiled." + c.ext, tiledTile);
        EXPECT_EQ(tiledTile, 16) << c.name << ": a tiled file";
        ASSERT_EQ(a.size(), b.size()) << c.name;
        std::size_t differing = 0;
        for (std::size_t i = 0; i < a.size(); ++i) differing += std::memcmp(&a[i], &b[i], sizeof(float)) != 0;
        EXPECT_EQ(differing, 0u) << c.name;
    }
    // A print-sized 8-bit sRGB TIFF beyond --memory-limit: tiled by itself, the same bytes.
    CliRun limited =
        runCli("render " + graph("s8-l", "s8-limited.tif", R"(, "datatype": "uint8", "compression": "zip")") +
               " --memory-limit 3M");
    ASSERT_EQ(limited.code, 0) << limited.out;
    EXPECT_NE(limited.out.find(": rendering it in tiles"), std::string::npos) << limited.out;
    int tile = 0;
    EXPECT_EQ(stored(dir + "/s8-whole.tif", tile), stored(dir + "/s8-limited.tif", tile));
}

// render --roi: every texture covers its region, not the frame (a 4096² float texture alone is
// 256 MiB; the rect's values with the blur's halo, well under 16).
GPU_TEST(TiledRender, RoiTexturesCoverTheirRegionsNotTheFrame) {
    const std::string dir = gouache::test::makeTempDir("roi-region-sized");
    const std::string g = writeGraph(dir, "big.json", "exact", 4096, 4096, dir + "/roi.exr");
    CliRun r = runCli("render --stats " + g + " --roi 1000,2000,256,192");
    ASSERT_EQ(r.code, 0) << r.out;
    const auto at = r.out.find("peak live textures ");
    ASSERT_NE(at, std::string::npos) << r.out;
    const auto mib = r.out.find('(', at);
    ASSERT_NE(mib, std::string::npos) << r.out;
    EXPECT_LT(std::stod(r.out.substr(mib + 1)), 16.0) << r.out;
    const Exr e = readExr(dir + "/roi.exr");
    EXPECT_EQ(e.width, 256);
    EXPECT_EQ(e.height, 192);
}

// A frame the device cannot hold whole is tiled without --tile where every output can be written
// in tiles: beyond --memory-limit and beyond any GPU's largest texture (found before the GPU
// starts), and beyond this device's (llvmpipe takes 16384 a side: found once it has started). Its
// pixels are the untiled render's (a PNG's bytes too); --tile off refuses it (exit 3), and so does
// a half TIFF output, saying why tiles would not do. Nothing is left behind by a refusal.
GPU_TEST(TiledRender, FramesBeyondTheDeviceAreTiledWithoutAsking) {
    const std::string dir = gouache::test::makeTempDir("tiled-auto");
    ASSERT_EQ(runCli("render -q " + writeGraph(dir, "whole.json", "exact", 512, 384, dir + "/whole.exr")).code, 0);
    const std::string limited = writeGraph(dir, "limited.json", "exact", 512, 384, dir + "/limited.exr");
    CliRun r = runCli("render " + limited + " --memory-limit 6M");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("more than the 6 MiB of --memory-limit 6M: rendering it in tiles"), std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("each within 6.0 MiB (--memory-limit 6M)"), std::string::npos) << r.out;
    const Exr whole = readExr(dir + "/whole.exr"), tiled = readExr(dir + "/limited.exr");
    EXPECT_GT(tiled.tileWidth, 0) << "written in tiles";
    ASSERT_EQ(tiled.pixels.size(), whole.pixels.size());
    EXPECT_EQ(compare(whole, tiled).first, 0) << "exact blur: bit for bit across the seams";
    std::filesystem::remove(dir + "/limited.exr");
    CliRun off = runCli("render " + limited + " --memory-limit 6M --tile off");
    EXPECT_EQ(off.code, 3) << off.out;
    EXPECT_NE(off.out.find("more than the 6 MiB of --memory-limit 6M"), std::string::npos) << off.out;
    // A PNG too (through a staged TIFF): the untiled file's bytes.
    ASSERT_EQ(runCli("render -q " + writeGraph(dir, "png.json", "exact", 512, 384, dir + "/whole.png", "uint8")).code,
              0);
    CliRun png = runCli("render " + writeGraph(dir, "png.json", "exact", 512, 384, dir + "/out.png", "uint8") +
                        " --memory-limit 6M");
    EXPECT_EQ(png.code, 0) << png.out;
    EXPECT_NE(png.out.find("rendering it in tiles"), std::string::npos) << png.out;
    EXPECT_EQ(fileText(dir + "/out.png"), fileText(dir + "/whole.png"));
    // What cannot be tiled (a half TIFF: no tiled writer stores half samples) is refused, nothing
    // written.
    CliRun refused = runCli("render " + writeGraph(dir, "half.json", "exact", 512, 384, dir + "/half.tif", "half") +
                            " --memory-limit 6M");
    EXPECT_EQ(refused.code, 3) << refused.out;
    EXPECT_NE(refused.out.find("; it cannot be rendered in tiles: node 'w': render --tile writes EXR, TIFF, PNG and "
                               "JPEG files only"),
              std::string::npos)
        << refused.out;
    EXPECT_FALSE(std::filesystem::exists(dir + "/limited.exr"));
    EXPECT_FALSE(std::filesystem::exists(dir + "/half.tif"));

    // 40000 wide: no GPU takes it whole. A 4096-wide ROI of the same graph (its own code path:
    // one evaluation, region-sized textures, a cropped EXR) gives the same pixels where they meet.
    const std::string wide = writeGraph(dir, "wide.json", "exact", 40000, 16, dir + "/wide.exr");
    CliRun w = runCli("render " + wide);
    ASSERT_EQ(w.code, 0) << w.out;
    EXPECT_NE(w.out.find("larger than the largest texture any current GPU takes (32768 a side): rendering it in tiles"),
              std::string::npos)
        << w.out;
    const std::string crop = writeGraph(dir, "crop.json", "exact", 40000, 16, dir + "/crop.exr");
    ASSERT_EQ(runCli("render -q " + crop + " --roi 20000,0,4096,16").code, 0);
    const Exr all = readExr(dir + "/wide.exr"), part = readExr(dir + "/crop.exr");
    ASSERT_EQ(all.width, 40000);
    ASSERT_EQ(part.width, 4096);
    ASSERT_EQ(part.height, 16);
    int differ = 0;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 4096; ++x)
            differ += std::memcmp(&all.pixels[(std::size_t(y) * 40000 + 20000 + x) * 4],
                                  &part.pixels[(std::size_t(y) * 4096 + x) * 4], 4 * sizeof(float)) != 0;
    EXPECT_EQ(differ, 0);

    // Beyond this device's largest texture but not every GPU's: tiled once the device says so.
    const int side = gouache::test::testBackend().limits().maxTextureSide;
    if (side > 0 && side < 20000) {
        const std::string dev = writeGraph(dir, "dev.json", "exact", 20000, 16, dir + "/dev.exr");
        CliRun d = runCli("render " + dev);
        ASSERT_EQ(d.code, 0) << d.out;
        EXPECT_NE(d.out.find("larger than the largest texture this device takes (" + std::to_string(side) +
                             " a side): rendering it in tiles"),
                  std::string::npos)
            << d.out;
        EXPECT_EQ(readExr(dir + "/dev.exr").width, 20000);
    }
}

// render --report and --dot under tiles (cli/TiledRender.cpp, cli/Report.cpp): the page is the
// frame's untiled plan, each pass listed once with its GPU time summed over the tiles, a node that
// some tiles fold says in how many; the picture has every node and the costs. A frame beyond
// --memory-limit tiles by itself with a report asked for; the last frame of a range is the one
// shown, and a range whose frames all exist writes none.
GPU_TEST(TiledRender, ReportsAndPicturesAssembleTheFrameFromItsTiles) {
    const std::string dir = gouache::test::makeTempDir("tiled-report");
    const std::string graph = dir + "/r.json";
    std::ofstream(graph) << R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 300, "height": 200},
        "nodes": {"grain": {"type": "noise", "params": {"scale": [6, 4], "z": {"expr": "frame * 0.37"}}},
                  "soft": {"type": "blur", "inputs": {"in": "grain"}, "params": {"sigma": 2}},
                  "dab": {"type": "brush", "inputs": {"in": "soft"}, "params": {"strokes": [
                      {"points": [[20, 20], [60, 30]], "radius": 8, "color": [0.9, 0.2, 0.1, 1]}]}},
                  "unused": {"type": "gamma", "inputs": {"in": "grain"}},
                  "out": {"type": "write", "inputs": {"in": "dab"}, "params": {"path": ")"
                         << dir << R"(/r.####.exr"}}},
        "outputs": ["out"]})";
    CliRun whole = runCli("render -q " + graph + " --report " + dir + "/whole.html --dot " + dir + "/whole.dot");
    ASSERT_EQ(whole.code, 0) << whole.out;
    CliRun r = runCli("render " + graph + " --tile 64x48 --report " + dir + "/t.html --dot " + dir + "/t.dot");
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("wrote " + dir + "/t.html"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("wrote " + dir + "/t.dot"), std::string::npos) << r.out;
    const std::string page = fileText(dir + "/t.html");
    EXPECT_NE(page.find("rendered in 25 tiles of 64x48 (5 across, 5 down), halo overhead "), std::string::npos);
    EXPECT_NE(page.find(" per tile</p>"), std::string::npos) << "the peak is a tile's";
    // The brush's one stroke is in the top-left tiles: the others fold it onto the blur.
    EXPECT_NE(page.find("; in 23 of 25 tiles folded in its region"), std::string::npos) << page.substr(0, 4000);
    EXPECT_NE(page.find("skipped: unreachable from the requested outputs"), std::string::npos) << "unused";
    EXPECT_NE(page.find("data-node=\"out\""), std::string::npos);
    const auto cards = reportCards(page);
    EXPECT_EQ(cards, reportCards(fileText(dir + "/whole.html")));
    for (const char* id : {"grain", "soft", "dab"})
        EXPECT_NE(cards.count(id) ? cards.at(id).find("<img") : std::string::npos, std::string::npos) << id;
    // Each pass once (its label), not once per tile.
    const std::size_t passes = page.find("id=\"passes\""), end = page.find("</table>", passes);
    ASSERT_NE(passes, std::string::npos);
    const std::string table = page.substr(passes, end - passes);
    for (const char* label : {"grain", "soft/", "dab/"}) {
        const std::size_t first = table.find("<tr><td>" + std::string(label));
        EXPECT_NE(first, std::string::npos) << label << table;
    }
    std::size_t rows = 0;
    for (std::size_t at = 0; (at = table.find("<tr><td>", at)) != std::string::npos; ++at) ++rows;
    const std::string wholePage = fileText(dir + "/whole.html");
    const std::size_t wp = wholePage.find("id=\"passes\"");
    std::size_t wholeRows = 0;
    const std::string wholeTable = wholePage.substr(wp, wholePage.find("</table>", wp) - wp);
    for (std::size_t at = 0; (at = wholeTable.find("<tr><td>", at)) != std::string::npos; ++at) ++wholeRows;
    EXPECT_EQ(rows, wholeRows) << table;
    // The picture: the untiled plan's nodes and edges, with costs.
    const std::string dot = fileText(dir + "/t.dot"), wholeDot = fileText(dir + "/whole.dot");
    EXPECT_EQ(dot.rfind("digraph \"r.json\" {", 0), 0u) << dot;
    EXPECT_NE(dot.find("ms GPU"), std::string::npos) << dot;
    auto structure = [](const std::string& text) {  // the DOT text without times and their colours
        std::string out;
        std::istringstream in(text);
        for (std::string line; std::getline(in, line);)
            out += line.substr(0, line.find("<br/><font point-size=\"9\"><b>")) + "\n";
        return out;
    };
    EXPECT_EQ(structure(dot), structure(wholeDot));

    // Beyond --memory-limit: tiled by itself, report and all.
    CliRun limited = runCli("render " + graph + " --memory-limit 600K --report " + dir + "/l.html");
    ASSERT_EQ(limited.code, 0) << limited.out;
    EXPECT_NE(limited.out.find("rendering it in tiles"), std::string::npos) << limited.out;
    EXPECT_EQ(reportCards(fileText(dir + "/l.html")), reportCards(wholePage));
    // A range: the last frame's page (the noise moves with the frame); every frame there
    // already: no page.
    CliRun range = runCli("render -q " + graph + " --frames 1-3 --tile 64x48 --report " + dir + "/range.html");
    ASSERT_EQ(range.code, 0) << range.out;
    EXPECT_NE(fileText(dir + "/range.html").find("frames 1-3 (3 frames)"), std::string::npos);
    ASSERT_EQ(runCli("render -q " + graph + " --frames 3 --report " + dir + "/three.html").code, 0);
    EXPECT_EQ(reportCards(fileText(dir + "/range.html")), reportCards(fileText(dir + "/three.html")));
    EXPECT_NE(reportCards(fileText(dir + "/range.html")).at("grain"), cards.at("grain")) << "frame 3, not 1";
    CliRun skipped =
        runCli("render " + graph + " --frames 1-3 --tile 64x48 --skip-existing --report " + dir + "/none.html");
    ASSERT_EQ(skipped.code, 0) << skipped.out;
    EXPECT_NE(skipped.out.find("no report: the last frame was not rendered"), std::string::npos) << skipped.out;
    EXPECT_FALSE(std::filesystem::exists(dir + "/none.html"));
    // A report that cannot be written: the write's code, nothing left behind.
    CliRun bad = runCli("render -q " + graph + " --tile 64x48 --report " + dir + "/no/such/r.html");
    EXPECT_EQ(bad.code, 6) << bad.out;
    EXPECT_NE(bad.out.find("--report: "), std::string::npos) << bad.out;
}

// PNG and JPEG have no tiled layout: the tiles store the file's samples (straight, sRGB-encoded,
// rounded as the codec rounds) into a staged TIFF beside it, which is then read in bands of rows
// into the codec. The files are the untiled render's byte for byte: 8-bit straight RGBA and
// 16-bit RGB PNGs, RGB and grey JPEGs; nothing but them is left in the folder.
GPU_TEST(TiledRender, PngAndJpegOutputsAreTheUntiledFilesByteForByte) {
    const std::string dir = gouache::test::makeTempDir("tiled-png");
    auto graph = [&](const std::string& prefix) {
        const std::string path = dir + "/" + prefix + ".json";
        std::ofstream(path) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 300, "height": 200},
            "nodes": {"n": {"type": "noise", "params": {"scale": [23, 17]}},
                      "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 3, "algorithm": "exact"}},
                      "s": {"type": "shuffle", "inputs": {"a": "b"}, "params": {"alpha": "a.g"}},
                      "a": {"type": "premultiply", "inputs": {"in": "s"}},
                      "p8": {"type": "write", "inputs": {"in": "a"}, "params": {"path": ")"
                            << prefix << R"(-8.png"}},
                      "p16": {"type": "write", "inputs": {"in": "b"},
                              "params": {"path": ")"
                            << prefix << R"(-16.png", "datatype": "uint16", "channels": "rgb"}},
                      "j": {"type": "write", "inputs": {"in": "b"}, "params": {"path": ")"
                            << prefix << R"(.jpg", "compression": "jpeg:90"}},
                      "jy": {"type": "write", "inputs": {"in": "b"}, "params": {"path": ")"
                            << prefix << R"(-y.jpg", "channels": "y"}}},
            "outputs": ["p8", "p16", "j", "jy"]})";
        return path;
    };
    ASSERT_EQ(runCli("render -q " + graph("whole")).code, 0);
    CliRun tiled = runCli("render " + graph("tiled") + " --tile 64x48");
    ASSERT_EQ(tiled.code, 0) << tiled.out;
    EXPECT_NE(tiled.out.find("tiles: 5x5 of 64x48"), std::string::npos) << tiled.out;
    for (const char* file : {"-8.png", "-16.png", ".jpg", "-y.jpg"}) {
        const std::string a = fileText(dir + "/whole" + file), b = fileText(dir + "/tiled" + file);
        EXPECT_GT(a.size(), 1000u) << file;
        EXPECT_EQ(a, b) << file;
    }
    for (const auto& e : std::filesystem::directory_iterator(dir))
        EXPECT_EQ(e.path().filename().string().find("gouache-tmp"), std::string::npos) << "left: " << e.path();
}
