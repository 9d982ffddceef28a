// The watercolor node: GPU against the fp64 reference for every layer alone and all together,
// with and without the noise, transfer and data inputs (both formats, measured errors printed;
// the data input with each channel and range, both smoothing modes at 512x512), and the
// formula's properties at hand-computed pixels: each switch adds its own term, smooth = all
// renders the one smoothed volume (Sokol's pseudo-code) and smooth = unlit smooths only the
// unlitthick terms (the node before version 2), the data value indexes T, no paint leaves white
// paper, the ramp interpolates, and a LUT image is the same ramp as params.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// Built-ins + `pattern` + `wc_image`: a generator of exactly the pixels its params list
// (row-major RGBA as stored), for hand-made shading, noise and LUT images.
const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        reg.add(*test::testNodes().find("pattern"));
        NodeType t;
        t.name = "wc_image";
        t.family = "test";
        t.description = "the listed pixels (tests only)";
        t.params = {intParam("width", 1, 1, 4096, "width"), intParam("height", 1, 1, 4096, "height"),
                    floatListParam("pixels", {0, 0, 0, 0}, 4, {}, {}, "RGBA, row-major, row 0 = top")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            return std::vector<Size>{{int(c.params.getInt("width")), int(c.params.getInt("height"))}};
        };
        auto make = [](const ParamSet& p) -> Result<ImageD> {
            ImageD img(int(p.getInt("width")), int(p.getInt("height")));
            const auto& px = p.getVector("pixels");
            if (px.size() != img.pixels.size()) return Error(ErrorKind::InvalidGraph, "wc_image: pixel count");
            img.pixels.assign(px.begin(), px.end());
            return img;
        };
        t.gpu = [make](NodeGpuContext& c) -> Status {
            auto img = make(c.params());
            if (!img.ok()) return img.error();
            return c.upload(c.output(), img->cast<float>());
        };
        t.cpu = [make](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            auto img = make(c.params);
            if (!img.ok()) return img.error();
            return std::vector<ImageD>{*img};
        };
        reg.add(std::move(t));
        return reg;
    }();
    return r;
}

void addImage(Graph& g, const std::string& id, int w, int h, std::vector<double> px) {
    must(g.addNode("wc_image", id));
    must(g.setParam(id, "width", std::int64_t(w)));
    must(g.setParam(id, "height", std::int64_t(h)));
    must(g.setParam(id, "pixels", std::move(px)));
}

// Node `w` with every layer switched as asked.
void addWatercolor(Graph& g, bool diffuse, bool unlit, bool perlin, int distortions = 4) {
    must(g.addNode("watercolor", "w"));
    must(g.setParam("w", "diffuse", diffuse));
    must(g.setParam("w", "unlit", unlit));
    must(g.setParam("w", "perlin", perlin));
    must(g.setParam("w", "unlit_distortions", std::int64_t(distortions)));
}

// Shading = pattern (premultiplied noise with alpha 0 and 1 in it); optional noise = Perlin fBm
// smoothed (or sharpened) upstream as Sokol's distortions; optional transfer = an 8x2 LUT.
Graph patternGraph(Size size, bool noise, bool transfer, bool sharpenNoise = false) {
    Graph g(registry());
    g.settings().size = size;
    must(g.addNode("pattern", "shade"));
    must(g.setParam("shade", "seed", std::int64_t(5)));
    if (noise) {
        must(g.addNode("noise", "perlin"));
        must(g.setParam("perlin", "scale", std::vector<double>{5, 4}));
        must(g.addNode(sharpenNoise ? "sharpen" : "smooth", "dist"));
        must(g.setParam("dist", "iterations", std::int64_t(sharpenNoise ? 2 : 3)));
        must(g.connect({"perlin"}, "dist", "in"));
    }
    if (transfer) {
        std::vector<double> px;
        for (int y = 0; y < 2; ++y)
            for (int i = 0; i < 8; ++i) {
                double t = i / 7.0;
                if (y == 0)
                    px.insert(px.end(), {0.9 - 0.6 * t, 0.3 + 0.5 * t * t, 0.7 * std::sin(3 * t) * std::sin(3 * t), 1});
                else px.insert(px.end(), {4, 4, 4, 1});  // below the top row: never sampled
            }
        addImage(g, "lut", 8, 2, px);
    }
    return g;
}

void connectAll(Graph& g, bool noise, bool transfer) {
    must(g.connect({"shade"}, "w", "shading"));
    if (noise) must(g.connect({"dist"}, "w", "noise"));
    if (transfer) must(g.connect({"lut"}, "w", "transfer"));
}

// The data input: node "data", a pattern of its own seed (every channel different), connected.
void addData(Graph& g, std::int64_t seed = 11) {
    must(g.addNode("pattern", "data"));
    must(g.setParam("data", "seed", seed));
    must(g.connect({"data"}, "w", "data"));
}

ImageF render(Graph& g, const std::string& node = "w", std::uint64_t* passes = nullptr,
              std::vector<std::string>* executed = nullptr) {
    Evaluator ev(test::testBackend());
    Status st = ev.evaluate(g, {{node}});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (!st.ok()) return {};
    if (passes) *passes = ev.lastStats().passes;
    if (executed) *executed = ev.lastStats().executedNodes;
    return *ev.read({node});
}

ImageD reference(const Graph& g, const std::string& node = "w") {
    auto r = evaluateReference(g, {{node}});
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? (*r)[0] : ImageD();
}

// The hand-made shading of the pixel tests, 4x1: opaque grey 0.25; grey 0.6 at alpha 0.5
// (premultiplied 0.3); transparent; opaque grey 0.25 again.
const std::vector<double> kShade4{0.25, 0.25, 0.25, 1, 0.3, 0.3, 0.3, 0.5, 0, 0, 0, 0, 0.25, 0.25, 0.25, 1};
// T(v) = (1 − 0.8 v, 0.5, 0.2 + 0.4 v).
const std::vector<double> kRamp2{0, 1.0, 0.5, 0.2, 1, 0.2, 0.5, 0.6};

Graph handGraph(bool diffuse, bool unlit, bool perlin) {
    Graph g(registry());
    addImage(g, "shade", 4, 1, kShade4);
    addWatercolor(g, diffuse, unlit, perlin, 0);
    must(g.setParam("w", "ramp", kRamp2));
    must(g.setParam("w", "Il", std::vector<double>{0.2, 0.4, 0.0, 1}));
    must(g.setParam("w", "Ia", std::vector<double>{0.5, 0.0, 0.25, 1}));
    must(g.connect({"shade"}, "w", "shading"));
    return g;
}

