// vector_blur and z_defocus (nodes/filter/VectorBlur.cpp, nodes/filter/Defocus.cpp), the filters
// that read a render's AOVs: their definitions on images small enough to work out by hand, their
// skips, and the GPU against the fp64 reference at 512² (which forms positions, radii and weights
// in double with code of its own). The registry-wide suites cover them at their params' edges and
// with NaN, Inf and subnormal input; tests/RegionTest.cpp their regions; the scene's motion layer
// is checked in tests/RenderMixTest.cpp with the others.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

using Params = std::vector<std::pair<std::string, ParamValue>>;

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// `type` reading image `in` on port "in" and image `aux` on port `auxPort`.
Graph twoInputs(ImageF in, ImageF aux, const std::string& type, const std::string& auxPort, const Params& params) {
    const std::int64_t a = test::addPixelsImage(std::move(in));
    const std::int64_t b = test::addPixelsImage(std::move(aux));
    Graph g(test::testNodesWithPixels());
    EXPECT_TRUE(g.addNode("pixels", "src").ok());
    EXPECT_TRUE(g.setParam("src", "index", a).ok());
    EXPECT_TRUE(g.addNode("pixels", "aux").ok());
    EXPECT_TRUE(g.setParam("aux", "index", b).ok());
    EXPECT_TRUE(g.addNode(type, "n").ok());
    for (const auto& [k, v] : params) {
        Status s = g.setParam("n", k, v);
        EXPECT_TRUE(s.ok()) << k << ": " << (s.ok() ? "" : s.geterror());
    }
    EXPECT_TRUE(g.connect({"src"}, "n", "in").ok());
    EXPECT_TRUE(g.connect({"aux"}, "n", auxPort).ok());
    return g;
}

ImageF renderOf(const Graph& g, std::map<std::string, int>* executions = nullptr) {
    Evaluator ev(test::testBackend(), test::unfused());
    Status st = ev.evaluate(g, {PortRef::parse("n")});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (executions) *executions = ev.executionCounts();
    auto img = ev.read(PortRef::parse("n"));
    return img.ok() ? *img : ImageF();
}

// Transparent black with one opaque white pixel at (x, y).
ImageF dotAt(int w, int h, int x, int y) {
    ImageF img(w, h, 0.0f);
    std::fill(img.at(x, y), img.at(x, y) + 4, 1.0f);
    return img;
}

// Every pixel's first two channels the vector (vx, vy).
ImageF uniformMotion(int w, int h, float vx, float vy) {
    ImageF img(w, h, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            img.at(x, y)[0] = vx;
            img.at(x, y)[1] = vy;
        }
    return img;
}

// A value rounded to a multiple of 1/32: exact in half up to 64 in magnitude, so the half run
// sees the same vectors and depths as the reference (the error measured is the node's own).
float halfExact(double v) { return float(std::round(v * 32.0) / 32.0); }

// A smooth field of vectors up to ~40 px in R, G (and a swapped copy in B, A).
ImageF swirl(int w, int h) {
    ImageF img(w, h, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = img.at(x, y);
            p[0] = halfExact(40.0 * std::sin(x / 37.0 + y / 53.0));
            p[1] = halfExact(30.0 * std::cos(x / 41.0 - y / 29.0));
            p[2] = p[1];
            p[3] = p[0];
        }
    return img;
}

}  // namespace

// A dot under a uniform vector of 4 px over a whole-frame shutter, 4 samples: offsets −1.5, −0.5,
// 0.5, 1.5 of bilinear taps, so the dot becomes the row 1/8, 1/4, 1/4, 1/4, 1/8 around it.
GPU_TEST(VectorBlur, ADotBecomesTheBoxOfItsVector) {
    Graph g = twoInputs(dotAt(21, 9, 10, 4), uniformMotion(21, 9, 4.0f, 0.0f), "vector_blur", "motion",
                        {{"samples", std::int64_t(4)}, {"shutter", 1.0}});
    const ImageF img = renderOf(g);
    const float expect[] = {0, 0.125f, 0.25f, 0.25f, 0.25f, 0.125f, 0};
    for (int i = 0; i < 7; ++i)
        for (int k = 0; k < 4; ++k) EXPECT_FLOAT_EQ(img.at(7 + i, 4)[k], expect[i]) << 7 + i << " " << k;
    for (int y : {3, 5}) EXPECT_EQ(img.at(10, y)[3], 0.0f) << "no vertical spread";
}

