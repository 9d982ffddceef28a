// The PNG codec (core/PngFile.cpp) against OpenImageIO, the reader and writer it replaces: files
// of every PNG layout (grey, grey + alpha, RGB, RGBA, palettes with and without tRNS, 1/2/4/8/16
// bits, interlaced) read the same through both, headers and every value bit for bit in float,
// double and bytes, and a tile's rows as the whole read's; files the codec writes hold the values OpenImageIO reads
// back; damaged files give one line of our own.
#include <gtest/gtest.h>

#include <png.h>

#include <OpenImageIO/imageio.h>

#include <csetjmp>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "core/ImageFile.h"
#include "core/RowBand.h"
#include "core/RowWindow.h"
#include "tests/CodecCompare.h"
#include "tests/LibpngFile.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

using imagefile::PixelType;
using test::Layout;
using test::writeLibpng;

TEST(PngCodec, EveryLayoutReadsAsOpenImageIOReadsIt) {
    const std::string dir = test::makeTempDir("png-codec");
    const std::vector<Layout> layouts = {
        {"grey1", PNG_COLOR_TYPE_GRAY, 1},
        {"grey2", PNG_COLOR_TYPE_GRAY, 2},
        {"grey4", PNG_COLOR_TYPE_GRAY, 4},
        {"grey8", PNG_COLOR_TYPE_GRAY, 8},
        {"grey16", PNG_COLOR_TYPE_GRAY, 16},
        {"greyalpha8", PNG_COLOR_TYPE_GRAY_ALPHA, 8},
        {"greyalpha16", PNG_COLOR_TYPE_GRAY_ALPHA, 16},
        {"rgb8", PNG_COLOR_TYPE_RGB, 8},
        {"rgb16", PNG_COLOR_TYPE_RGB, 16},
        {"rgba8", PNG_COLOR_TYPE_RGB_ALPHA, 8},
        {"rgba16", PNG_COLOR_TYPE_RGB_ALPHA, 16},
        {"palette8", PNG_COLOR_TYPE_PALETTE, 8},
        {"palette4", PNG_COLOR_TYPE_PALETTE, 4},
        {"palette8trns", PNG_COLOR_TYPE_PALETTE, 8, false, true},
        {"rgb8trns", PNG_COLOR_TYPE_RGB, 8, false, true},
        {"grey8trns", PNG_COLOR_TYPE_GRAY, 8, false, true},
        {"rgba8interlaced", PNG_COLOR_TYPE_RGB_ALPHA, 8, true},
        {"grey16interlaced", PNG_COLOR_TYPE_GRAY, 16, true},
    };
    std::string err;
    auto* module = imagefile::oiioCodec(err);
    ASSERT_TRUE(module) << err;
    for (const Layout& l : layouts) {
        SCOPED_TRACE(l.name);
        const std::string file = dir + "/" + l.name + ".png";
        ASSERT_TRUE(writeLibpng(file, l, 37, 23, unsigned(l.colour * 100 + l.depth)));
        auto native = imagefile::pngCodec().open(file, err);
        ASSERT_TRUE(native) << err;
        auto oiio = module->open(file, err);
        ASSERT_TRUE(oiio) << err;
        EXPECT_EQ(native->parts().at(0).attribute("Software"), "a test");
        test::expectReadsAlike(*native, *oiio);
        test::expectRowsAsTheWhole(imagefile::pngCodec(), file, l.interlaced);
    }
}

