// Production EXR (nodes/imageio/): layers and parts by name in `read`, the multi-layer
// `write_layers` sink (names, pixel types, compression, parts), header attributes
// (gouache/version, gouache/graph_hash) and OCIO colour spaces on read/write. Files are written
// and read back with OpenImageIO directly, so the nodes are checked against OIIO's view of them.
#include <gtest/gtest.h>
#include <unistd.h>

#include <OpenColorIO/OpenColorIO.h>
#include <OpenImageIO/half.h>
#include <OpenImageIO/imageio.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/color/Ocio.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

class ExrDir {
public:
    ExrDir() {
        static std::atomic<int> counter{0};
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        path_ = fs::temp_directory_path() / (std::string("gouache-exr-") + (info ? info->name() : "x") + "-" +
                                             std::to_string(::getpid()) + "-" + std::to_string(counter++));
        fs::remove_all(path_);
        fs::create_directories(path_);
    }
    ~ExrDir() {
        std::error_code ec;
        fs::remove_all(path_, ec);
    }
    std::string file(const std::string& name) const { return (path_ / name).string(); }

private:
    fs::path path_;
};

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

// Channel c of pixel p in the test files: distinct everywhere.
float valueAt(int p, int c) { return 0.125f * float(p) + 0.015625f * float(c) + 0.5f; }

struct PartDesc {
    std::string name;  // "" = unnamed
    std::vector<std::string> channels;
};

// Writes a (multi-part when parts > 1) float EXR; channel k overall (counting across parts) of
// pixel p holds valueAt(p, k).
void writeParts(const std::string& file, int w, int h, const std::vector<PartDesc>& parts) {
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out) << OIIO::geterror();
    std::vector<OIIO::ImageSpec> specs;
    for (const auto& p : parts) {
        OIIO::ImageSpec spec(w, h, int(p.channels.size()), OIIO::TypeDesc::FLOAT);
        spec.channelnames = p.channels;
        spec.alpha_channel = -1;
        if (!p.name.empty()) spec.attribute("oiio:subimagename", p.name);
        specs.push_back(spec);
    }
    int k0 = 0;
    for (std::size_t s = 0; s < parts.size(); ++s) {
        bool ok = s == 0 ? out->open(file, int(specs.size()), specs.data())
                         : out->open(file, specs[s], OIIO::ImageOutput::AppendSubimage);
        ASSERT_TRUE(ok) << out->geterror();
        const int nch = int(parts[s].channels.size());
        std::vector<float> px;
        for (int p = 0; p < w * h; ++p)
            for (int c = 0; c < nch; ++c) px.push_back(valueAt(p, k0 + c));
        ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data())) << out->geterror();
        k0 += nch;
    }
    ASSERT_TRUE(out->close()) << out->geterror();
}

// read node "r" of `file` with params, through the CPU reference (the same pixels the GPU gets).
Result<ImageD> readCpu(const std::string& file, const std::vector<std::pair<std::string, ParamValue>>& params,
                       const std::string& ocioConfig = {}) {
    Graph g(builtinNodes());
    EXPECT_TRUE(g.addNode("read", "r").ok());
    EXPECT_TRUE(g.setParam("r", "path", file).ok());
    for (const auto& [k, v] : params) EXPECT_TRUE(g.setParam("r", k, v).ok()) << k;
    g.settings().ocioConfig = ocioConfig;
    g.addOutput({"r", ""});
    auto plan = Plan::build(g);  // sizes (and so the header checks) first, as a render does
    if (!plan.ok()) return plan.error();
    auto r = evaluateReference(g);
    if (!r.ok()) return r.error();
    return r->at(0);
}

// Pixel p of `img` is (valueAt(p, k[0]), ..., ) with -1 = 0 and -2 = 1.
void expectChannels(const ImageD& img, std::array<int, 4> k) {
    for (int p = 0; p < img.width * img.height; ++p)
        for (int c = 0; c < 4; ++c) {
            double want = k[c] >= 0 ? double(valueAt(p, k[c])) : k[c] == -2 ? 1.0 : 0.0;
            EXPECT_EQ(img.pixels[std::size_t(p) * 4 + c], want) << "pixel " << p << " channel "
                                                                << "RGBA"[c];
        }
}