// Expects GPU (fp32) and reference pixels x = 0.. of row 0 to be the given RGB, alpha 1.
void expectPixels(Graph& g, const std::vector<std::array<double, 3>>& want, double tol = 2e-6) {
    ImageF gpu = render(g);
    ImageD ref = reference(g);
    ASSERT_EQ(gpu.width, int(want.size()));
    for (std::size_t x = 0; x < want.size(); ++x) {
        for (int k = 0; k < 3; ++k) {
            EXPECT_NEAR(ref.at(int(x), 0)[k], want[x][k], 1e-12) << "reference pixel " << x << " channel " << k;
            EXPECT_NEAR(gpu.at(int(x), 0)[k], want[x][k], tol) << "gpu pixel " << x << " channel " << k;
        }
        EXPECT_EQ(ref.at(int(x), 0)[3], 1.0);
        EXPECT_EQ(gpu.at(int(x), 0)[3], 1.0f);
    }
}

double maxDiff(const ImageF& a, const ImageF& b) {
    double m = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) m = std::max(m, double(std::abs(a.pixels[i] - b.pixels[i])));
    return m;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// GPU against the fp64 reference.

GPU_TEST(WatercolorReference, EachLayerAloneAndAllTogetherWithAndWithoutInputs) {
    struct Layers {
        const char* name;
        bool d, u, p;
    };
    for (Layers l : {Layers{"diffuse", true, false, false}, Layers{"unlit", false, true, false},
                     Layers{"perlin", false, false, true}, Layers{"all", true, true, true}})
        for (int inputs = 0; inputs < 4; ++inputs) {
            const bool noise = inputs & 1, transfer = inputs & 2;
            std::printf("layers %-7s noise %d transfer %d\n", l.name, int(noise), int(transfer));
            Graph g = patternGraph({64, 48}, noise, transfer);
            addWatercolor(g, l.d, l.u, l.p, 4);
            connectAll(g, noise, transfer);
            test::checkAgainstReference(g, "w", "watercolor");
        }
}

GPU_TEST(WatercolorReference, SharpenedNoiseChannelsBoundariesAndNoSmoothing) {
    for (const char* boundary : {"clamp", "wrap", "black"}) {
        Graph g = patternGraph({48, 40}, true, false, true);
        addWatercolor(g, true, true, true, 3);
        must(g.setParam("w", "boundary", std::string(boundary)));
        must(g.setParam("w", "gain", 1.5));
        must(g.setParam("w", "bias", 0.8));
        connectAll(g, true, false);
        std::printf("boundary %s\n", boundary);
        test::checkAgainstReference(g, "w", "watercolor");
    }
    for (const char* channel : {"red", "green", "blue"}) {
        Graph g = patternGraph({48, 40}, true, true);
        addWatercolor(g, true, true, true, 0);
        must(g.setParam("w", "channel", std::string(channel)));
        must(g.setParam("w", "Il", std::vector<double>{0.1, 0.3, 0.6, 1}));
        must(g.setParam("w", "Ia", std::vector<double>{0.7, 0.5, 0.2, 1}));
        connectAll(g, true, true);
        std::printf("channel %s\n", channel);
        test::checkAgainstReference(g, "w", "watercolor");
    }
}

GPU_TEST(WatercolorReference, PassesAreTheSmoothingsPlusOneCombine) {
    for (int n : {0, 1, 3}) {
        Graph g = patternGraph({16, 16}, false, false);
        addWatercolor(g, true, true, false, n);
        connectAll(g, false, false);
        std::uint64_t passes = 0;
        render(g, "w", &passes);
        EXPECT_EQ(passes, std::uint64_t(n + 1)) << n;
        must(g.setParam("w", "unlit", false));  // Sokol smooths only for the unlit wash
        render(g, "w", &passes);
        EXPECT_EQ(passes, 1u) << n;
    }
}

GPU_TEST(WatercolorReference, PackPassAddsOneWithDataAndSmoothing) {
    for (int n : {0, 1, 3}) {
        Graph g = patternGraph({16, 16}, false, false);
        addWatercolor(g, true, true, false, n);
        connectAll(g, false, false);
        addData(g);
        std::uint64_t passes = 0;
        render(g, "w", &passes);
        EXPECT_EQ(passes, std::uint64_t(n == 0 ? 1 : n + 2)) << n;  // pack, N smoothings, combine
    }
}

// 512x512, every layer, noise and LUT: the data input with each channel and a range of its own
// (reversed, partial, narrow), smooth = all and unlit, unlit_distortions 0, 40 and 100.
GPU_TEST(WatercolorReference, DataInputEachChannelAndRangeAt512) {
    struct Case {
        const char* channel;
        double lo, hi;
    };
    for (Case c : {Case{"luminance", 0, 1}, Case{"red", 0.2, 0.8}, Case{"green", 0.9, 0.1}, Case{"blue", 0, 0.5},
                   Case{"alpha", 0.25, 1}}) {
        Graph g = patternGraph({512, 512}, true, true);
        addWatercolor(g, true, true, true, 8);
        connectAll(g, true, true);
        addData(g);
        must(g.setParam("w", "data_channel", std::string(c.channel)));
        must(g.setParam("w", "data_range", std::vector<double>{c.lo, c.hi}));
        std::printf("512x512 data %-9s range [%g, %g], 8 smoothings, smooth all\n", c.channel, c.lo, c.hi);
        test::checkAgainstReference(g, "w", "watercolor");
    }
}

GPU_TEST(WatercolorReference, SmoothAllAndUnlitWithAndWithoutDataAt512) {
    for (const char* mode : {"all", "unlit"})
        for (int n : {0, 40})
            for (bool data : {false, true}) {
                Graph g = patternGraph({512, 512}, true, false);
                addWatercolor(g, true, true, true, n);
                must(g.setParam("w", "smooth", std::string(mode)));
                must(g.setParam("w", "boundary", std::string(n == 0 ? "clamp" : "black")));
                connectAll(g, true, false);
                if (data) {
                    addData(g);
                    must(g.setParam("w", "data_range", std::vector<double>{0.1, 0.9}));
                }
                std::printf("512x512 smooth %-5s %d smoothings, data %d\n", mode, n, int(data));
                test::checkAgainstReference(g, "w", "watercolor");
            }
    // The range's end: 100 smoothings, with data, in both modes.
    for (const char* mode : {"all", "unlit"}) {
        Graph g = patternGraph({512, 512}, false, true);
        addWatercolor(g, true, true, false, 100);
        must(g.setParam("w", "smooth", std::string(mode)));
        must(g.setParam("w", "boundary", std::string("wrap")));
        connectAll(g, false, true);
        addData(g);
        std::printf("512x512 smooth %-5s 100 smoothings, data 1\n", mode);
        test::checkAgainstReference(g, "w", "watercolor");
    }
}

GPU_TEST(WatercolorReference, DepthLikeDataInANarrowRangeAt512) {
    // Data about 500 (a depth) looked up over [480, 520] (and reversed): its half rounding (1/4 at
    // 500) reaches T's index magnified by 520/40 = 13, as the tolerance states.
    for (std::vector<double> range : {std::vector<double>{480, 520}, std::vector<double>{520, 480}}) {
        Graph g = patternGraph({512, 512}, true, false);
        addWatercolor(g, true, true, true, 4);
        connectAll(g, true, false);
        must(g.addNode("pattern", "p2"));
        must(g.setParam("p2", "seed", std::int64_t(12)));
        must(g.addNode("expression", "data"));
        for (const char* k : {"r", "g", "b", "a"}) must(g.setParam("data", k, std::string("475 + 50 * in0.g")));
        must(g.connect({"p2"}, "data", "in0"));
        must(g.connect({"data"}, "w", "data"));
        must(g.setParam("w", "data_channel", std::string("red")));
        must(g.setParam("w", "data_range", range));
        std::printf("512x512 depth-like data, range [%g, %g]\n", range[0], range[1]);
        test::checkAgainstReference(g, "w", "watercolor");
    }
}

