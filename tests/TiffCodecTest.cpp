// The TIFF codec (core/TiffFile.cpp) against OpenImageIO, the reader and writer it replaces:
// files written by OpenImageIO read the same through both (headers and every value, bit for
// bit, in float and double), files the codec writes hold the values OpenImageIO writes, the
// layouts it declines go to the module, and an uncompressed float TIFF uploads from its mapping
// with the same texels as a decode.
#include <gtest/gtest.h>

#include <OpenImageIO/imageio.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "core/ImageFile.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

using imagefile::PixelType;

void writeOiio(const std::string& file, int w, int h, int nch, OIIO::TypeDesc type, const std::vector<float>& px,
               const std::string& compression, bool unassociated) {
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    OIIO::ImageSpec spec(w, h, nch, type);
    if (nch == 4) spec.alpha_channel = 3;
    if (nch == 2) spec.alpha_channel = 1;
    if (unassociated) spec.attribute("oiio:UnassociatedAlpha", 1);
    spec.attribute("compression", compression);
    spec.attribute("tiff:RowsPerStrip", 4);  // many strips: row reads cut some
    ASSERT_TRUE(out->open(file, spec)) << out->geterror();
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data())) << out->geterror();
    ASSERT_TRUE(out->close()) << out->geterror();
}

std::vector<float> randomValues(std::size_t n, unsigned seed, float lo, float hi) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> d(lo, hi);
    std::vector<float> v(n);
    for (auto& x : v) x = d(rng);
    return v;
}

// A part for the TIFF writers: w × h of `nch` channels (Y, RGB or RGBA, alpha last) of type t.
imagefile::ImagePart tiffPart(int w, int h, PixelType t, int nch, const char* compression) {
    imagefile::ImagePart part;
    part.width = w;
    part.height = h;
    part.type = t;
    part.channels = nch == 4   ? std::vector<std::string>{"R", "G", "B", "A"}
                    : nch == 3 ? std::vector<std::string>{"R", "G", "B"}
                               : std::vector<std::string>{"Y"};
    part.channelTypes.assign(std::size_t(nch), t);
    part.alpha = nch == 4 ? 3 : -1;
    part.compression = compression;
    return part;
}

// Both codecs' views of one file: the same parts, the same values.
void expectSameAsModule(const std::string& file, bool expectNative) {
    std::string err;
    auto native = expectNative ? imagefile::openTiffNative(file, err) : imagefile::tiffCodec().open(file, err);
    ASSERT_TRUE(native) << file << ": " << err;
    auto* module = imagefile::oiioCodec(err);
    ASSERT_TRUE(module) << err;
    auto oiio = module->open(file, err);
    ASSERT_TRUE(oiio) << err;
    const auto& a = native->parts().at(0);
    const auto& b = oiio->parts().at(0);
    EXPECT_EQ(a.channels, b.channels) << file;
    EXPECT_EQ(a.alpha, b.alpha) << file;
    EXPECT_EQ(a.unassociated, b.unassociated) << file;
    EXPECT_EQ(int(a.type), int(b.type)) << file;
    EXPECT_EQ(a.width, b.width);
    EXPECT_EQ(a.height, b.height);
    const int n = int(a.channels.size());
    const std::size_t count = std::size_t(a.width) * a.height * n;
    std::vector<double> da(count), db(count);
    ASSERT_TRUE(native->read(0, 0, n, PixelType::Double, da.data())) << native->error();
    ASSERT_TRUE(oiio->read(0, 0, n, PixelType::Double, db.data())) << oiio->error();
    for (std::size_t i = 0; i < count; ++i) ASSERT_EQ(da[i], db[i]) << file << " value " << i;
    std::vector<float> fa(count), fb(count);
    ASSERT_TRUE(native->read(0, 0, n, PixelType::Float, fa.data())) << native->error();
    ASSERT_TRUE(oiio->read(0, 0, n, PixelType::Float, fb.data())) << oiio->error();
    for (std::size_t i = 0; i < count; ++i) ASSERT_EQ(fa[i], fb[i]) << file << " value " << i;
    // 8-bit files as their bytes (an 8-bit texture upload), strips or tiles.
    if (native->readsBytes() && a.type == PixelType::UInt8) {
        std::vector<std::uint8_t> bytes(count);
        ASSERT_TRUE(native->read(0, 0, n, PixelType::UInt8, bytes.data())) << native->error();
        for (std::size_t i = 0; i < count; ++i)
            ASSERT_EQ(long(bytes[i]), std::lround(fa[i] * 255.0f)) << file << " " << i;
    }
    // Rows (a tile's: only the strips holding them), whole channels and a later span: the same
    // values as those rows of the whole read.
    for (const auto& [y0, y1] : {std::pair{0, 1}, std::pair{3, 11}, std::pair{a.height - 5, a.height},
                                 std::pair{0, a.height}, std::pair{a.height / 2, a.height / 2 + 1}})
        for (int begin : {0, n > 1 ? 1 : 0}) {
            const int span = n - begin;
            std::vector<float> rows(std::size_t(a.width) * std::size_t(y1 - y0) * std::size_t(span));
            ASSERT_TRUE(native->readRows(0, begin, n, y0, y1, rows.data())) << file << ": " << native->error();
            for (int y = y0; y < y1; ++y)
                for (int x = 0; x < a.width; ++x)
                    for (int c = begin; c < n; ++c)
                        ASSERT_EQ(rows[(std::size_t(y - y0) * a.width + x) * span + (c - begin)],
                                  fa[(std::size_t(y) * a.width + x) * n + c])
                            << file << " row " << y << " x " << x << " channel " << c;
        }
    std::vector<float> none(1);
    EXPECT_FALSE(native->readRows(0, 0, n, 5, 5, none.data())) << "an empty range is refused";
    EXPECT_FALSE(native->readRows(0, 0, n, 0, a.height + 1, none.data())) << "rows past the end are refused";
}

