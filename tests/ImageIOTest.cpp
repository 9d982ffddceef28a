// Tests of the image family (nodes/imageio/): `read` through its cpu/outputSizes/hash
// functions (no GL), and `read` → `write` round trips through the Evaluator on the GL backend.
// Files are written with OpenImageIO directly so that the tests check the nodes against OIIO's
// view of the file, not against themselves.
#include <gtest/gtest.h>
#include <unistd.h>

#include <OpenImageIO/half.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/imageio/SrgbToBytes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

double srgbToLinear(double v) { return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4); }
double linearToSrgb(double v) { return v <= 0.0031308 ? v * 12.92 : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055; }

// A fresh folder per test, removed afterwards.
class TempDir {
public:
    TempDir() {
        static std::atomic<int> counter{0};
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        std::string name = std::string("gouache-imageio-") + (info ? info->name() : "x") + "-" +
                           std::to_string(::getpid()) + "-" + std::to_string(counter++);
        path_ = fs::temp_directory_path() / name;
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~TempDir() {
        std::error_code ec;
        fs::remove_all(path_, ec);
    }
    const fs::path& path() const { return path_; }
    std::string file(const std::string& name) const { return (path_ / name).string(); }
    std::vector<std::string> entries() const {
        std::vector<std::string> names;
        for (const auto& e : fs::directory_iterator(path_)) names.push_back(e.path().filename().string());
        return names;
    }

private:
    fs::path path_;
};

// Writes `pixels` (interleaved float, names.size() channels) with OIIO. `unassociated` marks the
// data as straight so that OIIO stores it as given (PNG/TIFF would otherwise un-premultiply).
void writeWithOiio(const std::string& file, int w, int h, const std::vector<std::string>& names, OIIO::TypeDesc type,
                   const std::vector<float>& pixels, bool unassociated = true) {
    ASSERT_EQ(pixels.size(), std::size_t(w) * h * names.size());
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    OIIO::ImageSpec spec(w, h, int(names.size()), type);
    spec.channelnames = names;
    spec.alpha_channel = -1;
    for (std::size_t c = 0; c < names.size(); ++c)
        if (names[c] == "A") spec.alpha_channel = int(c);
    if (unassociated) spec.attribute("oiio:UnassociatedAlpha", 1);
    ASSERT_TRUE(out->open(file, spec)) << out->geterror();
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, pixels.data())) << out->geterror();
    ASSERT_TRUE(out->close()) << out->geterror();
}

struct FileData {
    OIIO::ImageSpec spec;
    std::vector<float> pixels;
};

// Reads a file back as OIIO stores it (straight alpha stays straight).
FileData readWithOiio(const std::string& file) {
    OIIO::ImageSpec config;
    config.attribute("oiio:UnassociatedAlpha", 1);
    auto in = OIIO::ImageInput::open(file, &config);
    EXPECT_TRUE(in) << OIIO::geterror();
    if (!in) return {};
    FileData d;
    d.spec = in->spec();
    d.pixels.resize(std::size_t(d.spec.width) * d.spec.height * d.spec.nchannels);
    EXPECT_TRUE(in->read_image(0, 0, 0, d.spec.nchannels, OIIO::TypeDesc::FLOAT, d.pixels.data())) << in->geterror();
    return d;
}

// A graph with one read node "r" of `file` and extra params.
Graph readGraph(const std::string& file, const std::vector<std::pair<std::string, ParamValue>>& params = {}) {
    Graph g(builtinNodes());
    EXPECT_TRUE(g.addNode("read", "r").ok());
    EXPECT_TRUE(g.setParam("r", "path", file).ok());
    for (const auto& [k, v] : params) {
        Status s = g.setParam("r", k, v);
        EXPECT_TRUE(s.ok()) << k << ": " << (s.ok() ? "" : s.geterror());
    }
    return g;
}

Result<std::vector<Size>> sizesOf(const Graph& g, const std::string& id, std::vector<std::optional<Size>> inputs = {}) {
    const Node* n = g.findNode(id);
    ParamSet ps = n->paramSet();
    SizeContext ctx{ps, std::move(inputs), g.settings(), g.baseDir()};
    return n->type->outputSizes(ctx);
}

Result<ImageD> cpuRead(const Graph& g, const std::string& id = "r") {
    const Node* n = g.findNode(id);
    ParamSet ps = n->paramSet();
    std::vector<Size> sizes;
    if (auto s = sizesOf(g, id); s.ok()) sizes = *s;
    NodeCpuContext ctx{id, ps, {}, sizes, g.settings(), g.baseDir()};
    auto out = n->type->cpu(ctx);
    if (!out.ok()) return out.error();
    EXPECT_EQ(out->size(), 1u);
    return out->at(0);
}

void expectPixel(const ImageD& img, int x, int y, std::array<double, 4> want, double tol) {
    const double* p = img.at(x, y);
    for (int c = 0; c < 4; ++c)
        EXPECT_NEAR(p[c], want[c], tol) << "pixel (" << x << "," << y << ") channel "
                                        << "RGBA"[c];
}

// The process-wide GL backend (tests/TestSupport.h).
gpu::Backend& backend() { return test::testBackend(); }

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// ---------------------------------------------------------------------------------------------
// No GL needed.

// The 8-bit sRGB table stores exactly the bytes of the chain it replaces (srgbEncode, float, the
// codecs' rounding), over a dense sweep of [−0.01, 1.01], at and just below every threshold,
// and for the specials.
TEST(ImageIO, SrgbToBytesStoresTheChainsBytes) {
    const imageio::SrgbToBytes bytes;
    auto codecStores = [](float f) {  // as the codecs store a float into 8 bits (core/TiffFile.cpp)
        if (!(f == f)) return 0;
        float x = f * 255.0f;
        x += x < 0 ? -0.5f : 0.5f;
        return int(std::clamp(x, 0.0f, 255.0f));
    };
    std::size_t differ = 0, checked = 0;
    auto check = [&](double s) {  // the test's own sRGB curve, NaN stored as 0
        ++checked;
        differ += codecStores(float(bytes.encode(s))) != codecStores(float(linearToSrgb(s)));
    };
    for (int i = 0; i <= 10'200'000; ++i) check(-0.01 + double(i) * 1e-7);
    for (int k = 0; k <= 256; ++k) {
        const double t = (double(k) - 0.5) / 255.0;  // near every byte's edge, in encoded space
        for (double d = -1e-9; d <= 1e-9; d += 1e-11) {
            const double e = t + d;  // invert the curve roughly, then probe around it
            const double s = e <= 0.04045 ? e / 12.92 : std::pow((e + 0.055) / 1.055, 2.4);
            check(s);
            check(std::nextafter(s, -1.0));
            check(std::nextafter(s, 2.0));
        }
    }
    for (double s : {0.0, -0.0, 1.0, 2.0, -1.0, 1e300, -1e300, std::numeric_limits<double>::infinity(),
                     -std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(), 5e-324})
        check(s);
    EXPECT_EQ(differ, 0u) << "of " << checked;
    EXPECT_EQ(codecStores(float(bytes.encode(0.5))), 188);  // 0.5 linear is sRGB 0.7354: 187.5… → 188
}

