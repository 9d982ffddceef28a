// The colour family: gamma, degamma and srgb against their fp64 formulas; ocio's GPU path against
// OpenColorIO's own CPU processor; the LUT textures the GPU layer gained for OCIO; and the errors
// a user sees for a missing config or a misspelt colour space.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/color/Ocio.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;
namespace fs = std::filesystem;
namespace OCIO = OCIO_NAMESPACE;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

const std::string kOcioDir = std::string(GOUACHE_SOURCE_DIR) + "/tests/data/ocio";
const std::string kConfig = kOcioDir + "/config.ocio";

// Test images by index, served by the `pixels` node below.
std::vector<ImageF>& images() {
    static std::vector<ImageF> v;
    return v;
}
std::int64_t addImage(ImageF img) {
    images().push_back(std::move(img));
    return std::int64_t(images().size() - 1);
}

// The built-ins plus `pixels` (one of images(), exact in float; its fp64 value is the same floats).
const NodeRegistry& colorTestNodes() {
    static const NodeRegistry registry = [] {
        NodeRegistry r;
        registerBuiltinNodes(r);
        NodeType t;
        t.name = "pixels";
        t.family = "test";
        t.description = "a fixed test image (tests only)";
        t.params = {intParam("index", 0, 0, 1e6, "which of images()")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            return std::vector<Size>{images().at(std::size_t(c.params.getInt("index"))).size()};
        };
        t.hashExtra = [](const ParamSet& ps, const GraphSettings&, const std::string&, Hasher& h) {
            const ImageF& img = images().at(std::size_t(ps.getInt("index")));
            h.bytes(img.pixels.data(), img.pixels.size() * sizeof(float));
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), images().at(std::size_t(c.params().getInt("index"))));
        };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{images().at(std::size_t(c.params.getInt("index"))).cast<double>()};
        };
        r.add(std::move(t));
        return r;
    }();
    return registry;
}

// 64x64 premultiplied ramp: straight colour from lo to hi along x (channels offset from each
// other), alpha from 1/64 to 1 down y, with a row of alpha 0 (zero colour) and a row of alpha 0
// holding colour (additive light).
ImageF ramp(double lo, double hi) {
    ImageF img(64, 64);
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x) {
            float* p = img.at(x, y);
            float a = float(y + 1) / 64.0f;
            for (int k = 0; k < 3; ++k) {
                double t = std::fmod(double(x) / 63.0 + 0.29 * k, 1.0);
                double v = lo + (hi - lo) * t;
                p[k] = float(v) * a;
            }
            if (y == 10) {
                for (int k = 0; k < 3; ++k) p[k] = 0.0f;
                a = 0.0f;
            }
            if (y == 20) a = 0.0f;
            p[3] = a;
        }
    return img;
}

std::int64_t patternIndex() {
    static std::int64_t i = addImage(test::patternImage({64, 64}, 7));
    return i;
}

// pixels → node `n` of `type`; returns the graph ready for checkAgainstReference(g, "n", type).
Graph chain(std::int64_t image, const std::string& type,
            const std::vector<std::pair<std::string, ParamValue>>& params) {
    Graph g(colorTestNodes());
    g.settings().size = {64, 64};
    EXPECT_TRUE(g.addNode("pixels", "src").ok());
    EXPECT_TRUE(g.setParam("src", "index", image).ok());
    EXPECT_TRUE(g.addNode(type, "n").ok());
    for (const auto& [name, value] : params) {
        Status s = g.setParam("n", name, value);
        EXPECT_TRUE(s.ok()) << name << ": " << (s.ok() ? "" : s.geterror());
    }
    EXPECT_TRUE(g.connect({"src"}, "n", "in").ok());
    return g;
}

Result<ImageF> renderFloat(const Graph& g, const std::string& output = "n") {
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {PortRef::parse(output)});
    if (!st.ok()) return st.error();
    return ev.read(PortRef::parse(output));
}

// Runs the test over the ramp and the pattern; returns the worst fp32 / fp16 relative errors seen.
std::pair<double, double> checkBoth(std::int64_t rampImage, const std::string& type,
                                    const std::vector<std::pair<std::string, ParamValue>>& params) {
    double f32 = 0, f16 = 0;
    for (std::int64_t img : {rampImage, patternIndex()}) {
        Graph g = chain(img, type, params);
        for (const auto& r : test::checkAgainstReference(g, "n", type))
            (r.format == gpu::Format::RGBA32F ? f32 : f16) =
                std::max(r.format == gpu::Format::RGBA32F ? f32 : f16, r.error.maxRel);
    }
    std::string label = type;
    for (const auto& [name, value] : params)
        if (name != "config" && name != "file") label += " " + name + "=" + paramValueToString(value);
    std::printf("[measured] %-60s fp32 max rel %.2g  fp16 max rel %.2g\n", label.c_str(), f32, f16);
    return {f32, f16};
}

// The film-stock response make_luts.py wrote into film-stock.cube (keep the two in step).
std::array<double, 3> film(double r, double g, double b) {
    const double r1 = 0.82 * r + 0.13 * g + 0.05 * b;
    const double g1 = 0.08 * r + 0.80 * g + 0.12 * b;
    const double b1 = 0.04 * r + 0.16 * g + 0.80 * b;
    auto curve = [](double x) { return 0.55 * x * x * (3.0 - 2.0 * x) + 0.45 * x; };
    const double l = (r1 + g1 + b1) / 3.0;
    const double warm = 0.12 * l * (1.0 - l);
    std::array<double, 3> out{curve(r1) + warm, curve(g1), curve(b1) - warm};
    for (double& v : out) v = 0.015 + 0.97 * std::min(1.0, std::max(0.0, v));
    return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// grade

GPU_TEST(ColorGrade, MatchesReferenceOnRampAndPattern) {
    static const std::int64_t r = addImage(ramp(-0.5, 2.0));
    using V = std::vector<double>;
    const std::vector<std::vector<std::pair<std::string, ParamValue>>> settings = {
        {{"blackpoint", V{0.1, 0.05, 0.0}},
         {"whitepoint", V{0.9, 1.2, 0.8}},
         {"lift", V{0.02, 0.0, 0.1}},
         {"gain", V{1.1, 0.9, 1.3}}},
        {{"multiply", V{1.5, 0.7, 1.0}}, {"offset", V{-0.05, 0.1, 0.0}}, {"gamma", V{2.2, 1.0, 0.6}}},
        {{"lift", V{0.1, 0.1, 0.1}}, {"gamma", V{1.8, 1.8, 1.8}}, {"clamp_black", true}, {"clamp_white", true}},
        {{"gain", V{2.0, 2.0, 2.0}}, {"gamma", V{0.8, 0.8, 0.8}}, {"premultiplied", false}},
    };
    for (const auto& s : settings) {
        auto [f32, f16] = checkBoth(r, "grade", s);
        EXPECT_GT(f32 + f16, 0.0) << "the grade ran";
    }
}

GPU_TEST(ColorGrade, MapsBlackAndWhitePointsAndLeavesTransparentPixels) {
    ImageF img(4, 1);
    const float px[4][4] = {{0.1f, 0.1f, 0.1f, 1.0f},     // the blackpoint
                            {0.45f, 0.45f, 0.45f, 0.5f},  // straight 0.9: the whitepoint
                            {0.0f, 0.0f, 0.0f, 0.0f},     // transparent
                            {-0.2f, 2.0f, 0.5f, 1.0f}};   // below and above the range
    for (int x = 0; x < 4; ++x)
        for (int k = 0; k < 4; ++k) img.at(x, 0)[k] = px[x][k];
    const std::int64_t i = addImage(img);
    using V = std::vector<double>;
    Graph g = chain(i, "grade",
                    {{"blackpoint", V{0.1, 0.1, 0.1}},
                     {"whitepoint", V{0.9, 0.9, 0.9}},
                     {"lift", V{0.2, 0.2, 0.2}},
                     {"gain", V{0.8, 0.8, 0.8}}});
    auto out = renderFloat(g);
    ASSERT_TRUE(out.ok()) << out.geterror();
    for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(out->at(0, 0)[k], 0.2, 1e-6);
        EXPECT_NEAR(out->at(1, 0)[k], 0.8 * 0.5, 1e-6);  // re-premultiplied
        EXPECT_EQ(out->at(2, 0)[k], 0.0f) << "lift does not light transparent pixels";
    }
    EXPECT_NEAR(out->at(3, 0)[0], 0.2 + 0.75 * (-0.3), 1e-6);  // linear beyond the points
    EXPECT_NEAR(out->at(3, 0)[1], 0.2 + 0.75 * 1.9, 1e-6);
    EXPECT_EQ(out->at(1, 0)[3], 0.5f);
    must(g.setParam("n", "clamp_black", true));
    must(g.setParam("n", "clamp_white", true));
    out = renderFloat(g);
    ASSERT_TRUE(out.ok());
    EXPECT_EQ(out->at(3, 0)[0], 0.0f);
    EXPECT_EQ(out->at(3, 0)[1], 1.0f);
    // gamma acts on positive values only: v^(1/2) of 0.25 straight, negatives as they are.
    Graph gm = chain(i, "grade", {{"gamma", V{2.0, 2.0, 2.0}}, {"offset", V{-0.2, 0.15, -0.25}}});
    auto o2 = renderFloat(gm);
    ASSERT_TRUE(o2.ok());
    EXPECT_NEAR(o2->at(3, 0)[0], -0.4, 1e-6);
    EXPECT_NEAR(o2->at(3, 0)[1], std::sqrt(2.15), 1e-6);
    EXPECT_NEAR(o2->at(3, 0)[2], 0.5, 1e-6);
}

