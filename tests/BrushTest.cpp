// The paint family (brush, clone_brush, liquefy) and the backend's instanced quads and blending
// that it draws with.
#include <gtest/gtest.h>

#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "nodes/brush/Dabs.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

gpu::GlBackend& gl() { return static_cast<gpu::GlBackend&>(test::testBackend()); }

// Jargstorff's smoothstep fall-off, written out again here (not brush::dabAlpha) for the profile
// test: x = distance / radius; with `antialias` (the default) the fall-off is at least one pixel
// wide: from min(h·r, r − ½) to max(r, that + 1) pixels.
double expectedAlpha(double x, double h, double radius = 20, bool antialias = true) {
    double inner = h, outer = 1;
    if (antialias) {
        inner = std::min(h * radius, radius - 0.5) / radius;
        outer = std::max(radius, inner * radius + 1) / radius;
    }
    if (x >= outer) return 0;
    if (x <= inner) return 1;
    double t = (outer - x) / (outer - inner);
    return t * t * (3 - 2 * t);
}

// Forwards to another backend (the GL one unless told) and records each pass's label and quad
// count (-1: a full-frame pass).
class RecordingBackend final : public gpu::Backend {
public:
    explicit RecordingBackend(gpu::Backend& inner = test::testBackend()) : inner_(inner) {}
    std::string describe() const override { return "recording"; }
    Result<gpu::TextureRef> acquireTexture(Size s, gpu::Format f) override { return inner_.acquireTexture(s, f); }
    void releaseTexture(gpu::TextureRef t) override { inner_.releaseTexture(t); }
    Status upload(gpu::TextureRef t, const ImageF& i) override { return inner_.upload(t, i); }
    Result<ImageF> download(gpu::TextureRef t) override { return inner_.download(t); }
    Status runPass(const gpu::PassDesc& p) override {
        passes.emplace_back(p.label, p.quads ? p.quads->count : -1);
        return inner_.runPass(p);
    }
    gpu::BackendStats stats() const override { return inner_.stats(); }
    void resetPeaks() override { inner_.resetPeaks(); }
    std::vector<std::pair<std::string, int>> passes;

private:
    gpu::Backend& inner_;
};

Graph plate(Size size, const char* type, const std::string& strokes, std::int64_t seed = 7) {
    Graph g(test::testNodes());
    g.settings().size = size;
    EXPECT_TRUE(g.addNode("pattern", "plate").ok());
    EXPECT_TRUE(g.setParam("plate", "seed", seed).ok());
    EXPECT_TRUE(g.addNode(type, "b").ok());
    EXPECT_TRUE(g.connect({"plate"}, "b", "in").ok());
    Status s = g.setParam("b", "strokes", JsonText{strokes});
    EXPECT_TRUE(s.ok()) << s.geterror();
    g.addOutput({"b"});
    return g;
}

struct Rendered {
    ImageF image;
    std::uint64_t passes = 0;        // run by node "b"
    std::optional<SkipReason> skip;  // of node "b"
};

Rendered render(const Graph& g, gpu::Backend& inner = test::testBackend()) {
    Rendered r;
    RecordingBackend backend(inner);
    Evaluator ev(backend);
    Status s = ev.evaluate(g);
    EXPECT_TRUE(s.ok()) << s.geterror();
    if (!s.ok()) return r;
    auto img = ev.read({"b"});
    EXPECT_TRUE(img.ok());
    if (img.ok()) r.image = *img;
    for (const auto& [label, quads] : backend.passes)
        if (label == "b" || label.rfind("b/", 0) == 0) ++r.passes;
    for (const auto& k : ev.lastPlan()->skipped)
        if (g.nodes()[k.node].id == "b") r.skip = k.reason;
    return r;
}

