// transform and cornerpin: GPU against the fp64 reference for every filter in both working formats,
// exactness of identity / integer shifts / quarter turns, the anti-aliasing of the mipmap and
// anisotropic filters against a brute-force supersampled oracle, the perspective matrix and the
// corner pin against hand-computed maps, the outside modes, the horizon and the canvas size rule.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// Test pictures by name; the `held` node hands one to the graph (uploaded as it is, so the fp64
// reference sees exactly the floats the GPU gets).
std::map<std::string, ImageF>& heldImages() {
    static std::map<std::string, ImageF> images;
    return images;
}

const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        NodeType t;
        t.name = "held";
        t.family = "test";
        t.description = "a test picture from heldImages() (tests only)";
        t.params = {stringParam("name", "", "key in heldImages()")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            auto it = heldImages().find(c.params.getString("name"));
            if (it == heldImages().end())
                return Error(ErrorKind::Input, "held: no image " + c.params.getString("name"));
            return std::vector<Size>{it->second.size()};
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), heldImages().at(c.params().getString("name")));
        };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{heldImages().at(c.params.getString("name")).cast<double>()};
        };
        reg.add(std::move(t));
        return reg;
    }();
    return r;
}

std::string hold(const std::string& name, ImageF img) {
    heldImages()[name] = std::move(img);
    return name;
}

// Texel (i, j) holds its own centre (i + 0.5, j + 0.5): bilinear sampling of it returns the sample
// position itself (away from the edges), so a render shows where each output pixel sampled.
ImageF ramp(int w, int h) {
    ImageF img(w, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            p[0] = float(x + 0.5);
            p[1] = float(y + 0.5);
            p[2] = 0;
            p[3] = 1;
        }
    return img;
}

// Opaque grey checker: cells of `cell` pixels, 1 and 0.
ImageF checker(int w, int h, int cell) {
    ImageF img(w, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float v = ((x / cell + y / cell) % 2) ? 1.0f : 0.0f;
            float* p = img.at(x, y);
            p[0] = p[1] = p[2] = v;
            p[3] = 1;
        }
    return img;
}

using Params = std::vector<std::pair<std::string, ParamValue>>;

Graph makeGraph(const std::string& image, const Params& params, const std::string& type = "transform") {
    Graph g(registry());
    EXPECT_TRUE(g.addNode("held", "src").ok());
    EXPECT_TRUE(g.setParam("src", "name", image).ok());
    EXPECT_TRUE(g.addNode(type, "t").ok());
    for (const auto& [k, v] : params) {
        Status s = g.setParam("t", k, v);
        EXPECT_TRUE(s.ok()) << k << ": " << (s.ok() ? "" : s.geterror());
    }
    EXPECT_TRUE(g.connect({"src"}, "t", "in").ok());
    return g;
}

ImageF render(const Graph& g, gpu::Format format = gpu::Format::RGBA32F) {
    Graph copy = g;
    copy.settings().format = format;
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(copy, {{"t"}});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (!st.ok()) return {};
    auto img = ev.read({"t"});
    EXPECT_TRUE(img.ok());
    return img.ok() ? *img : ImageF{};
}

ImageD reference(const Graph& g) {
    auto r = evaluateReference(g, {{"t"}});
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? (*r)[0] : ImageD{};
}

std::vector<double> v2(double x, double y) { return {x, y}; }
std::vector<double> v3(double x, double y, double z) { return {x, y, z}; }

const std::vector<std::string> kFilters{"nearest", "bilinear", "bicubic", "mipmap", "anisotropic"};

// Solves the 8×8 system of the homography taking from[i] to to[i] (h22 = 1), by Gaussian
// elimination with partial pivoting — independent of the node's closed form.
std::array<double, 9> homography(const std::array<std::array<double, 2>, 4>& from,
                                 const std::array<std::array<double, 2>, 4>& to) {
    double a[8][9] = {};
    for (int i = 0; i < 4; ++i) {
        double x = from[i][0], y = from[i][1], X = to[i][0], Y = to[i][1];
        double r0[9] = {x, y, 1, 0, 0, 0, -X * x, -X * y, X};
        double r1[9] = {0, 0, 0, x, y, 1, -Y * x, -Y * y, Y};
        for (int k = 0; k < 9; ++k) {
            a[2 * i][k] = r0[k];
            a[2 * i + 1][k] = r1[k];
        }
    }
    for (int c = 0; c < 8; ++c) {
        int piv = c;
        for (int r = c + 1; r < 8; ++r)
            if (std::abs(a[r][c]) > std::abs(a[piv][c])) piv = r;
        for (int k = 0; k < 9; ++k) std::swap(a[c][k], a[piv][k]);
        for (int r = 0; r < 8; ++r) {
            if (r == c) continue;
            double f = a[r][c] / a[c][c];
            for (int k = c; k < 9; ++k) a[r][k] -= f * a[c][k];
        }
    }
    std::array<double, 9> h{};
    for (int i = 0; i < 8; ++i) h[i] = a[i][8] / a[i][i];
    h[8] = 1;
    return h;
}

