// The EXR codec (core/ExrFile.cpp) on files OpenEXR itself writes: what OpenEXR reads, `read`
// reads — luminance/chroma and luminance-only images, a multi-view file's default view, cube
// maps, mip-mapped tiles, deep files refused — and a write to a full disk is an error. The files
// are made with OpenEXR's own interfaces, and expectations come from OpenEXR's RGBA reader, so
// nothing here checks the codec against itself.
#include <gtest/gtest.h>

#include <ImfChannelList.h>
#include <ImfDeepFrameBuffer.h>
#include <ImfDeepScanLineOutputFile.h>
#include <ImfEnvmapAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfMultiPartInputFile.h>
#include <ImfMultiView.h>
#include <ImfOutputFile.h>
#include <ImfPartType.h>
#include <ImfRgbaFile.h>
#include <ImfStandardAttributes.h>
#include <ImfStringAttribute.h>
#include <ImfTiledInputPart.h>
#include <ImfTiledRgbaFile.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "core/ImageFile.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

// The read node's fp64 path (the very image the GPU path uploads) and its planned size.
struct ReadResult {
    Size size;
    ImageD image;
    std::string error;
};

ReadResult readNode(const std::string& file) {
    Graph g(builtinNodes());
    EXPECT_TRUE(g.addNode("read", "r").ok());
    EXPECT_TRUE(g.setParam("r", "path", file).ok());
    const Node* n = g.findNode("r");
    ParamSet ps = n->paramSet();
    ReadResult r;
    SizeContext sctx{ps, {}, g.settings(), g.baseDir()};
    auto sizes = n->type->outputSizes(sctx);
    if (!sizes.ok()) {
        r.error = sizes.error().message;
        return r;
    }
    r.size = sizes->at(0);
    NodeCpuContext ctx{"r", ps, {}, *sizes, g.settings(), g.baseDir()};
    auto out = n->type->cpu(ctx);
    if (!out.ok()) {
        r.error = out.error().message;
        return r;
    }
    r.image = out->at(0);
    return r;
}

// A smooth RGBA pattern with colour that varies within 2x2 blocks (so chroma subsampling shows).
Imf::Rgba patternPixel(int x, int y, int w, int h) {
    const float a = 0.25f + 0.75f * float(x) / float(w);
    return Imf::Rgba(0.9f * float(x) / float(w) * a, 0.6f * float(y) / float(h) * a,
                     (0.2f + 0.3f * float((x + y) % 3)) * a, a);
}

// What OpenEXR's RGBA interface makes of a file.
std::vector<Imf::Rgba> readWithRgbaInterface(const std::string& file, int& w, int& h) {
    Imf::RgbaInputFile in(file.c_str());
    const Imath::Box2i dw = in.dataWindow();
    w = dw.max.x - dw.min.x + 1;
    h = dw.max.y - dw.min.y + 1;
    std::vector<Imf::Rgba> px(std::size_t(w) * h);
    in.setFrameBuffer(px.data() - dw.min.x - std::ptrdiff_t(dw.min.y) * w, 1, std::size_t(w));
    in.readPixels(dw.min.y, dw.max.y);
    return px;
}

// The pattern, w × h, written through OpenEXR's RGBA interface with `channels` (WRITE_YCA, ...).
std::vector<Imf::Rgba> writePattern(const std::string& file, int w, int h, Imf::RgbaChannels channels) {
    std::vector<Imf::Rgba> src(std::size_t(w) * h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) src[std::size_t(y) * w + x] = patternPixel(x, y, w, h);
    Imf::RgbaOutputFile out(file.c_str(), w, h, channels);
    out.setFrameBuffer(src.data(), 1, std::size_t(w));
    out.writePixels(h);
    return src;
}

TEST(ExrCodec, LuminanceChromaReadsAsOpenExrsRgbaInterfaceConvertsIt) {
    const std::string dir = test::makeTempDir("exr-yc");
    const std::string file = dir + "/yca.exr";
    const int w = 64, h = 48;
    const std::vector<Imf::Rgba> src = writePattern(file, w, h, Imf::WRITE_YCA);
    int rw = 0, rh = 0;
    const std::vector<Imf::Rgba> want = readWithRgbaInterface(file, rw, rh);
    ReadResult r = readNode(file);
    ASSERT_TRUE(r.error.empty()) << r.error;
    ASSERT_EQ(r.size, (Size{w, h}));
    double maxFromSource = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const Imf::Rgba& e = want[std::size_t(y) * w + x];
            const double* p = r.image.at(x, y);
            const float ev[4] = {float(e.r), float(e.g), float(e.b), float(e.a)};
            for (int c = 0; c < 4; ++c) ASSERT_EQ(p[c], double(ev[c])) << x << "," << y << " channel " << c;
            maxFromSource = std::max(maxFromSource, std::abs(p[0] - double(float(src[std::size_t(y) * w + x].r))));
        }
    // Subsampled chroma is lossy, but it is the picture: red within a few per cent of the source.
    EXPECT_LT(maxFromSource, 0.2);
    EXPECT_GT(maxFromSource, 0.0);  // and really reconstructed (a copy of R would be exact)
}