// NaN under the clamps, the same on the GPU and in the reference: clamp_black makes it 0,
// clamp_white alone keeps it (the shader's selects must not become min/max).
GPU_TEST(ColorGrade, NanUnderTheClampsMatchesTheReference) {
    ImageF img(2, 1);
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float px[2][4] = {{nan, 2.0f, 0.5f, 1.0f}, {0.25f, nan, -1.0f, 1.0f}};
    for (int x = 0; x < 2; ++x)
        for (int k = 0; k < 4; ++k) img.at(x, 0)[k] = px[x][k];
    const std::int64_t i = addImage(img);
    for (auto [black, white] : {std::pair{false, true}, std::pair{true, false}, std::pair{true, true}}) {
        SCOPED_TRACE(std::string("clamp_black ") + (black ? "on" : "off") + ", clamp_white " + (white ? "on" : "off"));
        Graph g = chain(i, "grade",
                        {{"gain", std::vector<double>{1.5, 1.5, 1.5}},
                         {"clamp_black", black},
                         {"clamp_white", white},
                         {"premultiplied", false}});
        g.addOutput({"n"});
        auto gpu = renderFloat(g);
        ASSERT_TRUE(gpu.ok()) << gpu.geterror();
        auto ref = evaluateReference(g);
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        for (std::size_t k = 0; k < gpu->pixels.size(); ++k) {
            const double r = (*ref)[0].pixels[k];
            if (std::isnan(r)) EXPECT_TRUE(std::isnan(gpu->pixels[k])) << k;
            else EXPECT_NEAR(gpu->pixels[k], r, 1e-6) << k;
        }
        EXPECT_EQ(std::isnan(gpu->at(0, 0)[0]), !black) << "NaN: 0 under clamp_black, else kept";
    }
}

TEST(ColorGrade, IdentityFoldsAndEqualPointsAreAnInvalidGraph) {
    Graph g = chain(patternIndex(), "grade", {});
    g.addOutput({"n"});
    auto plan = Plan::build(g);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    bool folded = false;
    for (const auto& s : plan->skipped)
        folded = folded || (g.nodes()[s.node].id == "n" && s.reason == SkipReason::Folded);
    EXPECT_TRUE(folded) << "the default grade is the identity: no pass";
    must(g.setParam("n", "offset", std::vector<double>{0.0, 0.0, 0.01}));
    plan = Plan::build(g);
    ASSERT_TRUE(plan.ok());
    EXPECT_TRUE(plan->skipped.empty());

    must(g.setParam("n", "whitepoint", std::vector<double>{1.0, 0.5, 1.0}));
    must(g.setParam("n", "blackpoint", std::vector<double>{0.0, 0.5, 0.0}));
    auto bad = Plan::build(g);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().kind, ErrorKind::InvalidGraph);
    EXPECT_NE(bad.geterror().find("/nodes/n"), std::string::npos) << bad.geterror();
    EXPECT_NE(bad.geterror().find("channel g"), std::string::npos) << bad.geterror();
}

GPU_TEST(ColorGrade, FusesWithTheColourNodesAroundIt) {
    Graph g = chain(patternIndex(), "grade",
                    {{"gain", std::vector<double>{1.2, 1.0, 0.9}}, {"gamma", std::vector<double>{1.4, 1.4, 1.4}}});
    must(g.addNode("srgb", "enc"));
    must(g.setParam("enc", "direction", std::string("to-srgb")));
    must(g.connect({"n"}, "enc", "in"));
    g.addOutput({"enc"});
    Evaluator fused(test::testBackend()), plain(test::testBackend(), test::unfused());
    must(fused.evaluate(g));
    must(plain.evaluate(g));
    EXPECT_EQ(fused.lastStats().passes, 1u);
    EXPECT_EQ(plain.lastStats().passes, 2u);
    ImageF a = *fused.read({"enc"}), b = *plain.read({"enc"});
    double worst = 0;
    for (std::size_t k = 0; k < a.pixels.size(); ++k)
        worst = std::max(worst, double(std::abs(a.pixels[k] - b.pixels[k])));
    EXPECT_LE(worst, 1e-6);
}

// ---------------------------------------------------------------------------------------------
// gamma, degamma, srgb

// ---------------------------------------------------------------------------------------------
// invert

GPU_TEST(ColorInvert, MatchesReferenceOnRampAndPattern) {
    static const std::int64_t r = addImage(ramp(-2.0, 4.0));
    for (bool premultiplied : {true, false}) {
        SCOPED_TRACE(std::string("premultiplied ") + (premultiplied ? "on" : "off"));
        checkBoth(r, "invert", {{"premultiplied", premultiplied}});
    }
}

// The complement under alpha, exactly: alpha − c premultiplied (a straight colour's 1 − c/alpha),
// transparent stays transparent, alpha passes through; 1 − c on the stored values otherwise. And
// twice is the identity.
GPU_TEST(ColorInvert, IsTheComplementUnderAlphaAndItsOwnInverse) {
    ImageF img(3, 1);
    const float px[3][4] = {{0.25f, 0.125f, 0.0f, 0.5f}, {0.0f, 0.0f, 0.0f, 0.0f}, {0.75f, 1.0f, 0.5f, 1.0f}};
    for (int x = 0; x < 3; ++x)
        for (int c = 0; c < 4; ++c) img.pixels[std::size_t(x) * 4 + c] = px[x][c];
    const std::int64_t i = addImage(img);
    for (bool premultiplied : {true, false}) {
        Graph g = chain(i, "invert", {{"premultiplied", premultiplied}});
        g.settings().size = {3, 1};
        auto out = renderFloat(g);
        ASSERT_TRUE(out.ok()) << out.geterror();
        for (int x = 0; x < 3; ++x)
            for (int c = 0; c < 4; ++c) {
                const float want = c == 3 ? px[x][3] : (premultiplied ? px[x][3] : 1.0f) - px[x][c];
                EXPECT_EQ(out->pixels[std::size_t(x) * 4 + c], want) << "pixel " << x << " channel " << c;
            }
        // Twice: the identity.
        ASSERT_TRUE(g.addNode("invert", "n2").ok());
        ASSERT_TRUE(g.setParam("n2", "premultiplied", premultiplied).ok());
        ASSERT_TRUE(g.connect({"n"}, "n2", "in").ok());
        auto twice = renderFloat(g, "n2");
        ASSERT_TRUE(twice.ok()) << twice.geterror();
        EXPECT_EQ(twice->pixels, img.pixels);
    }
}