// ---------------------------------------------------------------------------------------------
// read: layers and parts

TEST(ExrLayers, ReadLayerByNameInOnePart) {
    ExrDir dir;
    const std::string file = dir.file("layers.exr");
    //                        0      1      2      3          4            5            6
    writeParts(file, 3, 2,
               {{"",
                 {"R", "G", "B", "A", "diffuse.B", "diffuse.G", "diffuse.R",
                  //  7       8      9     10      11       12
                  "N.X", "N.Y", "N.Z", "Z", "spec.A", "spec.r"}}});
    // OIIO reports the channels in file order: EXR sorts them by name, so look them up by name.
    auto in = OIIO::ImageInput::open(file);
    ASSERT_TRUE(in);
    OIIO::ImageSpec spec = in->spec();
    in->close();
    auto k = [&](const std::string& name) { return spec.channelindex(name); };
    // Values follow the file's channel order as OIIO wrote them: index into what OIIO reports.
    // writeParts numbered channels by our list, so map names to our list's indices instead.
    std::vector<std::string> ours = {"R",   "G",   "B",   "A", "diffuse.B", "diffuse.G", "diffuse.R",
                                     "N.X", "N.Y", "N.Z", "Z", "spec.A",    "spec.r"};
    auto id = [&](const std::string& name) { return int(std::find(ours.begin(), ours.end(), name) - ours.begin()); };
    ASSERT_GE(k("diffuse.R"), 0);

    auto diffuse = readCpu(file, {{"layer", std::string("diffuse")}});
    ASSERT_TRUE(diffuse.ok()) << diffuse.geterror();
    expectChannels(*diffuse, {id("diffuse.R"), id("diffuse.G"), id("diffuse.B"), -2});  // by suffix, opaque

    auto n = readCpu(file, {{"layer", std::string("N")}});
    ASSERT_TRUE(n.ok()) << n.geterror();
    expectChannels(*n, {id("N.X"), id("N.Y"), id("N.Z"), -2});  // X,Y,Z → R,G,B

    auto z = readCpu(file, {{"layer", std::string("Z")}});
    ASSERT_TRUE(z.ok()) << z.geterror();
    expectChannels(*z, {id("Z"), id("Z"), id("Z"), -2});  // a lone channel named like the layer

    auto spec1 = readCpu(file, {{"layer", std::string("spec")}});
    ASSERT_TRUE(spec1.ok()) << spec1.geterror();
    expectChannels(*spec1, {id("spec.r"), id("spec.r"), id("spec.r"), id("spec.A")});  // one colour channel + alpha

    auto main = readCpu(file, {});
    ASSERT_TRUE(main.ok()) << main.geterror();
    expectChannels(*main, {id("R"), id("G"), id("B"), id("A")});

    auto missing = readCpu(file, {{"layer", std::string("specular")}});
    ASSERT_FALSE(missing.ok());
    EXPECT_EQ(missing.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(missing.geterror(), "no layer \"specular\"")) << missing.geterror();
    EXPECT_TRUE(contains(missing.geterror(), "diffuse.R")) << missing.geterror();  // lists what there is

    auto both = readCpu(file, {{"layer", std::string("N")}, {"channels", std::string("N.X")}});
    ASSERT_FALSE(both.ok());
    EXPECT_TRUE(contains(both.geterror(), "either channels or layer")) << both.geterror();
}