TEST(ExrCodec, LuminanceOnlyReadsAsGrey) {
    const std::string dir = test::makeTempDir("exr-y");
    const std::string file = dir + "/y.exr";
    const int w = 16, h = 8;
    writePattern(file, w, h, Imf::WRITE_Y);
    int rw = 0, rh = 0;
    const std::vector<Imf::Rgba> want = readWithRgbaInterface(file, rw, rh);
    ReadResult r = readNode(file);
    ASSERT_TRUE(r.error.empty()) << r.error;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double* p = r.image.at(x, y);
            const Imf::Rgba& e = want[std::size_t(y) * w + x];
            EXPECT_EQ(p[0], double(float(e.r)));
            EXPECT_EQ(p[1], p[0]);
            EXPECT_EQ(p[2], p[0]);
            EXPECT_EQ(p[3], 1.0);
        }
}

// A stereo file keeps its default view's channels unprefixed (Y) and the other view's prefixed
// (right.Y); `read` with no channels asked gives the default view.
TEST(ExrCodec, MultiViewLuminanceGivesTheDefaultView) {
    const std::string dir = test::makeTempDir("exr-views");
    const std::string file = dir + "/stereo.exr";
    const int w = 4, h = 2;
    Imf::Header header(w, h);
    header.channels().insert("Y", Imf::Channel(Imf::FLOAT));
    header.channels().insert("right.Y", Imf::Channel(Imf::FLOAT));
    Imf::addMultiView(header, Imf::StringVector{"left", "right"});
    std::vector<float> left(std::size_t(w) * h, 0.25f), right(std::size_t(w) * h, 0.75f);
    {
        Imf::OutputFile out(file.c_str(), header);
        Imf::FrameBuffer fb;
        fb.insert("Y", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(left.data()), sizeof(float), sizeof(float) * w));
        fb.insert("right.Y",
                  Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(right.data()), sizeof(float), sizeof(float) * w));
        out.setFrameBuffer(fb);
        out.writePixels(h);
    }
    ReadResult r = readNode(file);
    ASSERT_TRUE(r.error.empty()) << r.error;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double* p = r.image.at(x, y);
            EXPECT_EQ(p[0], 0.25);
            EXPECT_EQ(p[1], 0.25);
            EXPECT_EQ(p[2], 0.25);
            EXPECT_EQ(p[3], 1.0);
        }
}

// A cube map is one image of six faces stacked (+X, -X, +Y, -Y, +Z, -Z), each face w × w.
TEST(ExrCodec, CubeMapReadsAsItsSixFaceFrame) {
    const std::string dir = test::makeTempDir("exr-cube");
    const std::string file = dir + "/cube.exr";
    const int face = 8;
    Imf::Header header(face, face * 6);
    Imf::addEnvmap(header, Imf::ENVMAP_CUBE);
    std::vector<Imf::Rgba> px(std::size_t(face) * face * 6);
    for (int f = 0; f < 6; ++f)
        for (int i = 0; i < face * face; ++i)
            px[std::size_t(f) * face * face + i] = Imf::Rgba(float(f) / 8.0f, 0, 0, 1);
    {
        Imf::RgbaOutputFile out(file.c_str(), header, Imf::WRITE_RGBA);
        out.setFrameBuffer(px.data(), 1, std::size_t(face));
        out.writePixels(face * 6);
    }
    ReadResult r = readNode(file);
    ASSERT_TRUE(r.error.empty()) << r.error;
    ASSERT_EQ(r.size, (Size{face, face * 6}));
    for (int f = 0; f < 6; ++f) EXPECT_EQ(r.image.at(3, f * face + 4)[0], double(f) / 8.0) << "face " << f;
}

TEST(ExrCodec, MipMappedTilesReadLevelZero) {
    const std::string dir = test::makeTempDir("exr-mip");
    const std::string file = dir + "/mip.exr";
    const int w = 32, h = 16;
    {
        Imf::TiledRgbaOutputFile out(file.c_str(), w, h, 8, 8, Imf::MIPMAP_LEVELS, Imf::ROUND_DOWN, Imf::WRITE_RGBA);
        for (int level = 0; level < out.numLevels(); ++level) {
            const int lw = out.levelWidth(level), lh = out.levelHeight(level);
            std::vector<Imf::Rgba> px(std::size_t(lw) * lh);
            for (int y = 0; y < lh; ++y)
                for (int x = 0; x < lw; ++x)
                    px[std::size_t(y) * lw + x] = Imf::Rgba(float(level) + float(x) / 64.0f, float(y) / 64.0f, 0, 1);
            out.setFrameBuffer(px.data(), 1, std::size_t(lw));
            out.writeTiles(0, out.numXTiles(level) - 1, 0, out.numYTiles(level) - 1, level);
        }
    }
    ReadResult r = readNode(file);
    ASSERT_TRUE(r.error.empty()) << r.error;
    ASSERT_EQ(r.size, (Size{w, h}));
    for (int y = 0; y < h; y += 5)
        for (int x = 0; x < w; x += 7) {
            EXPECT_EQ(r.image.at(x, y)[0], double(float(Imath::half(float(x) / 64.0f))));
            EXPECT_EQ(r.image.at(x, y)[1], double(float(Imath::half(float(y) / 64.0f))));
        }
}