// What the codec writes, OpenImageIO reads back: the same values (8 and 16 bits, grey, RGB and
// RGBA, from floats and from bytes), the colour space and the text attributes.
TEST(PngCodec, WrittenFilesReadBackThroughOpenImageIO) {
    const std::string dir = test::makeTempDir("png-codec-write");
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> d(-0.1f, 1.1f);
    for (int n : {1, 3, 4})
        for (PixelType type : {PixelType::UInt8, PixelType::UInt16})
            for (bool bytes : {false, true}) {
                if (bytes && type != PixelType::UInt8) continue;
                SCOPED_TRACE(std::to_string(n) + " channels, " + imagefile::pixelTypeName(type) +
                             (bytes ? " from bytes" : ""));
                imagefile::ImagePart p;
                p.width = p.fullWidth = 41;
                p.height = p.fullHeight = 19;
                p.channels = n == 1   ? std::vector<std::string>{"Y"}
                             : n == 3 ? std::vector<std::string>{"R", "G", "B"}
                                      : std::vector<std::string>{"R", "G", "B", "A"};
                p.type = type;
                p.channelTypes.assign(std::size_t(n), type);
                p.alpha = n == 4 ? 3 : -1;
                p.unassociated = true;
                p.bytePixels = bytes;
                p.attributes = {
                    {"oiio:ColorSpace", "sRGB"}, {"Software", "Gouache test"}, {"DateTime", "1970:01:01 00:00:00"}};
                const std::size_t values = std::size_t(p.width) * std::size_t(p.height) * std::size_t(n);
                std::vector<float> f(values);
                std::vector<unsigned char> b(values);
                for (std::size_t i = 0; i < values; ++i) f[i] = d(rng), b[i] = (unsigned char)(rng() & 0xff);
                const std::string file =
                    dir + "/w" + std::to_string(n) + imagefile::pixelTypeName(type) + (bytes ? "b" : "") + ".png";
                std::string err;
                ASSERT_TRUE(imagefile::pngCodec().write(file, {p},
                                                        {bytes ? static_cast<const void*>(b.data()) : f.data()}, err))
                    << err;
                OIIO::ImageSpec config;
                config.attribute("oiio:UnassociatedAlpha", 1);
                auto in = OIIO::ImageInput::open(file, &config);
                ASSERT_TRUE(in) << OIIO::geterror();
                ASSERT_EQ(in->spec().nchannels, n);
                EXPECT_EQ(in->spec().format, type == PixelType::UInt8 ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::UINT16);
                EXPECT_EQ(in->spec().get_string_attribute("oiio:ColorSpace"), "sRGB");
                EXPECT_EQ(in->spec().get_string_attribute("Software"), "Gouache test");
                std::vector<float> back(values);
                ASSERT_TRUE(in->read_image(0, 0, 0, n, OIIO::TypeDesc::FLOAT, back.data()));
                std::size_t differ = 0;
                for (std::size_t i = 0; i < values; ++i) {
                    const double want = bytes ? b[i] / 255.0
                                        : type == PixelType::UInt8
                                            ? imagefile::storedInteger<std::uint8_t>(f[i]) / 255.0
                                            : imagefile::storedInteger<std::uint16_t>(f[i]) / 65535.0;
                    differ += std::abs(back[i] - want) > 1e-7;
                }
                EXPECT_EQ(differ, 0u);
            }
}

// A damaged PNG: one line of our own, naming the file, and nothing on stderr from libpng.
TEST(PngCodec, DamagedFilesGiveOneLineOfTheirOwn) {
    const std::string dir = test::makeTempDir("png-codec-damaged");
    const std::string good = dir + "/good.png";
    ASSERT_TRUE(writeLibpng(good, {"rgba8", PNG_COLOR_TYPE_RGB_ALPHA, 8}, 64, 64, 3));
    std::ifstream in(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    struct Damage {
        const char* name;
        std::string data;
    };
    std::string flipped = bytes;
    flipped[bytes.size() / 2] ^= 0x5a;                        // inside the image data: a CRC or zlib error
    std::string cut = bytes.substr(0, bytes.size() * 2 / 3);  // truncated
    std::string huge = bytes;
    huge[16] = 0x7f;  // IHDR width ~2^31: beyond the user limit
    for (const Damage& dmg : {Damage{"flipped", flipped}, Damage{"cut", cut}, Damage{"huge", huge}}) {
        SCOPED_TRACE(dmg.name);
        const std::string file = dir + "/" + dmg.name + ".png";
        std::ofstream(file, std::ios::binary) << dmg.data;
        std::string err;
        testing::internal::CaptureStderr();
        const bool failed = !test::opensAndReadsWhole(imagefile::pngCodec(), file, err);
        const std::string printed = testing::internal::GetCapturedStderr();
        EXPECT_TRUE(failed);
        EXPECT_EQ(printed, "") << "libpng printed on its own";
        EXPECT_NE(err.find(file), std::string::npos) << err;
        EXPECT_EQ(err.find('\n'), std::string::npos) << err;
    }
}

}  // namespace
}  // namespace gouache

