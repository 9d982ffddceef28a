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

#include <OpenImageIO/imageio.h>

#include "core/HalfFloat.h"
#include "core/ImageFile.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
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
// With `ringRows` > 0 the buffer is a ring of that many rows, as the write node uses for codecs
// that stream; the producer then waits for room as the readback does.
bool writeStreamed(const std::string& path, imagefile::ImagePart part, const std::vector<float>& px, int failAt,
                   std::string& err, int ringRows = 0) {
    const int w = part.width, h = part.height;
    const std::size_t rowFloats = std::size_t(w) * 4;
    std::vector<float> buffer(rowFloats * std::size_t(ringRows > 0 ? ringRows : h), -1.0f);
    imagefile::RowsReady rows(buffer.data(), rowFloats * sizeof(float));
    if (ringRows > 0) rows.setRing(ringRows);
    part.rows = &rows;
    imagefile::ImageCodec* codec = imagefile::codecForWriting(path, err);
    if (!codec) return false;
    if (ringRows > 0 && !codec->streams(path, part)) {
        err = "does not stream";
        return false;
    }
    std::thread producer([&] {
        for (int y = 0; y < h; y += 32) {
            if (failAt >= 0 && y >= failAt) {
                rows.fail();
                return;
            }
            const int end = std::min(h, y + 32);
            if (!rows.waitForRoom(end)) return;
            for (int r = y; r < end; ++r)
                std::copy(px.begin() + std::ptrdiff_t(r) * w * 4, px.begin() + std::ptrdiff_t(r + 1) * w * 4,
                          static_cast<float*>(rows.rowForWriting(r)));
            if (y % 96 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
            rows.publish(end);
        }
    });
    const bool ok = codec->write(path, {part}, {buffer.data()}, err);
    rows.abandon();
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
        // Through a ring of 64 rows (the image has 181), where the codec streams.
        const bool streams = codec->streams(whole, part);
        EXPECT_EQ(streams, std::string(c.file) != "piz.exr" && std::string(c.file) != "module.png") << c.file;
        if (!streams) continue;
        const std::string ringed = dir + "/ring-" + c.file;
        ASSERT_TRUE(writeStreamed(ringed, part, px, -1, err, 64)) << err;
        EXPECT_TRUE(fileBytes(ringed) == a) << "the file written through a ring differs";
    }
}

// A codec that fails while the producer waits for room in the ring (a full disk) lets it go.
TEST(StreamedWrite, AFailingCodecReleasesAProducerWaitingForRoom) {
    const int w = 64, h = 400;
    const std::vector<float> px = randomRgba(w, h, 5);
    std::string err;
    EXPECT_FALSE(writeStreamed("/dev/full", partFor(w, h, PixelType::Float, "none"), px, -1, err, 64));
    EXPECT_FALSE(err.empty());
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
                                  std::string(file).rfind("piz", 0) == 0 ? "piz"
                                  : ext == "tif"                         ? "none"
                                                                         : "");
        EXPECT_FALSE(writeStreamed(dir + "/" + file, part, px, 56, err));
        EXPECT_NE(err.find("did not arrive"), std::string::npos) << err;
    }
}

GPU_TEST(StreamedWriteGpu, BandedReadbackEqualsAWholeOne) {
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
            const std::size_t rowFloats = std::size_t(w) * std::size_t(channels);
            ASSERT_TRUE(gl.downloadRows(
                              *t, channels, gpu::Backend::Sample::Float, 0,
                              [&](int y, int) { return banded.data() + std::size_t(y) * rowFloats; },
                              [&](int y) { reported.push_back(y); })
                            .ok());
            EXPECT_TRUE(banded == expected);
            ASSERT_GE(reported.size(), 2u) << "in bands";
            for (std::size_t i = 1; i < reported.size(); ++i) EXPECT_GT(reported[i], reported[i - 1]);
            EXPECT_EQ(reported.back(), h);
            // As half bits: the float values rounded to half (exact for a half texture), in half
            // the bytes.
            std::vector<std::uint16_t> halves(banded.size(), 0xFFFF), expectedHalves(banded.size());
            floatsToHalves(expected.data(), expectedHalves.data(), expected.size());
            const std::uint64_t before = gl.stats().downloadBytes;
            ASSERT_TRUE(gl.downloadRows(*t, channels, gpu::Backend::Sample::Half, 0,
                                        [&](int y, int) { return halves.data() + std::size_t(y) * rowFloats; }, {})
                            .ok());
            EXPECT_TRUE(halves == expectedHalves);
            EXPECT_EQ(gl.stats().downloadBytes - before, halves.size() * 2);
        }
        auto wholeHalf = gl.downloadHalf(*t);
        ASSERT_TRUE(wholeHalf.ok());
        std::vector<std::uint16_t> expectedHalf(whole->pixels.size());
        floatsToHalves(whole->pixels.data(), expectedHalf.data(), expectedHalf.size());
        EXPECT_TRUE(std::equal(wholeHalf->pixels.begin(), wholeHalf->pixels.end(), expectedHalf.begin()));
        std::vector<float> two(std::size_t(w) * h * 2);
        EXPECT_FALSE(
            gl.downloadRows(*t, 2, gpu::Backend::Sample::Float, 0, [&](int, int) { return two.data(); }, {}).ok())
            << "1, 3 or 4 channels only";
        // A destination that gives up stops the readback.
        EXPECT_FALSE(gl.downloadRows(*t, 4, gpu::Backend::Sample::Float, 64,
                                     [&](int y, int) { return y < 128 ? two.data() : nullptr; }, {})
                         .ok());
        gl.releaseTexture(*t);
    }
}