// ---------------------------------------------------------------------------------------------
// The formula at hand-computed pixels (ramp T(v) = (1 − 0.8v, 0.5, 0.2 + 0.4v), Il = (.2, .4, 0),
// Ia = (.5, 0, .25), shading kShade4, no smoothing).

GPU_TEST(WatercolorLayers, DiffuseOnlyIsOneMinusTvTimesDiffthickTimesInverseIl) {
    // P0: v .25, diffthick .75, T (.8, .5, .3), 1 − Il (.8, .6, 1) → colour (.48, .225, .225).
    // P1: v .6, diffthick .5·.4 = .2, T (.52, .5, .44) → colour (.0832, .06, .088).
    // P2: alpha 0 → no paint. P3 = P0.
    Graph g = handGraph(true, false, false);
    expectPixels(g, {{0.52, 0.775, 0.775}, {0.9168, 0.94, 0.912}, {1, 1, 1}, {0.52, 0.775, 0.775}});
}

GPU_TEST(WatercolorLayers, UnlitOnlyIsOneMinusTvTimesUnlitthickTimesInverseIa) {
    // P0: unlitthick 1, T(.25) = (.8, .5, .3), 1 − Ia (.5, 1, .75) → colour (.4, .5, .225).
    // P1: unlitthick .5, T(.6) = (.52, .5, .44) → colour (.13, .25, .165).
    Graph g = handGraph(false, true, false);
    expectPixels(g, {{0.6, 0.5, 0.775}, {0.87, 0.75, 0.835}, {1, 1, 1}, {0.6, 0.5, 0.775}});
}

GPU_TEST(WatercolorLayers, PerlinOnlyIsTnoiseTimesGainAndBiasTermsClampedAndAbsentOutsideTheNoise) {
    Graph g = handGraph(false, false, true);
    must(g.setParam("w", "gain", 2.0));
    must(g.setParam("w", "bias", 0.5));
    addImage(g, "nz", 2, 1, {0.5, 0.5, 0.5, 1, 0.75, 0.75, 0.75, 1});  // covers P0 and P1 only
    must(g.connect({"nz"}, "w", "noise"));
    // P0: T(.5) = (.6, .5, .4); unlit part 1·(.5, 1, .75)·2 = (1, 2, 1.5); diffuse part
    //     .75·(.8, .6, 1)·.5 = (.3, .225, .375) → colour (.78, 1.1125, .75) → out (.22, 0 (clamped), .25).
    // P1: T(.75) = (.4, .5, .5); (.5, 1, .75) + (.08, .06, .1) → colour (.232, .53, .425).
    // P3: opaque paint, but no noise reaches it: no perlin layer.
    expectPixels(g, {{0.22, 0.0, 0.25}, {0.768, 0.47, 0.575}, {1, 1, 1}, {1, 1, 1}});
    // Without a noise input the perlin layer is absent.
    must(g.disconnect("w", "noise"));
    expectPixels(g, {{1, 1, 1}, {1, 1, 1}, {1, 1, 1}, {1, 1, 1}});
}

GPU_TEST(WatercolorLayers, AllLayersPaintTheSumOfTheTerms) {
    // No smoothing (so unlitthick is the same with the wash on or off) and no clamping (light
    // colours high, thin paint): 1 − out_all = Σ over the layers alone of (1 − out_layer).
    Graph g = patternGraph({40, 32}, true, false);
    addWatercolor(g, true, true, true, 0);
    must(g.setParam("w", "Il", std::vector<double>{0.5, 0.6, 0.7, 1}));
    must(g.setParam("w", "Ia", std::vector<double>{0.8, 0.7, 0.75, 1}));
    must(g.setParam("w", "gain", 0.3));
    must(g.setParam("w", "bias", 0.2));
    connectAll(g, true, false);
    ImageF all = render(g);
    ImageD allRef = reference(g);
    std::vector<ImageF> one;
    std::vector<ImageD> oneRef;
    for (std::string layer : {"diffuse", "unlit", "perlin"}) {
        for (std::string other : {"diffuse", "unlit", "perlin"}) must(g.setParam("w", other, other == layer));
        one.push_back(render(g));
        oneRef.push_back(reference(g));
    }
    double worst = 0, worstRef = 0;
    for (std::size_t i = 0; i < all.pixels.size(); ++i) {
        if (i % 4 == 3) continue;
        double sum = 0, sumRef = 0;
        for (int l = 0; l < 3; ++l) {
            sum += 1 - one[l].pixels[i];
            sumRef += 1 - oneRef[l].pixels[i];
        }
        ASSERT_LT(sumRef, 1.0) << "the test keeps clear of the clamp";
        worst = std::max(worst, std::abs((1 - all.pixels[i]) - sum));
        worstRef = std::max(worstRef, std::abs((1 - allRef.pixels[i]) - sumRef));
    }
    EXPECT_LT(worstRef, 1e-12);
    EXPECT_LT(worst, 2e-6);
    // Each layer alone paints somewhere.
    for (int l = 0; l < 3; ++l) EXPECT_GT(maxDiff(one[l], ImageF(40, 32, 1.0f)), 0.05) << l;
}

GPU_TEST(WatercolorLayers, SmoothUnlitDistortionsChangeOnlyTheUnlitthickTerms) {
    // smooth = unlit: the node before version 2.
    auto at = [](int n, bool d, bool u, bool p, double gain) {
        Graph g = patternGraph({40, 32}, true, false);
        addWatercolor(g, d, u, p, n);
        must(g.setParam("w", "smooth", std::string("unlit")));
        must(g.setParam("w", "gain", gain));
        must(g.setParam("w", "Il", std::vector<double>{0.5, 0.6, 0.7, 1}));
        must(g.setParam("w", "Ia", std::vector<double>{0.6, 0.6, 0.6, 1}));
        connectAll(g, true, false);
        return std::pair{render(g), reference(g)};
    };
    // The unlit wash alone changes, substantially somewhere.
    auto u0 = at(0, false, true, false, 0.5), u3 = at(3, false, true, false, 0.5);
    EXPECT_GT(maxDiff(u0.first, u3.first), 0.05);
    // With the unlit wash on: the diffuse term and the bias half of the perlin term stay put, so
    // the whole painting changes by exactly the unlit change when gain = 0 ...
    auto a0 = at(0, true, true, true, 0.0), a3 = at(3, true, true, true, 0.0);
    double worst = 0;
    for (std::size_t i = 0; i < a0.second.pixels.size(); ++i) {
        if (i % 4 == 3) continue;
        double dAll = a3.second.pixels[i] - a0.second.pixels[i], dUnlit = u3.second.pixels[i] - u0.second.pixels[i];
        EXPECT_NEAR(dAll, dUnlit, 1e-12) << i;
        worst = std::max(worst, std::abs(double(a3.first.pixels[i] - a0.first.pixels[i]) -
                                         double(u3.first.pixels[i] - u0.first.pixels[i])));
    }
    EXPECT_LT(worst, 4e-6);
    // ... and with gain > 0 the perlin term follows the smoothed unlitthick too (as Sokol writes it).
    auto g0 = at(0, true, true, true, 1.0), g3 = at(3, true, true, true, 1.0);
    EXPECT_GT(maxDiff(g3.first, g0.first), maxDiff(a3.first, a0.first) + 1e-3);
    // Diffuse alone never smooths.
    auto d0 = at(0, true, false, false, 0.5), d3 = at(3, true, false, false, 0.5);
    EXPECT_EQ(maxDiff(d0.first, d3.first), 0.0);
}