TEST(ExrLayers, ReadLayersAndChannelsAcrossParts) {
    ExrDir dir;
    const std::string file = dir.file("parts.exr");
    // Channel numbering across parts: rgba 0-3, diffuse 4-6, spec (bare names) 7-9.
    writeParts(file, 2, 2,
               {{"rgba", {"R", "G", "B", "A"}},
                {"diffuse", {"diffuse.R", "diffuse.G", "diffuse.B"}},
                {"spec", {"R", "G", "B"}}});
    {
        auto in = OIIO::ImageInput::open(file);
        ASSERT_TRUE(in);
        ASSERT_TRUE(in->seek_subimage(2, 0)) << "OIIO must see three parts";
        EXPECT_EQ(in->spec().get_string_attribute("oiio:subimagename"), "spec");
    }
    // Values belong to channel names (EXR sorts channels by name in the file): map names to the
    // numbering used when writing.
    auto byName = [](int first, const std::vector<std::string>& names, const std::string& n) {
        return first + int(std::find(names.begin(), names.end(), n) - names.begin());
    };
    const std::vector<std::string> d = {"diffuse.R", "diffuse.G", "diffuse.B"}, rgb = {"R", "G", "B"};

    // A layer is found in whichever part holds it.
    auto diffuse = readCpu(file, {{"layer", std::string("diffuse")}});
    ASSERT_TRUE(diffuse.ok()) << diffuse.geterror();
    expectChannels(*diffuse, {byName(4, d, "diffuse.R"), byName(4, d, "diffuse.G"), byName(4, d, "diffuse.B"), -2});

    // Channels by name too.
    auto g = readCpu(file, {{"channels", std::string("diffuse.G")}});
    ASSERT_TRUE(g.ok()) << g.geterror();
    expectChannels(*g, {byName(4, d, "diffuse.G"), -1, -1, -2});

    // A part that keeps bare names is a layer by its part name, and can be named as a part.
    auto spec = readCpu(file, {{"layer", std::string("spec")}});
    ASSERT_TRUE(spec.ok()) << spec.geterror();
    expectChannels(*spec, {byName(7, rgb, "R"), byName(7, rgb, "G"), byName(7, rgb, "B"), -2});
    auto part = readCpu(file, {{"part", std::string("spec")}});
    ASSERT_TRUE(part.ok()) << part.geterror();
    expectChannels(*part, {byName(7, rgb, "R"), byName(7, rgb, "G"), byName(7, rgb, "B"), -2});
    auto sub = readCpu(file, {{"subimage", std::int64_t(2)}});
    ASSERT_TRUE(sub.ok()) << sub.geterror();
    expectChannels(*sub, {byName(7, rgb, "R"), byName(7, rgb, "G"), byName(7, rgb, "B"), -2});

    // Default: the first part's R,G,B,A.
    auto main = readCpu(file, {});
    ASSERT_TRUE(main.ok()) << main.geterror();
    expectChannels(*main, {0, 1, 2, 3});

    // A part given explicitly is the only one searched; errors name the parts.
    auto wrongPart = readCpu(file, {{"part", std::string("rgba")}, {"layer", std::string("diffuse")}});
    ASSERT_FALSE(wrongPart.ok());
    EXPECT_TRUE(contains(wrongPart.geterror(), "part 0 \"rgba\"")) << wrongPart.geterror();
    auto noPart = readCpu(file, {{"part", std::string("nope")}});
    ASSERT_FALSE(noPart.ok());
    EXPECT_EQ(noPart.error().kind, ErrorKind::Input);
    EXPECT_TRUE(contains(noPart.geterror(), "\"diffuse\"")) << noPart.geterror();
    auto noChannel = readCpu(file, {{"channels", std::string("P.X")}});
    ASSERT_FALSE(noChannel.ok());
    EXPECT_TRUE(contains(noChannel.geterror(), "in any part")) << noChannel.geterror();
    EXPECT_TRUE(contains(noChannel.geterror(), "part 1 \"diffuse\": ")) << noChannel.geterror();
}

// ---------------------------------------------------------------------------------------------
// write_layers and header attributes (GPU)

gpu::Backend& backend() { return test::testBackend(); }