gpu::TextureRef texture(Size s, gpu::Format f = gpu::Format::RGBA32F) {
    auto t = gl().acquireTexture(s, f);
    EXPECT_TRUE(t.ok());
    return *t;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The backend: instanced quads, blending, clears.

GPU_TEST(BrushBackend, InstancedQuadsWriteExactlyTheirPixelsInInstanceOrder) {
    const Size size{32, 24};
    auto t = texture(size);
    gpu::PassDesc p;
    p.label = "quads-test";
    p.fragmentSource =
        "flat in vec4 v_inst1; flat in int v_instance; in vec2 v_quad;\n"
        "void main() { o_color = vec4(v_inst1.xyz, float(v_instance) + 0.25 * v_quad.x); }";
    p.target = t;
    p.clear = std::array<float, 4>{0.1f, 0.2f, 0.3f, 0.4f};
    struct R {
        int x0, y0, x1, y1;
        float r, g, b;
    };
    // The third overlaps the first (drawn later: it wins without blending); the fourth leaves the target.
    std::vector<R> rects = {
        {2, 3, 9, 7, 1, 0, 0}, {20, 1, 21, 2, 0, 1, 0}, {6, 5, 14, 12, 0, 0, 1}, {28, 20, 40, 30, 1, 1, 0}};
    gpu::QuadInstances q;
    q.floatsPerInstance = 7;  // rect + rgb: a_inst1.w lies beyond the stride (reads 1; unused)
    q.count = int(rects.size());
    for (auto& r : rects)
        for (float v : {float(r.x0), float(r.y0), float(r.x1), float(r.y1), r.r, r.g, r.b}) q.data.push_back(v);
    p.quads = q;
    ASSERT_TRUE(gl().runPass(p).ok());
    auto img = *gl().download(t);
    int wrong = 0;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            float want[4] = {0.1f, 0.2f, 0.3f, 0.4f};
            for (std::size_t i = 0; i < rects.size(); ++i) {
                const R& r = rects[i];
                if (x >= r.x0 && x < r.x1 && y >= r.y0 && y < r.y1) {
                    want[0] = r.r;
                    want[1] = r.g;
                    want[2] = r.b;
                    want[3] = float(i) + 0.25f * float((x + 0.5 - r.x0) / (r.x1 - r.x0));
                }
            }
            for (int k = 0; k < 4; ++k)
                if (std::abs(img.at(x, y)[k] - want[k]) > (k == 3 ? 1e-5f : 0.f)) ++wrong;
        }
    EXPECT_EQ(wrong, 0) << "every pixel inside a quad has its colour, every other keeps the clear";

    // A custom vertex body: a_inst0 = (centre x, centre y, half size), no clear: the rest stays.
    p.clear.reset();
    p.fragmentSource = "flat in float v_k; void main() { o_color = vec4(v_k); }";
    p.quads = gpu::QuadInstances{1,
                                 4,
                                 {16.f, 12.f, 2.f, 0.75f},
                                 "flat out float v_k;\n"
                                 "void main() {\n"
                                 "    v_k = a_inst0.w;\n"
                                 "    gl_Position = pixelToClip(a_inst0.xy + (quadCorner() * 2.0 - 1.0) * a_inst0.z);\n"
                                 "}\n"};
    auto custom = gl().runPass(p);
    ASSERT_TRUE(custom.ok()) << custom.geterror();
    auto img2 = *gl().download(t);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            bool in = x >= 14 && x < 18 && y >= 10 && y < 14;
            for (int k = 0; k < 4; ++k) ASSERT_EQ(img2.at(x, y)[k], in ? 0.75f : img.at(x, y)[k]) << x << "," << y;
        }

    // Zero quads draw nothing, but the clear still happens.
    p.fragmentSource = "void main() { o_color = vec4(1.0); }";
    p.quads = gpu::QuadInstances{};
    p.clear = std::array<float, 4>{0, 0, 0, 0};
    ASSERT_TRUE(gl().runPass(p).ok());
    auto img3 = *gl().download(t);
    for (float v : img3.pixels) ASSERT_EQ(v, 0.f);
    gl().releaseTexture(t);
}

GPU_TEST(BrushBackend, BlendingOnAndOffInBothFormatsAndItDoesNotLeak) {
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        const Size size{8, 8};
        ImageF base = test::patternImage(size, 11);
        auto t = texture(size, fmt);
        auto run = [&](gpu::BlendState blend, bool quads) {
            EXPECT_TRUE(gl().upload(t, base).ok());
            auto start = *gl().download(t);  // the base as the format holds it
            gpu::PassDesc p;
            p.label = "blend-test";
            p.fragmentSource = "void main() { o_color = vec4(0.25, 0.125, 0.0, 0.5); }";
            p.target = t;
            p.blend = blend;
            if (quads) p.quads = gpu::QuadInstances{1, 4, {0, 0, 4, 8}, ""};
            EXPECT_TRUE(gl().runPass(p).ok());
            return std::pair{start, *gl().download(t)};
        };
        const float src[4] = {0.25f, 0.125f, 0.f, 0.5f};
        const double tol = fmt == gpu::Format::RGBA32F ? 1e-7 : 1e-3;
        double worstOver = 0, worstAdd = 0;
        for (bool quads : {false, true}) {
            auto [d0, over] = run(gpu::BlendState::premultipliedOver(), quads);
            auto [d1, add] = run(gpu::BlendState::additive(), quads);
            auto [d2, off] = run(gpu::BlendState{}, quads);
            for (int y = 0; y < size.height; ++y)
                for (int x = 0; x < size.width; ++x) {
                    const bool drawn = !quads || x < 4;
                    for (int k = 0; k < 4; ++k) {
                        double dst = d0.at(x, y)[k];
                        if (drawn) {
                            worstOver = std::max(worstOver, std::abs(over.at(x, y)[k] - (src[k] + dst * (1 - src[3]))));
                            worstAdd = std::max(worstAdd, std::abs(add.at(x, y)[k] - (src[k] + dst)));
                        }
                        EXPECT_NEAR(over.at(x, y)[k], drawn ? src[k] + dst * (1 - src[3]) : dst,
                                    tol * std::max(1.0, dst));
                        EXPECT_NEAR(add.at(x, y)[k], drawn ? src[k] + dst : dst, tol * 2);
                        EXPECT_EQ(off.at(x, y)[k], drawn ? src[k] : float(dst)) << "blending off replaces";
                    }
                }
        }
        // fp32 blending is fp32 arithmetic (one rounding); half rounds the result to half.
        std::printf("[blend] %-5s GL blend vs exact: over max abs %.3g, additive max abs %.3g\n", gpu::formatName(fmt),
                    worstOver, worstAdd);
        gl().releaseTexture(t);
    }
}