// One smoothing of a 3x1 shading by hand: P0 opaque grey .25, P1 transparent, P2 opaque grey
// .75, clamp boundary. On one row the 3x3 binomial is [1 2 1]/4 across (the clamped rows above
// and below are the row itself): smoothed P0 = (3 P0 + P1)/4: alpha .75, v .25; P1 = (P0 + P2)/4:
// alpha .5, v .5; P2 = (P1 + 3 P2)/4: alpha .75, v .75. Ramp, Il and Ia as handGraph.
Graph smoothHandGraph(const char* mode, bool diffuse, bool unlit, bool perlin) {
    Graph g(registry());
    addImage(g, "shade", 3, 1, {0.25, 0.25, 0.25, 1, 0, 0, 0, 0, 0.75, 0.75, 0.75, 1});
    addWatercolor(g, diffuse, unlit, perlin, 1);
    must(g.setParam("w", "smooth", std::string(mode)));
    must(g.setParam("w", "ramp", kRamp2));
    must(g.setParam("w", "Il", std::vector<double>{0.2, 0.4, 0.0, 1}));
    must(g.setParam("w", "Ia", std::vector<double>{0.5, 0.0, 0.25, 1}));
    must(g.connect({"shade"}, "w", "shading"));
    return g;
}

GPU_TEST(WatercolorSmooth, UnlitModeIsTheOldNodeAtHandComputedPixels) {
    // Data absent, smooth = unlit: the node before version 2. T(.25) = (.8, .5, .3), T(.5) =
    // (.6, .5, .4), T(.75) = (.4, .5, .5); 1 − Il = (.8, .6, 1), 1 − Ia = (.5, 1, .75).
    // Unlit (smoothed): P0 .75·T(.25)·(1 − Ia) = (.3, .375, .16875); P1 .5·T(.5)·(1 − Ia) =
    // (.15, .25, .15); P2 .75·T(.75)·(1 − Ia) = (.15, .375, .28125).
    // Diffuse (not smoothed): P0 1·(1 − .25)·T(.25)·(1 − Il) = (.48, .225, .225); P1 none (alpha
    // 0); P2 (1 − .75)·T(.75)·(1 − Il) = (.08, .075, .125).
    Graph g = smoothHandGraph("unlit", true, true, false);
    expectPixels(g, {{0.22, 0.4, 0.60625}, {0.85, 0.75, 0.85}, {0.77, 0.55, 0.59375}});
    // The perlin term's bias half (gain 0, the wash made invisible with Ia = 1, noise .5, T(.5)
    // = (.6, .5, .4)) keeps the unsmoothed diffthick: P0 .75·T(.5)·(1 − Il) = (.36, .225, .3),
    // P1 0, P2 .25·(.48, .3, .4) = (.12, .075, .1).
    Graph b = smoothHandGraph("unlit", false, true, true);
    must(b.setParam("w", "Ia", std::vector<double>{1, 1, 1, 1}));
    must(b.setParam("w", "gain", 0.0));
    must(b.setParam("w", "bias", 1.0));
    addImage(b, "nz", 3, 1, {0.5, 0.5, 0.5, 1, 0.5, 0.5, 0.5, 1, 0.5, 0.5, 0.5, 1});
    must(b.connect({"nz"}, "w", "noise"));
    expectPixels(b, {{0.64, 0.775, 0.7}, {1, 1, 1}, {0.88, 0.925, 0.9}});
}

GPU_TEST(WatercolorSmooth, AllModeRendersTheSmoothedVolumeAtHandComputedPixels) {
    // smooth = all (the default): the unlit term as above, and the diffuse term from the smoothed
    // volume: diffthick = alpha_N·(1 − v_N) = .5625, .25, .1875 with T(v_N):
    // P0 .5625·(.64, .3, .3) = (.36, .16875, .16875); P1 .25·T(.5)·(1 − Il) = (.12, .075, .1);
    // P2 .1875·(.32, .3, .5) = (.06, .05625, .09375).
    Graph g = smoothHandGraph("all", true, true, false);
    expectPixels(g, {{0.34, 0.45625, 0.6625}, {0.73, 0.675, 0.75}, {0.79, 0.56875, 0.625}});
    // The bias half of the perlin term sees the smoothed diffthick too: .5625, .25, .1875 times
    // T(.5)·(1 − Il) = (.48, .3, .4).
    Graph b = smoothHandGraph("all", false, true, true);
    must(b.setParam("w", "Ia", std::vector<double>{1, 1, 1, 1}));
    must(b.setParam("w", "gain", 0.0));
    must(b.setParam("w", "bias", 1.0));
    addImage(b, "nz", 3, 1, {0.5, 0.5, 0.5, 1, 0.5, 0.5, 0.5, 1, 0.5, 0.5, 0.5, 1});
    must(b.connect({"nz"}, "w", "noise"));
    expectPixels(b, {{0.73, 0.83125, 0.775}, {0.88, 0.925, 0.9}, {0.91, 0.94375, 0.925}});
    // `all` is the default.
    Graph def(registry());
    addImage(def, "shade", 3, 1, {0.25, 0.25, 0.25, 1, 0, 0, 0, 0, 0.75, 0.75, 0.75, 1});
    addWatercolor(def, true, true, false, 1);
    must(def.setParam("w", "ramp", kRamp2));
    must(def.setParam("w", "Il", std::vector<double>{0.2, 0.4, 0.0, 1}));
    must(def.setParam("w", "Ia", std::vector<double>{0.5, 0.0, 0.25, 1}));
    must(def.connect({"shade"}, "w", "shading"));
    expectPixels(def, {{0.34, 0.45625, 0.6625}, {0.73, 0.675, 0.75}, {0.79, 0.56875, 0.625}});
}