TEST(ExrCodec, DeepFilesAreRefusedSayingSo) {
    const std::string dir = test::makeTempDir("exr-deep");
    const std::string file = dir + "/deep.exr";
    const int w = 2, h = 2;
    Imf::Header header(w, h);
    header.setType(Imf::DEEPSCANLINE);
    header.compression() = Imf::ZIPS_COMPRESSION;
    header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
    {
        Imf::DeepScanLineOutputFile out(file.c_str(), header);
        std::vector<unsigned int> counts(std::size_t(w) * h, 1);
        std::vector<float> z(std::size_t(w) * h, 1.5f);
        std::vector<float*> zp(std::size_t(w) * h);
        for (std::size_t i = 0; i < zp.size(); ++i) zp[i] = &z[i];
        Imf::DeepFrameBuffer fb;
        fb.insertSampleCountSlice(Imf::Slice(Imf::UINT, reinterpret_cast<char*>(counts.data()), sizeof(unsigned int),
                                             sizeof(unsigned int) * w));
        fb.insert("Z", Imf::DeepSlice(Imf::FLOAT, reinterpret_cast<char*>(zp.data()), sizeof(float*),
                                      sizeof(float*) * w, sizeof(float)));
        out.setFrameBuffer(fb);
        out.writePixels(h);
    }
    ReadResult r = readNode(file);
    ASSERT_FALSE(r.error.empty());
    EXPECT_NE(r.error.find("deep"), std::string::npos) << r.error;
    EXPECT_NE(r.error.find(file), std::string::npos) << r.error;
}