// The write's straight 8-bit RGBA rows (four pixels at a time where the CPU has AVX2) store what
// the chain stores pixel by pixel: colour stored(c / a) (0 where a ≤ 0), alpha rounded as the
// codecs round it; over random colours and alphas, every special value and a ragged row end.
TEST(ImageIO, SrgbToBytesStraightRowsStoreThePixelChain) {
    const imageio::SrgbToBytes bytes;
    const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
    const std::vector<float> specials = {0.0f,   -0.0f, 1.0f,       -1.0f, 2.0f,      nan,       inf,  -inf,
                                         1e-40f, 1e-5f, 1.5259e-5f, 0.5f,  0.999999f, 1.000001f, 3e38f};
    std::vector<float> px;
    std::uint32_t state = 12345;
    auto next = [&] {  // xorshift: reproducible
        state ^= state << 13, state ^= state >> 17, state ^= state << 5;
        return state;
    };
    for (int i = 0; i < 200'003; ++i) {  // not a multiple of 4: the tail takes the one-pixel path
        float a = float(next() % 1000001) / 1e6f;
        if (next() % 8 == 0) a = specials[next() % specials.size()];
        for (int c = 0; c < 3; ++c) {
            float v = a * float(next() % 1000001) / 1e6f;  // premultiplied: at most a
            if (next() % 16 == 0) v = specials[next() % specials.size()];
            px.push_back(v);
        }
        px.push_back(a);
    }
    // Each byte's edge: the lowest float that stores k, and the float below it, alone and under alpha ½.
    for (int k = 1; k <= 255; ++k) {
        std::uint32_t lo = 0, hi = 0x3f800000;  // float bits of 0 and 1: stored(lo) < k <= stored(hi)
        while (hi - lo > 1) {
            const std::uint32_t mid = lo + (hi - lo) / 2;
            float f;
            std::memcpy(&f, &mid, sizeof f);
            (imageio::SrgbToBytes::stored(f) >= k ? hi : lo) = mid;
        }
        for (std::uint32_t bits : {lo, hi}) {
            float f;
            std::memcpy(&f, &bits, sizeof f);
            px.insert(px.end(), {f, f, f, 1.0f, f * 0.5f, f * 0.5f, f * 0.5f, 0.5f});
        }
    }
    const int n = int(px.size() / 4);
    std::vector<std::uint8_t> row(px.size()), each(px.size());
    bytes.straightRgbaRow(px.data(), row.data(), n);
    auto codecStores = [](float f) {  // the codecs' rounding of a float into 8 bits
        if (!(f == f)) return 0;
        float x = f * 255.0f;
        x += x < 0 ? -0.5f : 0.5f;
        return int(std::clamp(x, 0.0f, 255.0f));
    };
    std::size_t differ = 0, first = 0;
    for (int i = 0; i < n; ++i) {
        const float* p = &px[std::size_t(i) * 4];
        bytes.straightRgbaPixel(p, &each[std::size_t(i) * 4]);
        for (int c = 0; c < 4; ++c) {
            const double a = p[3];
            const int want = c == 3 ? codecStores(p[3])
                                    : imageio::SrgbToBytes::stored(a > 0 || std::isnan(a) ? double(p[c]) / a : 0.0);
            const std::size_t at = std::size_t(i) * 4 + std::size_t(c);
            if ((row[at] != want || each[at] != want) && differ++ == 0) first = at;
        }
    }
    EXPECT_EQ(differ, 0u) << "first at sample " << first << ": row " << int(row[first]) << ", pixel "
                          << int(each[first]);
}

TEST(ImageIO, RegistersReadAndWrite) {
    const NodeType* r = builtinNodes().find("read");
    const NodeType* w = builtinNodes().find("write");
    ASSERT_NE(r, nullptr);
    ASSERT_NE(w, nullptr);
    EXPECT_EQ(r->family, "image");
    EXPECT_EQ(w->family, "image");
    EXPECT_TRUE(r->inputs.empty());
    EXPECT_EQ(r->outputs, std::vector<std::string>{"out"});
    EXPECT_TRUE(w->isSink());
    ASSERT_EQ(w->inputs.size(), 1u);
    EXPECT_EQ(w->inputs[0].name, "in");
    EXPECT_FALSE(w->inputs[0].optional);
    for (const char* p : {"path", "channels", "transfer", "subimage"}) EXPECT_NE(r->findParam(p), nullptr) << p;
    for (const char* p : {"path", "datatype", "transfer", "compression"}) EXPECT_NE(w->findParam(p), nullptr) << p;
    EXPECT_EQ(r->findParam("path")->type, ParamType::Path);
    EXPECT_EQ(r->toleranceFloat, 0.0);
    EXPECT_TRUE(r->gpu && r->cpu && r->outputSizes && r->hashExtra);
    EXPECT_TRUE(w->gpu && w->cpu && w->outputSizes);
}

TEST(ImageIO, ReadPng8WithAlphaIsPremultipliedLinear) {
    TempDir dir;
    std::string file = dir.file("a.png");
    const int bytes[3][4] = {{255, 128, 64, 128}, {10, 200, 30, 255}, {77, 77, 77, 0}};
    std::vector<float> px;
    for (auto& p : bytes)
        for (int c = 0; c < 4; ++c) px.push_back(p[c] / 255.0f);
    writeWithOiio(file, 3, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT8, px);

    Graph g = readGraph(file);
    auto sizes = sizesOf(g, "r");
    ASSERT_TRUE(sizes.ok()) << sizes.geterror();
    ASSERT_EQ(sizes->size(), 1u);
    EXPECT_EQ(sizes->at(0), (Size{3, 1}));

    auto img = cpuRead(g);
    ASSERT_TRUE(img.ok()) << img.geterror();
    ASSERT_EQ(img->size(), (Size{3, 1}));
    for (int x = 0; x < 3; ++x) {
        double a = bytes[x][3] / 255.0;
        expectPixel(*img, x, 0,
                    {srgbToLinear(bytes[x][0] / 255.0) * a, srgbToLinear(bytes[x][1] / 255.0) * a,
                     srgbToLinear(bytes[x][2] / 255.0) * a, a},
                    1e-6);
    }
}

TEST(ImageIO, ReadPngTransferLinearOnlyPremultiplies) {
    TempDir dir;
    std::string file = dir.file("a.png");
    writeWithOiio(file, 1, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT8,
                  {200 / 255.0f, 100 / 255.0f, 50 / 255.0f, 51 / 255.0f});
    auto img = cpuRead(readGraph(file, {{"transfer", std::string("linear")}}));
    ASSERT_TRUE(img.ok()) << img.geterror();
    double a = 51 / 255.0;
    expectPixel(*img, 0, 0, {200 / 255.0 * a, 100 / 255.0 * a, 50 / 255.0 * a, a}, 1e-6);
}

TEST(ImageIO, ReadTiff16IsStraightSrgbByDefault) {
    TempDir dir;
    std::string file = dir.file("a.tif");
    const int v[4] = {65535, 30000, 1000, 40000};
    writeWithOiio(file, 1, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT16,
                  {v[0] / 65535.0f, v[1] / 65535.0f, v[2] / 65535.0f, v[3] / 65535.0f});
    auto img = cpuRead(readGraph(file));
    ASSERT_TRUE(img.ok()) << img.geterror();
    double a = v[3] / 65535.0;
    expectPixel(
        *img, 0, 0,
        {srgbToLinear(v[0] / 65535.0) * a, srgbToLinear(v[1] / 65535.0) * a, srgbToLinear(v[2] / 65535.0) * a, a},
        1e-6);
}