GPU_TEST(ColorGamma, MatchesReferenceOnRampAndPattern) {
    static const std::int64_t r = addImage(ramp(-2.0, 4.0));
    for (bool invert : {false, true})
        for (bool premultiplied : {true, false}) {
            SCOPED_TRACE(std::string("invert ") + (invert ? "on" : "off") + ", premultiplied " +
                         (premultiplied ? "on" : "off"));
            checkBoth(
                r, "gamma",
                {{"gamma", std::vector<double>{2.2, 1.8, 0.45}}, {"invert", invert}, {"premultiplied", premultiplied}});
        }
    checkBoth(r, "degamma", {});
    checkBoth(r, "degamma", {{"gamma", 2.6}});
}

GPU_TEST(ColorGamma, WorksOnUnpremultipliedColourAndMirrorsNegatives) {
    ImageF img(4, 1);
    const float px[4][4] = {{0.25f, 0.25f, 0.25f, 0.5f},  // straight 0.5
                            {-0.5f, 0.5f, 0.0f, 1.0f},    // negative: mirrored
                            {0.3f, 0.0f, 0.0f, 0.0f},     // additive light: curve on the stored value
                            {0.0f, 0.0f, 0.0f, 0.0f}};
    for (int x = 0; x < 4; ++x)
        for (int k = 0; k < 4; ++k) img.at(x, 0)[k] = px[x][k];
    const std::int64_t i = addImage(img);
    Graph g = chain(i, "gamma", {{"gamma", std::vector<double>{2.0, 2.0, 2.0}}});
    auto out = renderFloat(g);
    ASSERT_TRUE(out.ok()) << out.geterror();
    EXPECT_NEAR(out->at(0, 0)[0], 0.125, 1e-7);  // 0.5² · 0.5
    EXPECT_EQ(out->at(0, 0)[3], 0.5f);
    EXPECT_NEAR(out->at(1, 0)[0], -0.25, 1e-7);
    EXPECT_NEAR(out->at(1, 0)[1], 0.25, 1e-7);
    EXPECT_EQ(out->at(1, 0)[2], 0.0f);
    EXPECT_NEAR(out->at(2, 0)[0], 0.09, 1e-7);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(out->at(3, 0)[k], 0.0f);
    must(g.setParam("n", "premultiplied", false));
    auto straight = renderFloat(g);
    ASSERT_TRUE(straight.ok());
    EXPECT_NEAR(straight->at(0, 0)[0], 0.0625, 1e-7);  // 0.25², alpha ignored

    // degamma is Jargstorff's pow(c, 2.2)
    Graph d = chain(i, "degamma", {});
    auto dg = renderFloat(d);
    ASSERT_TRUE(dg.ok());
    EXPECT_NEAR(dg->at(0, 0)[0], std::pow(0.5, 2.2) * 0.5, 1e-7);
}

GPU_TEST(ColorSrgb, MatchesReferenceBothDirections) {
    static const std::int64_t r = addImage(ramp(-2.0, 4.0));
    for (const char* dir : {"to-linear", "to-srgb"})
        for (bool premultiplied : {true, false}) {
            SCOPED_TRACE(std::string(dir) + (premultiplied ? " premultiplied" : " straight"));
            checkBoth(r, "srgb", {{"direction", std::string(dir)}, {"premultiplied", premultiplied}});
        }
}

GPU_TEST(ColorSrgb, RoundTripIsWithin1e6InFloat) {
    // Straight values over [-2, 4] in fine steps (denser near the breakpoints), opaque.
    ImageF img(64, 64);
    for (int i = 0; i < 64 * 64; ++i) {
        double t = double(i) / (64 * 64 - 1);
        double v = i % 2 ? -2.0 + 6.0 * t : 0.01 * t;
        float* p = &img.pixels[std::size_t(i) * 4];
        p[0] = float(v);
        p[1] = float(0.0031308 * (0.5 + t));
        p[2] = float(0.04045 * (0.5 + t));
        p[3] = 1.0f;
    }
    const std::int64_t idx = addImage(img);
    Graph g = chain(idx, "srgb", {{"direction", std::string("to-srgb")}});
    must(g.addNode("srgb", "back"));
    must(g.connect({"n"}, "back", "in"));
    g.settings().format = gpu::Format::RGBA32F;
    auto out = renderFloat(g, "back");
    ASSERT_TRUE(out.ok()) << out.geterror();
    test::ImageError e = test::compare(*out, img.cast<double>());
    std::printf("[error] srgb round trip fp32: max abs %.3g  max rel %.3g\n", e.maxAbs, e.maxRel);
    EXPECT_LE(e.maxRel, 1e-6);
}

GPU_TEST(ColorSrgb, PiecewiseBreakpoints) {
    // Around each breakpoint: the float below, the breakpoint's float, the float above.
    const float d0 = 0.04045f, e0 = 0.0031308f;
    const float decodeIn[3] = {std::nextafter(d0, 0.0f), d0, std::nextafter(d0, 1.0f)};
    const float encodeIn[3] = {std::nextafter(e0, 0.0f), e0, std::nextafter(e0, 1.0f)};
    ImageF img(3, 2);
    for (int x = 0; x < 3; ++x) {
        for (int k = 0; k < 3; ++k) img.at(x, 0)[k] = decodeIn[x];
        for (int k = 0; k < 3; ++k) img.at(x, 1)[k] = encodeIn[x];
        img.at(x, 0)[3] = img.at(x, 1)[3] = 1.0f;
    }
    const std::int64_t idx = addImage(img);

    // fp64 reference: at and below the breakpoint the linear segment, above it the power segment.
    for (const char* dir : {"to-linear", "to-srgb"}) {
        const bool dec = std::string(dir) == "to-linear";
        const int row = dec ? 0 : 1;
        const float* in = dec ? decodeIn : encodeIn;
        Graph g = chain(idx, "srgb", {{"direction", std::string(dir)}});
        auto ref = evaluateReference(g, {{"n"}});
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        auto gpuImg = renderFloat(g);
        ASSERT_TRUE(gpuImg.ok()) << gpuImg.geterror();
        for (int x = 0; x < 3; ++x) {
            const double v = in[x];
            const double linear = dec ? v / 12.92 : v * 12.92;
            const double power = dec ? std::pow((v + 0.055) / 1.055, 2.4) : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
            const double r = (*ref)[0].at(x, row)[0];
            // float(0.04045) lies below 0.04045, but float(0.0031308) lies above 0.0031308.
            const bool linearSide = dec ? x < 2 : x < 1;
            EXPECT_DOUBLE_EQ(r, linearSide ? linear : power) << dir << " at " << v;
            // The GPU agrees with the reference to float precision on both sides.
            EXPECT_NEAR(gpuImg->at(x, row)[0], r, 2e-9) << dir << " at " << v;
        }
        // The IEC curve's rounded constants leave a tiny step at the breakpoint (encoding: 2.7e-8
        // downwards), on the GPU as in the reference.
        EXPECT_NEAR((*ref)[0].at(2, row)[0], (*ref)[0].at(0, row)[0], 5e-8) << dir;
        EXPECT_NEAR(gpuImg->at(2, row)[0], gpuImg->at(0, row)[0], 5e-8) << dir;
    }
}