GPU_TEST(WatercolorSmooth, DataIsSmoothedOnTheCoverageAtHandComputedPixels) {
    // Data 3x1 grey (.1, .9, .7): the .9 sits where the shading is transparent and must not bleed
    // into the wash. (alpha·d) smoothed: P0 (3·.1 + 0)/4 = .075, / alpha_N .75 → d_N = .1;
    // P1 (.1 + .7)/4 = .2, / .5 → .4; P2 (0 + 3·.7)/4 = .525, / .75 → .7.
    // T(.1) = (.92, .5, .24), T(.4) = (.68, .5, .36), T(.7) = (.44, .5, .48).
    // Unlit term T(d_N)·unlitthick·(1 − Ia): P0 .75·(.46, .5, .18) = (.345, .375, .135);
    // P1 .5·(.34, .5, .27) = (.17, .25, .135); P2 .75·(.22, .5, .36) = (.165, .375, .27).
    for (const char* mode : {"unlit", "all"}) {
        SCOPED_TRACE(mode);
        Graph g = smoothHandGraph(mode, true, true, false);
        addImage(g, "d", 3, 1, {0.1, 0.1, 0.1, 1, 0.9, 0.9, 0.9, 1, 0.7, 0.7, 0.7, 1});
        must(g.connect({"d"}, "w", "data"));
        if (std::string(mode) == "unlit")
            // Diffuse, unsmoothed thickness and data: P0 .75·T(.1)·(1 − Il) = (.552, .225, .18);
            // P1 0; P2 .25·T(.7)·(1 − Il) = (.088, .075, .12).
            expectPixels(g, {{0.103, 0.4, 0.685}, {0.83, 0.75, 0.865}, {0.747, 0.55, 0.61}});
        else
            // Diffuse, smoothed thickness (.5625, .25, .1875) and d_N: P0 (.414, .16875, .135);
            // P1 .25·T(.4)·(1 − Il) = (.136, .075, .09); P2 .1875·(.352, .3, .48) = (.066, .05625, .09).
            expectPixels(g, {{0.241, 0.45625, 0.73}, {0.694, 0.675, 0.775}, {0.769, 0.56875, 0.64}});
    }
}

GPU_TEST(WatercolorSmooth, AllIsRenderingTheVolumeSmoothedUpstream) {
    // Sokol's pseudo-code: SmoothVolume(vol) N times, then RenderVolume(vol). With smooth = all
    // the node with N smoothings is the node with none on the shading smoothed N times by the
    // filter family's `smooth` (the same kernel and boundary), every layer on.
    for (const char* boundary : {"clamp", "wrap", "black"}) {
        SCOPED_TRACE(boundary);
        Graph g = patternGraph({40, 32}, true, false);
        addWatercolor(g, true, true, true, 3);
        must(g.setParam("w", "boundary", std::string(boundary)));
        connectAll(g, true, false);
        must(g.addNode("smooth", "vol"));
        must(g.setParam("vol", "iterations", std::int64_t(3)));
        must(g.setParam("vol", "boundary", std::string(boundary)));
        must(g.connect({"shade"}, "vol", "in"));
        must(g.addNode("watercolor", "w0"));
        must(g.setParam("w0", "unlit_distortions", std::int64_t(0)));
        must(g.connect({"vol"}, "w0", "shading"));
        must(g.connect({"dist"}, "w0", "noise"));
        ImageF a = render(g, "w"), b = render(g, "w0");
        ImageD ra = reference(g, "w"), rb = reference(g, "w0");
        double refDiff = 0;
        for (std::size_t i = 0; i < ra.pixels.size(); ++i)
            refDiff = std::max(refDiff, std::abs(ra.pixels[i] - rb.pixels[i]));
        EXPECT_LT(refDiff, 1e-12);
        EXPECT_LT(maxDiff(a, b), 2e-6);
        // ... and smooth = unlit is not: its diffuse term renders the unsmoothed shading.
        must(g.setParam("w", "smooth", std::string("unlit")));
        EXPECT_GT(maxDiff(render(g, "w"), b), 0.01);
    }
}

GPU_TEST(WatercolorSmooth, WithoutSmoothingBothModesAreTheSameBits) {
    // unlit_distortions 0, or the unlit wash off (nothing is smoothed): `smooth` changes nothing,
    // with or without data, in both formats.
    for (bool data : {false, true})
        for (int variant = 0; variant < 2; ++variant) {
            Graph g = patternGraph({64, 48}, true, true);
            addWatercolor(g, true, variant == 0, true, variant == 0 ? 0 : 5);
            connectAll(g, true, true);
            if (data) addData(g);
            for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
                g.settings().format = f;
                must(g.setParam("w", "smooth", std::string("all")));
                ImageF all = render(g);
                must(g.setParam("w", "smooth", std::string("unlit")));
                EXPECT_EQ(maxDiff(all, render(g)), 0.0)
                    << "data " << data << " variant " << variant << " " << gpu::formatName(f);
            }
        }
}

GPU_TEST(WatercolorSmooth, UnlitModeDiffuseTermIsTheSameBitsWhateverTheSmoothing) {
    // The old node's diffuse term never saw the smoothing: with smooth = unlit and the wash made
    // invisible (Ia = 1: its paint is exactly 0), N = 0 and N = 6 render the same bits in both
    // formats; with smooth = all they differ.
    for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        auto at = [f](const char* mode, int n) {
            Graph g = patternGraph({48, 40}, true, false);
            g.settings().format = f;
            addWatercolor(g, true, true, true, n);
            must(g.setParam("w", "smooth", std::string(mode)));
            must(g.setParam("w", "Ia", std::vector<double>{1, 1, 1, 1}));
            connectAll(g, true, false);
            return render(g);
        };
        EXPECT_EQ(maxDiff(at("unlit", 0), at("unlit", 6)), 0.0) << gpu::formatName(f);
        EXPECT_GT(maxDiff(at("all", 0), at("all", 6)), 0.02) << gpu::formatName(f);
    }
}

// ---------------------------------------------------------------------------------------------
// The data input indexes T.

// Opaque constant shading (grey .5: v .5, diffthick .5, unlitthick 1), Il = Ia = .5 grey (so the
// paint is T·(.5·.5 + 1·.5) = .75·T, clear of the clamp), a 64x1 data ramp d = x/63 (red; green
// is 1 − d), a ramp with a kink at .3 and a step at .6 (T varies unlike anything else along x).
const std::vector<double> kRampKinked{0.0, 0.9, 0.2, 0.1,  //
                                      0.3, 0.3, 0.6, 0.2,  //
                                      0.6, 0.5, 0.1, 0.8,  //
                                      0.6, 0.1, 0.9, 0.4,  //
                                      1.0, 0.7, 0.5, 0.0};

std::array<double, 3> kinkedT(double x) {
    const auto& r = kRampKinked;
    if (x <= r[0]) return {r[1], r[2], r[3]};
    for (std::size_t i = 1; i < r.size() / 4; ++i)
        if (x < r[4 * i]) {
            const double t = (x - r[4 * (i - 1)]) / (r[4 * i] - r[4 * (i - 1)]);
            std::array<double, 3> c;
            for (int k = 0; k < 3; ++k) c[k] = r[4 * (i - 1) + 1 + k] + t * (r[4 * i + 1 + k] - r[4 * (i - 1) + 1 + k]);
            return c;
        }
    return {r[r.size() - 3], r[r.size() - 2], r[r.size() - 1]};
}