namespace gouache {
namespace {

// The cost of rows read as tiles ask for them (core/RowWindow.h): a frame of 4 rows of tiles,
// 5 tiles across, each asking for its 64 rows and a halo of 8 (the next band overlaps the last by
// 16 rows), decodes each of the 256 rows once; an ask above the kept rows starts again from the top.
TEST(RowWindow, TilesDecodeEachRowOnceInOrder) {
    const std::size_t rowBytes = 3;
    imagefile::RowWindow window(rowBytes);
    int restarts = 0, decoded = 0, next = 0;
    bool inOrder = true;
    auto restart = [&] {
        ++restarts;
        next = 0;
        return true;
    };
    auto decode = [&](int from, int to, auto rowAt) {
        inOrder = inOrder && from == next;
        for (int y = from; y < to; ++y, ++decoded) std::fill_n(rowAt(y), rowBytes, static_cast<unsigned char>(y));
        next = to;
        return true;
    };
    for (int band = 0; band < 4; ++band)
        for (int tile = 0; tile < 5; ++tile) {
            const int y0 = std::max(0, band * 64 - 8), y1 = std::min(256, band * 64 + 72);
            const unsigned char* rows = window.rows(y0, y1, restart, decode);
            ASSERT_NE(rows, nullptr);
            for (int y = y0; y < y1; ++y)
                ASSERT_EQ(rows[std::size_t(y - y0) * rowBytes + 2], static_cast<unsigned char>(y)) << y;
        }
    EXPECT_TRUE(inOrder);
    EXPECT_EQ(decoded, 256) << "each row once";
    EXPECT_EQ(restarts, 0);
    // Above the kept rows (they start at 184): from the top again, rows above the ask dropped.
    const unsigned char* top = window.rows(10, 20, restart, decode);
    ASSERT_NE(top, nullptr);
    EXPECT_EQ(top[0], 10);
    EXPECT_EQ(restarts, 1);
    EXPECT_EQ(decoded, 256 + 20);
    EXPECT_TRUE(inOrder);
    // A failed decode gives null.
    EXPECT_EQ(window.rows(30, 40, restart, [](int, int, auto) { return false; }), nullptr);
}

// The rows a tile's read keeps for the next (core/RowBand.h): the 5 tiles of each of 4 rows of
// tiles ask for the same rows with their halo, read once per row of tiles; a tile asking for
// fewer of them (a culled region) is served too; another part or span of channels, or rows the
// band does not hold, reads again; a failed read keeps nothing.
TEST(RowBand, TilesOfOneRowReadItsRowsOnce) {
    imagefile::RowBand band;
    const std::size_t rowFloats = 6;  // 3 pixels of 2 channels
    int reads = 0;
    std::size_t stride = rowFloats;  // the floats of a row read asks for
    auto read = [&](int y0, int y1, float* out) {
        ++reads;
        for (int y = y0; y < y1; ++y)
            for (std::size_t i = 0; i < stride; ++i) out[std::size_t(y - y0) * stride + i] = float(y * 10 + int(i));
        return true;
    };
    for (int row = 0; row < 4; ++row)
        for (int tile = 0; tile < 5; ++tile) {
            const int y0 = std::max(0, row * 64 - 8), y1 = std::min(256, row * 64 + 72);
            const int a = tile == 2 ? y0 + 4 : y0, b = tile == 2 ? y1 - 4 : y1;  // the middle tile asks less
            const float* rows = band.rows(0, 1, 3, a, b, rowFloats, read);
            ASSERT_NE(rows, nullptr);
            for (int y = a; y < b; ++y) ASSERT_EQ(rows[std::size_t(y - a) * rowFloats + 5], float(y * 10 + 5)) << y;
        }
    EXPECT_EQ(reads, 4) << "once per row of tiles";
    ASSERT_NE(band.rows(0, 1, 3, 190, 200, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 4) << "held";
    ASSERT_NE(band.rows(0, 0, 3, 190, 200, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 5) << "another span of channels";
    ASSERT_NE(band.rows(1, 0, 3, 190, 200, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 6) << "another part";
    ASSERT_NE(band.rows(1, 0, 3, 185, 200, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 7) << "rows above the band";
    ASSERT_NE(band.rows(1, 0, 3, 190, 201, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 8) << "rows below the band";
    stride = rowFloats + 2;
    const float* wider = band.rows(1, 0, 3, 190, 201, stride, read);
    ASSERT_NE(wider, nullptr);
    EXPECT_EQ(reads, 9) << "rows of another width";
    EXPECT_EQ(wider[stride + 7], float(191 * 10 + 7));
    stride = rowFloats;
    EXPECT_EQ(band.rows(1, 0, 3, 0, 10, rowFloats, [](int, int, float*) { return false; }), nullptr);
    ASSERT_NE(band.rows(1, 0, 3, 190, 200, rowFloats, read), nullptr);
    EXPECT_EQ(reads, 10) << "a failed read keeps nothing";
}

}  // namespace
}  // namespace gouache