std::array<double, 2> apply(const std::array<double, 9>& h, double x, double y) {
    double w = h[6] * x + h[7] * y + h[8];
    return {(h[0] * x + h[1] * y + h[2]) / w, (h[3] * x + h[4] * y + h[5]) / w};
}

// Values that differ (a size mismatch counts every value).
std::size_t countDifferent(const ImageF& a, const ImageF& b) {
    if (a.size() != b.size()) return std::max(a.pixels.size(), b.pixels.size()) + 1;
    std::size_t n = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) n += a.pixels[i] != b.pixels[i];
    return n;
}

double rmsDifference(const ImageF& a, const ImageD& b) {
    double sum = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) sum += (a.pixels[i] - b.pixels[i]) * (a.pixels[i] - b.pixels[i]);
    return std::sqrt(sum / double(a.pixels.size()));
}

}  // namespace

// Every filter, on noise, through an affine map (rotate + anisotropic scale + skew + subpixel
// translate), perspective ones (mild, and strongly minifying) and a magnifying one, under each
// outside rule. 96×80 gives odd pyramid levels (5×3, 3×2), where `outside` fills the missing texels.
GPU_TEST(TransformReference, EveryFilterMatchesFp64InBothFormats) {
    std::string noise = hold("noise", test::patternImage({96, 80}, 5));
    struct Case {
        const char* label;
        Params params;
    };
    const std::vector<Case> cases = {
        {"affine/black",
         {{"rotate", 23.0}, {"scale", v2(0.62, 0.41)}, {"skew", v2(12, -7)}, {"translate", v2(3.3, -2.1)}}},
        {"perspective/clamp",
         {{"rotate", -11.0}, {"matrix_row2", v3(0.004, 0.0015, 1)}, {"outside", std::string("clamp")}}},
        {"minify/wrap",
         {{"rotate", -31.0},
          {"scale", v2(0.3, 0.22)},
          {"matrix_row2", v3(-0.003, 0.002, 1)},
          {"outside", std::string("wrap")}}},
        {"magnify/wrap",
         {{"rotate", 37.0},
          {"scale", v2(2.7, 1.9)},
          {"outside", std::string("wrap")},
          {"width", std::int64_t(72)},
          {"height", std::int64_t(64)}}},
    };
    for (const auto& c : cases)
        for (const auto& f : kFilters) {
            if (f == "nearest") continue;  // below, on maps that keep clear of texel boundaries
            Params p = c.params;
            p.push_back({"filter", f});
            Graph g = makeGraph(noise, p);
            std::printf("[case] %s %s\n", c.label, f.c_str());
            SCOPED_TRACE(std::string(c.label) + " " + f);
            test::checkAgainstReference(g, "t", "transform");
        }
    // Nearest is discontinuous at texel boundaries, so a map whose sample positions come within
    // float rounding (~1e-5 px) of one could pick the other texel; these stay ≥ 0.04 px away.
    for (const char* outside : {"black", "clamp", "wrap"}) {
        Graph g = makeGraph(noise, {{"filter", std::string("nearest")},
                                    {"scale", v2(0.75, 1.25)},
                                    {"translate", v2(0.1, 0.3)},
                                    {"outside", std::string(outside)}});
        std::printf("[case] scale %s nearest\n", outside);
        test::checkAgainstReference(g, "t", "transform");
    }
}

GPU_TEST(TransformReference, CornerpinMatchesFp64) {
    std::string noise = hold("noise64", test::patternImage({64, 64}, 9));
    for (const auto& f : {"bilinear", "bicubic", "mipmap", "anisotropic"}) {
        Graph g = makeGraph(noise,
                            {{"filter", std::string(f)},
                             {"units", std::string("pixels")},
                             {"top_left", v2(20, 6)},
                             {"top_right", v2(45, 4)},
                             {"bottom_right", v2(63, 60)},
                             {"bottom_left", v2(2, 58)}},
                            "cornerpin");
        std::printf("[case] cornerpin %s\n", f);
        test::checkAgainstReference(g, "t", "cornerpin");
    }
}