Graph rampDataGraph(int smoothings) {
    Graph g(registry());
    std::vector<double> shade, data;
    for (int x = 0; x < 64; ++x) {
        shade.insert(shade.end(), {0.5, 0.5, 0.5, 1});
        const double d = x / 63.0;
        data.insert(data.end(), {d, 1 - d, 0.5, 1});  // red: the ramp; green: reversed
    }
    addImage(g, "shade", 64, 1, shade);
    addImage(g, "d", 64, 1, data);
    addWatercolor(g, true, true, false, smoothings);
    must(g.setParam("w", "ramp", kRampKinked));
    must(g.setParam("w", "Il", std::vector<double>{0.5, 0.5, 0.5, 1}));
    must(g.setParam("w", "Ia", std::vector<double>{0.5, 0.5, 0.5, 1}));
    must(g.setParam("w", "data_channel", std::string("red")));
    must(g.connect({"shade"}, "w", "shading"));
    must(g.connect({"d"}, "w", "data"));
    return g;
}

GPU_TEST(WatercolorData, ConstantShadingAndARampOfDataPaintsTAlongX) {
    // out(x) = 1 − .75·T(D(x/63)): the painting varies along x exactly as T does (the thicknesses
    // are constant).
    auto expected = [](double lo, double hi) {
        std::vector<std::array<double, 3>> want;
        for (int x = 0; x < 64; ++x) {
            const auto t = kinkedT(std::clamp((x / 63.0 - lo) / (hi - lo), 0.0, 1.0));
            want.push_back({1 - 0.75 * t[0], 1 - 0.75 * t[1], 1 - 0.75 * t[2]});
        }
        return want;
    };
    for (const char* mode : {"all", "unlit"}) {
        SCOPED_TRACE(mode);
        Graph g = rampDataGraph(0);
        must(g.setParam("w", "smooth", std::string(mode)));
        expectPixels(g, expected(0, 1));
        must(g.setParam("w", "data_range", std::vector<double>{0.25, 0.75}));
        expectPixels(g, expected(0.25, 0.75));  // clamped to T's ends beyond the range
        must(g.setParam("w", "data_range", std::vector<double>{0.75, 0.25}));
        expectPixels(g, expected(0.75, 0.25));  // reversed
        // The green channel is the reversed ramp: the same as the red one through a reversed range.
        must(g.setParam("w", "data_channel", std::string("green")));
        must(g.setParam("w", "data_range", std::vector<double>{1, 0}));
        expectPixels(g, expected(0, 1));
        // Without data the light (.5 everywhere) indexes T: one colour along the row.
        must(g.disconnect("w", "data"));
        const auto t = kinkedT(0.5);
        expectPixels(g, std::vector<std::array<double, 3>>(64, {1 - 0.75 * t[0], 1 - 0.75 * t[1], 1 - 0.75 * t[2]}));
    }
}

GPU_TEST(WatercolorData, SmoothingKeepsALinearRampOfDataAwayFromTheEdges) {
    // Opaque constant shading keeps alpha 1 through the smoothing, and the symmetric binomial keeps
    // a linear ramp linear: with 3 smoothings, away from the clamped ends (3 pixels), the data is
    // still x/63 and the painting T along x, in both modes.
    for (const char* mode : {"all", "unlit"}) {
        SCOPED_TRACE(mode);
        Graph g = rampDataGraph(3);
        must(g.setParam("w", "smooth", std::string(mode)));
        ImageF gpu = render(g);
        ImageD ref = reference(g);
        for (int x = 3; x < 61; ++x) {
            const auto t = kinkedT(x / 63.0);
            for (int k = 0; k < 3; ++k) {
                const double want = 1 - 0.75 * t[k];
                EXPECT_NEAR(ref.at(x, 0)[k], want, 1e-12) << x << " " << k;
                EXPECT_NEAR(gpu.at(x, 0)[k], want, 4e-6) << x << " " << k;
            }
        }
    }
}

GPU_TEST(WatercolorData, TheFeatheredWashKeepsTheObjectsDataNotTheBackgrounds) {
    // An opaque 4x4 square (data .8) in a transparent 16x16 frame whose data is 1000 (a sky
    // depth), range [0, 1]: the wash feathered past the edge by 3 smoothings is coloured T(.8)
    // everywhere it reaches (d_N = (alpha·d)_N / alpha_N = .8), never T(1).
    std::vector<double> px, data;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) {
            const bool in = x >= 6 && x < 10 && y >= 6 && y < 10;
            px.insert(px.end(), {in ? 0.4 : 0.0, in ? 0.4 : 0.0, in ? 0.4 : 0.0, in ? 1.0 : 0.0});
            const double d = in ? 0.8 : 1000.0;
            data.insert(data.end(), {d, d, d, d});
        }
    Graph g(registry());
    addImage(g, "shade", 16, 16, px);
    addImage(g, "d", 16, 16, data);
    addWatercolor(g, false, true, false, 3);
    must(g.setParam("w", "ramp", kRamp2));  // T(x) = (1 − .8x, .5, .2 + .4x)
    must(g.setParam("w", "Ia", std::vector<double>{0, 0, 0, 1}));
    must(g.connect({"shade"}, "w", "shading"));
    must(g.connect({"d"}, "w", "data"));
    ImageF img = render(g);
    ImageD ref = reference(g);
    must(g.addNode("smooth", "s"));
    must(g.setParam("s", "iterations", std::int64_t(3)));
    must(g.connect({"shade"}, "s", "in"));
    const ImageD alpha = reference(g, "s");
    int washed = 0;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) {
            const double a = std::clamp(alpha.at(x, y)[3], 0.0, 1.0);
            // 1 − out = T(.8)·unlitthick = (.36, .5, .52)·a
            const std::array<double, 3> want{1 - 0.36 * a, 1 - 0.5 * a, 1 - 0.52 * a};
            for (int k = 0; k < 3; ++k) {
                EXPECT_NEAR(ref.at(x, y)[k], want[k], 1e-12) << x << "," << y;
                EXPECT_NEAR(img.at(x, y)[k], want[k], 2e-6) << x << "," << y;
            }
            washed += a > 0 && a < 1;
        }
    EXPECT_GT(washed, 40);  // the feathered rim
}

GPU_TEST(WatercolorData, UnconnectedDataWithDataParamsSetIsAbsent) {
    // data_channel and data_range set, nothing on `data`: the same bits as the defaults, both
    // modes, both formats.
    for (const char* mode : {"all", "unlit"})
        for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            Graph g = patternGraph({48, 40}, true, true);
            g.settings().format = f;
            addWatercolor(g, true, true, true, 3);
            must(g.setParam("w", "smooth", std::string(mode)));
            connectAll(g, true, true);
            const ImageF plain = render(g);
            must(g.setParam("w", "data_channel", std::string("alpha")));
            must(g.setParam("w", "data_range", std::vector<double>{0.3, 0.35}));
            EXPECT_EQ(maxDiff(plain, render(g)), 0.0) << mode << " " << gpu::formatName(f);
            // Connected, it is used.
            addData(g);
            EXPECT_GT(maxDiff(plain, render(g)), 0.01) << mode << " " << gpu::formatName(f);
        }
}