// Where the shutter opens: `start` looks along the vector (towards the next frame), `end` back;
// y up (the default) points up the image, y_up off down the rows.
GPU_TEST(VectorBlur, ShutterPositionAndTheYAxisChooseTheSide) {
    auto litRows = [](const ImageF& img) {
        std::vector<int> rows;
        for (int y = 0; y < img.height; ++y)
            if (img.at(5, y)[3] > 0.0f) rows.push_back(y);
        return rows;
    };
    const Params base{{"samples", std::int64_t(8)}, {"shutter", 1.0}};
    auto run = [&](const std::string& position, bool yUp) {
        Params p = base;
        p.push_back({"shutter_position", position});
        p.push_back({"y_up", yUp});
        return litRows(
            renderOf(twoInputs(dotAt(11, 21, 5, 10), uniformMotion(11, 21, 0.0f, 4.0f), "vector_blur", "motion", p)));
    };
    // Vector (0, 4) up the image: pixel y samples rows y − 4t, t in [0, 1]; the dot at row 10 shows
    // in rows 10 … 14 (below it) for `start`, rows 6 … 10 for `end`.
    const std::vector<int> below{10, 11, 12, 13, 14}, above{6, 7, 8, 9, 10};
    EXPECT_EQ(run("start", true), below);
    EXPECT_EQ(run("end", true), above);
    EXPECT_EQ(run("start", false), above);
    EXPECT_EQ(run("end", false), below);
}

// Vectors longer than max_length are shortened to it, direction kept.
GPU_TEST(VectorBlur, MaxLengthShortensLongVectors) {
    const Params p{{"samples", std::int64_t(4)}, {"shutter", 1.0}, {"max_length", 4.0}};
    const ImageF clamped =
        renderOf(twoInputs(dotAt(41, 9, 20, 4), uniformMotion(41, 9, 400.0f, 0.0f), "vector_blur", "motion", p));
    const ImageF four = renderOf(twoInputs(dotAt(41, 9, 20, 4), uniformMotion(41, 9, 4.0f, 0.0f), "vector_blur",
                                           "motion", {{"samples", std::int64_t(4)}, {"shutter", 1.0}}));
    for (int x = 0; x < 41; ++x) EXPECT_EQ(clamped.at(x, 4)[0], four.at(x, 4)[0]) << x;
}

// No motion, or a closed shutter: the input as it is. The closed shutter runs no pass and does
// not evaluate the motion input at all.
GPU_TEST(VectorBlur, StillPixelsAndAClosedShutterKeepTheInput) {
    ImageF in = test::patternImage({40, 30}, 5);
    const ImageF still = renderOf(twoInputs(in, ImageF(40, 30, 0.0f), "vector_blur", "motion", {}));
    for (int y = 0; y < 30; ++y)
        for (int x = 0; x < 40; ++x)
            for (int k = 0; k < 4; ++k) ASSERT_EQ(still.at(x, y)[k], in.at(x, y)[k]) << x << "," << y;
    std::map<std::string, int> runs;
    const ImageF closed =
        renderOf(twoInputs(in, uniformMotion(40, 30, 5, 5), "vector_blur", "motion", {{"shutter", 0.0}}), &runs);
    EXPECT_EQ(runs["n"], 0);
    EXPECT_EQ(runs["aux"], 0) << "the motion input is not needed";
    EXPECT_EQ(closed.at(7, 7)[0], in.at(7, 7)[0]);
}

// Non-finite vectors are no motion (and so do not poison the pixel).
GPU_TEST(VectorBlur, NonFiniteVectorsAreNoMotion) {
    ImageF in = test::patternImage({16, 16}, 9);
    ImageF m = uniformMotion(16, 16, 0, 0);
    m.at(3, 3)[0] = std::numeric_limits<float>::quiet_NaN();
    m.at(8, 8)[1] = std::numeric_limits<float>::infinity();
    const ImageF out = renderOf(twoInputs(in, m, "vector_blur", "motion", {{"shutter", 1.0}}));
    for (auto [x, y] : {std::pair{3, 3}, std::pair{8, 8}})
        for (int k = 0; k < 4; ++k) EXPECT_EQ(out.at(x, y)[k], in.at(x, y)[k]) << x << "," << y;
}

