// The planner's part of tiled evaluation (graph/Tiling.h), with no GL context: the grid, what each
// tile computes (the halo its filters need, counted exactly), the region-sized peak per tile, the
// tile chosen for a memory limit, and whole-input nodes named.
#include <gtest/gtest.h>

#include <string>

#include "graph/Plan.h"
#include "graph/Tiling.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

using namespace gouache;

namespace {

Graph load(const std::string& text) {
    GraphLoad l = loadGraphString(text, builtinNodes(), ".");
    EXPECT_TRUE(l.ok()) << l.message();
    return std::move(*l.graph);
}

// noise → blur σ → over a constant → grade → write, at side × side.
Graph chain(int side, double sigma) {
    return load(R"({"format": "gouache-graph", "version": 1, "settings": {"width": )" + std::to_string(side) +
                R"(, "height": )" + std::to_string(side) + R"(},
      "nodes": {"n": {"type": "noise"}, "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": )" +
                std::to_string(sigma) + R"(}},
                "c": {"type": "constant", "params": {"color": [0.2, 0.1, 0, 0.3]}},
                "o": {"type": "over", "inputs": {"fg": "c", "bg": "b"}},
                "g": {"type": "grade", "inputs": {"in": "o"}},
                "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "out.exr"}}},
      "outputs": ["w"]})");
}

PlanOptions rendered() {
    PlanOptions o;
    o.fuse = o.foldConstants = true;
    return o;
}

}  // namespace

TEST(Tiling, TilesComputeTheirHaloExactlyAndNothingElseTwice) {
    const Graph g = chain(2048, 8);
    TilingOptions to;
    to.tile = {512, 512};
    auto t = planTiling(g, rendered(), to);
    ASSERT_TRUE(t.ok()) << t.geterror();
    EXPECT_EQ(t->frame, (Size{2048, 2048}));
    EXPECT_EQ(t->columns, 4);
    EXPECT_EQ(t->rows, 4);
    ASSERT_EQ(t->tiles.size(), 16u);
    // The tiles cut the frame: disjoint, row by row, covering it.
    std::size_t area = 0;
    for (std::size_t i = 0; i < t->tiles.size(); ++i) {
        const Rect& r = t->tiles[i].rect;
        EXPECT_EQ(r.x, int(i % 4) * 512);
        EXPECT_EQ(r.y, int(i / 4) * 512);
        area += r.area();
    }
    EXPECT_EQ(area, std::size_t(2048) * 2048);
    // Only the noise under the blur is computed twice: each tile's noise is its rect widened by
    // the blur's reach R on every side that is not the frame's edge. Per axis the four tiles read
    // 2048 + 6R pixels, so the excess is (2048 + 6R)² − 2048².
    PlanOptions one = rendered();
    one.outputs = {{"g"}};
    one.roi = Rect{512, 512, 512, 512};
    auto inner = Plan::build(g, one);
    ASSERT_TRUE(inner.ok()) << inner.geterror();
    const ValueInfo* noise = nullptr;
    for (const auto& v : inner->values)
        if (g.nodes()[std::size_t(v.key.node)].id == "n") noise = &v;
    ASSERT_NE(noise, nullptr);
    const int reach = (noise->region.w - 512) / 2;
    EXPECT_GT(reach, 0);
    EXPECT_EQ(noise->region, (Rect{512 - reach, 512 - reach, 512 + 2 * reach, 512 + 2 * reach}));
    const std::size_t side = 2048 + 6 * std::size_t(reach);
    EXPECT_EQ(t->tiledPixels - t->untiledPixels, side * side - std::size_t(2048) * 2048);
    EXPECT_NEAR(t->haloOverhead(), double(side * side - 2048.0 * 2048.0) / double(t->untiledPixels), 1e-12);
    // Memory: the interior tile holds the most; far less than the untiled frame.
    EXPECT_EQ(t->peakBytesPerTile, inner->peakRegionBytes);
    EXPECT_LT(t->peakBytesPerTile * 8, t->untiledPeakBytes);
    EXPECT_TRUE(t->wholeInputNodes.empty());
}