// OpenEXR allocates what a header declares before reading it, so the codec checks the header's
// claims against the file first: an attribute longer than the file, a data window past the side
// limit, offset tables the file cannot hold are refused with what the header claims (and no
// gigabytes allocated). Files OpenEXR writes still open: scanline, tiled, multi-part.
TEST(ExrCodec, HeaderClaimsAreCheckedAgainstTheFileBeforeOpenExrAllocatesThem) {
    const std::string dir = test::makeTempDir("exr-claims");
    auto bytesOf = [](const std::string& f) {
        std::ifstream in(f, std::ios::binary);
        return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    };
    auto put = [](const std::string& f, const std::string& bytes) {
        std::ofstream(f, std::ios::binary | std::ios::trunc) << bytes;
    };
    auto openError = [](const std::string& f) {
        std::string error;
        auto in = imagefile::exrCodec().open(f, error);
        return in ? std::string() : error;
    };
    auto setInt = [](std::string& bytes, std::size_t at, std::int32_t v) {
        for (int k = 0; k < 4; ++k) bytes[at + std::size_t(k)] = char((std::uint32_t(v) >> (8 * k)) & 0xff);
    };
    // Where an offset table of `entries` entries starts: its first entry, the first chunk's
    // offset, points just past the table. 0: not found.
    auto tableStart = [](const std::string& bytes, std::size_t entries) {
        for (std::size_t at = 8; at + 8 <= bytes.size(); ++at) {
            std::uint64_t v = 0;
            std::memcpy(&v, bytes.data() + at, 8);
            if (v == at + entries * 8) return at;
        }
        return std::size_t(0);
    };

    // A valid scanline file with a comment, 8 x 300, no compression (300 chunks).
    const std::string good = dir + "/good.exr";
    {
        Imf::Header header(8, 300);
        header.compression() = Imf::NO_COMPRESSION;
        header.insert("comments", Imf::StringAttribute("hello"));
        Imf::RgbaOutputFile out(good.c_str(), header, Imf::WRITE_RGBA);
        std::vector<Imf::Rgba> px(8 * 300, Imf::Rgba(0.5f, 0.25f, 0.125f, 1.0f));
        out.setFrameBuffer(px.data(), 1, 8);
        out.writePixels(300);
    }
    EXPECT_EQ(openError(good), "");
    const std::string original = bytesOf(good);

    // The comment's size says 2 GB.
    {
        std::string bytes = original;
        const std::size_t at = bytes.find(std::string("comments\0string\0", 16));
        ASSERT_NE(at, std::string::npos);
        setInt(bytes, at + 16, 0x7fffff00);
        const std::string f = dir + "/long-attribute.exr";
        put(f, bytes);
        const std::string e = openError(f);
        EXPECT_NE(e.find("\"comments\" claims 2147483392 bytes, more than the file holds"), std::string::npos) << e;
        EXPECT_EQ(e.rfind(f, 0), 0u) << e;
    }
    // The data window says 8 x 100000 (past the side limit), then 8 x 60000: 60000 chunks, whose
    // offsets alone need more bytes than the file has.
    {
        std::string bytes = original;
        const std::size_t at = bytes.find(std::string("dataWindow\0box2i\0", 17));
        ASSERT_NE(at, std::string::npos);
        const std::size_t maxY = at + 17 + 4 + 12;  // size, then xMin yMin xMax yMax
        setInt(bytes, maxY, 99999);
        const std::string tall = dir + "/tall.exr";
        put(tall, bytes);
        std::string e = openError(tall);
        EXPECT_NE(e.find("its header claims 8x100000 stored pixels; at most 65536 on a side"), std::string::npos) << e;
        setInt(bytes, maxY, 59999);
        const std::string chunks = dir + "/chunks.exr";
        put(chunks, bytes);
        e = openError(chunks);
        EXPECT_NE(e.find("its header claims 60000 chunks, more than the file's " + std::to_string(bytes.size()) +
                         " bytes can index"),
                  std::string::npos)
            << e;
    }
    // A damaged offset table (OpenEXR would rebuild it, allocating what each chunk claims), and a
    // chunk that claims more bytes than the file has.
    {
        const std::size_t table = tableStart(original, 300);
        ASSERT_NE(table, 0u);
        std::string bytes = original;
        const std::uint64_t outside = 0x7fffffff00ull;
        std::memcpy(&bytes[table + 5 * 8], &outside, 8);
        const std::string f = dir + "/table.exr";
        put(f, bytes);
        EXPECT_NE(openError(f).find("its chunk offset table is damaged (part 0, entry 5 points outside the file)"),
                  std::string::npos)
            << openError(f);
        bytes = original;
        setInt(bytes, table + 300 * 8 + 4, 0x7fff0000);  // chunk 0: its line, then its size
        put(f, bytes);
        EXPECT_NE(openError(f).find("its chunk 0 (part 0) claims 2147418112 bytes, more than the file holds"),
                  std::string::npos)
            << openError(f);
    }
    // A channel list whose size says less than its channels take (OpenEXR reads channels up to
    // the empty name, whatever the size: it would read on into the next attribute).
    {
        std::string bytes = original;
        const std::size_t at = bytes.find(std::string("channels\0chlist\0", 16));
        ASSERT_NE(at, std::string::npos);
        setInt(bytes, at + 16, 19);
        const std::string f = dir + "/chlist.exr";
        put(f, bytes);
        EXPECT_NE(openError(f).find("its header's channel list \"channels\" does not end where its 19 bytes do"),
                  std::string::npos)
            << openError(f);
    }
    // Cut short inside the header.
    {
        const std::string f = dir + "/cut.exr";
        put(f, original.substr(0, 40));  // inside the channel list
        EXPECT_NE(openError(f).find("its header's attribute \"channels\" claims 73 bytes, more than the file holds"),
                  std::string::npos)
            << openError(f);
        put(f, original.substr(0, 20));  // inside the first attribute's name
        EXPECT_NE(openError(f).find("its header is cut short or malformed"), std::string::npos) << openError(f);
    }
    // Tiled (1 x 1 tiles: one chunk per pixel) and multi-part files OpenEXR writes open.
    {
        const std::string tiled = dir + "/tiled.exr";
        {
            Imf::TiledRgbaOutputFile out(tiled.c_str(), 5, 3, 1, 1, Imf::ONE_LEVEL, Imf::ROUND_DOWN, Imf::WRITE_RGBA);
            std::vector<Imf::Rgba> px(15, Imf::Rgba(0.5f, 0.5f, 0.5f, 1.0f));
            out.setFrameBuffer(px.data(), 1, 5);
            out.writeTiles(0, out.numXTiles() - 1, 0, out.numYTiles() - 1);
        }
        EXPECT_EQ(openError(tiled), "");
        // Its 15 tile offsets need 120 bytes after the header: cut the file inside the table.
        std::string bytes = bytesOf(tiled);
        const std::size_t table = tableStart(bytes, 15);
        ASSERT_NE(table, 0u);
        const std::string cut = dir + "/tiled-cut.exr";
        put(cut, bytes.substr(0, table + 64));
        EXPECT_NE(openError(cut).find("its header claims 15 chunks"), std::string::npos) << openError(cut);
    }
}

// OpenEXR writes its offset table as the file closes; a full disk there must still fail.
TEST(ExrCodec, WriteToAFullDiskFails) {
    if (!fs::exists("/dev/full")) GTEST_SKIP() << "no /dev/full";
    imagefile::ImagePart part;
    part.width = 64;
    part.height = 64;
    part.type = imagefile::PixelType::Half;
    part.channels = {"R", "G", "B", "A"};
    part.channelTypes.assign(4, part.type);
    part.alpha = 3;
    std::vector<float> px(64 * 64 * 4, 0.5f);
    std::string err;
    EXPECT_FALSE(imagefile::exrCodec().write("/dev/full", {part}, {px.data()}, err));
    EXPECT_NE(err.find("/dev/full"), std::string::npos) << err;
}