GPU_TEST(BrushBackend, ErrorPathsAndTextureUnitLimitStillWorkForQuads) {
    auto t = texture({4, 4});
    gpu::PassDesc p;
    p.label = "paint1/dabs";
    p.fragmentSource = "void main() { o_color = vec4(1.0); }";
    p.target = t;
    p.quads = gpu::QuadInstances{3, 12, std::vector<float>(30, 0.f), ""};
    auto short_ = gl().runPass(p);
    ASSERT_FALSE(short_.ok());
    EXPECT_NE(short_.geterror().find("paint1/dabs"), std::string::npos) << short_.geterror();
    EXPECT_NE(short_.geterror().find("need 36 floats"), std::string::npos) << short_.geterror();
    p.quads = gpu::QuadInstances{1, 17, std::vector<float>(17, 0.f), ""};
    EXPECT_FALSE(gl().runPass(p).ok()) << "stride above 16";
    p.quads = gpu::QuadInstances{1, 0, {}, ""};
    EXPECT_FALSE(gl().runPass(p).ok()) << "stride 0";
    p.quads = gpu::QuadInstances{1, 4, {0, 0, 4, 4}, "void main() { gl_Position = nonsense; }"};
    auto vs = gl().runPass(p);
    ASSERT_FALSE(vs.ok());
    EXPECT_NE(vs.geterror().find("vertex shader failed"), std::string::npos) << vs.geterror();
    EXPECT_NE(vs.geterror().find("paint1/dabs"), std::string::npos) << vs.geterror();
    p.quads = gpu::QuadInstances{1, 4, {0, 0, 4, 4}, ""};
    p.fragmentSource = "uniform sampler2D u_s; void main() { o_color = texelFetch(u_s, ivec2(0), 0); }";
    p.samplers = {{"u_s", t}};
    EXPECT_FALSE(gl().runPass(p).ok()) << "a quad pass sampling its target is a feedback loop too";

    // Every texture unit the GPU has works in a quad pass; one more is an error naming the pass.
    GLint units = 0;
    glGetIntegerv(GL_MAX_TEXTURE_IMAGE_UNITS, &units);
    ASSERT_GE(units, 16);
    auto src = texture({4, 4});
    ImageF ones(4, 4);
    for (auto& v : ones.pixels) v = 1.f / 64;
    ASSERT_TRUE(gl().upload(src, ones).ok());
    auto shaderFor = [](int n) {
        std::string s;
        for (int i = 0; i < n; ++i) s += "uniform sampler2D u_s" + std::to_string(i) + ";\n";
        s += "void main() { vec4 c = vec4(0.0);\n";
        for (int i = 0; i < n; ++i) s += "c += texelFetch(u_s" + std::to_string(i) + ", ivec2(gl_FragCoord.xy), 0);\n";
        return s + "o_color = c; }\n";
    };
    p.samplers.clear();
    for (int i = 0; i < units; ++i) p.samplers.push_back({"u_s" + std::to_string(i), src});
    p.fragmentSource = shaderFor(units);
    auto all = gl().runPass(p);
    ASSERT_TRUE(all.ok()) << all.geterror();
    EXPECT_FLOAT_EQ(gl().download(t)->at(1, 1)[0], float(units) / 64);
    p.samplers.push_back({"u_s" + std::to_string(units), src});
    p.fragmentSource = shaderFor(units + 1);
    auto tooMany = gl().runPass(p);
    ASSERT_FALSE(tooMany.ok());
    EXPECT_NE(tooMany.geterror().find("texture units"), std::string::npos) << tooMany.geterror();

    // The same fragment body as a full-frame pass and as quads: two programs, each compiled once.
    auto before = gl().programs().compiles();
    gpu::PassDesc f;
    f.label = "both";
    f.fragmentSource = "void main() { o_color = vec4(0.5); } // brush-both";
    f.target = t;
    ASSERT_TRUE(gl().runPass(f).ok());
    f.quads = gpu::QuadInstances{1, 4, {0, 0, 1, 1}, ""};
    ASSERT_TRUE(gl().runPass(f).ok());
    ASSERT_TRUE(gl().runPass(f).ok());
    EXPECT_EQ(gl().programs().compiles() - before, 2u);
    gl().releaseTexture(src);
    gl().releaseTexture(t);
}

// ---------------------------------------------------------------------------------------------
// Profile and placement.