// p0..p3 patterns into write_layers "w" (in = p0, layer1..3 = p1..p3).
Graph layersGraph(const std::string& path, const std::string& layersJson,
                  const std::vector<std::pair<std::string, ParamValue>>& params = {}) {
    Graph g(test::testNodes());
    for (int i = 0; i < 4; ++i) {
        std::string id = "p" + std::to_string(i);
        EXPECT_TRUE(g.addNode("pattern", id).ok());
        EXPECT_TRUE(g.setParam(id, "seed", std::int64_t(11 + i)).ok());
        EXPECT_TRUE(g.setParam(id, "width", std::int64_t(16)).ok());
        EXPECT_TRUE(g.setParam(id, "height", std::int64_t(12)).ok());
    }
    EXPECT_TRUE(g.addNode("write_layers", "w").ok());
    EXPECT_TRUE(g.setParam("w", "path", path).ok());
    Status s = g.setParam("w", "layers", JsonText{layersJson});
    EXPECT_TRUE(s.ok()) << (s.ok() ? "" : s.geterror());
    for (const auto& [k, v] : params) EXPECT_TRUE(g.setParam("w", k, v).ok()) << k;
    EXPECT_TRUE(g.connect({"p0"}, "w", "in").ok());
    for (int i = 1; i < 4; ++i)
        EXPECT_TRUE(g.connect({"p" + std::to_string(i)}, "w", "layer" + std::to_string(i)).ok());
    return g;
}

struct Part {
    OIIO::ImageSpec spec;
    std::vector<float> pixels;
    float at(int p, const std::string& channel) const {
        int c = spec.channelindex(channel);
        EXPECT_GE(c, 0) << channel;
        return c < 0 ? NAN : pixels[std::size_t(p) * spec.nchannels + c];
    }
};

std::vector<Part> readParts(const std::string& file) {
    std::vector<Part> parts;
    auto in = OIIO::ImageInput::open(file);
    EXPECT_TRUE(in) << OIIO::geterror();
    if (!in) return parts;
    for (int s = 0; in->seek_subimage(s, 0); ++s) {
        Part p;
        p.spec = in->spec();
        p.pixels.resize(std::size_t(p.spec.width) * p.spec.height * p.spec.nchannels);
        EXPECT_TRUE(in->read_image(s, 0, 0, p.spec.nchannels, OIIO::TypeDesc::FLOAT, p.pixels.data()))
            << in->geterror();
        parts.push_back(std::move(p));
    }
    return parts;
}

float asHalf(float v) { return float(Imath::half(v)); }