TEST(ImageIO, ReadExrIsPassedThroughPremultiplied) {
    TempDir dir;
    std::string file = dir.file("a.exr");
    // Premultiplied values, one with colour above alpha and one additive (alpha 0) pixel: a
    // round trip through un-premultiply would change both.
    std::vector<float> px = {0.8f, 0.25f, 0.125f, 0.5f, 0.3f, 0.2f, 0.1f, 0.0f, -0.5f, 2.5f, 1000.0f, 1.0f};
    writeWithOiio(file, 3, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, px, false);
    auto img = cpuRead(readGraph(file));
    ASSERT_TRUE(img.ok()) << img.geterror();
    for (std::size_t i = 0; i < px.size(); ++i) EXPECT_EQ(img->pixels[i], double(px[i])) << i;
}

// An EXR whose data window is not its display window (a renderer's crop, or overscan): read
// places the stored pixels in the display window by default, and hands them back alone with
// window = data.
TEST(ImageIO, ReadExrPlacesTheDataWindowInTheDisplayWindow) {
    TempDir dir;
    auto writeWindowed = [](const std::string& file, int x, int y, int w, int h, int fullW, int fullH) {
        auto out = OIIO::ImageOutput::create(file);
        ASSERT_TRUE(out);
        OIIO::ImageSpec spec(w, h, 4, OIIO::TypeDesc::FLOAT);
        spec.channelnames = {"R", "G", "B", "A"};
        spec.alpha_channel = 3;
        spec.x = x, spec.y = y, spec.full_x = 0, spec.full_y = 0, spec.full_width = fullW, spec.full_height = fullH;
        std::vector<float> px(std::size_t(w) * h * 4);
        for (int j = 0; j < h; ++j)
            for (int i = 0; i < w; ++i)
                for (int c = 0; c < 4; ++c)
                    px[(std::size_t(j) * w + i) * 4 + c] = c == 3 ? 1.0f : float(100 * j + i + c) / 1000.f;
        ASSERT_TRUE(out->open(file, spec)) << out->geterror();
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
        ASSERT_TRUE(out->close());
    };
    // A crop: 3x2 stored at (4, 1) of an 8x5 frame.
    const std::string crop = dir.file("crop.exr");
    writeWindowed(crop, 4, 1, 3, 2, 8, 5);
    Graph g = readGraph(crop);
    auto sizes = sizesOf(g, "r");
    ASSERT_TRUE(sizes.ok()) << sizes.geterror();
    EXPECT_EQ(sizes->at(0), (Size{8, 5}));
    auto img = cpuRead(g);
    ASSERT_TRUE(img.ok()) << img.geterror();
    ASSERT_EQ(img->size(), (Size{8, 5}));
    expectPixel(*img, 4, 1, {0.0, 0.001, 0.002, 1.0}, 1e-7);
    expectPixel(*img, 6, 2, {0.102, 0.103, 0.104, 1.0}, 1e-7);
    expectPixel(*img, 3, 1, {0, 0, 0, 0}, 0);
    expectPixel(*img, 7, 4, {0, 0, 0, 0}, 0);
    Graph d = readGraph(crop, {{"window", std::string("data")}});
    EXPECT_EQ(sizesOf(d, "r")->at(0), (Size{3, 2}));
    auto data = cpuRead(d);
    ASSERT_TRUE(data.ok());
    expectPixel(*data, 0, 0, {0.0, 0.001, 0.002, 1.0}, 1e-7);

    // Overscan: 6x4 stored from (-1, -1) around a 4x2 frame: the border is cut.
    const std::string over = dir.file("overscan.exr");
    writeWindowed(over, -1, -1, 6, 4, 4, 2);
    Graph o = readGraph(over);
    auto ov = cpuRead(o);
    ASSERT_TRUE(ov.ok()) << ov.geterror();
    ASSERT_EQ(ov->size(), (Size{4, 2}));
    expectPixel(*ov, 0, 0, {0.101, 0.102, 0.103, 1.0}, 1e-7);  // stored pixel (1, 1)
    expectPixel(*ov, 3, 1, {0.204, 0.205, 0.206, 1.0}, 1e-7);
}

TEST(ImageIO, ReadExrLayerChannelsByName) {
    TempDir dir;
    std::string file = dir.file("layers.exr");
    const int w = 2, h = 2;
    std::vector<std::string> names = {"diffuse.R", "diffuse.G", "diffuse.B", "specular.R", "specular.G", "specular.B"};
    std::vector<float> px;
    for (int p = 0; p < w * h; ++p)
        for (int c = 0; c < 6; ++c) px.push_back(0.1f * float(p) + 0.01f * float(c) + (c >= 3 ? 5.0f : 0.0f));
    writeWithOiio(file, w, h, names, OIIO::TypeDesc::FLOAT, px, false);

    Graph g = readGraph(file, {{"channels", std::string("diffuse.R,diffuse.G,diffuse.B")}});
    auto sizes = sizesOf(g, "r");
    ASSERT_TRUE(sizes.ok()) << sizes.geterror();
    EXPECT_EQ(sizes->at(0), (Size{w, h}));
    auto img = cpuRead(g);
    ASSERT_TRUE(img.ok()) << img.geterror();
    for (int p = 0; p < w * h; ++p) {
        const double* q = &img->pixels[std::size_t(p) * 4];
        for (int c = 0; c < 3; ++c) EXPECT_EQ(q[c], double(px[std::size_t(p) * 6 + c])) << p << "/" << c;
        EXPECT_EQ(q[3], 1.0);
    }

    // Fewer names: the rest of the colour is 0, alpha is 1; the order given is the order used.
    auto two = cpuRead(readGraph(file, {{"channels", std::string("specular.B, diffuse.G")}}));
    ASSERT_TRUE(two.ok()) << two.geterror();
    expectPixel(*two, 1, 0, {px[6 + 5], px[6 + 1], 0.0, 1.0}, 0.0);
}

TEST(ImageIO, ReadUnknownChannelIsInputErrorListingChannels) {
    TempDir dir;
    std::string file = dir.file("layers.exr");
    writeWithOiio(file, 1, 1, {"diffuse.R", "diffuse.G", "diffuse.B"}, OIIO::TypeDesc::HALF, {0.1f, 0.2f, 0.3f}, false);
    Graph g = readGraph(file, {{"channels", std::string("diffuse.R,diffuse.X,diffuse.B")}});
    for (int pass = 0; pass < 2; ++pass) {
        Error e = pass == 0 ? sizesOf(g, "r").error() : cpuRead(g).error();
        EXPECT_EQ(e.kind, ErrorKind::Input);
        EXPECT_TRUE(contains(e.message, "diffuse.X")) << e.message;
        EXPECT_TRUE(contains(e.message, file)) << e.message;
        EXPECT_TRUE(contains(e.message, "diffuse.G")) << e.message;  // lists what the file has
    }
}