GPU_TEST(BrushProfile, AlphaAlongARadiusFollowsTheHardnessRule) {
    // One opaque dab centred on a pixel centre of row 8, on transparent black: along the row the
    // distances are whole pixels, x = d / 20.
    for (bool antialias : {true, false})
        for (double h : {0.0, 0.4, 0.85, 0.99, 1.0}) {
            SCOPED_TRACE(std::string(antialias ? "antialiased" : "aliased") + " h " + std::to_string(h));
            Graph g(test::testNodes());
            g.settings().size = {64, 17};
            must(g.addNode("constant", "clear"));
            must(g.setParam("clear", "color", std::vector<double>{0, 0, 0, 0}));
            must(g.addNode("brush", "b"));
            must(g.connect({"clear"}, "b", "in"));
            char strokes[240];
            std::snprintf(strokes, sizeof strokes,
                          R"([{"points": [[32.5, 8.5]], "radius": 20, "hardness": %.17g, "antialias": %s,
                               "color": [1, 0.5, 0.25, 1]}])",
                          h, antialias ? "true" : "false");
            must(g.setParam("b", "strokes", JsonText{strokes}));
            g.addOutput({"b"});
            Rendered r = render(g);
            EXPECT_EQ(r.passes, 2u) << "copy + one instanced draw";
            int inside = 0, between = 0, outside = 0;
            for (int x = 32; x < 64; ++x) {
                const double d = x + 0.5 - 32.5;
                const double xr = d / 20;
                const double want = expectedAlpha(xr, h, 20, antialias);
                const float* px = r.image.at(x, 8);
                EXPECT_NEAR(px[3], want, 1e-6) << "x " << xr;
                EXPECT_NEAR(px[1], 0.5 * want, 1e-6) << "premultiplied colour";
                if (want == 0) {
                    EXPECT_EQ(px[3], 0.f) << "transparent beyond the fall-off";
                    ++outside;
                } else if (want == 1) {
                    EXPECT_EQ(px[3], 1.f) << "opaque core, x " << xr;
                    ++inside;
                } else {
                    EXPECT_GT(px[3], 0.f);
                    EXPECT_LT(px[3], 1.f);
                    ++between;
                }
            }
            EXPECT_GT(outside, 0);
            if (h > 0) EXPECT_GT(inside, 0);
            // Antialiased, even a hard dab has its outline pixel in between (d = 20, at the radius).
            if (20 * (1 - h) >= 1 || antialias) EXPECT_GT(between, 0);  // a fall-off at least a pixel wide
            if (h == 1 && !antialias) EXPECT_EQ(between, 0) << "an aliased disc";
            test::checkAgainstReference(g, "b", "brush");
        }
}

// A hard dab (hardness 1) is antialiased: moving it by a tenth of a pixel changes no pixel by
// more than about that (its edge is a one-pixel smoothstep, slope ≤ 1.5 per pixel), and its
// alpha sums to its area; "antialias": false is the aliased disc, whose edge pixels flip.
GPU_TEST(BrushProfile, HardDabsAreAntialiasedUnlessAskedNot) {
    auto dab = [](double cx, bool antialias) {
        Graph g(test::testNodes());
        g.settings().size = {32, 32};
        must(g.addNode("constant", "clear"));
        must(g.setParam("clear", "color", std::vector<double>{0, 0, 0, 0}));
        must(g.addNode("brush", "b"));
        must(g.connect({"clear"}, "b", "in"));
        char strokes[200];
        std::snprintf(strokes, sizeof strokes,
                      R"([{"points": [[%.17g, 15.3]], "radius": 6.3, "hardness": 1, "antialias": %s}])", cx,
                      antialias ? "true" : "false");
        must(g.setParam("b", "strokes", JsonText{strokes}));
        g.addOutput({"b"});
        return render(g).image;
    };
    for (bool antialias : {true, false}) {
        SCOPED_TRACE(antialias);
        const ImageF a = dab(15.2, antialias), b = dab(15.3, antialias);
        double change = 0, area = 0;
        for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 32; ++x) {
                change = std::max(change, double(std::abs(a.at(x, y)[3] - b.at(x, y)[3])));
                area += a.at(x, y)[3];
            }
        if (antialias) {
            EXPECT_LE(change, 0.151);
            EXPECT_NEAR(area, M_PI * 6.3 * 6.3, 1.0);
        } else {
            EXPECT_EQ(change, 1.0) << "an aliased disc's edge pixels flip";
        }
    }
}

