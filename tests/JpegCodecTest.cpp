// The JPEG codec (core/JpegFile.cpp) against OpenImageIO, the reader and writer it replaces:
// files OpenImageIO writes (grey, RGB with 4:2:0 and 4:4:4 chroma, progressive) read the same
// through both, headers and every value bit for bit in float, double and bytes; what the codec
// writes decodes as OpenImageIO's own file of the same image does; damaged files give one line of
// our own, and nothing on stderr.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "core/ImageFile.h"
#include "tests/CodecCompare.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

using imagefile::PixelType;

std::vector<float> smoothNoise(int w, int h, int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(0.0f, 1.0f);
    std::vector<float> px(std::size_t(w) * h * n);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            for (int c = 0; c < n; ++c)
                px[(std::size_t(y) * w + x) * n + c] = 0.5f + 0.3f * std::sin(0.2f * x + 0.3f * y + c) + 0.2f * d(rng);
    return px;
}

void writeOiioJpeg(const std::string& file, int w, int h, int n,
                   const std::vector<std::pair<std::string, std::string>>& attrs) {
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    OIIO::ImageSpec spec(w, h, n, OIIO::TypeDesc::UINT8);
    for (const auto& [k, v] : attrs) spec.attribute(k, v);
    ASSERT_TRUE(out->open(file, spec)) << out->geterror();
    const auto px = smoothNoise(w, h, n, unsigned(n * 7 + w));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data())) << out->geterror();
    ASSERT_TRUE(out->close());
}

TEST(JpegCodec, FilesReadAsOpenImageIOReadsThem) {
    const std::string dir = test::makeTempDir("jpeg-codec");
    struct Case {
        const char* name;
        int channels;
        std::vector<std::pair<std::string, std::string>> attrs;
    };
    const std::vector<Case> cases = {
        {"grey", 1, {}},
        {"rgb", 3, {}},
        {"rgb444", 3, {{"jpeg:subsampling", "4:4:4"}}},
        {"rgb422", 3, {{"jpeg:subsampling", "4:2:2"}}},
        {"progressive", 3, {{"jpeg:progressive", "1"}}},
        {"quality50", 3, {{"compression", "jpeg:50"}}},
    };
    std::string err;
    auto* module = imagefile::oiioCodec(err);
    ASSERT_TRUE(module) << err;
    for (const Case& c : cases) {
        SCOPED_TRACE(c.name);
        const std::string file = dir + "/" + c.name + ".jpg";
        writeOiioJpeg(file, 53, 37, c.channels, c.attrs);
        auto native = imagefile::jpegCodec().open(file, err);
        ASSERT_TRUE(native) << err;
        auto oiio = module->open(file, err);
        ASSERT_TRUE(oiio) << err;
        test::expectReadsAlike(*native, *oiio);
        test::expectRowsAsTheWhole(imagefile::jpegCodec(), file);
    }
}

// The codec's file of an image decodes to what OpenImageIO's file of it decodes to, at the same
// quality (98, OpenImageIO's default, and 75), from floats and from bytes; grey and RGB.
TEST(JpegCodec, WrittenFilesDecodeAsOpenImageIOsOwn) {
    const std::string dir = test::makeTempDir("jpeg-codec-write");
    for (int n : {1, 3})
        for (const char* compression : {"", "jpeg:75"})
            for (bool bytes : {false, true}) {
                SCOPED_TRACE(std::to_string(n) + " channels " + compression + (bytes ? " from bytes" : ""));
                const int w = 61, h = 29;
                const auto px = smoothNoise(w, h, n, 11);
                std::vector<unsigned char> b(px.size());
                for (std::size_t i = 0; i < px.size(); ++i) b[i] = imagefile::storedInteger<std::uint8_t>(px[i]);
                imagefile::ImagePart p;
                p.width = p.fullWidth = w;
                p.height = p.fullHeight = h;
                p.channels = n == 1 ? std::vector<std::string>{"Y"} : std::vector<std::string>{"R", "G", "B"};
                p.type = PixelType::UInt8;
                p.channelTypes.assign(std::size_t(n), PixelType::UInt8);
                p.compression = compression;
                p.bytePixels = bytes;
                p.attributes = {{"Software", "Gouache test"}};
                const std::string ours = dir + "/ours.jpg", theirs = dir + "/theirs.jpg";
                std::string err;
                ASSERT_TRUE(imagefile::jpegCodec().write(ours, {p},
                                                         {bytes ? static_cast<const void*>(b.data()) : px.data()}, err))
                    << err;
                auto* module = imagefile::oiioCodec(err);
                ASSERT_TRUE(module) << err;
                p.bytePixels = false;
                ASSERT_TRUE(module->write(theirs, {p}, {px.data()}, err)) << err;
                auto a = imagefile::jpegCodec().open(ours, err);
                auto t = imagefile::jpegCodec().open(theirs, err);
                ASSERT_TRUE(a && t) << err;
                std::vector<unsigned char> x(px.size()), y(px.size());
                ASSERT_TRUE(a->read(0, 0, n, PixelType::UInt8, x.data()));
                ASSERT_TRUE(t->read(0, 0, n, PixelType::UInt8, y.data()));
                std::size_t differ = 0;
                for (std::size_t i = 0; i < x.size(); ++i) differ += x[i] != y[i];
                EXPECT_EQ(differ, 0u);
            }
}

TEST(JpegCodec, DamagedFilesGiveOneLineOfTheirOwn) {
    const std::string dir = test::makeTempDir("jpeg-codec-damaged");
    const std::string good = dir + "/good.jpg";
    writeOiioJpeg(good, 64, 48, 3, {});
    std::ifstream in(good, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::string noFrame = bytes;
    const auto sof = noFrame.find("\xff\xc0");
    ASSERT_NE(sof, std::string::npos);
    noFrame[sof + 1] = char(0xc3);  // a lossless frame: not supported
    std::string zeroWidth = bytes;
    zeroWidth[sof + 7] = 0, zeroWidth[sof + 8] = 0;  // SOF0's width
    for (const auto& [name, data] : std::vector<std::pair<std::string, std::string>>{
             {"header-only", bytes.substr(0, 20)}, {"lossless", noFrame}, {"zero-width", zeroWidth}}) {
        SCOPED_TRACE(name);
        const std::string file = dir + "/" + name + ".jpg";
        std::ofstream(file, std::ios::binary) << data;
        std::string err;
        testing::internal::CaptureStderr();
        const bool failed = !test::opensAndReadsWhole(imagefile::jpegCodec(), file, err);
        EXPECT_EQ(testing::internal::GetCapturedStderr(), "") << "libjpeg printed on its own";
        EXPECT_TRUE(failed);
        EXPECT_NE(err.find(file), std::string::npos) << err;
        EXPECT_EQ(err.find('\n'), std::string::npos) << err;
    }
}

}  // namespace
}  // namespace gouache