// The codec's header attributes and windows, read back by OpenEXR's own interface.
TEST(ExrCodec, WrittenHeaderKeepsWindowsAttributesAndTypes) {
    const std::string dir = test::makeTempDir("exr-header");
    const std::string file = dir + "/h.exr";
    imagefile::ImagePart part;
    part.x = 10;
    part.y = 20;
    part.width = 4;
    part.height = 3;
    part.fullWidth = 64;
    part.fullHeight = 48;
    part.type = imagefile::PixelType::Float;
    part.channels = {"R", "G", "B", "A", "Z"};
    part.channelTypes = {imagefile::PixelType::Half, imagefile::PixelType::Half, imagefile::PixelType::Half,
                         imagefile::PixelType::Half, imagefile::PixelType::Float};
    part.attributes = {{"DateTime", "1970:01:01 00:00:00"}, {"gouache/version", "x"}, {"oiio:ColorSpace", "Linear"}};
    part.compression = "piz";
    std::vector<float> px(4 * 3 * 5);
    for (std::size_t i = 0; i < px.size(); ++i) px[i] = float(i) * 0.001f + 1.0f / 3.0f;
    std::string err;
    ASSERT_TRUE(imagefile::exrCodec().write(file, {part}, {px.data()}, err)) << err;
    Imf::RgbaInputFile in(file.c_str());
    const Imf::Header& h = in.header();
    EXPECT_EQ(h.dataWindow().min, Imath::V2i(10, 20));
    EXPECT_EQ(h.dataWindow().max, Imath::V2i(13, 22));
    EXPECT_EQ(h.displayWindow().max, Imath::V2i(63, 47));
    EXPECT_EQ(h.compression(), Imf::PIZ_COMPRESSION);
    EXPECT_EQ(h.channels().findChannel("Z")->type, Imf::FLOAT);
    EXPECT_EQ(h.channels().findChannel("R")->type, Imf::HALF);
    ASSERT_TRUE(h.findTypedAttribute<Imf::StringAttribute>("capDate"));
    EXPECT_EQ(h.findTypedAttribute<Imf::StringAttribute>("capDate")->value(), "1970:01:01 00:00:00");
    EXPECT_TRUE(h.findTypedAttribute<Imf::StringAttribute>("gouache/version"));
    EXPECT_EQ(h.find("oiio:ColorSpace"), h.end());
    // Half channels rounded as Imath rounds, float channels exact.
    std::string err2;
    auto reader = imagefile::exrCodec().open(file, err2);
    ASSERT_TRUE(reader) << err2;
    ASSERT_EQ(reader->parts().size(), 1u);
    EXPECT_EQ(reader->parts()[0].channels, (std::vector<std::string>{"R", "G", "B", "A", "Z"}));
    std::vector<float> back(px.size());
    ASSERT_TRUE(reader->read(0, 0, 5, imagefile::PixelType::Float, back.data())) << reader->error();
    for (std::size_t i = 0; i < px.size(); ++i) EXPECT_EQ(back[i], i % 5 == 4 ? px[i] : float(Imath::half(px[i]))) << i;
}