TEST(ImageIO, ReadMissingFileIsInputErrorNamingPath) {
    TempDir dir;
    std::string file = dir.file("nope.png");
    Graph g = readGraph(file);
    auto sizes = sizesOf(g, "r");
    ASSERT_FALSE(sizes.ok());
    EXPECT_EQ(sizes.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(sizes.geterror(), file)) << sizes.geterror();
    auto img = cpuRead(g);
    ASSERT_FALSE(img.ok());
    EXPECT_EQ(img.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(img.geterror(), file)) << img.geterror();

    // Not an image at all.
    std::string junk = dir.file("junk.png");
    {
        std::FILE* f = std::fopen(junk.c_str(), "wb");
        std::fputs("not a png", f);
        std::fclose(f);
    }
    auto bad = sizesOf(readGraph(junk), "r");
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(bad.geterror(), junk)) << bad.geterror();
}

TEST(ImageIO, ReadEmptyPathIsInputError) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("read", "r").ok());
    auto sizes = sizesOf(g, "r");
    ASSERT_FALSE(sizes.ok());
    EXPECT_EQ(sizes.error().kind, ErrorKind::Input);
    auto img = cpuRead(g);
    ASSERT_FALSE(img.ok());
    EXPECT_EQ(img.error().kind, ErrorKind::Input);
}

TEST(ImageIO, ReadRelativePathResolvesAgainstBaseDir) {
    TempDir dir;
    writeWithOiio(dir.file("rel.exr"), 2, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT,
                  {0.5f, 0.5f, 0.5f, 1.0f, 0.25f, 0.25f, 0.25f, 1.0f}, false);
    Graph g = readGraph("rel.exr");
    g.setBaseDir(dir.path().string());
    auto img = cpuRead(g);
    ASSERT_TRUE(img.ok()) << img.geterror();
    expectPixel(*img, 1, 0, {0.25, 0.25, 0.25, 1.0}, 0.0);
}

TEST(ImageIO, ReadSingleChannelIsReplicated) {
    TempDir dir;
    std::string png = dir.file("grey.png");
    writeWithOiio(png, 2, 1, {"Y"}, OIIO::TypeDesc::UINT8, {100 / 255.0f, 1.0f});
    auto img = cpuRead(readGraph(png));
    ASSERT_TRUE(img.ok()) << img.geterror();
    double y = srgbToLinear(100 / 255.0);
    expectPixel(*img, 0, 0, {y, y, y, 1.0}, 1e-6);
    expectPixel(*img, 1, 0, {1.0, 1.0, 1.0, 1.0}, 1e-6);

    std::string exr = dir.file("mask.exr");
    writeWithOiio(exr, 1, 1, {"mask"}, OIIO::TypeDesc::FLOAT, {0.375f}, false);
    auto m = cpuRead(readGraph(exr));
    ASSERT_TRUE(m.ok()) << m.geterror();
    expectPixel(*m, 0, 0, {0.375, 0.375, 0.375, 1.0}, 0.0);
}

TEST(ImageIO, ReadGreyAlphaPngIsReplicatedAndPremultiplied) {
    TempDir dir;
    std::string png = dir.file("ya.png");
    writeWithOiio(png, 1, 1, {"Y", "A"}, OIIO::TypeDesc::UINT8, {200 / 255.0f, 64 / 255.0f});
    auto img = cpuRead(readGraph(png));
    ASSERT_TRUE(img.ok()) << img.geterror();
    double a = 64 / 255.0, y = srgbToLinear(200 / 255.0) * a;
    expectPixel(*img, 0, 0, {y, y, y, a}, 1e-6);
}

TEST(ImageIO, ReadThreeChannelsIsOpaque) {
    TempDir dir;
    std::string file = dir.file("rgb.tif");
    writeWithOiio(file, 1, 1, {"R", "G", "B"}, OIIO::TypeDesc::FLOAT, {0.1f, 0.2f, 0.3f}, false);
    auto img = cpuRead(readGraph(file));
    ASSERT_TRUE(img.ok()) << img.geterror();
    expectPixel(*img, 0, 0, {0.1f, 0.2f, 0.3f, 1.0}, 0.0);  // float file: linear by default
}

TEST(ImageIO, ReadMissingSubimageIsInputError) {
    TempDir dir;
    std::string file = dir.file("a.exr");
    writeWithOiio(file, 1, 1, {"R", "G", "B", "A"}, OIIO::TypeDesc::HALF, {0, 0, 0, 1}, false);
    auto sizes = sizesOf(readGraph(file, {{"subimage", std::int64_t(3)}}), "r");
    ASSERT_FALSE(sizes.ok());
    EXPECT_EQ(sizes.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(sizes.geterror(), "subimage 3")) << sizes.geterror();
}

TEST(ImageIO, ReadHashChangesWhenFileIsRewritten) {
    TempDir dir;
    std::string file = dir.file("a.exr");
    writeWithOiio(file, 2, 2, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, std::vector<float>(16, 0.5f), false);
    Graph g = readGraph(file);
    auto h1 = computeNodeHashes(g);
    ASSERT_TRUE(h1.ok()) << h1.geterror();
    auto h1again = computeNodeHashes(g);
    ASSERT_TRUE(h1again.ok()) << h1again.geterror();
    EXPECT_EQ(h1->at(0), h1again->at(0));  // stable while nothing changes

    // Same dimensions, new pixels, and an mtime that certainly differs (file systems with coarse
    // timestamps would otherwise give the same one within a second).
    auto before = fs::last_write_time(file);
    writeWithOiio(file, 2, 2, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, std::vector<float>(16, 0.25f), false);
    fs::last_write_time(file, before + std::chrono::seconds(2));
    auto h2 = computeNodeHashes(g);
    ASSERT_TRUE(h2.ok()) << h2.geterror();
    EXPECT_NE(h1->at(0), h2->at(0));

    // A different size on disk with the mtime put back: still a new hash.
    writeWithOiio(file, 3, 2, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, std::vector<float>(24, 0.25f), false);
    fs::last_write_time(file, before + std::chrono::seconds(2));
    auto h3 = computeNodeHashes(g);
    ASSERT_TRUE(h3.ok()) << h3.geterror();
    EXPECT_NE(h2->at(0), h3->at(0));
}

TEST(ImageIO, WriteSizesNeedAnInputAndGiveNoOutputs) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("write", "w").ok());
    ASSERT_TRUE(g.setParam("w", "path", std::string("/tmp/x.png")).ok());
    auto missing = sizesOf(g, "w", {std::nullopt});
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.error().kind, ErrorKind::InvalidGraph);
    auto none = sizesOf(g, "w", {});
    ASSERT_FALSE(none.ok());
    EXPECT_EQ(none.error().kind, ErrorKind::InvalidGraph);
    auto ok = sizesOf(g, "w", {Size{4, 4}});
    ASSERT_TRUE(ok.ok()) << ok.geterror();
    EXPECT_TRUE(ok->empty());
    // The EXR window params are whole pixels, and a display size has both sides or neither.
    ASSERT_TRUE(g.setParam("w", "origin", std::vector<double>{2.5, 0}).ok());
    auto half = sizesOf(g, "w", {Size{4, 4}});
    ASSERT_FALSE(half.ok());
    EXPECT_NE(half.geterror().find("origin must be whole pixels"), std::string::npos) << half.geterror();
    ASSERT_TRUE(g.setParam("w", "origin", std::vector<double>{2, -3}).ok());
    ASSERT_TRUE(g.setParam("w", "display_size", std::vector<double>{8, 0}).ok());
    auto oneSide = sizesOf(g, "w", {Size{4, 4}});
    ASSERT_FALSE(oneSide.ok());
    EXPECT_NE(oneSide.geterror().find("display_size"), std::string::npos) << oneSide.geterror();
    ASSERT_TRUE(g.setParam("w", "display_size", std::vector<double>{8, 6}).ok());
    EXPECT_TRUE(sizesOf(g, "w", {Size{4, 4}}).ok());

    // The reference of a sink is nothing (and writes nothing).
    const Node* n = g.findNode("w");
    ParamSet ps = n->paramSet();
    ImageD in(4, 4, 0.5);
    NodeCpuContext ctx{"w", ps, {&in}, {}, g.settings(), g.baseDir()};
    auto out = n->type->cpu(ctx);
    ASSERT_TRUE(out.ok()) << out.geterror();
    EXPECT_TRUE(out->empty());
}