// Pixel centres map to pixel centres, so every filter weights exactly one texel by 1.
GPU_TEST(TransformExact, IdentityReturnsTheInputForEveryFilter) {
    ImageF src = test::patternImage({61, 47}, 3);
    std::string name = hold("odd", src);
    for (const auto& f : kFilters)
        for (const char* outside : {"black", "clamp", "wrap"}) {
            ImageF out = render(makeGraph(name, {{"filter", f}, {"outside", std::string(outside)}}));
            EXPECT_EQ(countDifferent(out, src), 0u) << f << " " << outside;
        }
    // The corner pin's default corners are the identity too.
    EXPECT_EQ(countDifferent(render(makeGraph(name, {{"filter", std::string("bicubic")}}, "cornerpin")), src), 0u);
}

GPU_TEST(TransformExact, IntegerTranslateShiftsThePixels) {
    ImageF src = test::patternImage({40, 30}, 4);
    std::string name = hold("shift", src);
    for (const auto& f : kFilters) {
        ImageF out = render(makeGraph(name, {{"filter", f}, {"translate", v2(5, -3)}}));
        ASSERT_EQ(out.size(), src.size());
        int bad = 0;
        for (int y = 0; y < 30; ++y)
            for (int x = 0; x < 40; ++x)
                for (int k = 0; k < 4; ++k) {
                    int sx = x - 5, sy = y + 3;
                    bool inside = sx >= 0 && sy < 30;
                    float want = inside ? src.at(sx, sy)[k] : 0.0f;
                    if (out.at(x, y)[k] != want) ++bad;
                }
        EXPECT_EQ(bad, 0) << f;
    }
}

// Positive angles turn clockwise on screen (y down): out(x, y) = in(y, W − 1 − x) for 90°.
GPU_TEST(TransformExact, QuarterTurnIsAnExactPixelRotation) {
    for (int w : {64, 63}) {
        ImageF src = test::patternImage({w, w}, 7);
        std::string name = hold("square" + std::to_string(w), src);
        for (const char* f : {"nearest", "bilinear", "bicubic"}) {
            for (double angle : {90.0, -270.0}) {
                ImageF out = render(makeGraph(name, {{"filter", std::string(f)}, {"rotate", angle}}));
                int bad = 0;
                for (int y = 0; y < w; ++y)
                    for (int x = 0; x < w; ++x)
                        for (int k = 0; k < 4; ++k)
                            if (out.at(x, y)[k] != src.at(y, w - 1 - x)[k]) ++bad;
                EXPECT_EQ(bad, 0) << f << " " << angle << " size " << w;
            }
            ImageF half = render(makeGraph(name, {{"filter", std::string(f)}, {"rotate", 180.0}}));
            int bad = 0;
            for (int y = 0; y < w; ++y)
                for (int x = 0; x < w; ++x)
                    for (int k = 0; k < 4; ++k)
                        if (half.at(x, y)[k] != src.at(w - 1 - x, w - 1 - y)[k]) ++bad;
            EXPECT_EQ(bad, 0) << f << " 180 size " << w;
        }
    }
}

// A one-pixel checker shrunk to a quarter (and turned a little, so plain sampling cannot land on
// a lucky phase): without a pyramid the result aliases into a moiré; with it, it is flat grey.
GPU_TEST(TransformMinification, MipmapRemovesTheAliasingOfAFineChecker) {
    std::string name = hold("fine", checker(128, 128, 1));
    auto deviation = [&](const std::string& filter) {
        ImageF out = render(makeGraph(name, {{"filter", filter}, {"scale", v2(0.25, 0.25)}, {"rotate", 5.0}}));
        double sum = 0;
        int n = 0;
        for (int y = 52; y < 76; ++y)  // well inside the 32×32 picture centred on (64, 64)
            for (int x = 52; x < 76; ++x, ++n) sum += (out.at(x, y)[0] - 0.5) * (out.at(x, y)[0] - 0.5);
        double rms = std::sqrt(sum / n);
        std::printf("[alias] %-11s rms deviation from mean grey %.4f\n", filter.c_str(), rms);
        return rms;
    };
    double nearest = deviation("nearest"), bilinear = deviation("bilinear"), bicubic = deviation("bicubic");
    double mip = deviation("mipmap"), aniso = deviation("anisotropic");
    EXPECT_GT(nearest, 0.3);
    EXPECT_GT(bilinear, 0.1);
    EXPECT_GT(bicubic, 0.1);
    EXPECT_LT(mip, 0.01);
    EXPECT_LT(mip, 0.1 * bilinear);
    EXPECT_LT(aniso, 0.01);
}