GPU_TEST(ExrLayersGpu, WriteLayersRoundTripNamesTypesCompressionAndHeader) {
    ExrDir dir;
    const std::string file = dir.file("layers.exr");
    Graph g = layersGraph(file,
                          R"(["diffuse", {"name": "N", "channels": "xyz", "pixel_type": "float"},
                              {"name": "Z", "channels": "mono", "pixel_type": "float"}])",
                          {{"compression", std::string("piz")}});
    Evaluator ev(backend());
    Status st = ev.evaluate(g);
    ASSERT_TRUE(st.ok()) << st.geterror();

    auto parts = readParts(file);
    ASSERT_EQ(parts.size(), 1u);
    const Part& p = parts[0];
    std::vector<std::string> names(p.spec.channelnames.begin(), p.spec.channelnames.end());
    std::sort(names.begin(), names.end());
    EXPECT_EQ(names, (std::vector<std::string>{"A", "B", "G", "N.X", "N.Y", "N.Z", "R", "Z", "diffuse.A", "diffuse.B",
                                               "diffuse.G", "diffuse.R"}));
    for (int c = 0; c < p.spec.nchannels; ++c) {
        const std::string& n = p.spec.channelnames[c];
        const bool isFloat = n == "Z" || n.rfind("N.", 0) == 0;
        EXPECT_EQ(p.spec.channelformat(c), isFloat ? OIIO::TypeDesc::FLOAT : OIIO::TypeDesc::HALF) << n;
    }
    EXPECT_EQ(p.spec.get_string_attribute("compression"), "piz");
    EXPECT_EQ(p.spec.get_string_attribute("gouache/version"), GOUACHE_VERSION);
    EXPECT_EQ(p.spec.alpha_channel, p.spec.channelindex("A"));

    // The header names the content: the hash of the written inputs in port order.
    const Plan& plan = *ev.lastPlan();
    Hasher h;
    h.str("gouache-write-layers");
    for (int port = 0; port < 9; ++port) {
        std::uint64_t v = 0;
        if (port < 4) v = valueHash(plan.nodeHashes[std::size_t(g.indexOf("p" + std::to_string(port)))], 0);
        h.u64(v);
    }
    EXPECT_EQ(p.spec.get_string_attribute("gouache/graph_hash"), hashToHex(h.digest()));

    // Pixels: half layers rounded once, float layers exact.
    const ImageF p0 = test::patternImage({16, 12}, 11), p1 = test::patternImage({16, 12}, 12),
                 p2 = test::patternImage({16, 12}, 13), p3 = test::patternImage({16, 12}, 14);
    for (int px = 0; px < 16 * 12; ++px) {
        for (int c = 0; c < 4; ++c) {
            EXPECT_EQ(p.at(px, std::string(1, "RGBA"[c])), asHalf(p0.pixels[px * 4 + c]));
            EXPECT_EQ(p.at(px, std::string("diffuse.") + "RGBA"[c]), asHalf(p1.pixels[px * 4 + c]));
        }
        for (int c = 0; c < 3; ++c) EXPECT_EQ(p.at(px, std::string("N.") + "XYZ"[c]), p2.pixels[px * 4 + c]);
        EXPECT_EQ(p.at(px, "Z"), p3.pixels[px * 4]);
    }

    // And `read` takes the layers back by name.
    auto n = readCpu(file, {{"layer", std::string("N")}});
    ASSERT_TRUE(n.ok()) << n.geterror();
    for (int px = 0; px < 16 * 12; ++px) {
        for (int c = 0; c < 3; ++c) EXPECT_EQ(n->pixels[px * 4 + c], double(p2.pixels[px * 4 + c]));
        EXPECT_EQ(n->pixels[px * 4 + 3], 1.0);
    }
    auto d = readCpu(file, {{"layer", std::string("diffuse")}});
    ASSERT_TRUE(d.ok()) << d.geterror();
    for (int i = 0; i < 16 * 12 * 4; ++i) EXPECT_EQ(d->pixels[i], double(asHalf(p1.pixels[i])));
}

GPU_TEST(ExrLayersGpu, WriteLayersMultipartNamesEachPart) {
    ExrDir dir;
    const std::string file = dir.file("parts.exr");
    Graph g = layersGraph(
        file, R"(["diffuse", {"name": "P", "channels": "xyz"}, {"name": "depth", "channels": "mono"}])",
        {{"multipart", true}, {"pixel_type", std::string("float")}, {"compression", std::string("dwaa:45")}});
    Evaluator ev(backend());
    Status st = ev.evaluate(g);
    ASSERT_TRUE(st.ok()) << st.geterror();
    auto parts = readParts(file);
    ASSERT_EQ(parts.size(), 4u);
    std::vector<std::string> names;
    for (const auto& p : parts) {
        names.push_back(p.spec.get_string_attribute("oiio:subimagename"));
        EXPECT_EQ(p.spec.format, OIIO::TypeDesc::FLOAT);
        // OIIO stores a one-channel part with zip whatever DWA was asked for (measured, OIIO 2.4).
        if (p.spec.nchannels >= 3)
            EXPECT_TRUE(contains(p.spec.get_string_attribute("compression"), "dwaa"))
                << p.spec.get_string_attribute("compression");
        EXPECT_FALSE(p.spec.get_string_attribute("gouache/graph_hash").empty());
    }
    EXPECT_EQ(names, (std::vector<std::string>{"rgba", "diffuse", "P", "depth"}));
    EXPECT_EQ(parts[1].spec.channelindex("diffuse.G") >= 0, true);
    EXPECT_EQ(parts[3].spec.nchannels, 1);
    EXPECT_EQ(parts[3].spec.channelnames[0], "depth");

    // read finds a layer in its part.
    auto p = readCpu(file, {{"layer", std::string("P")}});
    ASSERT_TRUE(p.ok()) << p.geterror();
    auto d = readCpu(file, {{"part", std::string("depth")}});
    ASSERT_TRUE(d.ok()) << d.geterror();
}

