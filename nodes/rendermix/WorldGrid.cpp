// render_mix: the world-space grid of candidate lists (nodes/rendermix/Culling.h).
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <limits>
#include <list>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/rendermix/Culling.h"
#include "nodes/rendermix/Distance.h"
#include "nodes/rendermix/RecentlyBuilt.h"
#include "nodes/rendermix/Weight.h"

namespace gouache::rendermix {

// Splits the cell block [i0, i1) × [j0, j1) × [k0, k1) in halves along every axis longer than one
// cell and calls f on each non-empty octant; false (nothing called) for a single cell.
template <class F>
bool forEachOctant(int i0, int j0, int k0, int i1, int j1, int k1, F&& f) {
    if (i1 - i0 <= 1 && j1 - j0 <= 1 && k1 - k0 <= 1) return false;
    const int im = i1 - i0 > 1 ? (i0 + i1) / 2 : i1, jm = j1 - j0 > 1 ? (j0 + j1) / 2 : j1,
              km = k1 - k0 > 1 ? (k0 + k1) / 2 : k1;
    for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b)
            for (int c = 0; c < 2; ++c) {
                const int x0 = a ? im : i0, x1 = a ? i1 : im, y0 = b ? jm : j0, y1 = b ? j1 : jm, z0 = c ? km : k0,
                          z1 = c ? k1 : km;
                if (x0 < x1 && y0 < y1 && z0 < z1) f(x0, y0, z0, x1, y1, z1);
            }
    return true;
}

constexpr int kGridMaxAxis = 64;
constexpr int k2DGridMaxAxis = 256;
constexpr std::size_t kGridMaxCells = std::size_t(1) << 16;
constexpr std::size_t kGridMaxListEntries = std::size_t(1) << 21;  // offsets · 4 stay below 2^24
// Refinement: a cell that would list more than kFineAbove elements gets a block of sub-cells,
// a power of 2 up to kFineMaxSplit along each axis, while the blocks' texels stay within
// kFineMaxTexels (offset·64 exact in fp32, and a modest texture to hash per pass).
constexpr int kFineMaxSplit = 8;
constexpr std::size_t kFineAbove = 2;
constexpr std::size_t kFineMaxTexels = std::size_t(1) << 18;