// A checker floor seen at a grazing angle. The oracle: 16×16 point samples per output pixel through
// the exact inverse map (a homography solved here independently), each taking the texel it lands
// in — the box-filtered area average of the piecewise-constant picture. Trilinear blurs the
// receding rows (its LOD follows the longer footprint axis); anisotropic probes stay sharp across.
GPU_TEST(TransformMinification, AnisotropicIsCloserToSupersampledTruthThanTrilinear) {
    const int n = 128, cell = 4;
    ImageF tex = checker(n, n, cell);
    std::string name = hold("floor", tex);
    const std::array<std::array<double, 2>, 4> quad{{{54, 10}, {74, 10}, {128, 126}, {0, 126}}};
    const std::array<std::array<double, 2>, 4> rect{{{0, 0}, {double(n), 0}, {double(n), double(n)}, {0, double(n)}}};
    const auto inv = homography(quad, rect);  // output → input
    ImageD truth(n, n);
    const int ss = 16;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            double sum[4] = {0, 0, 0, 0};
            for (int j = 0; j < ss; ++j)
                for (int i = 0; i < ss; ++i) {
                    auto u = apply(inv, x + (i + 0.5) / ss, y + (j + 0.5) / ss);
                    // The picture as the filters reconstruct it: bilinear between texel centres,
                    // transparent beyond the edge.
                    double fx = u[0] - 0.5 - std::floor(u[0] - 0.5), fy = u[1] - 0.5 - std::floor(u[1] - 0.5);
                    int tx = int(std::floor(u[0] - 0.5)), ty = int(std::floor(u[1] - 0.5));
                    for (int b = 0; b < 2; ++b)
                        for (int a = 0; a < 2; ++a) {
                            int px = tx + a, py = ty + b;
                            if (px < 0 || py < 0 || px >= n || py >= n) continue;
                            double w = (a ? fx : 1 - fx) * (b ? fy : 1 - fy);
                            for (int k = 0; k < 4; ++k) sum[k] += w * tex.at(px, py)[k];
                        }
                }
            for (int k = 0; k < 4; ++k) truth.at(x, y)[k] = sum[k] / (ss * ss);
        }
    auto error = [&](const std::string& filter) {
        Params p{{"filter", filter}, {"units", std::string("pixels")}, {"max_anisotropy", std::int64_t(16)}};
        const char* names[4] = {"top_left", "top_right", "bottom_right", "bottom_left"};
        for (int i = 0; i < 4; ++i) p.push_back({names[i], v2(quad[i][0], quad[i][1])});
        double e = rmsDifference(render(makeGraph(name, p, "cornerpin")), truth);
        std::printf("[oracle] %-11s rms error against 16x16 supersampling %.4f\n", filter.c_str(), e);
        return e;
    };
    double bilinear = error("bilinear"), trilinear = error("mipmap"), aniso = error("anisotropic");
    EXPECT_LT(trilinear, 0.6 * bilinear);  // measured 0.0287 vs 0.0689
    EXPECT_LT(aniso, 0.7 * trilinear);     // measured 0.0156 vs 0.0287
}