// ---------------------------------------------------------------------------------------------
// ocio: GPU against OCIO's CPU processor

GPU_TEST(ColorOcio, ColourSpaceConversionsMatchCpu) {
    static const std::int64_t r = addImage(ramp(-0.25, 1.5));
    static const std::int64_t hdr = addImage(ramp(0.0, 16.0));
    struct Case {
        const char* src;
        const char* dst;
        std::int64_t image;
    } cases[] = {
        {"ACEScg", "sRGB", r},     // 3x3 matrix then the sRGB curve, analytic in the shader
        {"linear", "log", hdr},    // 1024-entry mono 1-D LUT: a 1-D texture
        {"linear", "monitor", r},  // 4500-entry RGB 1-D LUT: a 2-D texture (4096 x 2)
        {"sRGB", "ACEScg", r},     // the inverse direction of both
    };
    for (const auto& c : cases) {
        SCOPED_TRACE(std::string(c.src) + " -> " + c.dst);
        auto [f32, f16] =
            checkBoth(c.image, "ocio", {{"config", kConfig}, {"src", std::string(c.src)}, {"dst", std::string(c.dst)}});
        EXPECT_LE(f32, 1e-4);
    }
}

GPU_TEST(ColorOcio, DisplayViewMatchesCpu) {
    static const std::int64_t r = addImage(ramp(-0.25, 1.5));
    for (const char* view : {"Film", "Standard", "Log"}) {
        SCOPED_TRACE(view);
        checkBoth(r, "ocio",
                  {{"config", kConfig},
                   {"mode", std::string("display")},
                   {"display", std::string("sRGB")},
                   {"view", std::string(view)}});
    }
    // Defaults: the config's default display (sRGB) and its default view (Standard); and the inverse.
    checkBoth(r, "ocio", {{"config", kConfig}, {"mode", std::string("display")}});
    checkBoth(r, "ocio",
              {{"config", kConfig},
               {"mode", std::string("display")},
               {"display", std::string("Monitor")},
               {"direction", std::string("inverse")}});
}

GPU_TEST(ColorOcio, CubeLutMatchesCpu) {
    static const std::int64_t r = addImage(ramp(-0.1, 1.1));
    const std::string cube = kOcioDir + "/film-stock.cube";
    for (const char* interp : {"best", "linear", "tetrahedral", "nearest"}) {
        SCOPED_TRACE(interp);
        auto [f32, f16] = checkBoth(
            r, "ocio", {{"mode", std::string("file")}, {"file", cube}, {"interpolation", std::string(interp)}});
        EXPECT_LE(f32, 1e-4);
    }
    // The interpolation param reaches OCIO: trilinear and tetrahedral differ between lattice points
    // (by ~2e-4 on this smooth LUT; OCIO treats "nearest" as linear for 3-D LUTs).
    Graph lin =
        chain(r, "ocio", {{"mode", std::string("file")}, {"file", cube}, {"interpolation", std::string("linear")}});
    Graph tet = chain(r, "ocio", {{"mode", std::string("file")}, {"file", cube}});
    auto a = renderFloat(lin), b = renderFloat(tet);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_GT(test::compare(*a, b->cast<double>()).maxAbs, 5e-5);
    // With a config given, and inverted (OCIO bakes the inverse into a forward LUT on both paths).
    checkBoth(r, "ocio", {{"mode", std::string("file")}, {"file", cube}, {"config", kConfig}});
    checkBoth(r, "ocio", {{"mode", std::string("file")}, {"file", cube}, {"direction", std::string("inverse")}});
}

// ocio is a pixel function whose code comes from its params: it fuses with the colour and blend
// nodes around it, two of them with their LUTs (a 1-D and a 3-D texture) in one pass, and the
// fused pass gives the unfused result.
GPU_TEST(ColorOcio, FusesWithItsNeighboursLutsIncluded) {
    Graph g = chain(patternIndex(), "gamma", {{"gamma", std::vector<double>{1.4, 1.4, 1.4}}});
    auto add = [&](const std::string& type, const std::string& id,
                   const std::vector<std::pair<std::string, ParamValue>>& params) {
        must(g.addNode(type, id));
        for (const auto& [name, value] : params) must(g.setParam(id, name, value));
    };
    add("ocio", "tolog", {{"config", kConfig}, {"src", std::string("linear")}, {"dst", std::string("log")}});
    add("ocio", "film", {{"mode", std::string("file")}, {"file", kOcioDir + "/film-stock.cube"}});
    add("constant", "tint", {{"color", std::vector<double>{0.1, 0.2, 0.3, 0.25}}});
    add("over", "o", {});
    must(g.connect({"n"}, "tolog", "in"));
    must(g.connect({"tolog"}, "film", "in"));
    must(g.connect({"tint"}, "o", "fg"));
    must(g.connect({"film"}, "o", "bg"));
    g.addOutput({"o"});

    PlanOptions po;
    po.fuse = true;
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    ASSERT_EQ(plan->fused.size(), 1u);
    const std::vector<std::string> ids = test::fusedUnitIds(g, *plan)[0];
    EXPECT_EQ(ids, (std::vector<std::string>{"n", "tolog", "film", "tint", "o"}));

    auto render = [&](EvaluatorOptions o, std::uint64_t passes) {
        Evaluator ev(test::testBackend(), o);
        Status st = ev.evaluate(g);
        EXPECT_TRUE(st.ok()) << st.geterror();
        EXPECT_EQ(ev.lastStats().passes, passes);
        return *ev.read({"o"});
    };
    ImageF fused = render({}, 1);  // the source is an upload, not a pass
    ImageF unfused = render(test::unfused(), 5);
    double worst = 0;
    for (std::size_t i = 0; i < fused.pixels.size(); ++i)
        worst = std::max(worst, double(std::abs(fused.pixels[i] - unfused.pixels[i])));
    EXPECT_LE(worst, 1e-6) << "fp32 links: only the compiler's freedom across inlined calls may differ";
    auto ref = evaluateReference(g);
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    EXPECT_LE(test::compare(fused, (*ref)[0]).maxRel, 1e-4);
}