TEST(ExrLayers, WriteLayersSchemaAndLinkChecks) {
    ExrDir dir;
    Graph g(test::testNodes());
    ASSERT_TRUE(g.addNode("write_layers", "w").ok());
    // The schema checks layers and compression at load.
    Status bad = g.setParam("w", "layers", JsonText{R"([{"name": "N", "channels": "uvw"}])"});
    ASSERT_FALSE(bad.ok());
    EXPECT_TRUE(contains(bad.geterror(), "uvw")) << bad.geterror();
    EXPECT_FALSE(g.setParam("w", "layers", JsonText{R"(["a", "a"])"}).ok());
    EXPECT_FALSE(g.setParam("w", "layers", JsonText{R"({"a": 1})"}).ok());
    Status badZip = g.setParam("w", "compression", std::string("zipp"));
    ASSERT_FALSE(badZip.ok());
    EXPECT_TRUE(contains(badZip.geterror(), "dwab")) << badZip.geterror();  // lists the names
    EXPECT_FALSE(g.setParam("w", "compression", std::string("lzw")).ok());  // not an EXR compression
    EXPECT_FALSE(g.setParam("w", "compression", std::string("piz:3")).ok());
    EXPECT_TRUE(g.setParam("w", "compression", std::string("dwab:100")).ok());
    ASSERT_TRUE(g.addNode("write", "w2").ok());
    EXPECT_TRUE(g.setParam("w2", "compression", std::string("lzw")).ok());  // TIFF
    EXPECT_FALSE(g.setParam("w2", "compression", std::string("lzma")).ok());

    auto planError = [&](Graph& graph) {
        auto p = Plan::build(graph);
        return p.ok() ? std::string() : p.geterror();
    };
    Graph named = layersGraph(dir.file("a.exr"), R"(["diffuse", "N"])");  // layer3 connected, unnamed
    EXPECT_TRUE(contains(planError(named), "layer3 is connected")) << planError(named);
    Graph unlinked = layersGraph(dir.file("a.exr"), R"(["a", "b", "c"])");
    ASSERT_TRUE(unlinked.disconnect("w", "layer2").ok());
    EXPECT_TRUE(contains(planError(unlinked), "layer2, which is not connected")) << planError(unlinked);
    Graph sizes = layersGraph(dir.file("a.exr"), R"(["a", "b", "c"])");
    ASSERT_TRUE(sizes.setParam("p2", "width", std::int64_t(8)).ok());
    EXPECT_TRUE(contains(planError(sizes), "one size")) << planError(sizes);
    Graph png = layersGraph(dir.file("a.png"), R"(["a", "b", "c"])");
    EXPECT_TRUE(contains(planError(png), ".exr")) << planError(png);
    Graph clash = layersGraph(dir.file("a.exr"), R"(["a", {"name": "R", "channels": "mono"}, "c"])");
    EXPECT_TRUE(contains(planError(clash), "twice")) << planError(clash);
}