// The tiled writer with several parts (render --tile's multi-part write_layers): a multi-part
// tiled file whose parts keep their names, channels, types and values (read back through
// OpenEXR's own multi-part interface), tiles given in any order and part; a part out of range, a
// region off the grid and a tile written twice are refused, and a file with a part's tiles
// missing is not finished.
TEST(ExrCodec, TiledWriterOfSeveralPartsIsWhatOpenExrReads) {
    const std::string dir = test::makeTempDir("exr-tiled-parts");
    const int w = 40, h = 24, side = 16;
    std::vector<imagefile::ImagePart> parts(2);
    parts[0].name = "rgba";
    parts[0].channels = {"R", "G", "B", "A"};
    parts[0].type = imagefile::PixelType::Half;
    parts[1].name = "N";
    parts[1].channels = {"N.X", "N.Y", "N.Z"};
    parts[1].type = imagefile::PixelType::Float;
    for (auto& p : parts) p.width = w, p.height = h, p.compression = "zip";
    auto value = [](std::size_t part, int x, int y, std::size_t c) {
        return float(part * 1000 + std::size_t(y) * 40 + std::size_t(x)) * 0.001f + float(c) * 0.25f + 1.0f / 3.0f;
    };
    auto region = [&](std::size_t part, int x0, int y0, int rw, int rh) {
        const std::size_t nch = parts[part].channels.size();
        std::vector<float> px(std::size_t(rw) * std::size_t(rh) * nch);
        for (int y = 0; y < rh; ++y)
            for (int x = 0; x < rw; ++x)
                for (std::size_t c = 0; c < nch; ++c)
                    px[(std::size_t(y) * std::size_t(rw) + std::size_t(x)) * nch + c] = value(part, x0 + x, y0 + y, c);
        return px;
    };
    auto writeAll = [&](imagefile::TiledImageWriter& writer, bool skipLast) {
        std::string err;
        for (int ty = 1; ty >= 0; --ty)  // bottom row first: any order
            for (std::size_t p : {std::size_t(1), std::size_t(0)})
                for (int tx = 0; tx < 3; ++tx) {
                    if (skipLast && p == 1 && tx == 2 && ty == 0) continue;
                    const int x0 = tx * side, y0 = ty * side;
                    const int rw = std::min(side, w - x0), rh = std::min(side, h - y0);
                    const auto px = region(p, x0, y0, rw, rh);
                    EXPECT_TRUE(writer.writePartRegion(p, x0, y0, rw, rh, px.data(),
                                                       std::size_t(rw) * parts[p].channels.size(), err))
                        << err;
                }
    };
    const std::string file = dir + "/parts.exr";
    std::string err;
    auto writer = imagefile::TiledImageWriter::create(file, parts, side, err);
    ASSERT_TRUE(writer) << err;
    const auto one = region(0, 0, 0, side, side);
    EXPECT_FALSE(writer->writePartRegion(2, 0, 0, side, side, one.data(), std::size_t(side) * 4, err)) << "no part 2";
    EXPECT_FALSE(writer->writePartRegion(0, 8, 0, side, side, one.data(), std::size_t(side) * 4, err)) << "off grid";
    writeAll(*writer, false);
    EXPECT_FALSE(writer->writePartRegion(0, 0, 0, side, side, one.data(), std::size_t(side) * 4, err)) << "twice";
    ASSERT_TRUE(writer->finish(err)) << err;

    Imf::MultiPartInputFile in(file.c_str());
    ASSERT_EQ(in.parts(), 2);
    for (int p = 0; p < 2; ++p) {
        const Imf::Header& hd = in.header(p);
        EXPECT_EQ(hd.name(), parts[std::size_t(p)].name);
        EXPECT_EQ(hd.type(), Imf::TILEDIMAGE);
        EXPECT_EQ(hd.tileDescription().xSize, unsigned(side));
        Imf::TiledInputPart part(in, p);
        const std::size_t nch = parts[std::size_t(p)].channels.size();
        std::vector<float> back(std::size_t(w) * h * nch);
        Imf::FrameBuffer fb;
        for (std::size_t c = 0; c < nch; ++c) {
            const std::string& name = parts[std::size_t(p)].channels[c];
            EXPECT_EQ(hd.channels().findChannel(name)->type, p == 0 ? Imf::HALF : Imf::FLOAT) << name;
            fb.insert(name, Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(back.data() + c), sizeof(float) * nch,
                                       sizeof(float) * nch * std::size_t(w)));
        }
        part.setFrameBuffer(fb);
        part.readTiles(0, part.numXTiles(0) - 1, 0, part.numYTiles(0) - 1);
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                for (std::size_t c = 0; c < nch; ++c) {
                    const float v = value(std::size_t(p), x, y, c);
                    ASSERT_EQ(back[(std::size_t(y) * w + std::size_t(x)) * nch + c], p == 0 ? float(Imath::half(v)) : v)
                        << "part " << p << " at " << x << "," << y << " channel " << c;
                }
    }
    // A part's tile missing: not finished.
    auto partial = imagefile::TiledImageWriter::create(dir + "/partial.exr", parts, side, err);
    ASSERT_TRUE(partial) << err;
    writeAll(*partial, true);
    EXPECT_FALSE(partial->finish(err));
    EXPECT_NE(err.find("1 of 12 tiles were not written"), std::string::npos) << err;
    // Parts of different sizes are refused.
    parts[1].width = 20;
    EXPECT_FALSE(imagefile::TiledImageWriter::create(dir + "/sizes.exr", parts, side, err));
    EXPECT_NE(err.find("first part's size"), std::string::npos) << err;
}

// ZIP and ZIPS files go through the codec's own writer (libdeflate): OpenEXR must read them back
// exactly — mixed half/float channels, a partial last chunk, a data window off the origin, and
// chunks that do not compress (stored raw, as OpenEXR does).
TEST(ExrCodec, ZipFilesWrittenWithLibdeflateReadBackThroughOpenExr) {
    const std::string dir = test::makeTempDir("exr-zip");
    for (const char* comp : {"", "zip", "zips", "zip:9", "zip:1"}) {
        imagefile::ImagePart part;
        part.x = 3;
        part.y = -5;
        part.width = 37;
        part.height = 41;  // 16-line chunks: the last holds 9
        part.fullWidth = 50;
        part.fullHeight = 40;
        part.type = imagefile::PixelType::Float;
        part.channels = {"R", "G", "B", "A", "depth.Z"};
        part.channelTypes = {imagefile::PixelType::Half, imagefile::PixelType::Half, imagefile::PixelType::Half,
                             imagefile::PixelType::Half, imagefile::PixelType::Float};
        part.attributes = {{"DateTime", "1970:01:01 00:00:00"}, {"Software", "test"}};
        part.compression = comp;
        std::vector<float> px(std::size_t(part.width) * part.height * 5);
        std::uint32_t state = 12345;
        for (std::size_t i = 0; i < px.size(); ++i) {
            state = state * 1664525u + 1013904223u;
            // Smooth in the top rows (compresses), noise below (does not: stored raw).
            const std::size_t row = i / (std::size_t(part.width) * 5);
            px[i] = row < 16 ? float(i % 97) * 0.01f : float(state >> 8) * (1.0f / 16777216.0f) * 4.0f - 1.0f;
        }
        const std::string file = dir + "/z.exr";
        std::string err;
        ASSERT_TRUE(imagefile::exrCodec().write(file, {part}, {px.data()}, err)) << err;
        Imf::InputFile in(file.c_str());
        const Imf::Header& h = in.header();
        EXPECT_EQ(h.compression(),
                  std::string(comp).rfind("zips", 0) == 0 ? Imf::ZIPS_COMPRESSION : Imf::ZIP_COMPRESSION)
            << comp;
        EXPECT_EQ(h.dataWindow().min, Imath::V2i(3, -5));
        EXPECT_EQ(h.displayWindow().max, Imath::V2i(49, 39));
        ASSERT_TRUE(h.findTypedAttribute<Imf::StringAttribute>("capDate"));
        EXPECT_EQ(h.channels().findChannel("depth.Z")->type, Imf::FLOAT);
        const Imath::Box2i dw = h.dataWindow();
        std::vector<float> back(px.size());
        Imf::FrameBuffer fb;
        const std::size_t xs = 5 * sizeof(float), ys = xs * std::size_t(part.width);
        const char* names[] = {"R", "G", "B", "A", "depth.Z"};
        for (int c = 0; c < 5; ++c) fb.insert(names[c], Imf::Slice::Make(Imf::FLOAT, back.data() + c, dw, xs, ys));
        in.setFrameBuffer(fb);
        in.readPixels(dw.min.y, dw.max.y);
        for (std::size_t i = 0; i < px.size(); ++i)
            ASSERT_EQ(back[i], i % 5 == 4 ? px[i] : float(Imath::half(px[i]))) << comp << " value " << i;
    }
}