TEST(TiffCodec, ReadsWhatOpenImageIOWroteExactlyAsOpenImageIOReadsIt) {
    const std::string dir = test::makeTempDir("tiff-read");
    const int w = 37, h = 45;  // odd sizes: a partial last strip
    int k = 0;
    for (auto type : {OIIO::TypeDesc::UINT8, OIIO::TypeDesc::UINT16, OIIO::TypeDesc::FLOAT})
        for (int nch : {1, 2, 3, 4})
            for (const char* comp : {"none", "zip", "lzw", "packbits"})
                for (bool straight : {false, true}) {
                    if (nch != 4 && nch != 2 && straight) continue;
                    const std::string file = dir + "/t" + std::to_string(k++) + ".tif";
                    auto px = randomValues(std::size_t(w) * h * nch, unsigned(k), -0.2f, 1.3f);
                    writeOiio(file, w, h, nch, type, px, comp, straight);
                    std::string err;
                    auto r = imagefile::openImage(file, err);
                    ASSERT_TRUE(r) << err;
                    expectSameAsModule(file, true);
                }
}

// Values the native writer stores equal OpenImageIO's for the same floats: rounding, clamping,
// NaN and infinities included.
TEST(TiffCodec, WritesTheValuesOpenImageIOWrites) {
    const std::string dir = test::makeTempDir("tiff-write");
    const int w = 19, h = 70;
    for (PixelType t : {PixelType::UInt8, PixelType::UInt16, PixelType::Float})
        for (int nch : {1, 3, 4})
            for (const char* comp : {"", "none", "zip:9", "lzw"}) {
                auto px = randomValues(std::size_t(w) * h * nch, unsigned(nch * 7 + int(t)), -0.3f, 1.4f);
                px[0] = NAN;
                px[1] = INFINITY;
                px[2] = -INFINITY;
                px[3] = 0.5f / 255.0f;  // a rounding tie for uint8
                const imagefile::ImagePart part = tiffPart(w, h, t, nch, comp);
                const std::string ours = dir + "/ours.tif", theirs = dir + "/theirs.tif";
                std::string err;
                ASSERT_TRUE(imagefile::tiffCodec().write(ours, {part}, {px.data()}, err)) << err;
                auto* module = imagefile::oiioCodec(err);
                ASSERT_TRUE(module) << err;
                ASSERT_TRUE(module->write(theirs, {part}, {px.data()}, err)) << err;
                auto a = OIIO::ImageInput::open(ours);
                auto b = OIIO::ImageInput::open(theirs);
                ASSERT_TRUE(a && b) << OIIO::geterror();
                EXPECT_EQ(a->spec().nchannels, nch);
                EXPECT_EQ(a->spec().format, b->spec().format);
                const std::size_t count = std::size_t(w) * h * nch;
                std::vector<double> da(count), db(count);
                ASSERT_TRUE(a->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, da.data()));
                ASSERT_TRUE(b->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, db.data()));
                for (std::size_t i = 0; i < count; ++i) {
                    if (std::isnan(db[i])) {
                        EXPECT_TRUE(std::isnan(da[i])) << i;
                        continue;
                    }
                    ASSERT_EQ(da[i], db[i]) << "type " << int(t) << " channels " << nch << " compression '" << comp
                                            << "' value " << i << " from " << px[i];
                }
            }
}

