// What render_mix's passes loop over, built on the host: per-tile candidate lists in the image
// spaces (Tiles.cpp) and a uniform grid with refined cells in world space (WorldGrid.cpp). Both
// are exact: every weight is the same as looping over every element.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/Rect.h"
#include "gpu/Backend.h"
#include "graph/NodeServices.h"
#include "nodes/rendermix/Distance.h"

namespace gouache::rendermix {

enum class Space { Pixels, Normalized, World };

// Above every dr3 in `dr3s` (and finite distances): where no element is nearer, every weight is 0.
inline double searchCut(double maxDr3) { return maxDr3 * (1.0 + 1e-5) + 1e-20; }

// The elements of `subset` that can be nearest somewhere in rectangle r (or box b) within `cut`
// (Tiles.cpp: the rule the tiles and the grid cells share; `slack` widens it for fp32 rounding).
std::vector<int> keptElements(const std::vector<Element>& els, const std::vector<int>& subset, const Rect& r,
                              double cut, double slack);
std::vector<int> keptElements(const std::vector<Element>& els, const std::vector<int>& subset, const Box& b, double cut,
                              double slack);

// The rectangle spanned by the pixel centres of `part` (default: the whole image), in the key
// points' units.
rendermix::Rect centreRect(Size s, Space space, std::optional<gouache::Rect> part = std::nullopt);

// Per-tile candidate lists for the image spaces, so that a pixel loops over the few elements
// that can be nearest in its tile instead of all of them (on llvmpipe the loop is the pass's
// cost). For a tile T (the rectangle of its pixel centres) and element e, lo_e = min_T dist(·, e)
// (exact, Distance.h) and up_e = max over T's corners of dist(·, e) (a true bound: dist(·, e)
// is convex). Element e is kept when lo_e <= min(U, cut) with U = min_e up_e:
//  * the nearest element e* of any pixel F in T has lo_e* <= d(F) <= U, so it is kept unless
//    lo_e* > cut;
//  * dropping elements with lo_e > cut (cut = the largest dr3 in use) only changes d where the
//    true d > cut, and there every weight is 0 with either value.
// So every weight is unchanged. Elements are referred to by index (segment i = P_i P_i+1).
struct Tiles {
    int tileSize = 4;
    gpu::LutTexture table, list;
};

// The lists depend only on (elements, size, space, cut); remembered in `services` (null: built every time).
std::optional<Tiles> buildTiles(NodeServices* services, const std::vector<Element>& els, Size size, Space space,
                                double cut);

// World space: a uniform 3-D grid of candidate lists, the world-space counterpart of the tiles.
// The P of a pixel is only known on the GPU, so the host cannot tile the screen usefully (a
// screen tile's P box spans metres on a ground plane); it tiles space instead. The grid covers the
// elements' bounding box widened by a margin above the cut: a P outside it is farther than the cut
// from every element, every weight is 0, and the shader returns the far value without looping.
// Inside, each cell lists the elements keptElements keeps for the cell's box (the same rule as
// the tiles, over 8 corners and the exact box distance), so every weight is unchanged. Cells are
// widened by `eps` on every side, so that the fp32 cell index the shader computes from P (which
// may round a P near a face into the neighbour) still finds its nearest element listed.
struct Grid {
    std::array<float, 3> origin{}, scale{};  // cell index = floor((P − origin) · scale)
    std::array<int, 3> cells{};
    std::array<float, 3> texelX{}, texelY{};   // cell c is texel (c·texelX, c·texelY) of the table
    std::size_t listedCells = 0, entries = 0;  // coarse cells
    // Refined cells (see buildGridUncached): `split` the finest split of a block along an axis
    // (1: none), `fineShift` = log2 of fine's width.
    int split = 1, fineShift = 0;
    std::size_t refinedCells = 0, leafCells = 0, leafEntries = 0;
    double leafVolumeMean = 0.0;
    gpu::LutTexture table, list, fine;
};

// The grid depends only on (elements, cut) (the two passes have two cuts); remembered as the tiles are.
std::optional<Grid> buildGrid(NodeServices* services, const std::vector<Element>& els, double cut);

// kCommon's GRID keyDistance on the host, in the same fp32 steps: the elements it loops over at p.
std::vector<int> gridCandidates(const Grid& g, const std::array<float, 3>& p);

}  // namespace gouache::rendermix