GPU_TEST(VectorBlur, MatchesTheReferenceAt512) {
    const ImageF in = test::patternImage({512, 512}, 11);
    const ImageF motion = swirl(512, 512);
    const std::vector<Params> cases{
        {},
        {{"samples", std::int64_t(64)}, {"shutter", 1.0}, {"shutter_position", std::string("start")}},
        {{"samples", std::int64_t(1)}, {"shutter", 2.0}, {"shutter_position", std::string("end")}},
        {{"samples", std::int64_t(12)}, {"scale", 1.5}, {"max_length", 64.0}, {"boundary", std::string("black")}},
        {{"samples", std::int64_t(7)},
         {"x_channel", std::string("alpha")},
         {"y_channel", std::string("blue")},
         {"y_up", false},
         {"boundary", std::string("wrap")}},
    };
    for (std::size_t i = 0; i < cases.size(); ++i) {
        SCOPED_TRACE(i);
        Graph g = twoInputs(in, motion, "vector_blur", "motion", cases[i]);
        test::checkAgainstReference(g, "n", "vector_blur");
    }
    // A motion layer smaller than the image: no motion beyond it.
    Graph g = twoInputs(test::patternImage({96, 80}, 2), swirl(50, 40), "vector_blur", "motion", {});
    test::checkAgainstReference(g, "n", "vector_blur");
}

// ---------------------------------------------------------------------------------------------
// z_defocus

namespace {

ImageF depthOf(int w, int h, float z) {
    ImageF img(w, h, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) img.at(x, y)[0] = z;
    return img;
}

int litCount(const ImageF& img, int k = 3) {
    int n = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) n += img.at(x, y)[k] > 0.0f;
    return n;
}

// A scene-like depth: a ramp of ground, discs at several depths in front, patches of no depth
// (0, negative, NaN) and infinity; values exact in half.
ImageF sceneDepth(int w, int h) {
    ImageF img(w, h, 0.0f);
    struct Disc {
        double x, y, r, z;
    };
    const Disc discs[] = {{0.3, 0.4, 0.12, 2.0}, {0.6, 0.55, 0.18, 5.0}, {0.8, 0.3, 0.1, 9.5}, {0.45, 0.8, 0.08, 3.25}};
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            double z = 1.0 + 30.0 * (1.0 - double(y) / h);  // near at the bottom
            for (const Disc& d : discs)
                if (std::hypot(x - d.x * w, y - d.y * h) < d.r * w) z = d.z;
            float v = halfExact(z);
            if (x < w / 10 && y < h / 10) v = 0.0f;
            if (x > w - w / 10 && y < h / 10) v = -3.0f;
            if (x < w / 10 && y > h - h / 10) v = std::numeric_limits<float>::quiet_NaN();
            if (x > w - w / 10 && y > h - h / 10) v = std::numeric_limits<float>::infinity();
            img.at(x, y)[0] = v;
        }
    return img;
}

}  // namespace

// In focus everywhere: every radius is 0 and each pixel keeps its own colour.
GPU_TEST(ZDefocus, InFocusKeepsTheImage) {
    ImageF in = test::patternImage({48, 40}, 4);
    const ImageF out = renderOf(twoInputs(in, depthOf(48, 40, 5.0f), "z_defocus", "depth", {{"focal_distance", 5.0}}));
    for (int y = 0; y < 40; ++y)
        for (int x = 0; x < 48; ++x)
            for (int k = 0; k < 4; ++k) ASSERT_NEAR(out.at(x, y)[k], in.at(x, y)[k], 2e-7) << x << "," << y;
}

// A point far away spreads into a disc of radius size (here r = 4·|1 − 5/1e6| ≈ 4): its pixels
// are those whose antialiased coverage is > 0, i.e. within 4.5 of the centre.
GPU_TEST(ZDefocus, AFarPointBecomesItsBokeh) {
    for (const char* bokeh : {"disc", "polygon"}) {
        SCOPED_TRACE(bokeh);
        const ImageF out = renderOf(twoInputs(dotAt(31, 31, 15, 15), depthOf(31, 31, 1e6f), "z_defocus", "depth",
                                              {{"size", 4.0},
                                               {"max_radius", std::int64_t(8)},
                                               {"bokeh", std::string(bokeh)},
                                               {"blades", std::int64_t(6)}}));
        int expected = 0;
        for (int dy = -8; dy <= 8; ++dy)
            for (int dx = -8; dx <= 8; ++dx) {
                double d = std::hypot(dx, dy);
                if (std::string(bokeh) == "polygon") {
                    double m = -1;  // the hexagon's norm, a vertex pointing right (y up)
                    for (int k = 0; k < 6; ++k) {
                        const double a = (2 * k + 1) * M_PI / 6;
                        m = std::max(m, dx * std::cos(a) - dy * std::sin(a));
                    }
                    d = m / std::cos(M_PI / 6);
                }
                const bool in = 4.0 - d + 0.5 > 1e-6;
                expected += in;
                EXPECT_EQ(out.at(15 + dx, 15 + dy)[3] > 0.0f, in) << dx << "," << dy;
            }
        EXPECT_EQ(litCount(out), expected);
    }
    // The hexagon reaches its vertices along x but only its apothem (4·cos 30° ≈ 3.46) along y.
    const ImageF hex = renderOf(twoInputs(dotAt(31, 31, 15, 15), depthOf(31, 31, 1e6f), "z_defocus", "depth",
                                          {{"size", 4.0}, {"bokeh", std::string("polygon")}}));
    EXPECT_GT(hex.at(19, 15)[3], 0.0f);
    EXPECT_EQ(hex.at(15, 19)[3], 0.0f);
}