// The ocio node's fp64 reference is ours (nodes/color/OcioReference.cpp), not OCIO's CPU
// processor: it covers every processor of the GPU tests above but the inverse LUT, and where it
// covers one it agrees with OCIO's own F32 CPU evaluation to float precision (two independent
// implementations of the same formulas), while trilinear and tetrahedral stay apart.
TEST(ColorOcio, TheReferenceEvaluatesTheParsedOperationsItself) {
    auto cfg = OCIO::Config::CreateFromFile(kConfig.c_str());
    auto raw = OCIO::Config::CreateRaw();
    auto cube = [&](OCIO::Interpolation in, OCIO::TransformDirection dir) {
        auto f = OCIO::FileTransform::Create();
        f->setSrc((kOcioDir + "/film-stock.cube").c_str());
        f->setInterpolation(in);
        f->setDirection(dir);
        return raw->getProcessor(f);
    };
    struct Case {
        const char* what;
        OCIO::ConstProcessorRcPtr processor;
        bool covered;
    } cases[] = {
        {"ACEScg -> sRGB (matrix, sRGB curve)", cfg->getProcessor("ACEScg", "sRGB"), true},
        {"sRGB -> ACEScg (both inverted)", cfg->getProcessor("sRGB", "ACEScg"), true},
        {"linear -> log (1-D LUT)", cfg->getProcessor("linear", "log"), true},
        {"linear -> monitor (RGB 1-D LUT)", cfg->getProcessor("linear", "monitor"), true},
        {"display sRGB/Film (3-D LUT)", cfg->getProcessor("linear", "sRGB", "Film", OCIO::TRANSFORM_DIR_FORWARD), true},
        {"cube tetrahedral", cube(OCIO::INTERP_TETRAHEDRAL, OCIO::TRANSFORM_DIR_FORWARD), true},
        {"cube trilinear", cube(OCIO::INTERP_LINEAR, OCIO::TRANSFORM_DIR_FORWARD), true},
        {"cube best", cube(OCIO::INTERP_BEST, OCIO::TRANSFORM_DIR_FORWARD), true},
        {"cube inverse (OCIO bakes it)", cube(OCIO::INTERP_LINEAR, OCIO::TRANSFORM_DIR_INVERSE), false},
        {"display Monitor inverse (inverse 1-D LUT)",
         cfg->getProcessor("linear", "Monitor", "Tinted", OCIO::TRANSFORM_DIR_INVERSE), false},
    };
    const ImageD input = ramp(-0.25, 1.5).cast<double>();
    for (const auto& c : cases) {
        SCOPED_TRACE(c.what);
        EXPECT_EQ(color::ocioReferenceCovers(c.processor), c.covered);
        ImageD ours = input, theirs = input;
        must(color::ocioApplyReference(c.processor, ours, true));
        must(color::ocioApplyCpu(c.processor, theirs, true));
        double worst = 0;
        for (std::size_t i = 0; i < ours.pixels.size(); ++i)
            worst =
                std::max(worst, std::abs(ours.pixels[i] - theirs.pixels[i]) / std::max(1.0, std::abs(ours.pixels[i])));
        std::printf("[ocio ref] %-44s fp64 reference vs OCIO's F32 CPU: max rel %.3g\n", c.what, worst);
        EXPECT_LE(worst, 1e-6);
    }
    // Trilinear and tetrahedral differ between lattice points, by far more than the node's bound.
    ImageD tri = input, tet = input;
    must(color::ocioApplyReference(cube(OCIO::INTERP_LINEAR, OCIO::TRANSFORM_DIR_FORWARD), tri, true));
    must(color::ocioApplyReference(cube(OCIO::INTERP_TETRAHEDRAL, OCIO::TRANSFORM_DIR_FORWARD), tet, true));
    double apart = 0;
    for (std::size_t i = 0; i < tri.pixels.size(); ++i)
        apart = std::max(apart, std::abs(tri.pixels[i] - tet.pixels[i]));
    EXPECT_GT(apart, 50 * test::testNodes().find("ocio")->toleranceFloat);
}

// Each ocio member counts the LUT textures its transform binds (known at plan time): a run of
// them splits where the unit would pass GL's guaranteed 16 texture units (plan only, no GPU).
TEST(ColorOcio, FusedUnitsCountTheLutTextures) {
    auto cfg = OCIO::Config::CreateFromFile(kConfig.c_str());
    auto file = OCIO::FileTransform::Create();
    file->setSrc((kOcioDir + "/film-stock.cube").c_str());
    EXPECT_EQ(color::ocioLutCount(OCIO::Config::CreateRaw()->getProcessor(file)), 1) << "one 3-D LUT";
    EXPECT_EQ(color::ocioLutCount(cfg->getProcessor("ACEScg", "sRGB")), 0) << "a matrix and an analytic curve";

    Graph g = chain(patternIndex(), "gamma", {});
    std::string prev = "n";
    for (int i = 0; i < 16; ++i) {
        const std::string id = "lut" + std::to_string(i);
        must(g.addNode("ocio", id));
        must(g.setParam(id, "mode", std::string("file")));
        must(g.setParam(id, "file", kOcioDir + "/film-stock.cube"));
        must(g.connect({prev}, id, "in"));
        prev = id;
    }
    g.addOutput({prev});
    PlanOptions po;
    po.fuse = true;
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.geterror();
    ASSERT_EQ(plan->fused.size(), 1u);
    const std::vector<std::string> ids = test::fusedUnitIds(g, *plan)[0];
    ASSERT_EQ(ids.size(), 16u) << "1 sampler + 15 LUTs; lut15 would be the 17th texture unit";
    EXPECT_EQ(ids.front(), "n");
    EXPECT_EQ(ids.back(), "lut14");
}

GPU_TEST(ColorOcio, CubeIsReadAsWrittenAndIsNotSeparable) {
    // Lattice points go through the LUT exactly: OCIO's reading of the .cube (red fastest) must give
    // make_luts.py's film() back, on the CPU reference and on the GPU.
    ImageF img(17, 17);
    for (int y = 0; y < 17; ++y)
        for (int x = 0; x < 17; ++x) {
            float* p = img.at(x, y);
            p[0] = float(x / 16.0);
            p[1] = float(y / 16.0);
            p[2] = float(((x * 7 + y * 3) % 17) / 16.0);
            p[3] = 1.0f;
        }
    const std::int64_t idx = addImage(img);
    Graph g = chain(idx, "ocio", {{"mode", std::string("file")}, {"file", kOcioDir + "/film-stock.cube"}});
    auto ref = evaluateReference(g, {{"n"}});
    ASSERT_TRUE(ref.ok()) << ref.geterror();
    auto gpuImg = renderFloat(g);
    ASSERT_TRUE(gpuImg.ok()) << gpuImg.geterror();
    double worst = 0;
    for (int y = 0; y < 17; ++y)
        for (int x = 0; x < 17; ++x) {
            const float* p = img.at(x, y);
            auto want = film(p[0], p[1], p[2]);
            for (int k = 0; k < 3; ++k) {
                worst = std::max(worst, std::abs((*ref)[0].at(x, y)[k] - want[k]));
                EXPECT_NEAR(gpuImg->at(x, y)[k], want[k], 2e-6) << x << "," << y << " channel " << k;
            }
        }
    EXPECT_LE(worst, 1e-6) << "the .cube holds film() to 6 decimals";
    // graphs/color.json's copy is the same file.
    auto slurp = [](const std::string& path) {
        std::ifstream in(path, std::ios::binary);
        std::stringstream ss;
        ss << in.rdbuf();
        return ss.str();
    };
    const std::string shipped = slurp(std::string(GOUACHE_SOURCE_DIR) + "/graphs/assets/film-stock.cube");
    EXPECT_FALSE(shipped.empty());
    EXPECT_EQ(shipped, slurp(kOcioDir + "/film-stock.cube")) << "rerun tests/data/ocio/make_luts.py";
    // Cross-talk: red out depends on green in.
    EXPECT_GT(std::abs(film(0.5, 1.0, 0.5)[0] - film(0.5, 0.0, 0.5)[0]), 0.05);
}

GPU_TEST(ColorOcio, TransparentPixelsStayTransparentAndAlphaPassesThrough) {
    ImageF img(2, 1);
    img.at(1, 0)[0] = 0.2f;
    img.at(1, 0)[3] = 0.4f;  // straight 0.5
    const std::int64_t idx = addImage(img);
    Graph g = chain(idx, "ocio", {{"mode", std::string("file")}, {"file", kOcioDir + "/film-stock.cube"}});
    auto out = renderFloat(g);
    ASSERT_TRUE(out.ok()) << out.geterror();
    for (int k = 0; k < 4; ++k) EXPECT_EQ(out->at(0, 0)[k], 0.0f) << "the film base must not lift alpha-0 pixels";
    EXPECT_EQ(out->at(1, 0)[3], 0.4f);
    EXPECT_GT(out->at(1, 0)[2], 0.0f) << "un-premultiplied (0.5, 0, 0) gets the film base on blue";
    must(g.setParam("n", "premultiplied", false));
    auto straight = renderFloat(g);
    ASSERT_TRUE(straight.ok());
    EXPECT_NEAR(straight->at(0, 0)[0], 0.015, 1e-5) << "premultiplied off: black gets the film base";
    EXPECT_EQ(straight->at(0, 0)[3], 0.0f);
}

