// color_matrix and hsv (nodes/color/Matrix.cpp) on known colours, their presets and edge rules,
// their folds and errors, and against the fp64 reference on noise, near-grey and HDR colour in
// both working formats (the registry-wide suites cover them at 512² and at their params' edges).
#include <gtest/gtest.h>

#include <cmath>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

// pixels(img) → `type` as node "n" with `params`.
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

// One row of premultiplied pixels.
ImageF row(const std::vector<std::array<float, 4>>& px) {
    ImageF img(int(px.size()), 1);
    for (std::size_t x = 0; x < px.size(); ++x) std::copy(px[x].begin(), px[x].end(), img.at(int(x), 0));
    return img;
}

ImageF renderOf(const Graph& g, std::map<std::string, int>* executions = nullptr) {
    Evaluator ev(test::testBackend(), test::unfused());
    Status st = ev.evaluate(g, {PortRef::parse("n")});
    EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    if (executions) *executions = ev.executionCounts();
    auto img = ev.read(PortRef::parse("n"));
    return img.ok() ? *img : ImageF();
}

void expectPixel(const ImageF& img, int x, std::array<double, 4> want, double tol = 2e-6) {
    for (int k = 0; k < 4; ++k)
        EXPECT_NEAR(img.at(x, 0)[k], want[std::size_t(k)], tol) << "pixel " << x << " channel " << k;
}

// Premultiplied noise with near-grey and HDR straight colours mixed in: 96×64.
ImageF hardImage() {
    ImageF img = test::patternImage({96, 64}, 5);
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 96; ++x) {
            float* p = img.at(x, y);
            const float a = p[3];
            if (y % 4 == 1) {  // near grey: channels 1e-4 apart
                const float g = float(x) / 95.0f;
                p[0] = g * a, p[1] = (g + 1e-4f) * a, p[2] = (g - 5e-5f) * a;
            } else if (y % 4 == 2) {  // HDR and negative straight colour
                p[0] = 3.5f * a, p[1] = -0.25f * a, p[2] = float(x) / 20.0f * a;
            }
        }
    return img;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// color_matrix

GPU_TEST(ColorMatrix, ThreeByFourAppliesRowsAndOffsetsToStraightColour) {
    // Straight (0.5, 0.25, 1.0) under alpha 0.5; alpha 0 with colour passes unchanged.
    Graph g = chain(row({{0.25f, 0.125f, 0.5f, 0.5f}, {0.3f, 0.2f, 0.1f, 0.0f}}), "color_matrix",
                    {{"matrix", std::vector<double>{0.5, 0.5, 0, 0.1, 0, 1, 0, 0, 1, 0, 1, -0.2}}});
    const ImageF out = renderOf(g);
    // R = 0.5·0.5 + 0.5·0.25 + 0.1 = 0.475, G = 0.25, B = 0.5 + 1 − 0.2 = 1.3; times alpha 0.5.
    expectPixel(out, 0, {0.2375, 0.125, 0.65, 0.5});
    expectPixel(out, 1, {0.3f, 0.2f, 0.1f, 0.0f}, 0);
}

GPU_TEST(ColorMatrix, FourByFourChangesAlphaAndRepremultipliesByIt) {
    // Alpha row: a' = 0.5·a + 0.5·r (straight r = 1).
    Graph g = chain(row({{0.5f, 0.25f, 0.0f, 0.5f}}), "color_matrix",
                    {{"matrix", std::vector<double>{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.5, 0, 0, 0.5}}});
    const ImageF out = renderOf(g);
    // Straight (1, 0.5, 0, 0.5) → a' = 0.75 → premultiplied (0.75, 0.375, 0, 0.75).
    expectPixel(out, 0, {0.75, 0.375, 0.0, 0.75});
}

GPU_TEST(ColorMatrix, PresetsSaturationAndSepia) {
    const ImageF in = row({{1.0f, 0.0f, 0.0f, 1.0f}, {0.2f, 0.4f, 0.6f, 1.0f}});
    ImageF grey = renderOf(chain(in, "color_matrix", {{"preset", std::string("saturation")}, {"saturation", 0.0}}));
    expectPixel(grey, 0, {0.2126, 0.2126, 0.2126, 1});  // Rec. 709 luma of red
    const double l = 0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.6;
    expectPixel(grey, 1, {l, l, l, 1});
    ImageF more = renderOf(chain(in, "color_matrix", {{"preset", std::string("saturation")}, {"saturation", 2.0}}));
    expectPixel(more, 1, {2 * 0.2 - l, 2 * 0.4 - l, 2 * 0.6 - l, 1});  // lerp(luma, c, 2)
    ImageF sepia = renderOf(chain(in, "color_matrix", {{"preset", std::string("sepia")}}));
    expectPixel(sepia, 0, {0.393, 0.349, 0.272, 1});
}