GPU_TEST(WatercolorData, DataIsNotEvaluatedForThePerlinLayerAlone) {
    // The perlin term is coloured by the noise (transfunc[vol2]): with diffuse and unlit off the
    // data is not needed, not run, and changes nothing.
    Graph g = patternGraph({32, 24}, true, false);
    addWatercolor(g, false, false, true, 0);
    connectAll(g, true, false);
    const ImageF plain = render(g);
    addData(g);
    std::vector<std::string> executed;
    const ImageF with = render(g, "w", nullptr, &executed);
    for (const auto& id : executed) EXPECT_NE(id, "data") << "ran for nothing";
    EXPECT_EQ(maxDiff(plain, with), 0.0);
    must(g.setParam("w", "diffuse", true));
    render(g, "w", nullptr, &executed);
    EXPECT_NE(std::find(executed.begin(), executed.end(), "data"), executed.end());
}

GPU_TEST(WatercolorLayers, SmoothingFeathersTheWashPastTheEdge) {
    // An opaque 4x4 square in a transparent 16x16 frame: with 3 smoothings the wash reaches 3
    // pixels out (the binomial's support grows by one per pass), thinning outwards, with the
    // square's own pigment and the filter family's `smooth` as its thickness.
    std::vector<double> px;
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) {
            bool in = x >= 6 && x < 10 && y >= 6 && y < 10;
            px.insert(px.end(), {in ? 0.4 : 0.0, in ? 0.4 : 0.0, in ? 0.4 : 0.0, in ? 1.0 : 0.0});
        }
    Graph g(registry());
    addImage(g, "shade", 16, 16, px);
    addWatercolor(g, false, true, false, 3);
    must(g.connect({"shade"}, "w", "shading"));
    ImageF img = render(g);
    ImageD ref = reference(g);
    for (int x = 0; x < 16; ++x) {
        const double r = ref.at(x, 8)[0];
        if (x <= 2 || x >= 13) EXPECT_EQ(r, 1.0) << "beyond the reach of 3 passes: paper, x = " << x;
        else EXPECT_LT(r, 1.0) << "feathered wash, x = " << x;
        EXPECT_NEAR(img.at(x, 8)[0], r, 1e-6);
    }
    EXPECT_LT(ref.at(5, 8)[0], ref.at(4, 8)[0]);
    EXPECT_LT(ref.at(4, 8)[0], ref.at(3, 8)[0]);
    // The feathered wash keeps the square's pigment: its smoothed straight value is the square's.
    Graph one(registry());
    addImage(one, "shade", 1, 1, {0.4, 0.4, 0.4, 1.0});
    addWatercolor(one, false, true, false, 0);
    must(one.connect({"shade"}, "w", "shading"));
    ImageD solid = reference(one);
    double a = 1.0 - ref.at(3, 8)[0];  // = T(0.4)·(1 − Ia)·unlitthick, channel 0
    double full = 1.0 - solid.at(0, 0)[0];
    EXPECT_GT(a, 0.0);
    // unlitthick there is the square's alpha after the filter family's `smooth`, 3 iterations.
    must(g.addNode("smooth", "s"));
    must(g.setParam("s", "iterations", std::int64_t(3)));
    must(g.connect({"shade"}, "s", "in"));
    const double smoothedAlpha = reference(g, "s").at(3, 8)[3];
    ASSERT_GT(smoothedAlpha, 0.0);
    ASSERT_LT(smoothedAlpha, 0.1);
    EXPECT_NEAR(a / smoothedAlpha, full, 1e-12);
}

// ---------------------------------------------------------------------------------------------
// White paper.

GPU_TEST(WatercolorPaper, NoPaintLeavesWhitePaper) {
    // Transparent shading: no coverage, no thickness, whatever is switched on.
    {
        Graph g(registry());
        g.settings().size = {24, 16};
        must(g.addNode("constant", "shade"));
        must(g.setParam("shade", "color", std::vector<double>{0, 0, 0, 0}));
        must(g.addNode("noise", "perlin"));
        must(g.addNode("smooth", "dist"));
        must(g.connect({"perlin"}, "dist", "in"));
        addWatercolor(g, true, true, true, 4);
        must(g.setParam("w", "gain", 3.0));
        must(g.setParam("w", "bias", 3.0));
        must(g.connect({"shade"}, "w", "shading"));
        must(g.connect({"dist"}, "w", "noise"));
        for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            g.settings().format = f;
            ImageF img = render(g);
            for (float v : img.pixels) ASSERT_EQ(v, 1.0f) << gpu::formatName(f);
        }
        g.settings().format = gpu::Format::RGBA32F;
    }
    // Fully lit, opaque: diffthick = 0, so the diffuse layer and the perlin bias half paint nothing.
    {
        Graph g(registry());
        addImage(g, "shade", 2, 1, {1, 1, 1, 1, 3, 2, 5, 1});  // HDR light clamps to v = 1
        addImage(g, "nz", 2, 1, {0.3, 0.3, 0.3, 1, 0.9, 0.9, 0.9, 1});
        addWatercolor(g, true, false, true, 0);
        must(g.setParam("w", "gain", 0.0));
        must(g.connect({"shade"}, "w", "shading"));
        must(g.connect({"nz"}, "w", "noise"));
        expectPixels(g, {{1, 1, 1}, {1, 1, 1}});
    }
    // White light and white ambient: 1 − Il = 1 − Ia = 0, nothing to subtract anywhere.
    {
        Graph g = patternGraph({32, 24}, true, true);
        addWatercolor(g, true, true, true, 2);
        must(g.setParam("w", "Il", std::vector<double>{1, 1, 1, 1}));
        must(g.setParam("w", "Ia", std::vector<double>{1, 1, 1, 1}));
        connectAll(g, true, true);
        ImageF img = render(g);
        for (float v : img.pixels) ASSERT_EQ(v, 1.0f);
    }
}

// ---------------------------------------------------------------------------------------------
// The transfer function.