GPU_TEST(ColorOcio, ConfigComesFromParamThenEnvironment) {
    static const std::int64_t r = addImage(ramp(0.0, 1.0));
    const char* old = std::getenv("OCIO");
    const std::string saved = old ? old : "";
    ::setenv("OCIO", kConfig.c_str(), 1);
    {
        Graph g = chain(r, "ocio", {{"src", std::string("linear")}, {"dst", std::string("sRGB")}});
        test::checkAgainstReference(g, "n", "ocio");
    }
    ::unsetenv("OCIO");
    {
        Graph g = chain(r, "ocio", {{"src", std::string("linear")}, {"dst", std::string("sRGB")}});
        auto out = renderFloat(g);
        ASSERT_FALSE(out.ok());
        EXPECT_EQ(out.error().kind, ErrorKind::Input) << out.geterror();
        EXPECT_NE(out.geterror().find("param 'config'"), std::string::npos) << out.geterror();
        EXPECT_NE(out.geterror().find("$OCIO"), std::string::npos) << out.geterror();
        EXPECT_NE(out.geterror().find("/nodes/n"), std::string::npos) << out.geterror();
        auto ref = evaluateReference(g, {{"n"}});
        EXPECT_FALSE(ref.ok());
    }
    {
        // No silent fallback to a nearby config: a named file that does not exist is an Input error.
        Graph g = chain(r, "ocio", {{"config", std::string("/nonexistent/config.ocio")}, {"dst", std::string("sRGB")}});
        auto out = renderFloat(g);
        ASSERT_FALSE(out.ok());
        EXPECT_EQ(out.error().kind, ErrorKind::Input);
        EXPECT_NE(out.geterror().find("/nonexistent/config.ocio"), std::string::npos) << out.geterror();
        EXPECT_NE(out.geterror().find("param 'config'"), std::string::npos) << out.geterror();
    }
    {
        // A file that is not a config.
        Graph g = chain(r, "ocio", {{"config", kOcioDir + "/film-stock.cube"}, {"dst", std::string("sRGB")}});
        auto out = renderFloat(g);
        ASSERT_FALSE(out.ok());
        EXPECT_EQ(out.error().kind, ErrorKind::Input) << out.geterror();
    }
    {
        // Relative config paths resolve against the graph's folder.
        Graph g = chain(r, "ocio", {{"config", std::string("ocio/config.ocio")}, {"dst", std::string("sRGB")}});
        g.setBaseDir(std::string(GOUACHE_SOURCE_DIR) + "/tests/data");
        EXPECT_TRUE(renderFloat(g).ok());
    }
    {
        // The graph setting comes after the param and before $OCIO, and is part of the hash.
        ::setenv("OCIO", "/nonexistent/env-config.ocio", 1);
        Graph g = chain(r, "ocio", {{"src", std::string("linear")}, {"dst", std::string("sRGB")}});
        g.settings().ocioConfig = "ocio/config.ocio";
        g.setBaseDir(std::string(GOUACHE_SOURCE_DIR) + "/tests/data");
        auto before = computeNodeHashes(g);
        EXPECT_TRUE(renderFloat(g).ok());
        test::checkAgainstReference(g, "n", "ocio");
        g.settings().ocioConfig = "/nonexistent/setting.ocio";
        auto out = renderFloat(g);
        ASSERT_FALSE(out.ok());
        EXPECT_NE(out.geterror().find("graph setting 'ocio_config'"), std::string::npos) << out.geterror();
        ::unsetenv("OCIO");
        ASSERT_TRUE(before.ok());
    }
    if (old) ::setenv("OCIO", saved.c_str(), 1);
}

GPU_TEST(ColorOcio, UnknownNamesListWhatTheConfigHas) {
    static const std::int64_t r = addImage(ramp(0.0, 1.0));
    auto failure = [&](const std::vector<std::pair<std::string, ParamValue>>& params) {
        Graph g = chain(r, "ocio", params);
        auto out = renderFloat(g);
        EXPECT_FALSE(out.ok());
        return out.ok() ? Error() : out.error();
    };
    Error e = failure({{"config", kConfig}, {"src", std::string("ACEScgg")}, {"dst", std::string("sRGB")}});
    EXPECT_EQ(e.kind, ErrorKind::InvalidGraph);
    for (const char* s : {"param 'src'", "'ACEScgg'", "ACEScg", "linear", "film-sRGB", "scene_linear"})
        EXPECT_NE(e.message.find(s), std::string::npos) << s << " in: " << e.message;
    e = failure({{"config", kConfig}, {"src", std::string("linear")}});
    EXPECT_EQ(e.kind, ErrorKind::InvalidGraph);
    EXPECT_NE(e.message.find("param 'dst' is empty"), std::string::npos) << e.message;
    e = failure({{"config", kConfig}, {"mode", std::string("display")}, {"display", std::string("P3")}});
    EXPECT_EQ(e.kind, ErrorKind::InvalidGraph);
    EXPECT_NE(e.message.find("param 'display'"), std::string::npos) << e.message;
    EXPECT_NE(e.message.find("sRGB, Monitor"), std::string::npos) << e.message;
    e = failure({{"config", kConfig}, {"mode", std::string("display")}, {"view", std::string("Filmic")}});
    EXPECT_EQ(e.kind, ErrorKind::InvalidGraph);
    EXPECT_NE(e.message.find("param 'view'"), std::string::npos) << e.message;
    EXPECT_NE(e.message.find("Standard, Film, Log, Raw"), std::string::npos) << e.message;
    e = failure({{"mode", std::string("file")}, {"file", kOcioDir + "/no-such.cube"}});
    EXPECT_EQ(e.kind, ErrorKind::Input);
    EXPECT_NE(e.message.find("param 'file'"), std::string::npos) << e.message;
    EXPECT_NE(e.message.find("no-such.cube"), std::string::npos) << e.message;
    e = failure({{"mode", std::string("file")}, {"file", kConfig}});  // exists, but is no LUT
    EXPECT_EQ(e.kind, ErrorKind::Input);
    EXPECT_NE(e.message.find("param 'file'"), std::string::npos) << e.message;
}