TEST(Tiling, RegionSizedPeakIsTheWholeSizePeakWithoutARegion) {
    const Graph g = chain(512, 4);
    auto p = Plan::build(g, rendered());
    ASSERT_TRUE(p.ok()) << p.geterror();
    EXPECT_EQ(p->peakRegionBytes, p->peakLiveBytes);
    PlanOptions o = rendered();
    o.outputs = {{"g"}};
    o.roi = Rect{0, 0, 64, 64};
    auto roi = Plan::build(g, o);
    ASSERT_TRUE(roi.ok());
    EXPECT_EQ(roi->peakLiveBytes, p->peakLiveBytes) << "the evaluator's textures stay whole-size";
    EXPECT_LT(roi->peakRegionBytes * 16, roi->peakLiveBytes);
}

TEST(Tiling, AMemoryLimitPicksTheLargestTileThatFits) {
    const Graph g = chain(2048, 8);
    TilingOptions to;
    to.memoryLimit = std::size_t(40) << 20;
    auto t = planTiling(g, rendered(), to);
    ASSERT_TRUE(t.ok()) << t.geterror();
    EXPECT_LE(t->peakBytesPerTile, to.memoryLimit);
    EXPECT_GT(t->tiles.size(), 1u);
    // The tile before the last halving did not fit (from the square frame the longer side halves:
    // S×S, S/2×S, S/2×S/2, ...).
    TilingOptions bigger;
    bigger.tile = t->tile.width == t->tile.height ? Size{t->tile.width, t->tile.height * 2}
                                                  : Size{t->tile.width * 2, t->tile.height};
    auto b = planTiling(g, rendered(), bigger);
    ASSERT_TRUE(b.ok());
    EXPECT_GT(b->peakBytesPerTile, to.memoryLimit) << b->tile.width << "x" << b->tile.height;
    // A limit below any tile: refused, naming the smallest tried.
    to.memoryLimit = 1024;
    auto none = planTiling(g, rendered(), to);
    ASSERT_FALSE(none.ok());
    EXPECT_EQ(none.error().kind, ErrorKind::Usage);
    EXPECT_NE(none.error().message.find("no tile fits"), std::string::npos) << none.error().message;
}

TEST(Tiling, ANodeThatReadsItsInputWholeIsNamed) {
    const Graph g = load(R"({"format": "gouache-graph", "version": 1, "settings": {"width": 256, "height": 256},
      "nodes": {"n": {"type": "noise"},
                "clone": {"type": "clone_brush", "inputs": {"in": "n"}, "params": {"offset": [0, -60],
                          "strokes": [{"points": [[60, 96], [160, 100]], "radius": 20}]}},
                "g": {"type": "grade", "inputs": {"in": "clone"}},
                "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "out.exr"}}},
      "outputs": ["w"]})");
    TilingOptions to;
    to.tile = {64, 64};
    auto t = planTiling(g, rendered(), to);
    ASSERT_TRUE(t.ok()) << t.geterror();
    ASSERT_EQ(t->wholeInputNodes.size(), 1u);
    EXPECT_EQ(g.nodes()[std::size_t(t->wholeInputNodes[0])].id, "clone");
    // A tile the dabs cross computes the whole noise: at least one whole noise more than untiled.
    EXPECT_GE(t->tiledPixels, t->untiledPixels + 256 * 256) << t->tiledPixels;
}