// ---------------------------------------------------------------------------------------------
// Through the Evaluator on the GL backend.

// read(src) → write(dst) with extra write params; returns evaluate()'s status.
Status runReadWrite(const std::string& src, const std::string& dst,
                    const std::vector<std::pair<std::string, ParamValue>>& writeParams = {}) {
    Graph g(builtinNodes());
    EXPECT_TRUE(g.addNode("read", "r").ok());
    EXPECT_TRUE(g.setParam("r", "path", src).ok());
    EXPECT_TRUE(g.addNode("write", "w").ok());
    EXPECT_TRUE(g.setParam("w", "path", dst).ok());
    for (const auto& [k, v] : writeParams) EXPECT_TRUE(g.setParam("w", k, v).ok()) << k;
    EXPECT_TRUE(g.connect({"r", ""}, "w", "in").ok());
    Evaluator ev(backend());
    return ev.evaluate(g);
}

bool hasTemporary(const TempDir& dir) {
    for (const auto& name : dir.entries())
        if (contains(name, ".gouache-tmp-")) return true;
    return false;
}

// Premultiplied linear test pixels, including alpha 0 and colour above 1.
const std::vector<float> kPremultiplied = {
    0.5f,  0.25f, 0.125f, 0.5f,   // half transparent
    0.9f,  0.05f, 0.4f,   1.0f,   // opaque
    0.02f, 0.01f, 0.0f,   0.04f,  // nearly transparent
    0.0f,  0.0f,  0.0f,   0.0f,   // empty
    1.5f,  0.75f, 0.2f,   1.0f,   // over range: clamps in 8 bits
    0.18f, 0.18f, 0.18f,  0.75f,
};
constexpr int kW = 3, kH = 2;

GPU_TEST(ImageIOGpu, ReadMatchesReferenceExactly) {
    TempDir dir;
    std::string file = dir.file("a.png");
    std::vector<float> px;
    for (int i = 0; i < 8 * 8 * 4; ++i) px.push_back(float((i * 37) % 256) / 255.0f);
    writeWithOiio(file, 8, 8, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT8, px);
    Graph g = readGraph(file);
    g.addOutput({"r", ""});
    Evaluator ev(backend());
    Status st = ev.evaluate(g);
    ASSERT_TRUE(st.ok()) << st.geterror();
    auto gpuImg = ev.read({"r", ""});
    ASSERT_TRUE(gpuImg.ok()) << gpuImg.geterror();
    auto ref = cpuRead(g);
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    ASSERT_EQ(gpuImg->pixels.size(), ref->pixels.size());
    double worst = 0;
    for (std::size_t i = 0; i < ref->pixels.size(); ++i)
        worst = std::max(worst, std::abs(double(gpuImg->pixels[i]) - ref->pixels[i]));
    EXPECT_LE(worst, builtinNodes().find("read")->toleranceFloat);
}

GPU_TEST(ImageIOGpu, PngRoundTripStoresStraightSrgb) {
    TempDir dir;
    std::string src = dir.file("src.exr"), dst = dir.file("out.png");
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, kPremultiplied, false);
    Status st = runReadWrite(src, dst);
    ASSERT_TRUE(st.ok()) << st.geterror();

    FileData d = readWithOiio(dst);
    ASSERT_EQ(d.spec.width, kW);
    ASSERT_EQ(d.spec.height, kH);
    ASSERT_EQ(d.spec.nchannels, 4);
    EXPECT_EQ(d.spec.format, OIIO::TypeDesc::UINT8);
    for (int p = 0; p < kW * kH; ++p) {
        double a = kPremultiplied[p * 4 + 3];
        for (int c = 0; c < 3; ++c) {
            double straight = a > 0 ? kPremultiplied[p * 4 + c] / a : 0.0;
            double want = std::clamp(linearToSrgb(straight), 0.0, 1.0);
            EXPECT_NEAR(d.pixels[p * 4 + c], want, 1.0 / 255) << "pixel " << p << " channel " << c;
        }
        EXPECT_NEAR(d.pixels[p * 4 + 3], a, 1.0 / 255) << "pixel " << p;
    }
    EXPECT_EQ(d.spec.get_string_attribute("Software"), std::string("Gouache ") + GOUACHE_VERSION);
    EXPECT_FALSE(hasTemporary(dir));
}