GPU_TEST(BrushPlacement, DabCountsAndSpacingAlongPolylines) {
    brush::Stroke s;
    s.radius = 4;
    s.spacing = 0.25;  // step 1 px
    s.points = {{0, 0, 1}, {20, 0, 1}};
    auto d = brush::placeDabs(s);
    ASSERT_EQ(d.size(), 21u) << "0, 1, ..., 20: the end is placed when it falls on a step";
    for (std::size_t i = 0; i < d.size(); ++i) EXPECT_DOUBLE_EQ(d[i].x, double(i));

    // The remainder carries across the corner: 0, 1, 2 | 0.5, 1.5, 2.5 along the second segment.
    s.points = {{0, 0, 1}, {2.5, 0, 1}, {2.5, 2.5, 1}};
    d = brush::placeDabs(s);
    ASSERT_EQ(d.size(), 6u);
    const double ys[] = {0, 0, 0, 0.5, 1.5, 2.5};
    const double xs[] = {0, 1, 2, 2.5, 2.5, 2.5};
    for (int i = 0; i < 6; ++i) {
        EXPECT_DOUBLE_EQ(d[std::size_t(i)].x, xs[i]);
        EXPECT_DOUBLE_EQ(d[std::size_t(i)].y, ys[i]);
    }
    EXPECT_DOUBLE_EQ(d[3].motionY, 1.0) << "motion: the segment's direction x the step";

    s.points = {{5, 5, 1}};
    EXPECT_EQ(brush::placeDabs(s).size(), 1u) << "a single point is one dab";
    s.points = {{5, 5, 1}, {5, 5, 1}, {5, 5, 1}};
    EXPECT_EQ(brush::placeDabs(s).size(), 1u) << "coincident points add nothing";
    s.spacing = 0.5;  // step 2
    s.points = {{0, 0, 0.2}, {10, 0, 1}};
    s.pressure = brush::PressureMode::Both;
    d = brush::placeDabs(s);
    ASSERT_EQ(d.size(), 6u);
    EXPECT_NEAR(d[2].radius, 4 * (0.2 + 0.8 * 0.4), 1e-12) << "pressure interpolated along the segment";
    EXPECT_NEAR(d[2].alpha, 0.2 + 0.8 * 0.4, 1e-12);
    s.pressure = brush::PressureMode::Opacity;
    EXPECT_DOUBLE_EQ(brush::placeDabs(s)[2].radius, 4.0);

    // Through the node: the instanced draw's count is the number of dabs that reach the image
    // (the stroke runs 40 px out to the left: those dabs are culled).
    Graph g = plate({32, 32}, "brush", R"([{"points": [[-40, 10], [24, 10], [24, 20]], "radius": 3, "spacing": 0.5}])");
    brush::Stroke node;
    node.radius = 3;
    node.spacing = 0.5;
    node.points = {{-40, 10, 1}, {24, 10, 1}, {24, 20, 1}};
    auto placed = brush::placeDabs(node);
    ASSERT_EQ(placed.size(), 1u + 49u) << "74 px of path at 1.5 px";
    int reaching = 0;
    for (const auto& dab : placed) reaching += brush::dabTouchesImage(dab, {32, 32}) ? 1 : 0;
    // x = -1, 0.5, ..., 23 on the first segment (x = -2.5 misses the pixel centre (0.5, 9.5) by
    // 0.04 px), then all 7 on the second.
    EXPECT_EQ(reaching, 17 + 7);
    RecordingBackend rec;
    Evaluator ev(rec);
    must(ev.evaluate(g));
    ASSERT_EQ(rec.passes.size(), 2u) << "the plate uploads; the brush copies, then draws";
    EXPECT_EQ(rec.passes[0], (std::pair<std::string, int>{"b/copy", -1}));
    EXPECT_EQ(rec.passes[1], (std::pair<std::string, int>{"b/dabs", reaching}));
}

// ---------------------------------------------------------------------------------------------
// GPU against the fp64 references.

GPU_TEST(BrushGpu, BrushMatchesReferenceInBothFormats) {
    Graph g = plate({96, 80}, "brush", R"([
        {"points": [[5, 10], [60, 30], [90, 12]], "radius": 9, "spacing": 0.25, "color": [1, 0.2, 0.1, 1],
         "opacity": 0.35, "hardness": 0.2},
        {"points": [[10, 70, 0.1], [40, 40, 1], [70, 75, 0.3]], "radius": 12, "spacing": 0.1,
         "color": [0.1, 0.4, 1, 0.8], "hardness": 0.7, "pressure": "both"},
        {"points": [[48.3, 50.7]], "radius": 15.2, "hardness": 1, "color": [0.9, 0.9, 0.2, 0.5]},
        {"points": [[80, 60, 1], [95, 79, 0.2]], "radius": 6, "spacing": 0.3, "hardness": 0.0,
         "color": [3, 2, 1, 1], "pressure": "radius"}])");
    Rendered r = render(g);
    EXPECT_EQ(r.passes, 2u);
    test::checkAgainstReference(g, "b", "brush");
}

GPU_TEST(BrushGpu, CloneMatchesReferenceInBothFormats) {
    // Strokes that cross their own earlier dabs, fractional offsets, soft and hard edges.
    Graph g = plate({80, 64}, "clone_brush", R"([
        {"points": [[10, 10], [60, 20], [20, 40], [60, 50]], "radius": 7, "spacing": 0.6, "hardness": 0.3,
         "offset": [6.3, -3.7]},
        {"points": [[70, 10, 0.4], [70, 60, 1]], "radius": 5.5, "spacing": 0.5, "opacity": 0.8},
        {"points": [[40, 30]], "radius": 9.3, "hardness": 1, "offset": [-12.25, 0.5]}])");
    must(g.setParam("b", "offset", std::vector<double>{-4.5, 2.25}));
    Rendered r = render(g);
    EXPECT_GT(r.passes, 3u);
    EXPECT_EQ(r.passes % 2, 1u) << "copy + draw/copy-back pairs";
    test::checkAgainstReference(g, "b", "clone_brush");
}