GPU_TEST(ColorOcio, EditingTheConfigOrTheLutChangesTheHashAndTheResult) {
    const std::string dir = test::makeTempDir("ocio");
    for (const char* f : {"config.ocio", "film-stock.cube", "log-curve.spi1d", "tint-rgb.spi1d"})
        fs::copy_file(kOcioDir + "/" + f, dir + "/" + f);
    static const std::int64_t r = addImage(ramp(0.0, 1.0));
    Graph g = chain(r, "ocio",
                    {{"config", dir + "/config.ocio"}, {"src", std::string("ACEScg")}, {"dst", std::string("linear")}});
    must(g.addNode("ocio", "lut"));
    must(g.setParam("lut", "mode", std::string("file")));
    must(g.setParam("lut", "file", dir + "/film-stock.cube"));
    must(g.connect({"src"}, "lut", "in"));
    g.addOutput({"n"});
    g.addOutput({"lut"});
    auto hashes = [&] {
        auto h = computeNodeHashes(g);
        EXPECT_TRUE(h.ok());
        return h.ok() ? *h : std::vector<std::uint64_t>{};
    };
    Evaluator ev(test::testBackend(), EvaluatorOptions{64 << 20});
    must(ev.evaluate(g));
    const ImageF before = *ev.read({"n"});
    const ImageF lutBefore = *ev.read({"lut"});
    const auto h0 = hashes();
    must(ev.evaluate(g));
    EXPECT_EQ(ev.lastStats().passes, 0u) << "unchanged: cached";

    auto rewrite = [](const std::string& path, const std::string& from, const std::string& to) {
        std::ifstream in(path);
        std::stringstream ss;
        ss << in.rdbuf();
        std::string s = ss.str();
        auto pos = s.find(from);
        ASSERT_NE(pos, std::string::npos) << from;
        s.replace(pos, from.size(), to);
        std::ofstream(path, std::ios::trunc) << s;
        // mtime resolution can be coarse: make the edit visible whatever it is
        fs::last_write_time(path, fs::last_write_time(path) + std::chrono::seconds(5));
    };
    rewrite(dir + "/config.ocio", "1.70505, -0.62179", "1.60505, -0.52179");
    const auto h1 = hashes();
    EXPECT_NE(h0[1], h1[1]) << "config edit changes the ocio node's hash";
    must(ev.evaluate(g));
    const ImageF after = *ev.read({"n"});
    EXPECT_NE(before.pixels, after.pixels) << "and its result";

    // A different film: a 2³ LUT that swaps red and blue.
    std::ofstream(dir + "/film-stock.cube", std::ios::trunc)
        << "LUT_3D_SIZE 2\n0 0 0\n0 0 1\n0 1 0\n0 1 1\n1 0 0\n1 0 1\n1 1 0\n1 1 1\n";
    fs::last_write_time(dir + "/film-stock.cube",
                        fs::last_write_time(dir + "/film-stock.cube") + std::chrono::seconds(5));
    const auto h2 = hashes();
    EXPECT_NE(h1[2], h2[2]) << "LUT edit changes the file-mode node's hash";
    must(ev.evaluate(g));
    const ImageF lutAfter = *ev.read({"lut"});
    EXPECT_NE(lutBefore.pixels, lutAfter.pixels) << "and its result (OCIO's file cache was cleared)";
    fs::remove_all(dir);
}

GPU_TEST(ColorOcio, BigLutIsUploadedOncePerBackend) {
    auto* gl = dynamic_cast<gpu::GlBackend*>(&test::testBackend());
    ASSERT_NE(gl, nullptr);
    static const std::int64_t r = addImage(ramp(0.0, 1.0));
    Graph g = chain(r, "ocio",
                    {{"mode", std::string("file")},
                     {"file", kOcioDir + "/film-stock.cube"},
                     {"interpolation", std::string("linear")}});
    const auto before = gl->lutUploads();
    auto a = renderFloat(g);  // a fresh evaluator each time: no result cache
    ASSERT_TRUE(a.ok()) << a.geterror();
    const auto mid = gl->lutUploads();
    EXPECT_LE(mid - before, 1u);
    auto b = renderFloat(g);
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(gl->lutUploads(), mid) << "the second pass reuses the cached 3-D texture";
    EXPECT_EQ(a->pixels, b->pixels);
    EXPECT_GE(gl->lutCacheEntries(), 1u);
}

// Dynamic properties arrive as uniforms (double, bool, float3); int arrays are refused.
GPU_TEST(ColorOcio, DynamicPropertyUniformsMatchCpu) {
    const ImageF img = test::patternImage({32, 32}, 11);
    auto runOnGpu = [&](const OCIO::ConstProcessorRcPtr& proc) -> Result<ImageF> {
        auto prog = color::ocioGpuProgram(proc, true);
        if (!prog.ok()) return prog.error();
        EXPECT_FALSE(prog->uniforms.empty());
        auto& be = test::testBackend();
        auto in = be.acquireTexture(img.size(), gpu::Format::RGBA32F);
        auto out = be.acquireTexture(img.size(), gpu::Format::RGBA32F);
        EXPECT_TRUE(in.ok() && out.ok());
        EXPECT_TRUE(be.upload(*in, img).ok());
        gpu::PassDesc pass;
        pass.label = "dynamic-ocio";
        pass.fragmentSource = prog->fragmentSource;
        pass.samplers = {{prog->input, *in}};
        pass.uniforms = prog->uniforms;
        pass.luts = prog->luts;
        pass.target = *out;
        Status st = be.runPass(pass);
        auto result = st.ok() ? be.download(*out) : Result<ImageF>(st.error());
        be.releaseTexture(*in);
        be.releaseTexture(*out);
        return result;
    };
    auto cfg = OCIO::Config::CreateRaw();

    auto ec = OCIO::ExposureContrastTransform::Create();
    ec->setStyle(OCIO::EXPOSURE_CONTRAST_LINEAR);
    ec->setExposure(0.7);
    ec->setContrast(1.3);
    ec->setPivot(0.18);
    ec->makeExposureDynamic();
    ec->makeContrastDynamic();
    auto gp = OCIO::GradingPrimaryTransform::Create(OCIO::GRADING_LIN);
    OCIO::GradingPrimary v(OCIO::GRADING_LIN);
    v.m_offset = OCIO::GradingRGBM(0.01, -0.02, 0.03, 0.0);
    v.m_exposure = OCIO::GradingRGBM(0.1, 0.0, -0.1, 0.2);
    v.m_contrast = OCIO::GradingRGBM(1.1, 0.9, 1.0, 1.05);
    v.m_saturation = 1.2;
    gp->setValue(v);
    gp->makeDynamic();
    for (auto t : {OCIO::ConstTransformRcPtr(ec), OCIO::ConstTransformRcPtr(gp)}) {
        auto proc = cfg->getProcessor(t);
        auto gpuImg = runOnGpu(proc);
        ASSERT_TRUE(gpuImg.ok()) << gpuImg.geterror();
        ImageD ref = img.cast<double>();
        must(color::ocioApplyCpu(proc, ref, true));
        test::ImageError e = test::compare(*gpuImg, ref);
        std::printf(
            "[error] ocio dynamic %s fp32: max rel %.3g\n",
            t->getTransformType() == OCIO::TRANSFORM_TYPE_EXPOSURE_CONTRAST ? "exposure/contrast" : "grading primary",
            e.maxRel);
        EXPECT_LE(e.maxRel, 1e-4);
    }

    auto curve = OCIO::GradingRGBCurveTransform::Create(OCIO::GRADING_LIN);
    curve->makeDynamic();
    auto refused = color::ocioGpuProgram(cfg->getProcessor(curve), true);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().kind, ErrorKind::Execution);
    EXPECT_NE(refused.geterror().find("int array"), std::string::npos) << refused.geterror();
}

// ---------------------------------------------------------------------------------------------
// The GPU layer's LUT textures (PassDesc::luts)