// Deflated 8/16-bit strips are compressed and inflated on every core (core/TiffFile.cpp: the
// horizontal predictor and libdeflate, not libtiff's codec): many strips, a partial last one and
// both levels give files OpenImageIO (libtiff's own decode) reads to the values written, read back
// natively the same, rows included; a corrupt strip fails the read with the file named, and the
// rows of the strips before it still read.
TEST(TiffCodec, DeflatedStripsOnEveryCoreAreLibtiffs) {
    const std::string dir = test::makeTempDir("tiff-deflate");
    const int w = 53, h = 301;  // 10 strips of 32 rows, the last of 13
    for (PixelType t : {PixelType::UInt8, PixelType::UInt16})
        for (int nch : {1, 3, 4})
            for (const char* comp : {"zip", "zip:1"}) {
                SCOPED_TRACE(std::to_string(int(t)) + " " + std::to_string(nch) + " " + comp);
                auto px = randomValues(std::size_t(w) * h * nch, unsigned(nch * 3 + int(t)), -0.1f, 1.1f);
                const std::string ours = dir + "/ours.tif", theirs = dir + "/theirs.tif";
                std::string err;
                ASSERT_TRUE(imagefile::tiffCodec().write(ours, {tiffPart(w, h, t, nch, comp)}, {px.data()}, err))
                    << err;
                auto* module = imagefile::oiioCodec(err);
                ASSERT_TRUE(module) << err;
                ASSERT_TRUE(module->write(theirs, {tiffPart(w, h, t, nch, comp)}, {px.data()}, err)) << err;
                auto a = OIIO::ImageInput::open(ours);
                auto b = OIIO::ImageInput::open(theirs);
                ASSERT_TRUE(a && b) << OIIO::geterror();
                const std::size_t count = std::size_t(w) * h * nch;
                std::vector<double> da(count), db(count);
                ASSERT_TRUE(a->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, da.data())) << a->geterror();
                ASSERT_TRUE(b->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, db.data())) << b->geterror();
                for (std::size_t i = 0; i < count; ++i) ASSERT_EQ(da[i], db[i]) << "value " << i;
                a.reset();
                expectSameAsModule(ours, true);
                expectSameAsModule(theirs, true);
            }
    // A 16-bit file with garbage in the middle of its strips (the directory is at the end).
    const int nch = 4;
    auto px = randomValues(std::size_t(w) * h * nch, 11, 0.0f, 1.0f);
    const std::string file = dir + "/corrupt.tif";
    std::string err;
    ASSERT_TRUE(imagefile::tiffCodec().write(file, {tiffPart(w, h, PixelType::UInt16, nch, "zip")}, {px.data()}, err))
        << err;
    const auto size = std::filesystem::file_size(file);
    {
        std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(std::streamoff(size / 2));
        for (int i = 0; i < 256; ++i) f.put(char(i * 37 + 11));
    }
    auto r = imagefile::openTiffNative(file, err);
    ASSERT_TRUE(r) << err;
    std::vector<float> all(std::size_t(w) * h * nch);
    EXPECT_FALSE(r->read(0, 0, nch, PixelType::Float, all.data()));
    EXPECT_NE(r->error().find(file), std::string::npos) << r->error();
    std::vector<float> first(std::size_t(w) * 32 * nch);
    EXPECT_TRUE(r->readRows(0, 0, nch, 0, 32, first.data())) << r->error();
}