GPU_TEST(BrushGpu, LiquefyMatchesReferenceInBothFormats) {
    Graph g = plate({96, 80}, "liquefy", R"([
        {"points": [[10, 40], [50, 35], [85, 50]], "radius": 14, "spacing": 0.2, "strength": 0.6, "hardness": 0.2},
        {"points": [[60, 70, 1], [40, 10, 0.3]], "radius": 10, "spacing": 0.25, "strength": -0.4}])");
    must(g.setParam("b", "scale", 1.5));
    Rendered r = render(g);
    EXPECT_EQ(r.passes, 2u) << "offsets + warp";
    test::checkAgainstReference(g, "b", "liquefy");
}

// ---------------------------------------------------------------------------------------------
// Semantics.

GPU_TEST(BrushClone, EachDabReadsTheImageTheDabBeforeLeft) {
    // Two hard aliased dabs, both copying from 4 px to the right. Dab 1 (centre x 12) fills x 10..13 with
    // the plate from x 14..17; dab 2 (centre x 8) copies x 10..13 — which dab 1 has just painted —
    // into x 6..9. So dab 2's pixels end up holding the plate from 8 px to their right (reading the
    // untouched plate would give 4 px).
    const Size size{24, 16};
    Graph g = plate(size, "clone_brush", R"([
        {"points": [[12, 8]], "radius": 2.5, "hardness": 1, "antialias": false, "offset": [4, 0]},
        {"points": [[8, 8]], "radius": 2.5, "hardness": 1, "antialias": false, "offset": [4, 0]}])");
    ImageF in = test::patternImage(size, 7);
    auto inDab = [](int x, int y, double cx) { return std::hypot(x + 0.5 - cx, y + 0.5 - 8) < 2.5; };
    ImageF want = in;
    int twice = 0;
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            int from = inDab(x, y, 8) ? x + 8 : inDab(x, y, 12) ? x + 4 : x;
            twice += inDab(x, y, 8) ? 1 : 0;
            for (int k = 0; k < 4; ++k) want.at(x, y)[k] = in.at(from, y)[k];
        }
    ASSERT_GT(twice, 8);
    Rendered r = render(g);
    EXPECT_EQ(r.passes, 5u) << "copy, then draw + copy-back per dab: dab 2 reads what dab 1 writes";
    EXPECT_EQ(r.image.pixels, want.pixels) << "hard dabs at a whole-pixel offset copy exactly";
    auto ref = evaluateReference(g, {{"b"}});
    ASSERT_TRUE(ref.ok());
    EXPECT_EQ(test::compare(want, (*ref)[0]).maxAbs, 0.0) << "the reference has the same semantics";

    // Apart, the two dabs neither read nor write each other's pixels: one batch, same result as one by one.
    Graph apart = plate(size, "clone_brush", R"([
        {"points": [[4, 4]], "radius": 2.5, "hardness": 0.5, "offset": [3, 0]},
        {"points": [[16, 12]], "radius": 2.5, "hardness": 0.5, "offset": [-3, 0.5]}])");
    EXPECT_EQ(render(apart).passes, 3u) << "copy + one draw + one copy-back";
    test::checkAgainstReference(apart, "b", "clone_brush");
}

GPU_TEST(BrushLiquefy, ZeroStrengthIsTheIdentity) {
    const std::string strokes = R"([{"points": [[10, 10], [50, 40]], "radius": 12, "strength": 0}])";
    Graph g = plate({64, 48}, "liquefy", strokes);
    Rendered r = render(g);
    EXPECT_EQ(r.image.pixels, test::patternImage({64, 48}, 7).pixels);
    EXPECT_EQ(r.passes, 0u);
    EXPECT_EQ(r.skip, SkipReason::Folded);
    // Strength everywhere but a zero scale: the same.
    must(g.setParam("b", "strokes", JsonText{R"([{"points": [[10, 10], [50, 40]], "radius": 12}])"}));
    must(g.setParam("b", "scale", 0.0));
    EXPECT_EQ(render(g).passes, 0u);
    // A liquefy that does run moves pixels only near its stroke.
    must(g.setParam("b", "scale", 1.0));
    Rendered moved = render(g);
    EXPECT_EQ(moved.passes, 2u);
    EXPECT_NE(moved.image.pixels, r.image.pixels);
    for (int k = 0; k < 4; ++k) EXPECT_EQ(moved.image.at(60, 5)[k], r.image.at(60, 5)[k]) << "far from the stroke";
}