// A sharp object in front of a blurred background keeps its colour to its edge; a blurred object
// in front of a sharp background spreads over it.
GPU_TEST(ZDefocus, TheNearerOfTwoPixelsDecidesWhoSpreads) {
    // Left half red, right half green; the left half's depth is `left`, the right half's `right`.
    ImageF in(40, 20, 0.0f), depth(40, 20, 0.0f);
    for (int y = 0; y < 20; ++y)
        for (int x = 0; x < 40; ++x) {
            in.at(x, y)[x < 20 ? 0 : 1] = 1.0f;
            in.at(x, y)[3] = 1.0f;
        }
    auto run = [&](float left, float right) {
        for (int y = 0; y < 20; ++y)
            for (int x = 0; x < 40; ++x) depth.at(x, y)[0] = x < 20 ? left : right;
        return renderOf(twoInputs(in, depth, "z_defocus", "depth",
                                  {{"focal_distance", 5.0}, {"size", 6.0}, {"max_radius", std::int64_t(8)}}));
    };
    // Red sharp (in focus) in front, green far behind, blurred: red stays pure up to x = 19.
    const ImageF sharpFront = run(5.0f, 1000.0f);
    for (int x = 0; x < 20; ++x) EXPECT_EQ(sharpFront.at(x, 10)[1], 0.0f) << x << ": no green on the sharp red";
    EXPECT_EQ(sharpFront.at(21, 10)[0], 0.0f) << "nor red on the green: a sharp pixel spreads over nothing";
    // Red near and blurred (z = 2.5: r = 6), green in focus behind: red spreads over the green.
    const ImageF blurredFront = run(2.5f, 5.0f);
    EXPECT_GT(blurredFront.at(22, 10)[0], 0.05f) << "red spreads onto the sharp green";
    EXPECT_EQ(blurredFront.at(30, 10)[0], 0.0f) << "not beyond its radius";
}

// Size 0 runs no pass and does not evaluate the depth.
GPU_TEST(ZDefocus, SizeZeroIsNoPass) {
    std::map<std::string, int> runs;
    ImageF in = test::patternImage({20, 20}, 1);
    const ImageF out = renderOf(twoInputs(in, depthOf(20, 20, 1.0f), "z_defocus", "depth", {{"size", 0.0}}), &runs);
    EXPECT_EQ(runs["n"], 0);
    EXPECT_EQ(runs["aux"], 0);
    EXPECT_EQ(out.at(3, 4)[2], in.at(3, 4)[2]);
}

GPU_TEST(ZDefocus, MatchesTheReferenceAt512) {
    const ImageF in = test::patternImage({512, 512}, 8);
    const ImageF depth = sceneDepth(512, 512);
    const std::vector<Params> cases{
        {{"max_radius", std::int64_t(8)}},
        {{"max_radius", std::int64_t(8)},
         {"bokeh", std::string("polygon")},
         {"blades", std::int64_t(5)},
         {"rotation", 17.0},
         {"boundary", std::string("black")}},
        {{"max_radius", std::int64_t(6)}, {"focal_distance", 20.0}, {"size", 30.0}, {"boundary", std::string("wrap")}},
    };
    for (std::size_t i = 0; i < cases.size(); ++i) {
        SCOPED_TRACE(i);
        Graph g = twoInputs(in, depth, "z_defocus", "depth", cases[i]);
        test::checkAgainstReference(g, "n", "z_defocus");
    }
    // Large radii on a smaller image; a depth layer smaller than the image (0 beyond: sharp).
    Graph big = twoInputs(test::patternImage({160, 160}, 3), sceneDepth(160, 160), "z_defocus", "depth",
                          {{"max_radius", std::int64_t(32)},
                           {"size", 40.0},
                           {"bokeh", std::string("polygon")},
                           {"blades", std::int64_t(3)}});
    test::checkAgainstReference(big, "n", "z_defocus");
    Graph small = twoInputs(test::patternImage({96, 80}, 6), sceneDepth(50, 40), "z_defocus", "depth", {});
    test::checkAgainstReference(small, "n", "z_defocus");
}