// The tiled TIFF writer (render --tile) stores what OpenImageIO's strip writer stores for the same
// floats, tiles arriving in any order (partial tiles at the edges), and refuses a region off the
// tile grid, a tile written twice, and a file whose tiles are not all written.
TEST(TiffCodec, TiledWriterStoresWhatOpenImageIOWrites) {
    const std::string dir = test::makeTempDir("tiff-tiled-write");
    const int w = 72, h = 40;
    for (PixelType t : {PixelType::UInt8, PixelType::UInt16, PixelType::Float})
        for (int nch : {1, 3, 4})
            for (const char* comp : {"none", "zip", "lzw"})
                for (int side : {16, 32}) {
                    SCOPED_TRACE(std::to_string(int(t)) + " " + std::to_string(nch) + " " + comp + " " +
                                 std::to_string(side));
                    auto px = randomValues(std::size_t(w) * h * nch, unsigned(nch * 5 + int(t) + side), -0.3f, 1.4f);
                    const imagefile::ImagePart part = tiffPart(w, h, t, nch, comp);
                    const std::string ours = dir + "/tiled.tif", theirs = dir + "/strips.tif";
                    std::string err;
                    ASSERT_TRUE(imagefile::tiledWriterSupports(ours, part));
                    auto writer = imagefile::TiledImageWriter::create(ours, part, side, err);
                    ASSERT_TRUE(writer) << err;
                    // Tiles from the bottom right up, one at a time, then the first row in one region.
                    const int cols = (w + side - 1) / side, rows = (h + side - 1) / side;
                    const std::size_t rowFloats = std::size_t(w) * nch;
                    for (int r = rows - 1; r >= 1; --r)
                        for (int c = cols - 1; c >= 0; --c) {
                            const int x = c * side, y = r * side;
                            ASSERT_TRUE(writer->writeRegion(
                                x, y, std::min(side, w - x), std::min(side, h - y),
                                px.data() + std::size_t(y) * rowFloats + std::size_t(x) * nch, rowFloats, err))
                                << err;
                        }
                    EXPECT_FALSE(writer->finish(err)) << "the first row is missing";
                    writer.reset();
                    writer = imagefile::TiledImageWriter::create(ours, part, side, err);
                    ASSERT_TRUE(writer) << err;
                    EXPECT_FALSE(writer->writeRegion(8, 0, side, side, px.data(), rowFloats, err)) << "off the grid";
                    for (int r = 0; r < rows; ++r)
                        ASSERT_TRUE(writer->writeRegion(0, r * side, w, std::min(side, h - r * side),
                                                        px.data() + std::size_t(r * side) * rowFloats, rowFloats, err))
                            << err;
                    EXPECT_FALSE(writer->writeRegion(0, 0, side, side, px.data(), rowFloats, err)) << "written twice";
                    ASSERT_TRUE(writer->finish(err)) << err;
                    auto* module = imagefile::oiioCodec(err);
                    ASSERT_TRUE(module) << err;
                    ASSERT_TRUE(module->write(theirs, {part}, {px.data()}, err)) << err;
                    auto a = OIIO::ImageInput::open(ours);
                    auto b = OIIO::ImageInput::open(theirs);
                    ASSERT_TRUE(a && b) << OIIO::geterror();
                    EXPECT_EQ(a->spec().tile_width, side);
                    EXPECT_EQ(a->spec().format, b->spec().format);
                    const std::size_t count = std::size_t(w) * h * nch;
                    std::vector<double> da(count), db(count);
                    ASSERT_TRUE(a->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, da.data())) << a->geterror();
                    ASSERT_TRUE(b->read_image(0, 0, 0, nch, OIIO::TypeDesc::DOUBLE, db.data()));
                    for (std::size_t i = 0; i < count; ++i) ASSERT_EQ(da[i], db[i]) << "value " << i;
                    // And the native reader reads it back, rows included (expectSameAsModule).
                    expectSameAsModule(ours, true);
                }
}

// Tiled TIFFs (what render --tile writes) are read natively, tile by tile, the same as the
// module reads them: partial tiles at the right and bottom edges, every sample type and
// compression, rows read through only the tiles that hold them.
TEST(TiffCodec, TiledFilesReadAsOpenImageIOReadsThem) {
    const std::string dir = test::makeTempDir("tiff-tiled");
    int k = 0;
    for (auto type : {OIIO::TypeDesc::UINT8, OIIO::TypeDesc::UINT16, OIIO::TypeDesc::FLOAT})
        for (int nch : {1, 3, 4})
            for (const char* comp : {"none", "zip"}) {
                const std::string file = dir + "/t" + std::to_string(k++) + ".tif";
                auto out = OIIO::ImageOutput::create(file);
                ASSERT_TRUE(out);
                OIIO::ImageSpec spec(40, 24, nch, type);  // 3 × 2 tiles of 16, the last ones partial
                spec.tile_width = 16;
                spec.tile_height = 16;
                if (nch == 4) spec.alpha_channel = 3;
                spec.attribute("compression", comp);
                ASSERT_TRUE(out->open(file, spec)) << out->geterror();
                auto px = randomValues(std::size_t(40) * 24 * nch, unsigned(k), -0.2f, 1.3f);
                ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
                ASSERT_TRUE(out->close());
                std::string err;
                EXPECT_TRUE(imagefile::openTiffNative(file, err)) << file << ": " << err;
                expectSameAsModule(file, true);
            }
}