GPU_TEST(ColorLutTextures, OneTwoAndThreeDimensionsWithEachChannelCount) {
    auto& be = test::testBackend();
    auto target = be.acquireTexture({4, 1}, gpu::Format::RGBA32F);
    ASSERT_TRUE(target.ok());
    auto run = [&](const std::string& decl, const std::string& expr, gpu::LutTexture lut) -> Result<ImageF> {
        gpu::PassDesc pass;
        pass.label = "lut-test";
        pass.fragmentSource =
            decl + " u_lut;\nvoid main() { float x = (gl_FragCoord.x - 0.5) / 3.0; o_color = " + expr + "; }\n";
        lut.samplerName = "u_lut";
        pass.luts = {std::move(lut)};
        pass.target = *target;
        Status st = be.runPass(pass);
        if (!st.ok()) return st.error();
        return be.download(*target);
    };
    // 1-D, one channel, linear: a 2-texel ramp 0 → 1 sampled between the texel centres.
    gpu::LutTexture l1;
    l1.dimensions = 1;
    l1.width = 2;
    l1.channels = 1;
    l1.data = {0.0f, 1.0f};
    auto a = run("uniform sampler1D", "vec4(texture(u_lut, 0.25 + 0.5 * x).r)", l1);
    ASSERT_TRUE(a.ok()) << a.geterror();
    for (int x = 0; x < 4; ++x) EXPECT_NEAR(a->at(x, 0)[0], x / 3.0, 1e-6) << x;
    // Clamp to edge outside [0, 1].
    auto clamp = run("uniform sampler1D", "vec4(texture(u_lut, -1.0 + 3.0 * x).r)", l1);
    ASSERT_TRUE(clamp.ok());
    EXPECT_EQ(clamp->at(0, 0)[0], 0.0f);
    EXPECT_EQ(clamp->at(3, 0)[0], 1.0f);
    // 2-D, three channels, nearest: texel (x, y) holds (x, y, 10 + x + 2y).
    gpu::LutTexture l2;
    l2.dimensions = 2;
    l2.width = 2;
    l2.height = 3;
    l2.channels = 3;
    for (int y = 0; y < 3; ++y)
        for (int x = 0; x < 2; ++x) l2.data.insert(l2.data.end(), {float(x), float(y), float(10 + x + 2 * y)});
    l2.filter = gpu::Filter::Nearest;
    auto b = run("uniform sampler2D", "vec4(texture(u_lut, vec2(0.75, (0.5 + min(x * 3.0, 2.0)) / 3.0)).rgb, 1.0)", l2);
    ASSERT_TRUE(b.ok()) << b.geterror();
    for (int x = 0; x < 3; ++x) {
        EXPECT_EQ(b->at(x, 0)[0], 1.0f);
        EXPECT_EQ(b->at(x, 0)[1], float(x));
        EXPECT_EQ(b->at(x, 0)[2], float(11 + 2 * x));
    }
    // 3-D, four channels: x fastest, then y, then z.
    gpu::LutTexture l3;
    l3.dimensions = 3;
    l3.width = l3.height = l3.depth = 2;
    l3.channels = 4;
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 2; ++y)
            for (int x = 0; x < 2; ++x) l3.data.insert(l3.data.end(), {float(x), float(y), float(z), 0.5f});
    l3.filter = gpu::Filter::Nearest;
    auto c = run("uniform sampler3D", "texture(u_lut, vec3(0.75, 0.25, x > 0.5 ? 0.75 : 0.25))", l3);
    ASSERT_TRUE(c.ok()) << c.geterror();
    EXPECT_EQ(c->at(0, 0)[0], 1.0f);
    EXPECT_EQ(c->at(0, 0)[1], 0.0f);
    EXPECT_EQ(c->at(0, 0)[2], 0.0f);
    EXPECT_EQ(c->at(3, 0)[2], 1.0f);
    EXPECT_EQ(c->at(3, 0)[3], 0.5f);
    // A LUT whose data does not fill its shape is refused, naming the pass and the sampler.
    gpu::LutTexture bad = l3;
    bad.data.pop_back();
    auto e = run("uniform sampler3D", "texture(u_lut, vec3(0.5))", bad);
    ASSERT_FALSE(e.ok());
    EXPECT_NE(e.geterror().find("pass 'lut-test'"), std::string::npos) << e.geterror();
    EXPECT_NE(e.geterror().find("u_lut"), std::string::npos) << e.geterror();
    be.releaseTexture(*target);
}

// A caller's content key stands for the data: the cache finds the texture by the key (no upload,
// whatever the data now holds), and a new key uploads again.
GPU_TEST(ColorLutTextures, ContentKeyFindsTheCachedTexture) {
    auto* gl = dynamic_cast<gpu::GlBackend*>(&test::testBackend());
    ASSERT_NE(gl, nullptr);
    auto target = gl->acquireTexture({2, 1}, gpu::Format::RGBA32F);
    ASSERT_TRUE(target.ok());
    auto run = [&](gpu::LutTexture lut) -> Result<ImageF> {
        gpu::PassDesc pass;
        pass.label = "lut-key";
        pass.fragmentSource =
            "uniform sampler1D u_lut;\nvoid main() { o_color = vec4(texelFetch(u_lut, int(gl_FragCoord.x), 0).r); }\n";
        lut.samplerName = "u_lut";
        pass.luts = {std::move(lut)};
        pass.target = *target;
        Status st = gl->runPass(pass);
        if (!st.ok()) return st.error();
        return gl->download(*target);
    };
    gpu::LutTexture l;
    l.dimensions = 1;
    l.width = 2;
    l.channels = 1;
    l.filter = gpu::Filter::Nearest;
    l.data = {0.25f, 0.75f};
    l.contentKey = 0x5eed0001;
    const auto before = gl->lutUploads();
    auto a = run(l);
    ASSERT_TRUE(a.ok()) << a.geterror();
    EXPECT_EQ(a->at(1, 0)[0], 0.75f);
    EXPECT_EQ(gl->lutUploads(), before + 1);
    gpu::LutTexture same = l;
    same.data = {9.0f, 9.0f};  // breaks the caller's promise on purpose: the key decides
    auto b = run(same);
    ASSERT_TRUE(b.ok());
    EXPECT_EQ(gl->lutUploads(), before + 1) << "found by its key, not uploaded";
    EXPECT_EQ(b->at(1, 0)[0], 0.75f);
    same.contentKey = 0x5eed0002;
    auto c = run(same);
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(gl->lutUploads(), before + 2);
    EXPECT_EQ(c->at(1, 0)[0], 9.0f);
    gl->releaseTexture(*target);
}

GPU_TEST(ColorLutTextures, LutsSitAfterTheRegularSamplers) {
    // A pass with an image sampler and two LUTs: each sampler reads its own texture.
    auto& be = test::testBackend();
    ImageF img(2, 2, 0.25f);
    auto in = be.acquireTexture({2, 2}, gpu::Format::RGBA32F);
    auto out = be.acquireTexture({2, 2}, gpu::Format::RGBA32F);
    ASSERT_TRUE(in.ok() && out.ok());
    must(be.upload(*in, img));
    gpu::PassDesc pass;
    pass.label = "lut-units";
    pass.fragmentSource = R"(
uniform sampler2D u_img;
uniform sampler1D u_a;
uniform sampler3D u_b;
void main() {
    o_color = vec4(texelFetch(u_img, ivec2(gl_FragCoord.xy), 0).r, texture(u_a, 0.5).r, texture(u_b, vec3(0.5)).g, 1.0);
}
)";
    pass.samplers = {{"u_img", *in}};
    gpu::LutTexture a;
    a.samplerName = "u_a";
    a.data = {3.0f};
    gpu::LutTexture b;
    b.samplerName = "u_b";
    b.dimensions = 3;
    b.channels = 3;
    b.data = {5.0f, 7.0f, 9.0f};
    pass.luts = {a, b};
    pass.target = *out;
    must(be.runPass(pass));
    auto res = be.download(*out);
    ASSERT_TRUE(res.ok());
    EXPECT_EQ(res->at(1, 1)[0], 0.25f);
    EXPECT_EQ(res->at(1, 1)[1], 3.0f);
    EXPECT_EQ(res->at(1, 1)[2], 7.0f);
    be.releaseTexture(*in);
    be.releaseTexture(*out);
}
