// dilate, erode and median (nodes/filter/Morphology.cpp): their windows on known images, their
// boundaries and folds, and the GPU against the fp64 reference (which visits every window pixel,
// where the GPU separates the square and sorts with a network). The registry-wide suites cover
// them at 512², at their params' edges and with NaN, Inf and subnormal input; tests/RegionTest.cpp
// their regions.
#include <gtest/gtest.h>

#include <cmath>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

Graph chain(ImageF img, const std::string& type, const std::vector<std::pair<std::string, ParamValue>>& params) {
    const std::int64_t index = test::addPixelsImage(std::move(img));
    Graph g(test::testNodesWithPixels());
    EXPECT_TRUE(g.addNode("pixels", "src").ok());
    EXPECT_TRUE(g.setParam("src", "index", index).ok());
    EXPECT_TRUE(g.addNode(type, "n").ok());
    for (const auto& [k, v] : params) {
        Status s = g.setParam("n", k, v);
        EXPECT_TRUE(s.ok()) << k << ": " << (s.ok() ? "" : s.geterror());
    }
    EXPECT_TRUE(g.connect({"src"}, "n", "in").ok());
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

// A transparent 21×21 image with one opaque white pixel at (10, 10).
ImageF dot() {
    ImageF img(21, 21, 0.0f);
    std::fill(img.at(10, 10), img.at(10, 10) + 4, 1.0f);
    return img;
}

int lit(const ImageF& img) {
    int n = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) n += img.at(x, y)[3] > 0.5f;
    return n;
}

}  // namespace

GPU_TEST(Morphology, DilatingAPixelDrawsTheWindow) {
    for (int r : {1, 2, 3, 6}) {
        SCOPED_TRACE(r);
        const ImageF box = renderOf(chain(dot(), "dilate", {{"radius", std::int64_t(r)}}));
        EXPECT_EQ(lit(box), (2 * r + 1) * (2 * r + 1));
        EXPECT_EQ(box.at(10 + r, 10 - r)[0], 1.0f);  // the square's corner
        const ImageF disc =
            renderOf(chain(dot(), "dilate", {{"radius", std::int64_t(r)}, {"shape", std::string("disc")}}));
        int inside = 0;
        for (int dy = -r; dy <= r; ++dy)
            for (int dx = -r; dx <= r; ++dx) {
                const bool in = dx * dx + dy * dy <= r * r;
                inside += in;
                EXPECT_EQ(disc.at(10 + dx, 10 + dy)[3], in ? 1.0f : 0.0f) << dx << "," << dy;
            }
        EXPECT_EQ(lit(disc), inside);  // 5, 13, 29, 113 pixels
    }
}

GPU_TEST(Morphology, ErodingAnOpaqueSquareShrinksItByTheRadius) {
    ImageF img(24, 24, 0.0f);
    for (int y = 4; y < 20; ++y)
        for (int x = 4; x < 20; ++x) std::fill(img.at(x, y), img.at(x, y) + 4, 0.5f);
    const ImageF out = renderOf(chain(img, "erode", {{"radius", std::int64_t(3)}}));
    EXPECT_EQ(lit(out), 0) << "alpha 0.5 is not above 0.5";
    for (int y = 0; y < 24; ++y)
        for (int x = 0; x < 24; ++x) {
            const bool in = x >= 7 && x < 17 && y >= 7 && y < 17;
            EXPECT_EQ(out.at(x, y)[3], in ? 0.5f : 0.0f) << x << "," << y;
        }
}

GPU_TEST(Morphology, BoundariesDecideWhatLiesBeyondTheEdge) {
    ImageF img(8, 8, 1.0f);  // opaque white everywhere
    const ImageF clamped = renderOf(chain(img, "erode", {{"radius", std::int64_t(2)}}));
    EXPECT_EQ(clamped.at(0, 0)[3], 1.0f) << "clamp: the edge repeats";
    const ImageF black =
        renderOf(chain(img, "erode", {{"radius", std::int64_t(2)}, {"boundary", std::string("black")}}));
    EXPECT_EQ(black.at(1, 4)[3], 0.0f) << "black: transparent beyond the edge";
    EXPECT_EQ(black.at(2, 4)[3], 1.0f);
}

GPU_TEST(Morphology, MatchesTheReferenceForEveryShapeAndBoundary) {
    for (const char* type : {"dilate", "erode"})
        for (const char* shape : {"box", "disc"})
            for (const char* boundary : {"clamp", "wrap", "black"})
                for (int r : {1, 4}) {
                    SCOPED_TRACE(std::string(type) + " " + shape + " " + boundary + " r " + std::to_string(r));
                    Graph g = chain(test::patternImage({67, 45}, 3), type,
                                    {{"radius", std::int64_t(r)},
                                     {"shape", std::string(shape)},
                                     {"boundary", std::string(boundary)}});
                    for (const auto& e : test::checkAgainstReference(g, "n", type))
                        if (e.format == gpu::Format::RGBA32F) EXPECT_EQ(e.error.maxAbs, 0.0);
                }
}

GPU_TEST(Morphology, RadiusZeroFolds) {
    std::map<std::string, int> runs;
    renderOf(chain(dot(), "dilate", {{"radius", std::int64_t(0)}}), &runs);
    EXPECT_EQ(runs.count("n"), 0u);
}

GPU_TEST(Median, RemovesAnImpulseAndKeepsAStepEdge) {
    ImageF img(16, 16);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 16; ++x) {
            const float v = x < 8 ? 0.2f : 0.8f;
            std::fill(img.at(x, y), img.at(x, y) + 3, v);
            img.at(x, y)[3] = 1.0f;
        }
    std::fill(img.at(3, 5), img.at(3, 5) + 3, 1.0f);    // salt
    std::fill(img.at(12, 9), img.at(12, 9) + 3, 0.0f);  // pepper
    for (const char* size : {"3x3", "5x5"}) {
        SCOPED_TRACE(size);
        const ImageF out = renderOf(chain(img, "median", {{"size", std::string(size)}}));
        for (int y = 0; y < 16; ++y)
            for (int x = 0; x < 16; ++x) EXPECT_EQ(out.at(x, y)[0], x < 8 ? 0.2f : 0.8f) << x << "," << y;
    }
}

GPU_TEST(Median, MatchesTheReferenceForBothSizesAndEveryBoundary) {
    for (const char* size : {"3x3", "5x5"})
        for (const char* boundary : {"clamp", "wrap", "black"}) {
            SCOPED_TRACE(std::string(size) + " " + boundary);
            Graph g = chain(test::patternImage({67, 45}, 4), "median",
                            {{"size", std::string(size)}, {"boundary", std::string(boundary)}});
            for (const auto& e : test::checkAgainstReference(g, "n", "median"))
                if (e.format == gpu::Format::RGBA32F) EXPECT_EQ(e.error.maxAbs, 0.0);
        }
}