// Separate planes and several directories are the module's.
TEST(TiffCodec, LayoutsItDeclinesAreReadByTheModule) {
    const std::string dir = test::makeTempDir("tiff-decline");
    const std::string file = dir + "/planes.tif";
    {
        auto out = OIIO::ImageOutput::create(file);
        ASSERT_TRUE(out);
        OIIO::ImageSpec spec(40, 24, 4, OIIO::TypeDesc::FLOAT);
        spec.attribute("planarconfig", "separate");
        spec.alpha_channel = 3;
        ASSERT_TRUE(out->open(file, spec)) << out->geterror();
        auto px = randomValues(40 * 24 * 4, 3, 0, 1);
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
        ASSERT_TRUE(out->close());
    }
    std::string err;
    EXPECT_FALSE(imagefile::openTiffNative(file, err));
    EXPECT_TRUE(err.empty()) << err;  // declined, not an error
    auto r = imagefile::openImage(file, err);
    ASSERT_TRUE(r) << err;
    EXPECT_EQ(r->parts().at(0).width, 40);
}

// An uncompressed float RGBA TIFF is uploaded from its mapping: the same texels as the decoded
// path (a zip file with the same values), and an unmappable one (compressed) still reads.
GPU_TEST(TiffCodecGpu, MappedUploadEqualsDecodedUpload) {
    const std::string dir = test::makeTempDir("tiff-mapped");
    const int w = 64, h = 40;
    auto px = randomValues(std::size_t(w) * h * 4, 11, -0.5f, 2.0f);
    writeOiio(dir + "/raw.tif", w, h, 4, OIIO::TypeDesc::FLOAT, px, "none", false);
    writeOiio(dir + "/zip.tif", w, h, 4, OIIO::TypeDesc::FLOAT, px, "zip", false);
    std::string err;
    auto raw = imagefile::openImage(dir + "/raw.tif", err);
    ASSERT_TRUE(raw) << err;
    auto mapped = raw->mapRgbaFloat(0);
    ASSERT_TRUE(mapped.pixels) << "an uncompressed float RGBA TIFF maps";
    std::vector<float> got(px.size());
    std::memcpy(got.data(), mapped.pixels, got.size() * sizeof(float));
    for (std::size_t i = 0; i < px.size(); ++i) ASSERT_EQ(got[i], px[i]) << i;
    auto zip = imagefile::openImage(dir + "/zip.tif", err);
    ASSERT_TRUE(zip) << err;
    EXPECT_FALSE(zip->mapRgbaFloat(0).pixels) << "a compressed one does not";

    for (const char* name : {"raw.tif", "zip.tif"}) {
        Graph g(builtinNodes());
        g.settings().size = {w, h};
        ASSERT_TRUE(g.addNode("read", "r").ok());
        ASSERT_TRUE(g.setParam("r", "path", dir + "/" + name).ok());
        g.addOutput({"r"});
        Evaluator ev(test::testBackend());
        ASSERT_TRUE(ev.evaluate(g).ok());
        auto img = ev.read({"r"});
        ASSERT_TRUE(img.ok()) << img.geterror();
        for (std::size_t i = 0; i < px.size(); ++i) ASSERT_EQ(img->pixels[i], px[i]) << name << " " << i;
    }
}