// Half conversion on the fast zip path (F16C where the CPU has it) is Imath's, bit for bit: every
// one of the 65536 half patterns read, and floats (ties, denormals, overflow, NaN, random bits)
// written.
TEST(ExrCodec, ZipPathHalfConversionIsImathsBitForBit) {
    const std::string dir = test::makeTempDir("exr-half");
    {
        // Read: a file of all 65536 half patterns, written by OpenEXR.
        const std::string file = dir + "/all.exr";
        const int w = 256, h = 256;
        Imf::Header header(w, h);
        header.compression() = Imf::ZIP_COMPRESSION;
        header.channels().insert("Y", Imf::Channel(Imf::HALF));
        std::vector<std::uint16_t> bits(std::size_t(w) * h);
        for (std::size_t i = 0; i < bits.size(); ++i) bits[i] = std::uint16_t(i);
        {
            Imf::OutputFile out(file.c_str(), header);
            Imf::FrameBuffer fb;
            fb.insert("Y", Imf::Slice(Imf::HALF, reinterpret_cast<char*>(bits.data()), 2, 2 * w));
            out.setFrameBuffer(fb);
            out.writePixels(h);
        }
        std::string err;
        auto r = imagefile::exrCodec().open(file, err);
        ASSERT_TRUE(r) << err;
        std::vector<float> got(bits.size());
        ASSERT_TRUE(r->read(0, 0, 1, imagefile::PixelType::Float, got.data())) << r->error();
        for (std::size_t i = 0; i < bits.size(); ++i) {
            Imath::half hv;
            hv.setBits(bits[i]);
            if (hv.isNan()) ASSERT_TRUE(std::isnan(got[i])) << i;
            else ASSERT_EQ(got[i], float(hv)) << "half bits " << i;
        }
    }
    {
        // Write: floats through the codec, read back by OpenEXR as half bits.
        std::vector<float> v;
        for (float f : {0.0f, -0.0f, 1.0f, 65504.0f, 65520.0f, 65519.99f, 1e-8f, 5.96e-8f, 2.98e-8f, 6.1e-5f, 6.09e-5f,
                        INFINITY, -INFINITY, NAN, 1.0f + 1.0f / 2048, 1.0f + 3.0f / 2048, -3.14159f})
            v.push_back(f);
        std::uint32_t state = 7;
        while (v.size() < 64 * 64) {
            state = state * 1664525u + 1013904223u;
            float f;
            std::memcpy(&f, &state, 4);
            v.push_back(f);
        }
        imagefile::ImagePart part;
        part.width = 64;
        part.height = 64;
        part.type = imagefile::PixelType::Half;
        part.channels = {"Y"};
        part.channelTypes = {imagefile::PixelType::Half};
        const std::string file = dir + "/w.exr";
        std::string err;
        ASSERT_TRUE(imagefile::exrCodec().write(file, {part}, {v.data()}, err)) << err;
        Imf::InputFile in(file.c_str());
        std::vector<std::uint16_t> back(v.size());
        Imf::FrameBuffer fb;
        fb.insert("Y", Imf::Slice(Imf::HALF, reinterpret_cast<char*>(back.data()), 2, 2 * 64));
        in.setFrameBuffer(fb);
        in.readPixels(0, 63);
        for (std::size_t i = 0; i < v.size(); ++i) {
            const Imath::half want(v[i]);
            Imath::half got;
            got.setBits(back[i]);
            if (want.isNan()) ASSERT_TRUE(got.isNan()) << i;
            else ASSERT_EQ(back[i], want.bits()) << "float " << v[i] << " at " << i;
        }
    }
}