// 8-bit files store exactly the bytes of the documented chain (straight colour, sRGB curve, then
// scaled by 255, rounded half away from zero, clamped; NaN as 0), computed here on our own, for
// PNG (the OpenImageIO module) and TIFF (libtiff), with and without alpha and curve: the write
// rounds to bytes itself and the 8-bit sRGB curve comes from a table (imageio::SrgbToBytes).
GPU_TEST(ImageIOGpu, EightBitWritesStoreTheChainsBytes) {
    TempDir dir;
    const int w = 257, h = 129;
    std::vector<float> px(std::size_t(w) * h * 4);
    std::uint32_t state = 12345;
    auto next = [&] { return (state = state * 1664525u + 1013904223u) / 4294967296.0f; };
    for (std::size_t p = 0; p < std::size_t(w) * h; ++p) {
        const float a = p % 17 == 0 ? 0.0f : p % 13 == 0 ? 1.0f : next();
        for (int c = 0; c < 3; ++c) px[p * 4 + c] = (next() * 1.2f - 0.1f) * (p % 7 == 0 ? 1.0f : a);
        px[p * 4 + 3] = a;
    }
    px[4 * 5] = std::numeric_limits<float>::quiet_NaN();
    const std::string src = dir.file("src.exr");
    writeWithOiio(src, w, h, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, px, false);
    auto byteOf = [](double x) {  // x ≥ 0; in float arithmetic, as OpenImageIO rounds (x·255 is rounded to float first)
        const float f = float(x);
        if (!(f == f)) return 0;
        const float scaled = f * 255.0f;
        return int(std::clamp(std::floor(scaled + 0.5f), 0.0f, 255.0f));
    };
    struct Case {
        const char* file;
        const char* channels;
        const char* transfer;
    };
    for (const Case& c :
         {Case{"a.png", "rgba", "auto"}, Case{"b.png", "rgb", "auto"}, Case{"c.png", "y", "linear"},
          Case{"d.tif", "rgba", "auto"}, Case{"e.tif", "rgba", "linear"}, Case{"f.tif", "rgb", "srgb"}}) {
        SCOPED_TRACE(c.file);
        Status st = runReadWrite(src, dir.file(c.file),
                                 {{"channels", std::string(c.channels)},
                                  {"transfer", std::string(c.transfer)},
                                  {"datatype", std::string("uint8")}});
        ASSERT_TRUE(st.ok()) << st.geterror();
        OIIO::ImageSpec config;
        config.attribute("oiio:UnassociatedAlpha", 1);  // the stored bytes, not premultiplied on reading
        auto in = OIIO::ImageInput::open(dir.file(c.file), &config);
        ASSERT_TRUE(in);
        const int nch = in->spec().nchannels;
        std::vector<unsigned char> got(std::size_t(w) * h * std::size_t(nch));
        ASSERT_TRUE(in->read_image(0, 0, 0, nch, OIIO::TypeDesc::UINT8, got.data()));
        const bool srgb = std::string(c.transfer) != "linear";
        std::size_t differ = 0;
        for (std::size_t p = 0; p < std::size_t(w) * h; ++p) {
            const double a = px[p * 4 + 3];
            for (int k = 0; k < nch; ++k) {
                double v = px[p * 4 + std::size_t(k)];
                int want;
                if (nch == 4 && k == 3) {
                    want = byteOf(std::max(a, 0.0));
                } else {
                    if (nch == 4) v = a > 0 ? v / a : 0.0;  // straight colour in files with alpha
                    const double e = srgb ? linearToSrgb(v) : v;
                    want = e != e ? 0 : byteOf(std::max(e, 0.0));
                }
                const int stored = got[p * std::size_t(nch) + std::size_t(k)];
                if (stored != want && differ++ < 3)
                    ADD_FAILURE() << "pixel " << p << " channel " << k << ": " << stored << " vs " << want << " from "
                                  << px[p * 4 + std::size_t(k)] << " alpha " << a;
            }
        }
        EXPECT_EQ(differ, 0u);
    }
}

GPU_TEST(ImageIOGpu, WriteExrHalfKeepsPremultipliedValues) {
    TempDir dir;
    std::string src = dir.file("src.exr"), dst = dir.file("out.exr");
    std::vector<float> px = kPremultiplied;
    px[0] = 0.1f;  // values that half does not hold exactly
    px[1] = 1.0f / 3.0f;
    px[2] = 100.25f;
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, px, false);
    Status st = runReadWrite(src, dst, {{"compression", std::string("piz")}});
    ASSERT_TRUE(st.ok()) << st.geterror();

    FileData d = readWithOiio(dst);
    ASSERT_EQ(d.spec.nchannels, 4);
    EXPECT_EQ(d.spec.format, OIIO::TypeDesc::HALF);  // auto for .exr
    EXPECT_EQ(d.spec.get_string_attribute("compression"), "piz");
    EXPECT_EQ(d.spec.get_string_attribute("gouache:version"), GOUACHE_VERSION);
    ASSERT_EQ(d.pixels.size(), px.size());
    for (std::size_t i = 0; i < px.size(); ++i) EXPECT_EQ(d.pixels[i], float(Imath::half(px[i]))) << i;
    EXPECT_FALSE(hasTemporary(dir));
}

GPU_TEST(ImageIOGpu, WriteTiff16ReadsBackThroughRead) {
    // The straight-alpha convention must agree between write and read: a 16-bit TIFF round trip
    // gives the premultiplied values back to 16-bit sRGB precision.
    TempDir dir;
    std::string src = dir.file("src.exr"), dst = dir.file("out.tif");
    std::vector<float> px = kPremultiplied;
    px[16] = 1.0f;  // keep within [0, 1] so nothing clamps
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, px, false);
    Status st = runReadWrite(src, dst);
    ASSERT_TRUE(st.ok()) << st.geterror();
    EXPECT_EQ(readWithOiio(dst).spec.format, OIIO::TypeDesc::UINT16);
    auto back = cpuRead(readGraph(dst));
    ASSERT_TRUE(back.ok()) << back.geterror();
    for (std::size_t i = 0; i < px.size(); ++i) EXPECT_NEAR(back->pixels[i], px[i], 1e-4) << i;
}

GPU_TEST(ImageIOGpu, WriteJpegHasThreeChannelsOverBlack) {
    TempDir dir;
    std::string src = dir.file("src.exr"), dst = dir.file("out.jpg");
    std::vector<float> px(8 * 8 * 4);
    for (std::size_t p = 0; p < px.size(); p += 4)
        px[p] = 0.25f, px[p + 1] = 0.25f, px[p + 2] = 0.25f, px[p + 3] = 0.5f;
    writeWithOiio(src, 8, 8, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, px, false);
    Status st = runReadWrite(src, dst);
    ASSERT_TRUE(st.ok()) << st.geterror();
    FileData d = readWithOiio(dst);
    ASSERT_EQ(d.spec.nchannels, 3);
    EXPECT_NEAR(d.pixels[0], linearToSrgb(0.25), 3.0 / 255);  // lossy: a few codes of slack
}

GPU_TEST(ImageIOGpu, WriteIntoMissingFolderIsWriteErrorAndLeavesNothing) {
    TempDir dir;
    std::string src = dir.file("src.exr");
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, kPremultiplied, false);
    fs::path missing = dir.path() / "no-such-folder";
    std::string dst = (missing / "out.png").string();
    Status st = runReadWrite(src, dst);
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::Write);
    EXPECT_TRUE(contains(st.geterror(), dst)) << st.geterror();
    EXPECT_FALSE(fs::exists(missing));  // not created behind the user's back
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"src.exr"});
}

GPU_TEST(ImageIOGpu, FailedWriteLeavesNoTemporary) {
    TempDir dir;
    std::string src = dir.file("src.exr");
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, kPremultiplied, false);
    // An extension write does not store: refused before anything is written (checkWritableFormat).
    Status st = runReadWrite(src, dir.file("out.nosuchformat"));
    ASSERT_FALSE(st.ok());
    EXPECT_EQ(st.error().kind, ErrorKind::InvalidGraph);
    EXPECT_FALSE(contains(st.geterror(), ".gouache-tmp-")) << st.geterror();  // names the real path
    EXPECT_EQ(dir.entries(), std::vector<std::string>{"src.exr"});
}

GPU_TEST(ImageIOGpu, SuccessfulWriteReplacesFileAndLeavesNoTemporary) {
    TempDir dir;
    std::string src = dir.file("src.exr"), dst = dir.file("out.exr");
    writeWithOiio(src, kW, kH, {"R", "G", "B", "A"}, OIIO::TypeDesc::FLOAT, kPremultiplied, false);
    {
        std::FILE* f = std::fopen(dst.c_str(), "wb");
        std::fputs("old contents", f);
        std::fclose(f);
    }
    Status st = runReadWrite(src, dst, {{"datatype", std::string("float")}});
    ASSERT_TRUE(st.ok()) << st.geterror();
    FileData d = readWithOiio(dst);
    EXPECT_EQ(d.spec.format, OIIO::TypeDesc::FLOAT);
    EXPECT_EQ(d.pixels, kPremultiplied);  // float EXR: premultiplied values bit for bit
    EXPECT_FALSE(hasTemporary(dir));
    auto names = dir.entries();
    std::sort(names.begin(), names.end());
    EXPECT_EQ(names, (std::vector<std::string>{"out.exr", "src.exr"}));
}