// --tile auto holds every tile to the limit, not only the centre one it starts from: a clone dab
// in a corner makes that tile read the whole noise, which no tile size avoids.
TEST(Tiling, AutoHoldsEveryTileToTheLimitNotOnlyTheCentre) {
    const Graph g = load(R"({"format": "gouache-graph", "version": 1, "settings": {"width": 2048, "height": 2048},
      "nodes": {"n": {"type": "noise"},
                "clone": {"type": "clone_brush", "inputs": {"in": "n"}, "params": {"offset": [0, 40],
                          "strokes": [{"points": [[30, 30], [60, 30]], "radius": 10}]}},
                "g": {"type": "grade", "inputs": {"in": "clone"}},
                "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "out.exr"}}},
      "outputs": ["w"]})");
    TilingOptions to;
    to.memoryLimit = std::size_t(40) << 20;  // the whole noise alone is 64 MiB
    auto t = planTiling(g, rendered(), to);
    ASSERT_FALSE(t.ok()) << "a " << t->tile.width << "x" << t->tile.height << " tiling with a " << t->peakBytesPerTile
                         << "-byte tile";
    EXPECT_NE(t.error().message.find("no tile fits"), std::string::npos) << t.error().message;
    // With room for the whole noise, the corner tile fits and so does every other.
    to.memoryLimit = std::size_t(200) << 20;
    auto fits = planTiling(g, rendered(), to);
    ASSERT_TRUE(fits.ok()) << fits.geterror();
    EXPECT_LE(fits->peakBytesPerTile, to.memoryLimit);
}

// --tile auto on a device whose textures are smaller than the frame's (llvmpipe: 16384 a side,
// about 1.5 GiB each): the chosen tile's textures stay within both, whatever the memory; and
// halved sides of a large frame are multiples of kPreferredTileUnit (an EXR's own tiles of 256,
// not the 16 that 6000 = 16 × 375 allows).
TEST(Tiling, AutoKeepsEveryTextureWithinTheDevicesLargest) {
    const Graph g = chain(12000, 4);
    TilingOptions to;
    to.align = 16;
    to.memoryLimit = std::size_t(64) << 30;  // no memory bound to speak of
    to.maxTextureSide = 16384;
    to.maxTextureBytes = std::size_t(1) << 30;
    auto t = planTiling(g, rendered(), to);
    ASSERT_TRUE(t.ok()) << t.geterror();
    EXPECT_GT(t->tiles.size(), 1u) << "12000² float is 2.1 GiB a texture";
    EXPECT_EQ(t->tile.width % kPreferredTileUnit, 0) << t->tile.width;
    EXPECT_EQ(t->tile.height % kPreferredTileUnit == 0 || t->tile.height == 12000, true) << t->tile.height;
    gpu::DeviceLimits device;
    device.maxTextureSide = to.maxTextureSide;
    device.maxTextureBytes = to.maxTextureBytes;
    for (const PlannedTile& tile : t->tiles) {
        PlanOptions o = rendered();  // as planTiling plans a tile: the write's input, region-sized
        o.outputs = {*g.findNode("w")->inputFor("in")};
        o.roi = tile.rect;
        o.regionSizedValues = true;
        auto p = Plan::build(g, o);
        ASSERT_TRUE(p.ok());
        EXPECT_TRUE(checkPlanFits(g, *p, device, /*regionSized=*/true).ok()) << tile.rect.str();
    }
    // The largest texture side alone (no memory limit) bounds the tile too.
    TilingOptions side;
    side.maxTextureSide = 4096;
    auto s = planTiling(chain(10000, 2), rendered(), side);
    ASSERT_TRUE(s.ok()) << s.geterror();
    EXPECT_GT(s->tiles.size(), 1u);
    EXPECT_LT(s->tile.width, 4096) << "the halo widens the tile's textures beyond the tile";
    // No tile fits a texture limit below the smallest tile: refused, saying so.
    TilingOptions tiny;
    tiny.maxTextureBytes = 1024;
    auto none = planTiling(chain(512, 2), rendered(), tiny);
    ASSERT_FALSE(none.ok());
    EXPECT_NE(none.error().message.find("no tile fits textures of at most"), std::string::npos) << none.error().message;
}