// Reads as Half (ImageReader::readsHalf) give the stored 16-bit patterns, unconverted, on every
// path: the libdeflate zip reader, OpenEXR's (PIZ, uncompressed), a span of channels, and a
// luminance/chroma file (as OpenEXR's RGBA interface converts it). A span with a float channel
// is refused.
TEST(ExrCodec, HalfReadsGiveTheStoredBitsOnEveryPath) {
    const std::string dir = test::makeTempDir("exr-halfbits");
    const int w = 37, h = 41;  // 16-line zip chunks: the last holds 9
    std::vector<std::uint16_t> bits(std::size_t(w) * h * 4);
    std::uint32_t state = 99;
    for (auto& b : bits) {
        state = state * 1664525u + 1013904223u;
        b = std::uint16_t(state >> 16);
        if ((b & 0x7C00) == 0x7C00) b &= 0xFBFF;  // no Inf/NaN: OpenEXR may canonicalise NaN payloads
    }
    std::vector<float> depth(std::size_t(w) * h, 2.5f);
    for (Imf::Compression comp :
         {Imf::ZIP_COMPRESSION, Imf::ZIPS_COMPRESSION, Imf::PIZ_COMPRESSION, Imf::NO_COMPRESSION}) {
        const std::string file = dir + "/h" + std::to_string(int(comp)) + ".exr";
        Imf::Header header(w, h);
        header.compression() = comp;
        const char* names[] = {"R", "G", "B", "A"};
        for (const char* n : names) header.channels().insert(n, Imf::Channel(Imf::HALF));
        header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
        {
            Imf::OutputFile out(file.c_str(), header);
            Imf::FrameBuffer fb;
            for (int c = 0; c < 4; ++c)
                fb.insert(names[c],
                          Imf::Slice(Imf::HALF, reinterpret_cast<char*>(bits.data() + c), 8, 8 * std::size_t(w)));
            fb.insert("Z", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(depth.data()), 4, 4 * std::size_t(w)));
            out.setFrameBuffer(fb);
            out.writePixels(h);
        }
        std::string err;
        auto r = imagefile::exrCodec().open(file, err);
        ASSERT_TRUE(r) << err;
        ASSERT_TRUE(r->readsHalf());
        const auto& part = r->parts().at(0);
        const int cr = part.channelIndex("R"), cg = part.channelIndex("G"), cb = part.channelIndex("B"),
                  ca = part.channelIndex("A"), cz = part.channelIndex("Z");
        ASSERT_TRUE(cr >= 0 && cg >= 0 && cb >= 0 && ca >= 0 && cz >= 0);
        // Every half channel, in the reader's channel order.
        int hb = std::min({cr, cg, cb, ca}), he = std::max({cr, cg, cb, ca}) + 1;
        ASSERT_EQ(he - hb, 4) << "the four half channels are contiguous";
        std::vector<std::uint16_t> got(std::size_t(w) * h * 4, 0xFFFF);
        ASSERT_TRUE(r->read(0, hb, he, imagefile::PixelType::Half, got.data())) << r->error();
        const int src[4] = {cr, cg, cb, ca};
        for (std::size_t p = 0; p < std::size_t(w) * h; ++p)
            for (int c = 0; c < 4; ++c)
                ASSERT_EQ(got[p * 4 + std::size_t(src[c] - hb)], bits[p * 4 + std::size_t(c)])
                    << "compression " << int(comp) << " pixel " << p << " " << names[c];
        // A span of two.
        std::vector<std::uint16_t> two(std::size_t(w) * h * 2);
        ASSERT_TRUE(r->read(0, hb + 1, hb + 3, imagefile::PixelType::Half, two.data())) << r->error();
        for (std::size_t p = 0; p < std::size_t(w) * h; ++p)
            for (int k = 0; k < 2; ++k)
                ASSERT_EQ(two[p * 2 + std::size_t(k)], got[p * 4 + 1 + std::size_t(k)]) << int(comp) << " pixel " << p;
        // The float channel cannot come as half.
        std::vector<std::uint16_t> all(std::size_t(w) * h * 5);
        EXPECT_FALSE(r->read(0, 0, 5, imagefile::PixelType::Half, all.data()));
        EXPECT_NE(r->error().find("not stored as half"), std::string::npos) << r->error();
    }
    // Luminance/chroma: the RGBA interface's halves.
    const std::string yca = dir + "/yca.exr";
    writePattern(yca, 64, 48, Imf::WRITE_YCA);
    int rw = 0, rh = 0;
    const std::vector<Imf::Rgba> want = readWithRgbaInterface(yca, rw, rh);
    std::string err;
    auto r = imagefile::exrCodec().open(yca, err);
    ASSERT_TRUE(r) << err;
    const auto& part = r->parts().at(0);
    ASSERT_EQ(part.channels.size(), 4u);
    std::vector<std::uint16_t> got(std::size_t(rw) * rh * 4);
    ASSERT_TRUE(r->read(0, 0, 4, imagefile::PixelType::Half, got.data())) << r->error();
    for (std::size_t p = 0; p < want.size(); ++p)
        for (int c = 0; c < 4; ++c) {
            const std::string& n = part.channels[std::size_t(c)];
            const Imath::half e = n == "R" ? want[p].r : n == "G" ? want[p].g : n == "B" ? want[p].b : want[p].a;
            ASSERT_EQ(got[p * 4 + std::size_t(c)], e.bits()) << "pixel " << p << " " << n;
        }
}

}  // namespace
}  // namespace gouache