// A half EXR read into a half working format goes up as its own bits: half the bytes of float,
// and the very values of the float path (a half is exact in float and back), which the fp64
// reference gives. So for RGBA, RGB (alpha 1), a layer's channels, the data window placed in the
// display window (overscan cut, the rest transparent); a file with a float channel among those
// read takes the float path, and a float working format always does.
GPU_TEST(ImageIOGpu, HalfExrIntoHalfTexturesUploadsItsOwnBits) {
    TempDir dir;
    const int w = 61, h = 37;
    auto value = [](std::size_t i) {  // half-exact, signed, over 1, denormal now and then
        const int k = int((i * 2654435761u) % 4096);
        return k % 97 == 0 ? float(half(3.0e-6f)) : float(half(float(k - 1024) / 512.0f));
    };
    auto writeExr = [&](const std::string& file, std::vector<std::string> names, std::vector<OIIO::TypeDesc> types,
                        int x = 0, int y = 0, int fullW = 0, int fullH = 0) {
        auto out = OIIO::ImageOutput::create(file);
        ASSERT_TRUE(out);
        OIIO::ImageSpec spec(w, h, int(names.size()), OIIO::TypeDesc::HALF);
        spec.channelnames = names;
        spec.channelformats = types;
        spec.alpha_channel = -1;
        if (fullW)
            spec.x = x, spec.y = y, spec.full_x = 0, spec.full_y = 0, spec.full_width = fullW, spec.full_height = fullH;
        std::vector<float> px(std::size_t(w) * h * names.size());
        for (std::size_t i = 0; i < px.size(); ++i) px[i] = value(i);
        ASSERT_TRUE(out->open(file, spec)) << out->geterror();
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data())) << out->geterror();
        ASSERT_TRUE(out->close());
    };
    const OIIO::TypeDesc H = OIIO::TypeDesc::HALF, F = OIIO::TypeDesc::FLOAT;
    writeExr(dir.file("rgba.exr"), {"R", "G", "B", "A"}, {H, H, H, H});
    writeExr(dir.file("rgb.exr"), {"R", "G", "B"}, {H, H, H});
    writeExr(dir.file("layer.exr"), {"R", "G", "B", "A", "spec.B", "spec.G", "spec.R"}, {H, H, H, H, H, H, H});
    writeExr(dir.file("window.exr"), {"R", "G", "B", "A"}, {H, H, H, H}, -3, 5, 50, 45);
    writeExr(dir.file("mixed.exr"), {"R", "G", "B", "A"}, {H, H, H, F});
    struct Case {
        const char* file;
        std::vector<std::pair<std::string, ParamValue>> params;
        bool halfPath;
    };
    const std::vector<Case> cases = {{"rgba.exr", {}, true},
                                     {"rgb.exr", {}, true},
                                     {"layer.exr", {{"layer", std::string("spec")}}, true},
                                     {"window.exr", {}, true},
                                     {"window.exr", {{"window", std::string("data")}}, true},
                                     {"mixed.exr", {}, false}};
    for (const Case& c : cases)
        for (gpu::Format format : {gpu::Format::RGBA16F, gpu::Format::RGBA32F}) {
            SCOPED_TRACE(std::string(c.file) + " " + gpu::formatName(format) +
                         (c.params.empty() ? "" : " with params"));
            Graph g = readGraph(dir.file(c.file), c.params);
            g.settings().format = format;
            g.addOutput({"r", ""});
            auto ref = cpuRead(g);
            ASSERT_TRUE(ref.ok()) << ref.geterror();
            Evaluator ev(backend());
            const std::uint64_t before = backend().stats().uploadBytes;
            Status st = ev.evaluate(g);
            ASSERT_TRUE(st.ok()) << st.geterror();
            const std::uint64_t pixels = std::uint64_t(ref->width) * std::uint64_t(ref->height);
            const bool half = c.halfPath && format == gpu::Format::RGBA16F;
            EXPECT_EQ(backend().stats().uploadBytes - before, pixels * (half ? 8 : 16));
            auto got = ev.read({"r", ""});
            ASSERT_TRUE(got.ok()) << got.geterror();
            ASSERT_EQ(got->size(), ref->size());
            for (std::size_t i = 0; i < ref->pixels.size(); ++i)
                ASSERT_EQ(double(got->pixels[i]), ref->pixels[i]) << "value " << i;
        }
}

// 8-bit files (PNG, JPEG, 8-bit TIFF) go to the GPU as their bytes, a quarter of float's, and are
// decoded there through a table: exactly the floats of the CPU decode, for every colour byte under
// every alpha byte, straight or associated, sRGB or linear, grey or RGB, with and without alpha.
GPU_TEST(ImageIOGpu, EightBitFilesDecodeOnTheGpuToTheCpuValuesExactly) {
    TempDir dir;
    const int w = 256, h = 256;
    auto byteImage = [&](int channels) {  // R: x, G: y, B: x + y, A: y — every (colour, alpha) pair
        std::vector<float> px;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                for (int c = 0; c < channels; ++c) {
                    const int b = channels < 3 ? (c == 0 ? x : y)
                                  : c == 0     ? x
                                  : c == 1     ? y
                                  : c == 2     ? (x + y) & 255
                                               : y;
                    px.push_back(float(b) / 255.0f);
                }
        return px;
    };
    const OIIO::TypeDesc U8 = OIIO::TypeDesc::UINT8;
    writeWithOiio(dir.file("rgba.png"), w, h, {"R", "G", "B", "A"}, U8, byteImage(4));
    writeWithOiio(dir.file("rgb.png"), w, h, {"R", "G", "B"}, U8, byteImage(3));
    writeWithOiio(dir.file("y.png"), w, h, {"Y"}, U8, byteImage(1));
    writeWithOiio(dir.file("ya.png"), w, h, {"Y", "A"}, U8, byteImage(2));
    writeWithOiio(dir.file("straight.tif"), w, h, {"R", "G", "B", "A"}, U8, byteImage(4));
    writeWithOiio(dir.file("associated.tif"), w, h, {"R", "G", "B", "A"}, U8, byteImage(4), /*unassociated=*/false);
    writeWithOiio(dir.file("rgb.jpg"), w, h, {"R", "G", "B"}, U8, byteImage(3));
    struct Case {
        const char* file;
        std::vector<std::pair<std::string, ParamValue>> params;
    };
    const std::vector<Case> cases = {{"rgba.png", {}},
                                     {"rgba.png", {{"transfer", std::string("linear")}}},
                                     {"rgb.png", {}},
                                     {"y.png", {}},
                                     {"ya.png", {}},
                                     {"straight.tif", {}},
                                     {"straight.tif", {{"transfer", std::string("linear")}}},
                                     {"associated.tif", {}},
                                     {"associated.tif", {{"transfer", std::string("linear")}}},
                                     {"rgb.jpg", {}},
                                     {"rgba.png", {{"channels", std::string("A,B,G,R")}}}};
    for (const Case& c : cases)
        for (gpu::Format format : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            SCOPED_TRACE(std::string(c.file) + " " + gpu::formatName(format) +
                         (c.params.empty() ? "" : " with params"));
            Graph g = readGraph(dir.file(c.file), c.params);
            g.settings().format = format;
            g.addOutput({"r", ""});
            auto ref = cpuRead(g);
            ASSERT_TRUE(ref.ok()) << ref.geterror();
            Evaluator ev(backend());
            const std::uint64_t before = backend().stats().uploadBytes;
            Status st = ev.evaluate(g);
            ASSERT_TRUE(st.ok()) << st.geterror();
            EXPECT_EQ(backend().stats().uploadBytes - before, std::uint64_t(w) * h * 4) << "the file's bytes";
            auto got = ev.read({"r", ""});
            ASSERT_TRUE(got.ok()) << got.geterror();
            ASSERT_EQ(got->size(), ref->size());
            std::size_t differ = 0, first = 0;
            for (std::size_t i = 0; i < ref->pixels.size(); ++i) {
                float want = float(ref->pixels[i]);
                if (format == gpu::Format::RGBA16F) want = float(half(want));
                if (got->pixels[i] != want && differ++ == 0) first = i;
            }
            EXPECT_EQ(differ, 0u) << "first at value " << first << ": " << got->pixels[first] << " vs "
                                  << ref->pixels[first];
        }
}