GPU_TEST(ExrLayersGpu, WriteStampsVersionAndInputHash) {
    ExrDir dir;
    const std::string file = dir.file("out.exr");
    Graph g(test::testNodes());
    ASSERT_TRUE(g.addNode("pattern", "p").ok());
    ASSERT_TRUE(g.setParam("p", "width", std::int64_t(8)).ok());
    ASSERT_TRUE(g.setParam("p", "height", std::int64_t(8)).ok());
    ASSERT_TRUE(g.addNode("write", "w").ok());
    ASSERT_TRUE(g.setParam("w", "path", file).ok());
    ASSERT_TRUE(g.setParam("w", "datatype", std::string("float")).ok());
    ASSERT_TRUE(g.setParam("w", "compression", std::string("zips")).ok());
    ASSERT_TRUE(g.connect({"p"}, "w", "in").ok());
    Evaluator ev(backend());
    Status st = ev.evaluate(g);
    ASSERT_TRUE(st.ok()) << st.geterror();
    auto parts = readParts(file);
    ASSERT_EQ(parts.size(), 1u);
    const auto& spec = parts[0].spec;
    EXPECT_EQ(spec.get_string_attribute("gouache/version"), GOUACHE_VERSION);
    EXPECT_EQ(spec.get_string_attribute("compression"), "zips");
    const std::uint64_t want = valueHash(ev.lastPlan()->nodeHashes[std::size_t(g.indexOf("p"))], 0);
    EXPECT_EQ(spec.get_string_attribute("gouache/graph_hash"), hashToHex(want));
    EXPECT_EQ(spec.format, OIIO::TypeDesc::FLOAT);
}

// ---------------------------------------------------------------------------------------------
// colour spaces

std::string testConfig() { return std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio/config.ocio"; }

// OCIO's CPU processor on straight RGB, premultiplied afterwards: the independent expectation.
std::vector<float> ocioCpu(const std::string& src, const std::string& dst, std::vector<float> rgb) {
    auto cfg = color::OCIO::Config::CreateFromFile(testConfig().c_str());
    // The same optimisation as the nodes (exact log/exp/pow; see nodes/color/Ocio.h).
    auto cpu = cfg->getProcessor(src.c_str(), dst.c_str())
                   ->getOptimizedCPUProcessor(color::OCIO::BIT_DEPTH_F32, color::OCIO::BIT_DEPTH_F32,
                                              color::ocioOptimization());
    color::OCIO::PackedImageDesc desc(rgb.data(), long(rgb.size() / 3), 1, 3);
    cpu->apply(desc);
    return rgb;
}

TEST(ExrLayers, ReadColorspaceConvertsToSceneLinearLikeOcio) {
    ExrDir dir;
    const std::string file = dir.file("srgb.exr");
    // Premultiplied values whose colour is sRGB-encoded: the file's colour space.
    const int n = 6;
    std::vector<float> straight = {0.0f,  0.2f,  0.5f, 0.04f, 0.9f, 1.0f, 0.3f,  0.6f, 0.1f,
                                   0.75f, 0.25f, 0.5f, 0.8f,  0.1f, 0.3f, 0.02f, 0.7f, 0.95f};
    std::vector<float> alpha = {1.0f, 0.5f, 0.25f, 1.0f, 0.0f, 0.8f};
    std::vector<float> px;
    for (int p = 0; p < n; ++p) {
        for (int c = 0; c < 3; ++c) px.push_back(straight[p * 3 + c] * alpha[p]);
        px.push_back(alpha[p]);
    }
    auto out = OIIO::ImageOutput::create(file);
    OIIO::ImageSpec spec(n, 1, 4, OIIO::TypeDesc::FLOAT);
    spec.alpha_channel = 3;
    ASSERT_TRUE(out->open(file, spec));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, px.data()));
    ASSERT_TRUE(out->close());

    auto img = readCpu(file, {{"colorspace", std::string("sRGB")}}, testConfig());
    ASSERT_TRUE(img.ok()) << img.geterror();
    // The straight colour recovered from the premultiplied file, as float, then OCIO.
    std::vector<float> un;
    for (int p = 0; p < n; ++p)
        for (int c = 0; c < 3; ++c)
            un.push_back(alpha[p] > 0 ? float(double(px[p * 4 + c]) / alpha[p]) : px[p * 4 + c]);
    std::vector<float> lin = ocioCpu("sRGB", "linear", un);
    double worst = 0;
    for (int p = 0; p < n; ++p) {
        for (int c = 0; c < 3; ++c) {
            double want = alpha[p] > 0 ? double(lin[p * 3 + c]) * alpha[p] : px[p * 4 + c];  // alpha 0 passes
            worst = std::max(worst, std::abs(img->pixels[p * 4 + c] - want));
        }
        EXPECT_EQ(img->pixels[p * 4 + 3], alpha[p]);
    }
    std::printf("read colorspace sRGB -> linear vs OCIO CPU: max abs error %.3g\n", worst);
    EXPECT_LE(worst, 1e-6);
    EXPECT_GT(std::abs(img->pixels[4] - px[4]), 0.01);  // it did convert

    // Unknown spaces list what the config has; no config is an Input error.
    auto bad = readCpu(file, {{"colorspace", std::string("Rec.2020")}}, testConfig());
    ASSERT_FALSE(bad.ok());
    EXPECT_TRUE(contains(bad.geterror(), "ACEScg")) << bad.geterror();
    if (!std::getenv("OCIO")) {
        auto none = readCpu(file, {{"colorspace", std::string("sRGB")}});
        ASSERT_FALSE(none.ok());
        EXPECT_EQ(none.error().kind, ErrorKind::Input);
        EXPECT_TRUE(contains(none.geterror(), "$OCIO")) << none.geterror();
    }
}

