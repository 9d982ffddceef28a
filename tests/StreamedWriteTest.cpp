// Writing while the pixels still arrive (imagefile::RowsReady): a readback in bands
// (Backend::downloadRows) feeds an encoder on another thread. Every codec gives the same file as
// when every row was there from the start, a producer that fails makes the write fail, and the
// banded readback gives the pixels of a whole one (all four channels, or the first three or one).
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/ImageFile.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

using imagefile::PixelType;

std::string fileBytes(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

imagefile::ImagePart partFor(int w, int h, PixelType type, const std::string& compression) {
    imagefile::ImagePart p;
    p.width = p.fullWidth = w;
    p.height = p.fullHeight = h;
    p.type = type;
    p.channels = {"R", "G", "B", "A"};
    p.channelTypes.assign(4, type);
    p.alpha = 3;
    p.compression = compression;
    p.attributes = {{"Software", "gouache test"}};
    return p;
}

std::vector<float> randomRgba(int w, int h, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(0.0f, 1.0f);
    std::vector<float> v(std::size_t(w) * h * 4);
    for (auto& x : v) x = d(rng);
    return v;
}

// Writes `px` to `path` while a producer thread copies it into the buffer the codec reads, a few
// rows at a time with pauses (so the codec really waits), failing after `failAt` rows if ≥ 0.
bool writeStreamed(const std::string& path, imagefile::ImagePart part, const std::vector<float>& px, int failAt,
                   std::string& err) {
    std::vector<float> buffer(px.size(), -1.0f);
    imagefile::RowsReady rows;
    part.rows = &rows;
    imagefile::ImageCodec* codec = imagefile::codecForWriting(path, err);
    if (!codec) return false;
    const int w = part.width, h = part.height;
    std::thread producer([&] {
        for (int y = 0; y < h; y += 7) {
            if (failAt >= 0 && y >= failAt) {
                rows.fail();
                return;
            }
            const int end = std::min(h, y + 7);
            std::copy(px.begin() + std::ptrdiff_t(y) * w * 4, px.begin() + std::ptrdiff_t(end) * w * 4,
                      buffer.begin() + std::ptrdiff_t(y) * w * 4);
            if (y % 35 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
            rows.publish(end);
        }
    });
    const bool ok = codec->write(path, {part}, {buffer.data()}, err);
    producer.join();
    return ok;
}

TEST(StreamedWrite, EveryCodecWritesTheSameFileAsFromACompleteImage) {
    const std::string dir = test::makeTempDir("streamed-write");
    const int w = 96, h = 181;  // rows not a multiple of any strip or chunk height
    const std::vector<float> px = randomRgba(w, h, 7);
    struct Case {
        const char* file;
        PixelType type;
        const char* compression;
    };
    for (const Case& c : {Case{"raw.tif", PixelType::Float, "none"}, Case{"zip.tif", PixelType::Float, "zip"},
                          Case{"u16.tif", PixelType::UInt16, "lzw"}, Case{"zip.exr", PixelType::Half, "zip"},
                          Case{"zips.exr", PixelType::Float, "zips"}, Case{"piz.exr", PixelType::Half, "piz"},
                          Case{"module.png", PixelType::UInt8, ""}}) {
        SCOPED_TRACE(c.file);
        const imagefile::ImagePart part = partFor(w, h, c.type, c.compression);
        std::string err;
        const std::string whole = dir + "/whole-" + c.file, streamed = dir + "/streamed-" + c.file;
        imagefile::ImageCodec* codec = imagefile::codecForWriting(whole, err);
        ASSERT_TRUE(codec) << err;
        ASSERT_TRUE(codec->write(whole, {part}, {px.data()}, err)) << err;
        ASSERT_TRUE(writeStreamed(streamed, part, px, -1, err)) << err;
        const std::string a = fileBytes(whole), b = fileBytes(streamed);
        EXPECT_GT(a.size(), 100u);
        EXPECT_TRUE(a == b) << "the streamed file differs (" << b.size() << " vs " << a.size() << " bytes)";
    }
}

TEST(StreamedWrite, AProducerThatFailsFailsTheWrite) {
    const std::string dir = test::makeTempDir("streamed-write-fail");
    const int w = 64, h = 120;
    const std::vector<float> px = randomRgba(w, h, 3);
    for (const char* file : {"raw.tif", "zip.exr", "piz.exr", "module.png"}) {
        SCOPED_TRACE(file);
        std::string err;
        const std::string ext = std::string(file).substr(std::string(file).rfind('.') + 1);
        const auto part = partFor(w, h, ext == "png" ? PixelType::UInt8 : PixelType::Half,
                                  std::string(file).rfind("piz", 0) == 0 ? "piz" : ext == "tif" ? "none" : "");
        EXPECT_FALSE(writeStreamed(dir + "/" + file, part, px, 56, err));
        EXPECT_NE(err.find("did not arrive"), std::string::npos) << err;
    }
}

TEST(StreamedWriteGpu, BandedReadbackEqualsAWholeOne) {
    gpu::Backend& gl = test::testBackend();
    for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        const int w = 700, h = 1033;  // bands of 2 MiB / (700·16 B) = 187 rows: 6 bands, the last short
        ImageF img(w, h);
        const std::vector<float> values = randomRgba(w, h, 11);
        img.pixels.assign(values.begin(), values.end());
        auto t = gl.acquireTexture({w, h}, f);
        ASSERT_TRUE(t.ok());
        ASSERT_TRUE(gl.upload(*t, img).ok());
        auto whole = gl.download(*t);
        ASSERT_TRUE(whole.ok());
        for (int channels : {4, 3, 1}) {
            SCOPED_TRACE(channels);
            std::vector<float> banded(std::size_t(w) * h * std::size_t(channels), -1.0f), expected;
            for (std::size_t p = 0; p < std::size_t(w) * h; ++p)
                for (int c = 0; c < channels; ++c) expected.push_back(whole->pixels[p * 4 + std::size_t(c)]);
            std::vector<int> reported;
            ASSERT_TRUE(gl.downloadRows(*t, banded.data(), channels, [&](int y) { reported.push_back(y); }).ok());
            EXPECT_TRUE(banded == expected);
            ASSERT_GE(reported.size(), 2u) << "in bands";
            for (std::size_t i = 1; i < reported.size(); ++i) EXPECT_GT(reported[i], reported[i - 1]);
            EXPECT_EQ(reported.back(), h);
        }
        std::vector<float> two(std::size_t(w) * h * 2);
        EXPECT_FALSE(gl.downloadRows(*t, two.data(), 2, {}).ok()) << "1, 3 or 4 channels only";
        gl.releaseTexture(*t);
    }
}

}  // namespace
}  // namespace gouache