GPU_TEST(WatercolorRamp, InterpolatesLinearlyBetweenStopsAndHoldsTheEndsBeyond) {
    // Unlit wash alone, no smoothing, Ia = 0, opaque grey v: out = 1 − T(v).
    const std::vector<double> vs{0.0, 0.1, 0.2, 0.35, 0.5, 0.7, 0.9, 1.0};
    std::vector<double> px;
    for (double v : vs) px.insert(px.end(), {v, v, v, 1});
    Graph g(registry());
    addImage(g, "shade", int(vs.size()), 1, px);
    addWatercolor(g, false, true, false, 0);
    must(g.setParam("w", "Ia", std::vector<double>{0, 0, 0, 1}));
    // Stops at .2, .5, .5 (a hard step: from .5 on the later colour) and .9.
    must(g.setParam("w", "ramp",
                    std::vector<double>{0.2, 0.1, 0.2, 0.3,  //
                                        0.5, 0.5, 0.6, 0.9,  //
                                        0.5, 0.9, 0.1, 0.4,  //
                                        0.9, 0.3, 0.3, 0.3}));
    must(g.connect({"shade"}, "w", "shading"));
    auto out = [](double r, double gg, double b) { return std::array<double, 3>{1 - r, 1 - gg, 1 - b}; };
    expectPixels(g, {out(0.1, 0.2, 0.3),    // below the first stop: its colour
                     out(0.1, 0.2, 0.3),    //
                     out(0.1, 0.2, 0.3),    // at the first stop
                     out(0.3, 0.4, 0.6),    // halfway between the first two
                     out(0.9, 0.1, 0.4),    // at the step: the later stop
                     out(0.6, 0.2, 0.35),   // halfway between .5 (second colour) and .9
                     out(0.3, 0.3, 0.3),    // at the last stop
                     out(0.3, 0.3, 0.3)});  // beyond it
    // One stop: a constant pigment.
    must(g.setParam("w", "ramp", std::vector<double>{0.5, 0.25, 0.5, 0.75}));
    expectPixels(g, std::vector<std::array<double, 3>>(vs.size(), out(0.25, 0.5, 0.75)));
}

TEST(WatercolorRamp, DefaultIsASinglePigmentDarkeningWithThickness) {
    Graph g(registry());
    addImage(g, "shade", 3, 1, {0.1, 0.1, 0.1, 1, 0.5, 0.5, 0.5, 1, 0.9, 0.9, 0.9, 1});
    addWatercolor(g, true, true, false, 0);
    must(g.connect({"shade"}, "w", "shading"));
    ImageD ref = reference(g);
    for (int x = 0; x < 3; ++x) {
        const double* p = ref.at(x, 0);
        EXPECT_LT(p[0], p[1]) << "a blue paint: less red than green left";
        EXPECT_LT(p[1], p[2]) << "and less green than blue";
        if (x > 0)
            EXPECT_GT(p[2] + p[1] + p[0], ref.at(x - 1, 0)[0] + ref.at(x - 1, 0)[1] + ref.at(x - 1, 0)[2])
                << "lighter where the light is brighter";
    }
}

GPU_TEST(WatercolorTransfer, LutImageEqualsTheSameRampInParams) {
    // An 8-texel LUT (plus a second row that must not be read) against the ramp with the same
    // colours at the texel centres (i + 0.5)/8.
    Graph lut = patternGraph({48, 32}, true, true);
    addWatercolor(lut, true, true, true, 2);
    connectAll(lut, true, true);
    Graph ramp = patternGraph({48, 32}, true, false);
    addWatercolor(ramp, true, true, true, 2);
    connectAll(ramp, true, false);
    const auto& px = lut.findNode("lut")->params;
    std::vector<double> texels;
    for (const auto& [name, v] : px)
        if (name == "pixels") texels = std::get<std::vector<double>>(v);
    ASSERT_EQ(texels.size(), 64u);
    std::vector<double> stops;
    for (int i = 0; i < 8; ++i)
        stops.insert(stops.end(), {(i + 0.5) / 8, texels[4 * i], texels[4 * i + 1], texels[4 * i + 2]});
    must(ramp.setParam("w", "ramp", stops));
    ImageF a = render(lut), b = render(ramp);
    ImageD ra = reference(lut), rb = reference(ramp);
    double refDiff = 0;
    for (std::size_t i = 0; i < ra.pixels.size(); ++i)
        refDiff = std::max(refDiff, std::abs(ra.pixels[i] - rb.pixels[i]));
    std::printf("LUT vs ramp: gpu max diff %.3g, reference max diff %.3g\n", maxDiff(a, b), refDiff);
    EXPECT_LT(refDiff, 1e-12);
    EXPECT_LT(maxDiff(a, b), 1e-6);
    // The LUT really is in use: a different ramp gives a different painting.
    must(ramp.setParam("w", "ramp", std::vector<double>{0, 0.5, 0.5, 0.5}));
    EXPECT_GT(maxDiff(a, render(ramp)), 0.01);
}

// ---------------------------------------------------------------------------------------------
// Params and inputs.

TEST(WatercolorParams, RampMustBeSortedStopsInRange) {
    Graph g(registry());
    must(g.addNode("watercolor", "w"));
    auto bad = [&](std::vector<double> v, const char* what) {
        Status s = g.setParam("w", "ramp", std::move(v));
        EXPECT_FALSE(s.ok()) << what;
        if (!s.ok()) {
            EXPECT_NE(s.geterror().find("/nodes/w/params/ramp"), std::string::npos) << s.geterror();
            std::printf("%s: %s\n", what, s.geterror().c_str());
        }
    };
    bad({}, "empty");
    bad({0.5, 0, 0, 0, 0.2, 1, 1, 1}, "unsorted");
    bad({1.5, 0, 0, 0}, "v above 1");
    bad({0.5, -0.1, 0, 0}, "negative colour");
    bad({0.5, 0, 0}, "not a multiple of 4");
    bad(std::vector<double>(65 * 4, 0.0), "65 stops");
    EXPECT_TRUE(g.setParam("w", "ramp", std::vector<double>(64 * 4, 0.0)).ok()) << "64 equal stops are fine";
}

TEST(WatercolorParams, DataRangeMustNotBeEmpty) {
    Graph g(registry());
    must(g.addNode("watercolor", "w"));
    Status s = g.setParam("w", "data_range", std::vector<double>{0.4, 0.4});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.geterror().find("/nodes/w/params/data_range"), std::string::npos) << s.geterror();
    std::printf("lo = hi: %s\n", s.geterror().c_str());
    EXPECT_TRUE(g.setParam("w", "data_range", std::vector<double>{520, 480}).ok()) << "reversed is fine";
    EXPECT_FALSE(g.setParam("w", "smooth", std::string("diffuse")).ok());
    EXPECT_FALSE(g.setParam("w", "channel", std::string("alpha")).ok()) << "the light is a colour channel";
    EXPECT_TRUE(g.setParam("w", "data_channel", std::string("alpha")).ok());
}

GPU_TEST(WatercolorParams, NoiseIsNotEvaluatedWithoutThePerlinLayer) {
    Graph g = patternGraph({16, 16}, true, false);
    addWatercolor(g, true, true, false, 1);
    connectAll(g, true, false);
    std::vector<std::string> executed;
    render(g, "w", nullptr, &executed);
    for (const auto& id : executed) EXPECT_TRUE(id != "perlin" && id != "dist") << id << " ran for nothing";
    must(g.setParam("w", "perlin", true));
    render(g, "w", nullptr, &executed);
    EXPECT_NE(std::find(executed.begin(), executed.end(), "dist"), executed.end());
}