// The perspective matrix alone: F(x, y) = (x, y) / (1 + x/64). A ramp shows, in every output pixel,
// the input position it sampled; mapping that position forward must give the pixel's centre.
GPU_TEST(TransformPerspective, MatrixMapsPointsWhereExpected) {
    std::string name = hold("ramp96", ramp(96, 96));
    ImageF out = render(makeGraph(name, {{"matrix_row2", v3(1.0 / 64, 0, 1)}}));
    // A point worked by hand: output centre (31.5, 15.5) comes from (31.5, 15.5)·64/32.5.
    EXPECT_NEAR(out.at(31, 15)[0], 31.5 * 64 / 32.5, 1e-3);
    EXPECT_NEAR(out.at(31, 15)[1], 15.5 * 64 / 32.5, 1e-3);
    // Everywhere the sample lies inside the ramp (0.5 from its edge), forward(sample) = centre.
    int checked = 0;
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            double ux = x + 0.5, uy = y + 0.5;
            double sx = ux / (1 - ux / 64), sy = uy / (1 - ux / 64);  // the inverse, for the test's mask
            if (!(ux < 64) || sx < 0.5 || sy < 0.5 || sx > 95.5 || sy > 95.5) {
                continue;
            }
            const float* p = out.at(x, y);
            double w = 1 + p[0] / 64.0;
            EXPECT_NEAR(p[0] / w, ux, 2e-3) << x << "," << y;
            EXPECT_NEAR(p[1] / w, uy, 2e-3) << x << "," << y;
            ++checked;
        }
    EXPECT_GT(checked, 1000);
}

GPU_TEST(TransformPerspective, CornerpinPutsTheCornersOnThePoints) {
    std::string name = hold("ramp64", ramp(64, 64));
    const std::array<std::array<double, 2>, 4> quad{{{10, 4}, {60, 12}, {50, 62}, {3, 40}}};
    const std::array<std::array<double, 2>, 4> rect{{{0, 0}, {64, 0}, {64, 64}, {0, 64}}};
    const auto inv = homography(quad, rect);
    for (const char* units : {"pixels", "fraction"}) {
        Params p{{"units", std::string(units)}};
        const char* names[4] = {"top_left", "top_right", "bottom_right", "bottom_left"};
        double scale = std::string(units) == "pixels" ? 1.0 : 1.0 / 64;
        for (int i = 0; i < 4; ++i) p.push_back({names[i], v2(quad[i][0] * scale, quad[i][1] * scale)});
        ImageF out = render(makeGraph(name, p, "cornerpin"));
        int checked = 0;
        for (int y = 0; y < 64; ++y)
            for (int x = 0; x < 64; ++x) {
                auto u = apply(inv, x + 0.5, y + 0.5);
                if (u[0] < 0.5 || u[1] < 0.5 || u[0] > 63.5 || u[1] > 63.5) continue;
                EXPECT_NEAR(out.at(x, y)[0], u[0], 1e-3) << units << " " << x << "," << y;
                EXPECT_NEAR(out.at(x, y)[1], u[1], 1e-3) << units << " " << x << "," << y;
                ++checked;
            }
        EXPECT_GT(checked, 1000) << units;
    }
}

GPU_TEST(TransformOutside, BlackClampAndWrap) {
    ImageF src = ramp(32, 24);
    std::string name = hold("ramp32", src);
    auto run = [&](const char* outside, Params p) {
        p.push_back({"filter", std::string("nearest")});
        p.push_back({"outside", std::string(outside)});
        return render(makeGraph(name, p));
    };
    // Shifted by (10, 6): the uncovered band is black, a copy of the edge, or the far side.
    for (const char* outside : {"black", "clamp", "wrap"}) {
        ImageF out = run(outside, {{"translate", v2(10, 6)}});
        int bad = 0;
        for (int y = 0; y < 24; ++y)
            for (int x = 0; x < 32; ++x) {
                int sx = x - 10, sy = y - 6;
                std::array<float, 4> want{0, 0, 0, 0};
                bool inside = sx >= 0 && sy >= 0;
                if (std::string(outside) == "clamp") sx = std::max(sx, 0), sy = std::max(sy, 0), inside = true;
                if (std::string(outside) == "wrap") sx = (sx + 32) % 32, sy = (sy + 24) % 24, inside = true;
                if (inside)
                    for (int k = 0; k < 4; ++k) want[k] = src.at(sx, sy)[k];
                for (int k = 0; k < 4; ++k)
                    if (out.at(x, y)[k] != want[k]) ++bad;
            }
        EXPECT_EQ(bad, 0) << outside;
    }
    // Shrunk to half about the top-left corner: wrap tiles the picture 2×2.
    ImageF tiles = run("wrap", {{"scale", v2(0.5, 0.5)}, {"pivot_from", std::string("top-left")}});
    int bad = 0;
    for (int y = 0; y < 24; ++y)
        for (int x = 0; x < 32; ++x)
            for (int k = 0; k < 4; ++k)
                if (tiles.at(x, y)[k] != src.at((2 * x + 1) % 32, (2 * y + 1) % 24)[k]) ++bad;
    EXPECT_EQ(bad, 0);
    // Bilinear against black fades the edge: half a texel out, half the edge value.
    ImageF soft = render(makeGraph(name, {{"translate", v2(0.5, 0)}}));
    EXPECT_FLOAT_EQ(soft.at(0, 5)[3], 0.5f);
    EXPECT_FLOAT_EQ(soft.at(0, 5)[1], 0.5f * 5.5f);
}