// The write node stages a one-frame readback through a ring of four bands where the codec
// streams (raw or zip TIFF, zip EXR), else the whole image in the channels it stores.
TEST(StreamedWrite, WriteStagingIsARingWhereTheCodecStreams) {
    Graph g(builtinNodes());
    ASSERT_TRUE(g.addNode("write", "w").ok());
    auto bytesFor = [&](const std::string& path, const std::string& channels, const std::string& datatype = "auto") {
        EXPECT_TRUE(g.setParam("w", "path", path).ok());
        EXPECT_TRUE(g.setParam("w", "channels", channels).ok());
        EXPECT_TRUE(g.setParam("w", "datatype", datatype).ok());
        const Node& n = g.nodes()[std::size_t(g.indexOf("w"))];
        return writeStagingBytes(n.paramSet(1), g.settings(), test::makeTempDir("staging"), {2048, 2048});
    };
    const std::size_t MiB = 1 << 20;
    EXPECT_EQ(bytesFor("a.tif", "rgba", "float"), 8 * MiB);  // bands of 64 rows of 32 KiB
    EXPECT_EQ(bytesFor("a.exr", "rgba"), 8 * MiB);           // half, zip
    EXPECT_EQ(bytesFor("a.tif", "y", "float"), 8 * MiB);     // bands of 256 rows of 8 KiB
    EXPECT_EQ(bytesFor("a.tif", "rgba"), 64 * MiB);          // uint16 sRGB, straight: a converted copy
    EXPECT_EQ(bytesFor("a.exr", "rgba", "float"), 8 * MiB);
    EXPECT_EQ(bytesFor("a.png", "rgba"), 64 * MiB);  // the module takes the whole image
    EXPECT_EQ(bytesFor("a.jpg", "rgba"), 48 * MiB);  // no alpha in JPEG: RGB, whole
    // A half working format is read back as half bits for a half EXR: bands of 128 rows of
    // 16 KiB, the same ring in bytes.
    g.settings().format = gpu::Format::RGBA16F;
    EXPECT_EQ(bytesFor("a.exr", "rgba"), 8 * MiB);
    EXPECT_EQ(bytesFor("a.exr", "rgba", "float"), 8 * MiB);  // a float file: float rows
    EXPECT_EQ(bytesFor("a.tif", "rgba", "float"), 8 * MiB);
}