GPU_TEST(BrushFold, NoStrokesOrStrokesOffTheImageRunNoPass) {
    for (const char* type : {"brush", "clone_brush", "liquefy"}) {
        const std::string clone = std::string(type) == "clone_brush" ? R"(, "offset": [5, 5])" : "";
        for (std::string strokes :
             {std::string("[]"), R"([{"points": [[-30, -30], [-10, -40]], "radius": 8)" + clone + "}]",
              R"([{"points": [[100, 10]], "radius": 20)" + clone + "}]",
              R"([{"points": [[10, 10]], "radius": 5, "opacity": 0)" + clone + "}]"}) {
            Graph g = plate({40, 30}, type, strokes);
            test::NullBackend null;
            Rendered r = render(g, null);
            EXPECT_EQ(r.passes, 0u) << type << " " << strokes;
            EXPECT_EQ(r.skip, SkipReason::Folded) << type << " " << strokes;
        }
        // A stroke that reaches the image runs.
        Graph g = plate({40, 30}, type, R"([{"points": [[-5, 10], [20, 10]], "radius": 8)" + clone + "}]");
        test::NullBackend null;
        Rendered r = render(g, null);
        EXPECT_FALSE(r.skip.has_value()) << type;
        EXPECT_GE(r.passes, 2u) << type;
    }
    // A transparent brush colour and a zero clone offset do nothing either.
    EXPECT_EQ(render(plate({20, 20}, "brush", R"([{"points": [[10, 10]], "color": [1, 0, 0, 0]}])")).skip,
              SkipReason::Folded);
    EXPECT_EQ(render(plate({20, 20}, "clone_brush", R"([{"points": [[10, 10]]}])")).skip, SkipReason::Folded);
}

TEST(BrushJson, BadStrokeDataIsReportedAtItsPointerOnLoad) {
    auto load = [](const std::string& type, const std::string& strokes) {
        std::string text = R"({"format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},
            "nodes": {"p": {"type": "constant"}, "paint": {"type": ")" +
                           type + R"(", "inputs": {"in": "p"}, "params": {"strokes": )" + strokes +
                           R"(}}}, "outputs": ["paint"]})";
        return loadGraphString(text, builtinNodes());
    };
    struct Case {
        const char* type;
        const char* strokes;
        const char* says;
    };
    const Case cases[] = {
        {"brush", R"({"points": [[1, 2]]})", "expected an array of strokes"},
        {"brush", R"([{"points": [[1, 2], [3]]}])", "/0/points/1: expected [x, y] or [x, y, pressure]"},
        {"brush", R"([{"points": [[1, 2]]}, {"points": [[1, 2, 1.5]]}])", "/1/points/0/2: expected a number in [0, 1]"},
        {"brush", R"([{"points": [[1, 2]], "radius": -3}])", "/0/radius: expected a number in [0, 4096]"},
        {"brush", R"([{"points": [[1, 2]], "colour": [1, 0, 0, 1]}])", "/0/colour: unknown stroke key"},
        {"brush", R"([{"points": [[1, 2]], "color": [1, 0, 0]}])", "/0/color: expected [r, g, b, a]"},
        {"brush", R"([{"points": [[1, 2]], "pressure": "size"}])", "/0/pressure: expected one of"},
        {"brush", R"([{"radius": 3}])", "/0: a stroke needs \"points\""},
        {"brush", R"([{"points": [[0, 0], [100000, 0]], "radius": 1, "spacing": 0.02}])", "more than 20000 dabs"},
        {"clone_brush", R"([{"points": [[1, 2]], "color": [1, 0, 0, 1]}])", "/0/color: unknown stroke key"},
        {"clone_brush", R"([{"points": [[1, 2]], "offset": [1]}])", "/0/offset: expected [dx, dy]"},
        {"liquefy", R"([{"points": [[1, 2]], "strength": "much"}])", "/0/strength: expected a number"},
    };
    for (const auto& c : cases) {
        auto g = load(c.type, c.strokes);
        ASSERT_FALSE(g.ok()) << c.strokes;
        ASSERT_FALSE(g.problems.empty());
        EXPECT_EQ(g.problems[0].where, "/nodes/paint/params/strokes") << c.strokes;
        EXPECT_NE(g.problems[0].message.find(c.says), std::string::npos) << g.message();
    }
    auto good = load("brush", R"([{"points": [[1, 2], [3, 4, 0.5]], "radius": 3, "color": [1, 0, 0, 1]}])");
    EXPECT_TRUE(good.ok()) << good.message();
}

// liquefy's offset field: written out with `output: offset` and fed back into a liquefy with no
// strokes it repeats the warp (whatever that node's scale); a uniform field alone translates; both
// against the reference.
GPU_TEST(BrushLiquefy, TheOffsetFieldCanBeSavedAndFedBack) {
    const std::string strokes = R"([{"points": [[10, 40], [50, 35], [85, 50]], "radius": 14, "strength": 0.6}])";
    Graph g = plate({96, 80}, "liquefy", strokes);
    must(g.setParam("b", "scale", 1.5));
    must(g.addNode("liquefy", "field"));
    must(g.connect({"plate"}, "field", "in"));
    must(g.setParam("field", "strokes", JsonText{strokes}));
    must(g.setParam("field", "scale", 1.5));
    must(g.setParam("field", "output", std::string("offset")));
    must(g.addNode("liquefy", "again"));  // no strokes: the field alone
    must(g.connect({"plate"}, "again", "in"));
    must(g.connect({"field"}, "again", "offset"));
    must(g.setParam("again", "scale", 7.0));  // scales painted offsets only: none here
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {{"b"}, {"field"}, {"again"}}));
    const ImageF direct = *ev.read({"b"}), field = *ev.read({"field"}), replay = *ev.read({"again"});
    EXPECT_EQ(replay.pixels, direct.pixels) << "the same offsets, the same warp";
    double longest = 0;
    for (int y = 0; y < 80; ++y)
        for (int x = 0; x < 96; ++x) {
            longest = std::max(longest, double(std::hypot(field.at(x, y)[0], field.at(x, y)[1])));
            EXPECT_EQ(field.at(x, y)[2], 0.0f);
            EXPECT_EQ(field.at(x, y)[3], 1.0f);
        }
    EXPECT_GT(longest, 3.0) << "the strokes drag by several pixels";
    test::checkAgainstReference(g, "field", "liquefy");
    // In half the field is itself a half value, rounded by up to 2^-12 of its ~10 px, which the
    // plate's contrast (up to ~6 per px) turns into up to 6 times the node's own half bound.
    test::checkAgainstReference(g, "again", "liquefy", 6.0);

    // A uniform field (3, -2) and no strokes: out(p) = in(p - (3, -2)), away from the clamped edges.
    Graph t(test::testNodes());
    t.settings().size = {40, 30};
    must(t.addNode("pattern", "plate"));
    must(t.addNode("constant", "shift"));
    must(t.setParam("shift", "color", std::vector<double>{3, -2, 0, 1}));
    must(t.addNode("liquefy", "b"));
    must(t.connect({"plate"}, "b", "in"));
    must(t.connect({"shift"}, "b", "offset"));
    Evaluator e2(test::testBackend());
    must(e2.evaluate(t, {{"b"}, {"plate"}}));
    const ImageF moved = *e2.read({"b"}), in = *e2.read({"plate"});
    for (int y = 0; y < 26; ++y)
        for (int x = 3; x < 40; ++x)
            for (int k = 0; k < 4; ++k) ASSERT_EQ(moved.at(x, y)[k], in.at(x - 3, y + 2)[k]) << x << "," << y;
    test::checkAgainstReference(t, "b", "liquefy");
}