// Beyond the horizon of a perspective map nothing is drawn, not even by clamp or wrap; a singular
// map draws nothing; and −M is the same projective map as M.
GPU_TEST(TransformOutside, HorizonAndSingularMapsAreTransparent) {
    ImageF white(64, 64, 1.0f);
    std::string name = hold("white", white);
    // Inverse map q.z = 1.5 − y/32 (zero at output row 48): forward row 2 = (0, 1/48, 2/3).
    for (const char* outside : {"black", "clamp", "wrap"})
        for (const char* filter : {"nearest", "bilinear", "anisotropic"}) {
            Params p{{"matrix_row2", v3(0, 1.0 / 48, 2.0 / 3)},
                     {"outside", std::string(outside)},
                     {"filter", std::string(filter)}};
            ImageF out = render(makeGraph(name, p));
            for (auto& [k, v] : p)
                if (k == "matrix_row2") v = v3(0, -1.0 / 48, -2.0 / 3);
            p.push_back({"matrix_row0", v3(-1, 0, 0)});
            p.push_back({"matrix_row1", v3(0, -1, 0)});
            ImageF negated = render(makeGraph(name, p));
            EXPECT_EQ(countDifferent(out, negated), 0u) << outside << " " << filter;
            for (int x = 3; x < 64; x += 7) {
                EXPECT_EQ(out.at(x, 48)[3], 0.0f) << outside << " " << filter;
                EXPECT_EQ(out.at(x, 63)[3], 0.0f) << outside << " " << filter;
                EXPECT_GT(out.at(x, 5)[3], 0.99f) << outside << " " << filter;
                if (std::string(outside) != "black") EXPECT_GT(out.at(x, 47)[3], 0.99f) << outside << " " << filter;
            }
        }
    ImageF flat = render(makeGraph(name, {{"scale", v2(0, 1)}, {"outside", std::string("clamp")}}));
    for (float v : flat.pixels) ASSERT_EQ(v, 0.0f);
    ImageF pinned = render(makeGraph(name, {{"top_right", v2(0.5, 0.5)}, {"bottom_right", v2(1, 1)}}, "cornerpin"));
    for (float v : pinned.pixels) ASSERT_EQ(v, 0.0f) << "three corners on a line";
}

GPU_TEST(TransformCanvas, WidthAndHeightSetTheOutputSizeAndTheInputStaysTopLeft) {
    ImageF src = test::patternImage({20, 16}, 2);
    std::string name = hold("small", src);
    ImageF same = render(makeGraph(name, {{"rotate", 10.0}}));
    EXPECT_EQ(same.size(), (Size{20, 16}));
    ImageF big = render(makeGraph(name, {{"width", std::int64_t(33)}, {"height", std::int64_t(25)}}));
    ASSERT_EQ(big.size(), (Size{33, 25}));
    for (int y = 0; y < 25; ++y)
        for (int x = 0; x < 33; ++x)
            for (int k = 0; k < 4; ++k) {
                float want = (x < 20 && y < 16) ? src.at(x, y)[k] : 0.0f;
                ASSERT_EQ(big.at(x, y)[k], want) << x << "," << y;
            }
    ImageF narrow = render(makeGraph(name, {{"width", std::int64_t(7)}}));
    EXPECT_EQ(narrow.size(), (Size{7, 16}));
    Graph g = makeGraph(name, {{"width", std::int64_t(9)}}, "cornerpin");
    EXPECT_EQ(reference(g).size(), (Size{9, 16}));
}

