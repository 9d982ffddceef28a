// Tiles of a frame: the planner's part of tiled evaluation. The output is cut into a grid of
// tiles; each tile is planned as a region of interest (PlanOptions::roi), so every node's region
// is what that tile needs of it (filters widened by their halo, transforms mapped back, brushes
// culled), and the tile's memory is its plan's peak with textures sized to their regions
// (Plan::peakRegionBytes). The halo overhead is the pixels the tiles compute beyond what one
// untiled pass computes. Nodes that need a frame-sized input whole in a tile (whole-input nodes:
// clone_brush where a dab falls in the tile, pyramids, recursive filters) show up as such: every
// tile that holds them computes that input whole.
//
// `gouache plan --tile WxH` / `--memory-limit` print it; `gouache render --tile` runs it
// (cli/TiledRender.h), each tile an evaluation with region-sized textures
// (EvaluatorOptions::regionSizedValues), whose peak is the tile's Plan::peakRegionBytes.
#pragma once

#include <cstddef>
#include <vector>

#include "core/Result.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache {

struct TilingOptions {
    Size tile{0, 0};              // the tile size; 0×0: the largest whose peak fits memoryLimit
    std::size_t memoryLimit = 0;  // with tile 0×0: bytes a tile's region-sized peak may take
    // With tile 0×0: what one texture may be (gpu::DeviceLimits; 0: not known). A chosen tile's
    // textures, each its value's region, stay within them (llvmpipe takes 1 GiB a texture).
    int maxTextureSide = 0;
    std::size_t maxTextureBytes = 0;
    // With tile 0×0: the chosen tile's sides are multiples of this (render --tile writes EXR tiles
    // of at least 16 that must be whole in every tile); the whole frame is always allowed.
    int align = 1;
};

struct PlannedTile {
    Rect rect;                       // in the output's pixels
    std::size_t computedPixels = 0;  // Σ over the values the tile's plan computes, of their regions
    std::size_t peakBytes = 0;       // its plan's Plan::peakRegionBytes
};

struct Tiling {
    Size frame;  // the output's size (the first requested output, or the first write's input)
    Size tile;
    int columns = 0, rows = 0;
    std::vector<PlannedTile> tiles;  // row by row, top first
    std::size_t untiledPixels = 0;   // what one untiled plan computes
    std::size_t tiledPixels = 0;     // Σ over the tiles
    // The same with each value computed whole counted once (what render computes when its cache
    // holds them: EvaluatorOptions::cacheWholeValuesOnly; equal to tiledPixels when none is).
    std::size_t tiledPixelsSharingWhole = 0;
    // Σ over the distinct values some tile computes whole (non-constant) of their bytes: what a
    // result cache of whole values holds at most (render --tile's; 0 for one tile).
    std::size_t wholeValueBytes = 0;
    std::size_t untiledPeakBytes = 0;
    std::size_t peakBytesPerTile = 0;  // the largest over the tiles
    std::vector<int> wholeInputNodes;  // graph nodes that read a frame-sized input whole in some tile
    double haloOverhead() const { return untiledPixels ? double(tiledPixels) / double(untiledPixels) - 1.0 : 0.0; }
    double haloOverheadSharingWhole() const {
        return untiledPixels ? double(tiledPixelsSharingWhole) / double(untiledPixels) - 1.0 : 0.0;
    }
};

inline constexpr int kSmallestTileSide = 64;      // --tile auto halves no further
inline constexpr int kPreferredTileUnit = 256;    // --tile auto's sides: multiples of it where they are large
inline constexpr std::size_t kMostTiles = 16384;  // a grid beyond it is refused (each tile is a plan)

// Plans the tiles of `graph` with `base` (its outputs, fusion, folding, in place; its roi is
// replaced per tile). InvalidGraph when the graph does not plan; Usage when no tile of at least
// 64 on its longer side fits the memory limit and the texture limits (naming the smallest tried and its peak), or when
// the grid would have more than kMostTiles tiles. An explicit tile is not held to the limit: the
// caller compares peakBytesPerTile with it.
Result<Tiling> planTiling(const Graph& graph, const PlanOptions& base, const TilingOptions& options);

}  // namespace gouache