// End to end through the ring (a 1024² image, bands of 128 rows, a ring of 512): the files hold
// the values of the RGBA readback.
GPU_TEST(StreamedWriteGpu, WritesThroughTheRingHoldTheImage) {
    const std::string dir = test::makeTempDir("ring-write");
    Graph g(builtinNodes());
    g.settings().size = {1024, 1024};
    ASSERT_TRUE(g.addNode("noise", "n").ok());
    ASSERT_TRUE(g.setParam("n", "range", std::string("unit")).ok());
    ASSERT_TRUE(g.setParam("n", "octaves", std::int64_t(3)).ok());
    struct Out {
        const char* file;
        const char* channels;
    };
    const Out outs[] = {{"raw.tif", "rgba"}, {"zip.exr", "rgba"}, {"y.tif", "y"}};
    for (const Out& o : outs) {
        const std::string id = "w" + std::to_string(&o - outs);
        ASSERT_TRUE(g.addNode("write", id).ok());
        ASSERT_TRUE(g.setParam(id, "path", dir + "/" + o.file).ok());
        ASSERT_TRUE(g.setParam(id, "channels", std::string(o.channels)).ok());
        ASSERT_TRUE(g.setParam(id, "datatype", std::string("float")).ok());
        if (std::string(o.file) == "raw.tif") ASSERT_TRUE(g.setParam(id, "compression", std::string("none")).ok());
        ASSERT_TRUE(g.connect({"n"}, id, "in").ok());
        g.addOutput({id});
        const Node& n = g.nodes()[std::size_t(g.indexOf(id))];
        EXPECT_LT(writeStagingBytes(n.paramSet(1), g.settings(), g.baseDir(), {1024, 1024}), std::size_t(16) << 20)
            << o.file << " goes through a ring";
    }
    g.addOutput({"n"});
    Evaluator ev(test::testBackend());
    ASSERT_TRUE(ev.evaluate(g).ok());
    auto img = ev.read({"n"});
    ASSERT_TRUE(img.ok());
    for (const Out& o : outs) {
        SCOPED_TRACE(o.file);
        auto in = OIIO::ImageInput::open(dir + "/" + o.file);
        ASSERT_TRUE(in) << OIIO::geterror();
        const int nch = in->spec().nchannels;
        ASSERT_EQ(nch, std::string(o.channels) == "y" ? 1 : 4);
        std::vector<float> v(std::size_t(1024) * 1024 * std::size_t(nch));
        ASSERT_TRUE(in->read_image(0, 0, 0, nch, OIIO::TypeDesc::FLOAT, v.data()));
        std::size_t differ = 0;
        for (std::size_t p = 0; p < std::size_t(1024) * 1024; ++p)
            for (int c = 0; c < nch; ++c)
                differ += v[p * std::size_t(nch) + std::size_t(c)] != img->pixels[p * 4 + std::size_t(c)];
        EXPECT_EQ(differ, 0u);
    }
}

// A half working format writes half EXRs from half bits read back as they are (the streamed zip
// path and OpenEXR's own writer): half the readback bytes, and the values of the texture exactly.
GPU_TEST(StreamedWriteGpu, HalfTexturesGoToHalfFilesAsTheyAre) {
    const std::string dir = test::makeTempDir("half-write");
    Graph g(builtinNodes());
    const int w = 640, h = 520;
    g.settings().size = {w, h};
    g.settings().format = gpu::Format::RGBA16F;
    ASSERT_TRUE(g.addNode("noise", "n").ok());
    ASSERT_TRUE(g.setParam("n", "range", std::string("raw")).ok());
    ASSERT_TRUE(g.setParam("n", "octaves", std::int64_t(3)).ok());
    struct Out {
        const char* file;
        const char* datatype;
        const char* compression;
        std::size_t readbackBytesPerPixel;
    };
    const Out outs[] = {
        {"zip.exr", "auto", "zip", 8}, {"piz.exr", "half", "piz", 8}, {"float.exr", "float", "zip", 16}};
    for (const Out& o : outs) {
        const std::string id = "w" + std::to_string(&o - outs);
        ASSERT_TRUE(g.addNode("write", id).ok());
        ASSERT_TRUE(g.setParam(id, "path", dir + "/" + o.file).ok());
        ASSERT_TRUE(g.setParam(id, "datatype", std::string(o.datatype)).ok());
        ASSERT_TRUE(g.setParam(id, "compression", std::string(o.compression)).ok());
        ASSERT_TRUE(g.connect({"n"}, id, "in").ok());
        g.addOutput({id});
    }
    g.addOutput({"n"});
    Evaluator ev(test::testBackend());
    const std::uint64_t before = test::testBackend().stats().downloadBytes;
    ASSERT_TRUE(ev.evaluate(g).ok());
    std::uint64_t expected = 0;
    for (const Out& o : outs) expected += std::uint64_t(w) * h * o.readbackBytesPerPixel;
    EXPECT_EQ(test::testBackend().stats().downloadBytes - before, expected);
    auto img = ev.read({"n"});
    ASSERT_TRUE(img.ok());
    std::size_t negative = 0;
    for (float v : img->pixels) negative += v < 0;
    EXPECT_GT(negative, img->pixels.size() / 8) << "signed noise: the sign bit travels too";
    for (const Out& o : outs) {
        SCOPED_TRACE(o.file);
        auto in = OIIO::ImageInput::open(dir + "/" + o.file);
        ASSERT_TRUE(in) << OIIO::geterror();
        ASSERT_EQ(in->spec().nchannels, 4);
        EXPECT_EQ(in->spec().format, std::string(o.datatype) == "float" ? OIIO::TypeDesc::FLOAT : OIIO::TypeDesc::HALF);
        std::vector<float> v(std::size_t(w) * h * 4);
        ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, v.data()));
        std::size_t differ = 0;
        for (std::size_t i = 0; i < v.size(); ++i) differ += v[i] != img->pixels[i];
        EXPECT_EQ(differ, 0u);
    }
}

}  // namespace
}  // namespace gouache