// An image tip: its channel stretched over each dab's square replaces the round profile. A flat
// tip paints the whole square (pixel centres within radius of the centre on each axis) and nothing
// else; a patterned tip matches the reference, by alpha and by luminance; sub-pixel dabs fade.
GPU_TEST(BrushTip, AnImageTipShapesTheDabs) {
    auto withTip = [](const std::string& strokes, const std::string& tipType, Size tipSize,
                      const std::string& channel) {
        Graph g = plate({64, 48}, "brush", strokes);
        must(g.addNode(tipType, "tip"));
        if (tipType == "constant") {
            must(g.setParam("tip", "color", std::vector<double>{0.5, 0.5, 0.5, 1}));
        } else {
            must(g.setParam("tip", "seed", std::int64_t(3)));
        }
        must(g.setParam("tip", "width", std::int64_t(tipSize.width)));
        must(g.setParam("tip", "height", std::int64_t(tipSize.height)));
        must(g.connect({"tip"}, "b", "tip"));
        must(g.setParam("b", "tip_channel", channel));
        return g;
    };
    // One dab of radius 5.5 at (20.3, 20.8), opaque red, a flat tip: the square [14.8, 25.8) ×
    // [15.3, 26.3] holds the centres x + 0.5 of x = 15 … 25 and y = 15 … 25.
    Graph flat =
        withTip(R"([{"points": [[20.3, 20.8]], "radius": 5.5, "color": [1, 0, 0, 1]}])", "constant", {8, 8}, "alpha");
    const ImageF plateImg = test::patternImage({64, 48}, 7);
    const Rendered r = render(flat);
    int painted = 0;
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x) {
            const bool inside = x >= 15 && x <= 25 && y >= 15 && y <= 25;
            const bool red = r.image.at(x, y)[0] == 1.0f && r.image.at(x, y)[1] == 0.0f && r.image.at(x, y)[3] == 1.0f;
            if (inside) EXPECT_TRUE(red) << x << "," << y;
            else EXPECT_EQ(r.image.at(x, y)[1], plateImg.at(x, y)[1]) << x << "," << y << " untouched";
            painted += red;
        }
    EXPECT_EQ(painted, 11 * 11);
    test::checkAgainstReference(flat, "b", "brush");
    const std::string strokes =
        R"([{"points": [[8, 10], [40, 30], [56, 12]], "radius": 7, "spacing": 0.4, "color": [0.2, 0.6, 1, 0.8],
             "opacity": 0.7},
            {"points": [[10, 40], [50, 44]], "radius": 0.3, "spacing": 4, "color": [1, 1, 0, 1]}])";
    for (const char* channel : {"alpha", "luminance", "green"}) {
        SCOPED_TRACE(channel);
        Graph g = withTip(strokes, "pattern", {9, 13}, channel);
        test::checkAgainstReference(g, "b", "brush");
    }
}