// Where every reader of an 8-bit file's value is a generated pixel pass, the value stays 8-bit on
// the GPU and the readers decode as they sample (EvaluatorOptions::keepBytes): no decode pass and
// no float copy, and exactly the values of the decoded path, fused or alone, float or half, with a
// smaller input placed at the top-left, and with a pass planned to write in place of the bytes.
// Readers that need floats (a blur, a requested output, a cache hit read by a blur) get them decoded.
GPU_TEST(ImageIOGpu, EightBitValuesStayBytesForPixelPassesWithTheDecodedValues) {
    TempDir dir;
    auto bytesImage = [](int w, int h, int seed) {
        std::vector<float> px;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                for (int c = 0; c < 4; ++c) px.push_back(float((x * 7 + y * 13 + c * 61 + seed * 101) % 256) / 255.0f);
        return px;
    };
    writeWithOiio(dir.file("a.png"), 48, 40, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT8, bytesImage(48, 40, 1));
    writeWithOiio(dir.file("b.tif"), 64, 56, {"R", "G", "B", "A"}, OIIO::TypeDesc::UINT8, bytesImage(64, 56, 2));
    // a over b (a smaller: placed), then gamma; `blurred` adds a reader that needs floats.
    auto graph = [&](bool blurred, gpu::Format format) {
        Graph g(builtinNodes());
        g.settings().format = format;
        EXPECT_TRUE(g.addNode("read", "a").ok());
        EXPECT_TRUE(g.setParam("a", "path", dir.file("a.png")).ok());
        EXPECT_TRUE(g.addNode("read", "b").ok());
        EXPECT_TRUE(g.setParam("b", "path", dir.file("b.tif")).ok());
        EXPECT_TRUE(g.addNode("over", "o").ok());
        EXPECT_TRUE(g.connect({"a", ""}, "o", "fg").ok());
        EXPECT_TRUE(g.connect({"b", ""}, "o", "bg").ok());
        EXPECT_TRUE(g.addNode("gamma", "gm").ok());
        EXPECT_TRUE(g.setParam("gm", "gamma", std::vector<double>{1.7, 1.3, 2.1}).ok());
        EXPECT_TRUE(g.connect({"o", ""}, "gm", "in").ok());
        g.addOutput({"gm", ""});
        if (blurred) {
            EXPECT_TRUE(g.addNode("blur", "bl").ok());
            EXPECT_TRUE(g.setParam("bl", "sigma", 2.0).ok());
            EXPECT_TRUE(g.connect({"b", ""}, "bl", "in").ok());
            g.addOutput({"bl", ""});
        }
        return g;
    };
    struct Run {
        ImageF gm, bl;
        std::uint64_t passes = 0;
        int peakTextures = 0;
    };
    auto run = [&](const Graph& g, bool keepBytes, bool fuse, bool inPlace) {
        EvaluatorOptions eo;
        eo.keepBytes = keepBytes;
        eo.fuse = fuse;
        eo.inPlace = inPlace;
        Evaluator ev(backend(), eo);
        Run r;
        const auto before = backend().stats().passes;
        Status st = ev.evaluate(g);
        EXPECT_TRUE(st.ok()) << st.geterror();
        if (!st.ok()) return r;
        r.passes = backend().stats().passes - before;
        r.peakTextures = ev.lastStats().peakLiveTextures;
        r.gm = *ev.read({"gm", ""});
        if (g.findNode("bl")) r.bl = *ev.read({"bl", ""});
        return r;
    };
    for (gpu::Format format : {gpu::Format::RGBA32F, gpu::Format::RGBA16F})
        for (bool blurred : {false, true})
            for (int mode = 0; mode < 3; ++mode) {  // fused in place, fused, alone
                const bool fuse = mode < 2, inPlace = mode == 0;
                SCOPED_TRACE(std::string(gpu::formatName(format)) + (blurred ? " blurred" : "") +
                             (fuse ? " fused" : " alone") + (inPlace ? " in place" : ""));
                const Graph g = graph(blurred, format);
                const Run decoded = run(g, false, fuse, inPlace), kept = run(g, true, fuse, inPlace);
                ASSERT_EQ(kept.gm.size(), decoded.gm.size());
                EXPECT_EQ(kept.gm.pixels, decoded.gm.pixels) << "the same values, exactly";
                EXPECT_EQ(kept.bl.pixels, decoded.bl.pixels);
                // a's decode pass always goes; b's too unless the blur reads it (decoded once).
                EXPECT_EQ(kept.passes, decoded.passes - (blurred ? 1 : 2));
            }

    // The plan says which values stay 8-bit, and counts them at 4 bytes a pixel: a (read by the
    // over alone) is kept, b (a blur reads it too) is not; nothing is kept without keepBytes.
    for (bool keepBytes : {false, true}) {
        PlanOptions po;
        po.fuse = true;
        po.keepBytes = keepBytes;
        const Graph g = graph(true, gpu::Format::RGBA32F);
        auto plan = Plan::build(g, po);
        ASSERT_TRUE(plan.ok()) << plan.geterror();
        const auto kept = [&](const char* id) { return plan->value(ValueKey{g.indexOf(id), 0})->keptAsBytes; };
        EXPECT_EQ(kept("a"), keepBytes);
        EXPECT_FALSE(kept("b"));
    }

    // A cached 8-bit value read next by a reader that needs floats is decoded for it.
    EvaluatorOptions eo;
    eo.cacheBytes = std::size_t(64) << 20;
    Evaluator ev(backend(), eo);
    ASSERT_TRUE(ev.evaluate(graph(false, gpu::Format::RGBA32F)).ok());
    const Graph both = graph(true, gpu::Format::RGBA32F);
    Status st = ev.evaluate(both);
    ASSERT_TRUE(st.ok()) << st.geterror();
    EXPECT_GE(ev.lastStats().cacheHits, 1u);
    const Run reference = run(both, false, true, true);
    EXPECT_EQ(ev.read({"bl", ""})->pixels, reference.bl.pixels);
}

}  // namespace
}  // namespace gouache