// write's channels = y stores one grey channel (TIFF min-is-black, EXR "Y").
GPU_TEST(TiffCodecGpu, WriteChannelsYStoresOneGreyChannel) {
    const std::string dir = test::makeTempDir("write-y");
    for (const char* ext : {"tif", "exr", "png"}) {
        Graph g(builtinNodes());
        g.settings().size = {16, 8};
        ASSERT_TRUE(g.addNode("constant", "c").ok());
        ASSERT_TRUE(g.setParam("c", "color", std::vector<double>{0.25, 0.5, 0.75, 1.0}).ok());
        ASSERT_TRUE(g.addNode("write", "w").ok());
        ASSERT_TRUE(g.setParam("w", "path", dir + "/y." + ext).ok());
        ASSERT_TRUE(g.setParam("w", "channels", std::string("y")).ok());
        ASSERT_TRUE(g.setParam("w", "datatype", std::string(std::string(ext) == "png" ? "uint8" : "float")).ok());
        ASSERT_TRUE(g.setParam("w", "transfer", std::string("linear")).ok());
        ASSERT_TRUE(g.connect({"c"}, "w", "in").ok());
        g.addOutput({"w"});
        Evaluator ev(test::testBackend());
        ASSERT_TRUE(ev.evaluate(g).ok());
        auto in = OIIO::ImageInput::open(dir + "/y." + ext);
        ASSERT_TRUE(in) << OIIO::geterror();
        EXPECT_EQ(in->spec().nchannels, 1) << ext;
        std::vector<float> v(16 * 8);
        ASSERT_TRUE(in->read_image(0, 0, 0, 1, OIIO::TypeDesc::FLOAT, v.data()));
        const float want = std::string(ext) == "png" ? std::round(0.25f * 255) / 255 : 0.25f;
        EXPECT_NEAR(v[5], want, 1e-7) << ext;
    }
}

// rgb and y read back only the channels they store (Backend::downloadRows): the stored values are
// those of the RGBA readback, bit for bit, in float and through the sRGB encode of 8-bit files.
GPU_TEST(TiffCodecGpu, RgbAndYStoreTheRgbaReadbacksChannels) {
    const std::string dir = test::makeTempDir("write-channels");
    auto readAll = [](const std::string& file, int& nch) {
        auto in = OIIO::ImageInput::open(file);
        EXPECT_TRUE(in) << OIIO::geterror();
        if (!in) return std::vector<float>{};
        nch = in->spec().nchannels;
        std::vector<float> v(std::size_t(in->spec().width) * in->spec().height * nch);
        EXPECT_TRUE(in->read_image(0, 0, 0, nch, OIIO::TypeDesc::FLOAT, v.data()));
        return v;
    };
    for (const char* ext : {"tif", "png"}) {
        Graph g(builtinNodes());
        g.settings().size = {67, 45};
        ASSERT_TRUE(g.addNode("noise", "n").ok());
        ASSERT_TRUE(g.setParam("n", "range", std::string("unit")).ok());
        const std::string datatype = std::string(ext) == "png" ? "uint8" : "float";
        for (const char* chans : {"rgba", "rgb", "y"}) {
            const std::string id = std::string("w_") + chans;
            ASSERT_TRUE(g.addNode("write", id).ok());
            ASSERT_TRUE(g.setParam(id, "path", dir + "/" + chans + "." + ext).ok());
            ASSERT_TRUE(g.setParam(id, "channels", std::string(chans)).ok());
            ASSERT_TRUE(g.setParam(id, "datatype", datatype).ok());
            ASSERT_TRUE(g.connect({"n"}, id, "in").ok());
            g.addOutput({id});
        }
        Evaluator ev(test::testBackend());
        ASSERT_TRUE(ev.evaluate(g).ok());
        int n4 = 0, n3 = 0, n1 = 0;
        const auto rgba = readAll(dir + "/rgba." + ext, n4), rgb = readAll(dir + "/rgb." + ext, n3),
                   y = readAll(dir + "/y." + ext, n1);
        ASSERT_EQ(n4, 4);
        ASSERT_EQ(n3, 3);
        ASSERT_EQ(n1, 1);
        ASSERT_EQ(rgb.size(), 67u * 45 * 3);
        // PNG stores straight alpha: the noise is opaque, so straight = premultiplied there too.
        std::size_t differ = 0;
        for (std::size_t p = 0; p < 67u * 45; ++p) {
            for (int c = 0; c < 3; ++c) differ += rgb[p * 3 + std::size_t(c)] != rgba[p * 4 + std::size_t(c)];
            differ += y[p] != rgba[p * 4];
        }
        EXPECT_EQ(differ, 0u) << ext;
    }
}

}  // namespace
}  // namespace gouache