// An affine map's LOD is the same at every pixel, so only the pyramid levels up to ⌊λ⌋ + 1 are
// built (nodes/transform/Transform.cpp, reachableLevels); a perspective map may reach any level. The fp64
// reference always builds the whole pyramid, so the results below also check that no level the
// sample pass needed was left out.
GPU_TEST(TransformPyramid, AffineMapsBuildOnlyTheLevelsTheirLodReaches) {
    std::string noise = hold("noise256", test::patternImage({256, 256}, 13));
    auto pyramidPasses = [&](const Params& p) {
        test::NullBackend null;
        Graph g = makeGraph(noise, p);
        Evaluator ev(null);
        Status st = ev.evaluate(g, {{"t"}});
        EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
        int n = 0;
        for (const auto& l : null.labels) n += l.rfind("t/pyramid", 0) == 0;
        return n;
    };
    const auto mip = std::string("mipmap"), aniso = std::string("anisotropic");
    // ½: λ = 1 → levels 0..2 (level 2 only for the float slack at an integer λ).
    EXPECT_EQ(pyramidPasses({{"filter", mip}, {"scale", v2(0.5, 0.5)}}), 2);
    // ⅛ with a turn: λ = 3 → levels 0..4.
    EXPECT_EQ(pyramidPasses({{"filter", mip}, {"scale", v2(0.125, 0.125)}, {"rotate", 30.0}}), 4);
    // Magnified: λ clamps to 0 → level 1 is still built for the slack.
    EXPECT_EQ(pyramidPasses({{"filter", mip}, {"scale", v2(3, 3)}}), 1);
    // Anisotropic 1 × ⅛: 8 probes of the minor footprint, λ = log2(8 / 8) = 0.
    EXPECT_EQ(pyramidPasses({{"filter", aniso}, {"scale", v2(1, 0.125)}}), 1);
    // Perspective, and a singular map: the whole pyramid (256 → 1 is 8 halvings).
    EXPECT_EQ(pyramidPasses({{"filter", mip}, {"matrix_row2", v3(0.001, 0.0, 1)}}), 8);
    EXPECT_EQ(pyramidPasses({{"filter", mip}, {"scale", v2(0, 0)}}), 8);
    EXPECT_EQ(pyramidPasses({{"filter", std::string("bilinear")}, {"scale", v2(0.125, 0.125)}}), 0);

    // An exact 2^-k box reduction about the top-left corner onto a canvas no larger than level k:
    // level k is built into the output, with no sample pass.
    auto labelsOf = [&](const Graph& g) {
        test::NullBackend null;
        Evaluator ev(null);
        EXPECT_TRUE(ev.evaluate(g, {{"t"}}).ok());
        return null.labels;
    };
    const auto topLeft = std::string("top-left");
    auto reduction = [&](const std::string& image, double scale, int w, int h, const std::string& outside) {
        return makeGraph(image, {{"filter", mip},
                                 {"scale", v2(scale, scale)},
                                 {"pivot_from", topLeft},
                                 {"width", std::int64_t(w)},
                                 {"height", std::int64_t(h)},
                                 {"outside", outside}});
    };
    EXPECT_EQ(labelsOf(reduction(noise, 0.5, 128, 128, "black")),
              (std::vector<std::string>{"t/pyramid1 (the output: an exact 2^-k box reduction)"}));
    EXPECT_EQ(labelsOf(reduction(noise, 0.25, 64, 64, "black")).size(), 2u);
    EXPECT_EQ(labelsOf(reduction(noise, 0.25, 65, 64, "black")).back(), "t/sample") << "canvas larger than level 2";
    EXPECT_EQ(labelsOf(reduction(noise, 0.3, 64, 64, "black")).back(), "t/sample") << "not a power of two";
    // Odd level sizes, where `outside` fills the last texels: 250 → 125 → 63 → 32.
    std::string odd = hold("noise250", test::patternImage({250, 250}, 17));
    for (const char* outside : {"black", "clamp", "wrap"})
        for (double scale : {0.5, 0.125}) {
            const int n = scale == 0.5 ? 125 : 32;
            Graph g = reduction(odd, scale, n, n - 3, outside);
            test::checkAgainstReference(g, "t", "transform");
        }

    for (const Params& p : {Params{{"filter", mip}, {"scale", v2(0.125, 0.19)}, {"rotate", 30.0}},
                            Params{{"filter", mip}, {"scale", v2(0.5, 0.5)}, {"pivot_from", std::string("top-left")}},
                            Params{{"filter", aniso}, {"scale", v2(0.7, 0.06)}, {"rotate", -12.0}},
                            Params{{"filter", mip}, {"scale", v2(0.26, 0.26)}, {"outside", std::string("wrap")}}}) {
        Graph g = makeGraph(noise, p);
        test::checkAgainstReference(g, "t", "transform");
    }
}