GPU_TEST(ColorMatrix, MatchesTheReferenceOnHardColoursInBothFormats) {
    for (const auto& params : std::vector<std::vector<std::pair<std::string, ParamValue>>>{
             {{"preset", std::string("sepia")}},
             {{"preset", std::string("saturation")}, {"saturation", 2.5}},
             {{"matrix", std::vector<double>{0.8, 0.3, -0.1, 0.02, 0.1, 0.7, 0.2, 0.0, 0.0, 0.25, 0.9, -0.03}}},
             {{"matrix", std::vector<double>{0.9, 0.1, 0, 0, 0, 1, 0, 0, 0.2, 0, 0.8, 0, 0, 0, 0.1, 0.9}}},
             {{"matrix", std::vector<double>{1, 2, 0, 0, 0, 1, 0, 0.5, 0, 0, 1, 0}}, {"premultiplied", false}}}) {
        Graph g = chain(hardImage(), "color_matrix", params);
        test::checkAgainstReference(g, "n", "color_matrix");
    }
}

GPU_TEST(ColorMatrix, TheIdentityFoldsAndABadMatrixNamesTheParam) {
    Graph g = chain(hardImage(), "color_matrix", {});
    std::map<std::string, int> runs;
    renderOf(g, &runs);
    EXPECT_EQ(runs.count("n"), 0u) << "the default matrix is the identity: no pass";
    Status s = g.setParam("n", "matrix", std::vector<double>{1, 0, 0, 0, 0, 1, 0, 0});
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.geterror().find("expected 12 numbers"), std::string::npos) << s.geterror();
}

// ---------------------------------------------------------------------------------------------
// hsv

GPU_TEST(ColorHsv, RotatesHueAndScalesSaturationAndValue) {
    const ImageF in = row({{1.0f, 0.0f, 0.0f, 1.0f}, {0.25f, 0.5f, 0.75f, 0.5f}, {-0.2f, -0.1f, -0.4f, 1.0f}});
    ImageF green = renderOf(chain(in, "hsv", {{"hue", 120.0}}));
    expectPixel(green, 0, {0, 1, 0, 1});
    ImageF blue = renderOf(chain(in, "hsv", {{"hue", -120.0}}));
    expectPixel(blue, 0, {0, 0, 1, 1});
    // Straight (0.5, 1, 1.5) under alpha 0.5: saturation 0 gives the grey of its value, 1.5.
    ImageF grey = renderOf(chain(in, "hsv", {{"saturation", 0.0}}));
    expectPixel(grey, 1, {0.75, 0.75, 0.75, 0.5});
    ImageF dim = renderOf(chain(in, "hsv", {{"value", 0.5}, {"hue", 40.0}}));
    expectPixel(dim, 2, {-0.1, -0.05, -0.2, 1});  // max ≤ 0: no hue, only value
}

GPU_TEST(ColorHsv, ATurnAndBackIsTheInputAndAFullTurnFolds) {
    Graph g = chain(hardImage(), "hsv", {{"hue", 100.0}});
    EXPECT_TRUE(g.addNode("hsv", "back").ok());
    must(g.setParam("back", "hue", -100.0));
    must(g.connect({"n"}, "back", "in"));
    Evaluator ev(test::testBackend());
    must(ev.evaluate(g, {PortRef::parse("back"), PortRef::parse("src")}));
    const ImageF out = *ev.read(PortRef::parse("back")), in = *ev.read(PortRef::parse("src"));
    double worst = 0;
    for (std::size_t i = 0; i < in.pixels.size(); ++i)
        worst = std::max(
            worst, double(std::abs(out.pixels[i] - in.pixels[i])) / std::max(1.0, double(std::abs(in.pixels[i]))));
    EXPECT_LE(worst, 4e-6);
    must(g.setParam("n", "hue", 360.0));
    std::map<std::string, int> runs;
    renderOf(g, &runs);
    EXPECT_EQ(runs.count("n"), 0u) << "a full turn with saturation and value 1 is the identity";
}

GPU_TEST(ColorHsv, MatchesTheReferenceOnHardColoursInBothFormats) {
    for (const auto& params : std::vector<std::vector<std::pair<std::string, ParamValue>>>{
             {{"hue", 75.0}, {"saturation", 1.4}, {"value", 0.9}},
             {{"hue", -170.0}},
             {{"saturation", 0.3}, {"value", 2.0}},
             {{"hue", 30.0}, {"saturation", 4.0}, {"premultiplied", false}}}) {
        Graph g = chain(hardImage(), "hsv", params);
        test::checkAgainstReference(g, "n", "hsv");
    }
}