std::optional<Grid> buildGridUncached(const std::vector<rendermix::Element>& els, double cut) {
    if (els.empty()) return std::nullopt;
    rendermix::P3 lo = els[0].a, hi = els[0].a;
    for (const auto& e : els)
        for (const auto& q : {e.a, e.b})
            for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
    // Key geometry in a plane normal to an axis (a path on a ground plane y = const, the usual
    // case): the nearest point of any element to F is its nearest point to F's projection on the
    // plane, so the nearest element, and "farther than the cut" (the in-plane distance is
    // already farther), are decided in the plane. The grid is then 2-D: one cell along that
    // axis, whose index the shader forces to 0 (scale 0), and zero-thickness cell boxes in the
    // plane, 4 times finer per axis for the same texel count.
    int flat = -1;
    for (int k = 0; k < 3 && flat < 0; ++k)
        if (lo[k] == hi[k]) flat = k;
    const double plane = flat >= 0 ? lo[flat] : 0.0;
    double scaleOfCoords = cut;
    for (int k = 0; k < 3; ++k) scaleOfCoords = std::max({scaleOfCoords, std::abs(lo[k]), std::abs(hi[k])});
    // fp32 rounding of P − origin and of the cell index is ~1e-7 of the coordinates' size.
    const double eps = 1e-5 * scaleOfCoords + 1e-30;
    const double margin = searchCut(cut) + 2.0 * eps;
    std::array<double, 3> extent{};
    for (int k = 0; k < 3; ++k) {
        lo[k] -= margin;
        hi[k] += margin;
        extent[k] = k == flat ? 1.0 : hi[k] - lo[k];
    }
    // Near-cubic (near-square) cells, at most kGridMaxAxis (k2DGridMaxAxis) along the longest
    // axis and kGridMaxCells in all.
    const int maxAxis = flat >= 0 ? k2DGridMaxAxis : kGridMaxAxis;
    double side = 0.0, volume = 1.0;
    for (int k = 0; k < 3; ++k)
        if (k != flat) side = std::max(side, extent[k] / maxAxis), volume *= extent[k];
    side = std::max(side,
                    flat >= 0 ? std::sqrt(volume / double(kGridMaxCells)) : std::cbrt(volume / double(kGridMaxCells)));
    // No finer than needed: cells half the typical element (median segment length, or distance
    // between neighbouring points) keep ~1 element each (more than 3 in ~1% of the cells on the
    // example path cut into 64), and a smaller table is cheaper to hash and upload (the example's
    // 7 points: 17 x 13 cells; cut into 64: 203 x 163, not 256 x 206).
    std::vector<double> spans;
    for (std::size_t i = 0; i < els.size(); ++i) {
        double span = rendermix::norm3(rendermix::sub(els[i].b, els[i].a));
        if (els[i].point) {
            span = std::numeric_limits<double>::infinity();
            for (std::size_t j = 0; j < els.size(); ++j)
                if (j != i) span = std::min(span, rendermix::norm3(rendermix::sub(els[j].a, els[i].a)));
        }
        if (std::isfinite(span)) spans.push_back(span);
    }
    double median = 0.0;
    if (!spans.empty()) {
        std::nth_element(spans.begin(), spans.begin() + spans.size() / 2, spans.end());
        median = spans[spans.size() / 2];
        side = std::max(side, median / 2.0);
    }
    Grid g;
    for (;;) {
        std::size_t total = 1;
        for (int k = 0; k < 3; ++k) {
            g.cells[k] = k == flat ? 1 : std::clamp(int(std::ceil(extent[k] / side - 1e-9)), 1, maxAxis);
            total *= std::size_t(g.cells[k]);
        }
        if (total <= kGridMaxCells) break;
        side *= 1.02;
    }
    // The shader's origin and scale are fp32: the host's cell boxes use the same rounded values.
    std::array<double, 3> o{}, cellSize{};
    for (int k = 0; k < 3; ++k) {
        if (k == flat) continue;  // origin 0, scale 0: index 0 for every finite P
        g.origin[k] = float(lo[k]);
        g.scale[k] = float(g.cells[k] / extent[k]);
        o[k] = g.origin[k];
        cellSize[k] = 1.0 / double(g.scale[k]);
    }
    // The fp32 origin and scale may leave a sliver of the margin box outside the grid: still
    // farther than the cut while the grid covers the elements' box widened by searchCut + eps.
    for (int k = 0; k < 3; ++k)
        if (k != flat && (o[k] > lo[k] + eps || o[k] + g.cells[k] * cellSize[k] < hi[k] - eps)) return std::nullopt;
    const int nx = g.cells[0], ny = g.cells[1], nz = g.cells[2];
    // Cells larger than the elements (the texel budget, in 3-D) keep several each near the key
    // geometry. Such a cell is refined into a block of sub-cells, 2^lb_k along axis k (up to
    // kFineMaxSplit), chosen per cell from its elements (see splitFor).
    double cellSide = 0.0;
    for (int k = 0; k < 3; ++k)
        if (k != flat) cellSide = std::max(cellSide, cellSize[k]);
    const bool mayRefine = median > 0.0 && cellSide > 0.75 * median;
    // The box of sub-cells [i0, i1) x ... at res_k sub-cells per cell along axis k (1: cells),
    // widened by eps: the shader's sub-cell index is floor(res·q) of the same fp32 q (see
    // keyDistance), so the fp32 rounding the cells allow for covers the sub-cells too.
    // cellSize / res is exact.
    using Res = std::array<int, 3>;
    auto box = [&](const Res& res, int i0, int j0, int k0, int i1, int j1, int k1) {
        const double sx = cellSize[0] / res[0], sy = cellSize[1] / res[1], sz = cellSize[2] / res[2];
        rendermix::Box b{{o[0] + i0 * sx - eps, o[1] + j0 * sy - eps, o[2] + k0 * sz - eps},
                         {o[0] + i1 * sx + eps, o[1] + j1 * sy + eps, o[2] + k1 * sz + eps}};
        if (flat >= 0) b.lo[flat] = b.hi[flat] = plane;
        return b;
    };
    const Res unit{1, 1, 1};
    auto boxVolume = [&](const rendermix::Box& b) {
        double v = 1.0;
        for (int k = 0; k < 3; ++k)
            if (k != flat) v *= b.hi[k] - b.lo[k] - 2.0 * eps;
        return v;
    };
    // The split of a cell keeping `kept`: along axis k, the nearest point of a P moving across
    // the cell moves along a segment e by about w_k·|t_k| (t_e its unit direction, w_k the cell's
    // width), crossing w_k·|t_k| / |e| segments; the planar cells (half the median element) see
    // about 0.5 and keep ~1.2 elements each. So axis k is split until each sub-cell sees 0.5 of
    // the shortest kept element at most; for points, the distance between the nearest two.
    auto splitFor = [&](const std::vector<int>& kept) {
        std::array<double, 3> rate{};
        double spacing = std::numeric_limits<double>::infinity();
        for (std::size_t x = 0; x < kept.size(); ++x) {
            const rendermix::Element& e = els[kept[x]];
            if (e.point) {
                for (std::size_t y = x + 1; y < kept.size(); ++y)
                    spacing = std::min(spacing, rendermix::norm3(rendermix::sub(els[kept[y]].a, e.a)));
                continue;
            }
            const rendermix::P3 d = rendermix::sub(e.b, e.a);
            const double l2 = rendermix::dot3(d, d);
            if (l2 > 0.0)
                for (int k = 0; k < 3; ++k) rate[k] = std::max(rate[k], cellSize[k] * std::abs(d[k]) / l2);
        }
        if (std::isfinite(spacing) && spacing > 0.0)
            for (int k = 0; k < 3; ++k) rate[k] = std::max(rate[k], cellSize[k] / spacing);
        Res lb{};
        for (int k = 0; k < 3; ++k)
            while (k != flat && (1 << lb[k]) < kFineMaxSplit && rate[k] / (1 << lb[k]) > 0.5) ++lb[k];
        return lb;
    };
    const double slack = eps;
    std::vector<int> all(els.size());
    for (std::size_t e = 0; e < els.size(); ++e) all[e] = int(e);
    // The table's layout: 3-D, cell (i, j, k) at texel (i, k·ny + j) (at most 64 x 4096); 2-D,
    // the two axes of the plane (at most 256 x 256, within every GL's texture size).
    const int ax = flat == 0 ? 1 : 0, ay = flat < 0 ? 1 : flat == 2 ? 1 : 2;
    g.texelX[ax] = 1.0f;
    g.texelY[ay] = 1.0f;
    if (flat < 0) g.texelY[2] = float(ny);
    const int width = g.cells[ax], height = flat < 0 ? ny * nz : g.cells[ay];
    std::vector<float> table(std::size_t(width) * height, 0.0f), list, fine;
    std::size_t total = 0, listed = 0;  // coarse cells: list entries (inline ones included), non-empty cells
    std::size_t leafCells = 0, leafEntries = 0, refined = 0;
    double leafVolume = 0.0, leafWeighted = 0.0;
    bool overflow = false;
    // kind + 4·payload (exact in fp32 below 2^24): kind 1, 2 = that many element indices (< 256)
    // inline, 8 bits each; kind 3 = offset of (elements..., −1) in the list.
    auto encode = [&](const std::vector<int>& kept) {
        if (kept.size() <= 2) return float(int(kept.size()) + 4 * (kept[0] + (kept.size() == 2 ? 256 * kept[1] : 0)));
        const float v = float(3 + 4 * std::int64_t(list.size()));
        for (int e : kept) list.push_back(float(e));
        list.push_back(-1.0f);
        overflow = overflow || list.size() > kGridMaxListEntries;
        return v;
    };
    auto leaf = [&](const std::vector<int>& kept, const rendermix::Box& b) {
        ++leafCells;
        leafEntries += kept.size();
        const double v = boxVolume(b);
        leafVolume += v;
        leafWeighted += v * double(kept.size());
    };
    // An octree over the cells, as the tiles' quadtree: each octant tests only its parent's
    // elements, and one that keeps none leaves its cells empty at once. The same inside a
    // refined cell, from the cell's elements (an element nearest somewhere in a sub-cell is
    // nearest somewhere in the cell), so a block costs a few cells' work.
    // (i, j, k): sub-cell indices over the whole grid at 2^lb per cell; base: the block's first
    // texel, where sub-cell s is texel s_x + s_y·2^lb_x + s_z·2^(lb_x + lb_y).
    std::function<void(const std::vector<int>&, const Res&, std::size_t, int, int, int, int, int, int)> visitFine =
        [&](const std::vector<int>& parent, const Res& lb, std::size_t base, int i0, int j0, int k0, int i1, int j1,
            int k1) {
            const Res res{1 << lb[0], 1 << lb[1], 1 << lb[2]};
            const rendermix::Box b = box(res, i0, j0, k0, i1, j1, k1);
            const auto kept = keptElements(els, parent, b, cut, slack);
            if (kept.empty()) return;
            auto texel = [&](int i, int j, int k) {
                return base + std::size_t(i % res[0]) + (std::size_t(j % res[1]) << lb[0]) +
                       (std::size_t(k % res[2]) << (lb[0] + lb[1]));
            };
            if (kept.size() == 1) {  // cannot get fewer (sub-cells past the cut would list none: as good)
                const float v = encode(kept);
                for (int k = k0; k < k1; ++k)
                    for (int j = j0; j < j1; ++j)
                        for (int i = i0; i < i1; ++i) fine[texel(i, j, k)] = v;
                leafCells += std::size_t(i1 - i0) * (j1 - j0) * (k1 - k0);
                leafEntries += std::size_t(i1 - i0) * (j1 - j0) * (k1 - k0);
                leafVolume += boxVolume(b);
                leafWeighted += boxVolume(b);
                return;
            }
            if (forEachOctant(i0, j0, k0, i1, j1, k1, [&](int x0, int y0, int z0, int x1, int y1, int z1) {
                    visitFine(kept, lb, base, x0, y0, z0, x1, y1, z1);
                }))
                return;
            leaf(kept, b);
            fine[texel(i0, j0, k0)] = encode(kept);
        };
    std::function<void(const std::vector<int>&, int, int, int, int, int, int)> visit =
        [&](const std::vector<int>& parent, int i0, int j0, int k0, int i1, int j1, int k1) {
            if (overflow) return;
            const auto kept = keptElements(els, parent, box(unit, i0, j0, k0, i1, j1, k1), cut, slack);
            if (kept.empty()) return;
            if (forEachOctant(i0, j0, k0, i1, j1, k1, [&](int x0, int y0, int z0, int x1, int y1, int z1) {
                    visit(kept, x0, y0, z0, x1, y1, z1);
                }))
                return;
            total += kept.size();
            ++listed;
            const std::array<int, 3> c{i0, j0, k0};
            const auto tx = std::size_t(g.texelX[0] * c[0] + g.texelX[1] * c[1] + g.texelX[2] * c[2]);
            const auto ty = std::size_t(g.texelY[0] * c[0] + g.texelY[1] * c[1] + g.texelY[2] * c[2]);
            float& cell = table[ty * std::size_t(width) + tx];
            const Res lb = mayRefine && kept.size() > kFineAbove ? splitFor(kept) : Res{};
            const std::size_t texels = std::size_t(1) << (lb[0] + lb[1] + lb[2]), base = fine.size();
            if (texels > 1 && base + texels <= kFineMaxTexels) {
                // Refined: v = −1 − (offset·64 + lb_x + 4·lb_y + 16·lb_z), offset = the block's first
                // texel (below 2^18: exact in fp32). Undone (the cell lists its elements) when no
                // sub-cell keeps kFineAbove or fewer: the second fetch would buy nothing.
                const std::size_t listBefore = list.size(), leavesBefore = leafCells, entriesBefore = leafEntries;
                const double volumeBefore = leafVolume, weightedBefore = leafWeighted;
                fine.resize(base + texels, 0.0f);
                const int f0 = i0 << lb[0], f1 = j0 << lb[1], f2 = k0 << lb[2];
                visitFine(kept, lb, base, f0, f1, f2, f0 + (1 << lb[0]), f1 + (1 << lb[1]), f2 + (1 << lb[2]));
                bool gain = false;
                for (std::size_t t = base; t < fine.size() && !gain; ++t) gain = (int(fine[t]) & 3) != 3;
                if (gain) {
                    cell = -1.0f - float(base * 64 + std::size_t(lb[0] + 4 * lb[1] + 16 * lb[2]));
                    ++refined;
                    g.split = std::max({g.split, 1 << lb[0], 1 << lb[1], 1 << lb[2]});
                    return;
                }
                fine.resize(base);
                list.resize(listBefore);
                leafCells = leavesBefore, leafEntries = entriesBefore, leafVolume = volumeBefore,
                leafWeighted = weightedBefore;
            }
            leaf(kept, box(unit, i0, j0, k0, i1, j1, k1));
            cell = encode(kept);
        };
    visit(all, 0, 0, 0, nx, ny, nz);
    // Gives up where the lists would only add work: more than half the elements per listed cell
    // on average (a single element, many coincident points).
    if (overflow || 2 * total > listed * els.size()) return std::nullopt;
    g.listedCells = listed;
    g.entries = total;
    g.refinedCells = refined;
    g.leafCells = leafCells;
    g.leafEntries = leafEntries;
    g.leafVolumeMean = leafVolume > 0.0 ? leafWeighted / leafVolume : 0.0;
    g.table.samplerName = "u_grid";
    g.table.dimensions = 2;  // (a 3-D texture costs llvmpipe more, first use included)
    g.table.width = width;
    g.table.height = height;
    g.table.channels = 1;
    g.table.data = std::move(table);
    g.table.filter = gpu::Filter::Nearest;
    auto texture = [](const char* name, std::vector<float> data, int w) {
        gpu::LutTexture t;
        const int rows = int(std::max<std::size_t>(1, (data.size() + w - 1) / w));
        data.resize(std::size_t(w) * rows, 0.0f);
        t.samplerName = name;
        t.dimensions = 2;
        t.width = w;
        t.height = rows;
        t.channels = 1;
        t.data = std::move(data);
        t.filter = gpu::Filter::Nearest;
        return t;
    };
    const int listWidth = int(std::clamp<std::size_t>(list.size(), 1, 4096));
    g.list = texture("u_list", std::move(list), listWidth);
    if (refined > 0) {
        // A power-of-2 width (the shader masks and shifts), at most 4096.
        while ((std::size_t(1) << g.fineShift) < std::min<std::size_t>(fine.size(), 4096)) ++g.fineShift;
        g.fine = texture("u_fine", std::move(fine), 1 << g.fineShift);
    }
    return g;
}