GPU_TEST(ExrLayersGpu, WriteColorspaceConvertsFromSceneLinearLikeOcio) {
    ExrDir dir;
    const std::string file = dir.file("acescg.exr");
    Graph g(test::testNodes());
    g.settings().ocioConfig = testConfig();
    ASSERT_TRUE(g.addNode("pattern", "p").ok());
    ASSERT_TRUE(g.setParam("p", "width", std::int64_t(16)).ok());
    ASSERT_TRUE(g.setParam("p", "height", std::int64_t(8)).ok());
    ASSERT_TRUE(g.addNode("write", "w").ok());
    ASSERT_TRUE(g.setParam("w", "path", file).ok());
    ASSERT_TRUE(g.setParam("w", "datatype", std::string("float")).ok());
    ASSERT_TRUE(g.setParam("w", "colorspace", std::string("ACEScg")).ok());
    ASSERT_TRUE(g.connect({"p"}, "w", "in").ok());
    Evaluator ev(backend());
    Status st = ev.evaluate(g);
    ASSERT_TRUE(st.ok()) << st.geterror();

    const ImageF src = test::patternImage({16, 8}, 1);
    std::vector<float> un;
    for (int p = 0; p < 16 * 8; ++p) {
        const float a = src.pixels[p * 4 + 3];
        for (int c = 0; c < 3; ++c)
            un.push_back(a > 0 ? float(double(src.pixels[p * 4 + c]) / a) : src.pixels[p * 4 + c]);
    }
    std::vector<float> want = ocioCpu("linear", "ACEScg", un);
    auto parts = readParts(file);
    ASSERT_EQ(parts.size(), 1u);
    EXPECT_EQ(parts[0].spec.get_string_attribute("gouache/colorspace"), "ACEScg");
    double worst = 0;
    int converted = 0;
    for (int p = 0; p < 16 * 8; ++p) {
        const float a = src.pixels[p * 4 + 3];
        for (int c = 0; c < 3; ++c) {
            double w = a > 0 ? double(want[p * 3 + c]) * a : src.pixels[p * 4 + c];
            double got = parts[0].at(p, std::string(1, "RGB"[c]));
            worst = std::max(worst, std::abs(got - w) / std::max(1.0, std::abs(w)));
            if (std::abs(got - src.pixels[p * 4 + c]) > 1e-3) ++converted;
        }
        EXPECT_EQ(parts[0].at(p, "A"), a);
    }
    std::printf("write colorspace linear -> ACEScg vs OCIO CPU: max rel error %.3g\n", worst);
    EXPECT_LE(worst, 1e-6);
    EXPECT_GT(converted, 16);
}

}  // namespace
}  // namespace gouache