// The grid depends only on (elements, cut) (the two passes have two cuts).
std::optional<Grid> buildGrid(NodeServices* services, const std::vector<rendermix::Element>& els, double cut) {
    Hasher h;
    h.str("render_mix grid").i64(kGridMaxAxis).i64(k2DGridMaxAxis).i64(std::int64_t(kGridMaxCells)).f64(cut);
    h.i64(kFineMaxSplit).i64(std::int64_t(kFineAbove)).i64(std::int64_t(kFineMaxTexels));
    return recentlyBuilt<Grid>(
        services, hashElements(h, els).digest(), [&] { return buildGridUncached(els, cut); },
        [](Grid& g, std::uint64_t key) {
            g.table.contentKey = lutKey(key, "table");
            g.list.contentKey = lutKey(key, "list");
            g.fine.contentKey = lutKey(key, "fine");
        });
}

// kCommon's GRID keyDistance on the host, in the same fp32 steps: the elements it loops over at p.
std::vector<int> gridCandidates(const Grid& g, const std::array<float, 3>& p) {
    std::vector<int> out;
    std::array<float, 3> q{}, c{};
    for (int k = 0; k < 3; ++k) {
        const volatile float d = p[k] - g.origin[k];  // (no contraction into an fma: the shader rounds here)
        q[k] = d * g.scale[k];
        if (!(q[k] >= 0.0f && q[k] < float(g.cells[k]))) return out;
        c[k] = std::floor(q[k]);
    }
    auto dot = [](const std::array<float, 3>& a, const std::array<float, 3>& b) {
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    };
    int v =
        int(g.table.data[std::size_t(dot(c, g.texelY)) * std::size_t(g.table.width) + std::size_t(dot(c, g.texelX))]);
    if (v < 0) {
        const int r = -1 - v, lb[3] = {r & 3, (r >> 2) & 3, (r >> 4) & 3};
        int sub[3];
        for (int k = 0; k < 3; ++k) sub[k] = int(std::floor((q[k] - c[k]) * float(1 << lb[k])));
        v = int(g.fine.data[std::size_t((r >> 6) + sub[0] + (sub[1] << lb[0]) + (sub[2] << (lb[0] + lb[1])))]);
    }
    if (v == 0) return out;
    const int kind = v & 3, pay = v >> 2;
    if (kind < 3)
        for (int k = 0; k < kind; ++k) out.push_back((pay >> (8 * k)) & 255);
    else
        for (std::size_t k = std::size_t(pay); g.list.data[k] >= 0.0f; ++k) out.push_back(int(g.list.data[k]));
    return out;
}

std::optional<WorldGridInfo> worldGridInfo(const std::vector<Element>& els, double cut) {
    const auto g = buildGrid(nullptr, els, cut);
    if (!g) return std::nullopt;
    WorldGridInfo info{g->origin, g->scale, g->cells, g->listedCells, g->entries};
    info.split = g->split;
    info.refinedCells = g->refinedCells;
    info.leafCells = g->leafCells;
    info.leafEntries = g->leafEntries;
    info.leafVolumeMean = g->leafVolumeMean;
    return info;
}

// kCommon's GRID keyDistance on the host, in the same fp32 steps.
std::optional<std::vector<std::vector<int>>> worldGridCandidates(const std::vector<Element>& els, double cut,
                                                                 const std::vector<std::array<float, 3>>& ps) {
    const auto g = buildGrid(nullptr, els, cut);
    if (!g) return std::nullopt;
    std::vector<std::vector<int>> all;
    for (const auto& p : ps) all.push_back(gridCandidates(*g, p));
    return all;
}

}  // namespace gouache::rendermix
