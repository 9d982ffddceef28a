// render_mix: per-tile candidate lists for the image spaces (nodes/rendermix/Culling.h).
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

// The rectangle spanned by the pixel centres of `part` (default: the whole image), in the key
// points' units.
rendermix::Rect centreRect(Size s, Space space, std::optional<gouache::Rect> part) {
    const gouache::Rect p = part ? *part : gouache::Rect{0, 0, s.width, s.height};
    rendermix::Rect r{p.x + 0.5, p.y + 0.5, p.x1() - 0.5, p.y1() - 0.5};
    if (space == Space::Normalized) {
        r.x0 /= s.width;
        r.x1 /= s.width;
        r.y0 /= s.height;
        r.y1 /= s.height;
    }
    return r;
}

// The unit vector from element e's nearest point to q (q not on e).
rendermix::P3 nearestDirection(const rendermix::Element& e, const rendermix::P3& q) {
    const rendermix::P3 ab = rendermix::sub(e.b, e.a), aq = rendermix::sub(q, e.a);
    const double l2 = rendermix::dot3(ab, ab);
    const double t = l2 > 0.0 ? std::clamp(rendermix::dot3(ab, aq) / l2, 0.0, 1.0) : 0.0;
    const rendermix::P3 v{aq[0] - t * ab[0], aq[1] - t * ab[1], aq[2] - t * ab[2]};
    const double n = rendermix::norm3(v);
    return n > 0.0 ? rendermix::P3{v[0] / n, v[1] / n, v[2] / n} : rendermix::P3{0.0, 0.0, 0.0};
}

// True when segment e shares an end point V with element o and V is e's nearest point on the
// whole rectangle (every corner lies behind V, looking along e; the set is a half-plane, so the
// corners decide). Then dist(·, e) = |· − V| >= dist(·, o) there: e never beats o and is dropped
// (a polyline's neighbours at a vertex, on the vertex's outer side).
// (The same holds for a box: the corners of any convex polytope decide.)
template <std::size_t N>
bool behindSharedEnd(const rendermix::Element& e, const rendermix::Element& o, const std::array<rendermix::P3, N>& cs) {
    if (e.point) return false;
    for (int end = 0; end < 2; ++end) {
        const rendermix::P3& v = end == 0 ? e.a : e.b;
        const rendermix::P3& w = end == 0 ? e.b : e.a;
        if (v != o.a && v != o.b) continue;
        const rendermix::P3 vw = rendermix::sub(w, v);
        bool all = true;
        for (const auto& q : cs) all = all && rendermix::dot3(rendermix::sub(q, v), vw) <= 0.0;
        if (all) return true;
    }
    return false;
}

// The rule for any convex polytope region (an image rectangle, a world-space box): c its centre, h
// its half diagonal, cs its corners, lower(e) = the exact min over the region of dist(·, e).
// halfWidths (a box's, or null): enables the second-order test below.
template <std::size_t N, class Lower>
std::vector<int> keptElementsIn(const std::vector<rendermix::Element>& els, const std::vector<int>& subset,
                                const rendermix::P3& c, double h, const std::array<rendermix::P3, N>& cs,
                                const Lower& lower, double cut, double slack,
                                const rendermix::P3* halfWidths = nullptr) {
    // Cheap bounds first, the exact ones only where they can decide: dist(·, e) over the region
    // lies within [dc − h, dc + h] (dc = dist(c, e); distance is 1-Lipschitz), and its maximum
    // over the region (at a corner, by convexity) is >= dc.
    std::vector<double> dc(subset.size());
    std::size_t best = 0;
    for (std::size_t k = 0; k < subset.size(); ++k) {
        dc[k] = rendermix::elementDistance(els[subset[k]], c);
        if (dc[k] < dc[best]) best = k;
    }
    auto farthest = [&](std::size_t k) {
        double far = 0.0;
        for (const auto& q : cs) far = std::max(far, rendermix::elementDistance(els[subset[k]], q));
        return far;
    };
    // U = min_e max_region dist(·, e); an element with dc >= U cannot lower it.
    double u = subset.empty() ? std::numeric_limits<double>::infinity() : farthest(best);
    for (std::size_t k = 0; k < subset.size(); ++k)
        if (k != best && dc[k] < u) u = std::min(u, farthest(k));
    // A little slack, so that fp32 rounding on the GPU cannot prefer a dropped element.
    const double keep = std::min(u, cut) * (1.0 + 1e-6) + slack;
    // A second, much sharper test away from the elements: e can be nearest somewhere in the region only if
    // g = dist(·, e) − dist(·, e*) (e* nearest at c) reaches 0 there. For a point q at distance
    // > 0 from element e with nearest point π(q), the gradient of dist(·, e) is the unit vector
    // n_e(q) = (q − π(q)) / |q − π(q)|; π is 1-Lipschitz and |x/|x| − y/|y|| <= 2|x − y| / |x|, so
    // |n_e(q) − n_e(c)| <= 4|q − c| / dc_e. Integrating along c → F (|F − c| <= h):
    //   g(F) >= g(c) − h·|n_e(c) − n_e*(c)| − 4h²·(1/dc_e + 1/dc_e*),
    // valid when dc_e, dc_e* > h. Far from the key geometry nearby elements point the same way,
    // so only those that really compete survive (the corner rule keeps a band ~2h wide).
    const rendermix::P3 nb = nearestDirection(els[subset[best]], c);
    // Chains of the shared-vertex rule (behindSharedEnd): segment e whose nearest point on the whole
    // region is its end V is dominated there by the neighbour o sharing V (dist(·, o) <= |· − V|);
    // o may in turn be dominated at its other end by its own neighbour, and so on along the path.
    // A chain that ends at an element not itself dropped by this rule (its nearest point on the
    // region is no single vertex, or no neighbour in the subset shares it) drops every element
    // before it: each is never nearer than that element, which the other tests keep unless it is
    // nearest nowhere or past the cut, and then so is each element it dominates. A chain that
    // meets an element whose nearest point is the very vertex it came through (a tie: both are
    // |· − V| everywhere) drops nothing. Far from a path cut into short segments this keeps only
    // the segments whose interior the region's nearest points can reach (the rule against the
    // nearest at the centre alone kept about 2x more). Neighbours are the index neighbours
    // (element i = P_i P_i+1, wrapping for a loop), when they share the vertex exactly.
    std::vector<unsigned char> behindEnds(subset.size(), 0);  // bit t: behind end t (0 = a, 1 = b)
    for (std::size_t k = 0; k < subset.size(); ++k) {
        const rendermix::Element& e = els[subset[k]];
        if (e.point) continue;
        for (int t = 0; t < 2; ++t) {
            const rendermix::P3& v = t == 0 ? e.a : e.b;
            const rendermix::P3 vw = rendermix::sub(t == 0 ? e.b : e.a, v);
            bool all = true;
            for (const auto& q : cs) all = all && rendermix::dot3(rendermix::sub(q, v), vw) <= 0.0;
            if (all) behindEnds[k] |= (unsigned char)(1 << t);
        }
    }
    auto position = [&](int element) -> std::ptrdiff_t {  // in the subset (sorted), or −1
        const auto it = std::lower_bound(subset.begin(), subset.end(), element);
        return it != subset.end() && *it == element ? it - subset.begin() : -1;
    };
    auto chainDominated = [&](std::size_t k) {
        const int n = int(els.size());
        std::size_t cur = k;
        rendermix::P3 arrival{};
        for (std::size_t step = 0; step <= subset.size(); ++step) {
            const rendermix::Element& e = els[subset[cur]];
            int end = -1;
            bool tie = false;
            for (int t = 0; t < 2; ++t) {
                if (!(behindEnds[cur] >> t & 1)) continue;
                const rendermix::P3& v = t == 0 ? e.a : e.b;
                if (step > 0 && v == arrival) tie = true;
                else if (end < 0) end = t;
            }
            if (end < 0) return step > 0 && !tie;
            const rendermix::P3 v = end == 0 ? e.a : e.b;
            std::ptrdiff_t next = -1;
            for (int o : {(subset[cur] + n - 1) % n, (subset[cur] + 1) % n}) {
                if (o == subset[cur] || els[o].point || (els[o].a != v && els[o].b != v)) continue;
                next = position(o);
                if (next >= 0) break;
            }
            if (next < 0) return step > 0;
            arrival = v;
            cur = std::size_t(next);
        }
        return false;
    };
    std::vector<int> kept;
    for (std::size_t k = 0; k < subset.size(); ++k) {
        if (dc[k] - h > keep) continue;
        if (k != best && behindSharedEnd(els[subset[k]], els[subset[best]], cs)) continue;
        if (k != best && behindEnds[k] && chainDominated(k)) continue;
        if (k != best && dc[best] > h && dc[k] > h) {
            const rendermix::P3 nk = nearestDirection(els[subset[k]], c);
            const double spread = rendermix::norm3(rendermix::sub(nk, nb));
            const double low = dc[k] - dc[best] - h * spread - 4.0 * h * h * (1.0 / dc[k] + 1.0 / dc[best]);
            if (low > slack + 1e-9 * dc[best]) continue;
            // Sharper, from the Hessian of a distance to a convex set (PSD, norm <= 1/dist): by
            // convexity dist(F, e) >= dc_e + n_e(c)·v (v = F − c), and by the curvature bound
            // dist(F, e*) <= dc_e* + n_e*(c)·v + |v|²/(2(dc_e* − h)) (valid while dc_e* > h). Over
            // the box, min (n_e − n_e*)·v = −Σ_k |n_e,k − n_e*,k|·halfWidth_k and |v| <= h.
            if (halfWidths) {
                double lin = 0.0;
                for (int q = 0; q < 3; ++q) lin += std::abs(nk[q] - nb[q]) * (*halfWidths)[q];
                const double low2 = dc[k] - dc[best] - lin - 0.5 * h * h / (dc[best] - h);
                if (low2 > slack + 1e-9 * dc[best]) continue;
            }
        }
        if (lower(els[subset[k]]) <= keep) kept.push_back(subset[k]);
    }
    return kept;
}

// The elements of `subset` that the rule keeps for rectangle r.
std::vector<int> keptElements(const std::vector<rendermix::Element>& els, const std::vector<int>& subset,
                              const rendermix::Rect& r, double cut, double slack) {
    const rendermix::P3 c{(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, 0.0};
    const double h = 0.5 * std::hypot(r.x1 - r.x0, r.y1 - r.y0);
    return keptElementsIn(
        els, subset, c, h, rendermix::corners(r),
        [&r](const rendermix::Element& e) { return rendermix::rectElementDistance(r, e); }, cut, slack);
}

// The same rule over a world-space box.
std::vector<int> keptElements(const std::vector<rendermix::Element>& els, const std::vector<int>& subset,
                              const rendermix::Box& b, double cut, double slack) {
    const rendermix::P3 c{(b.lo[0] + b.hi[0]) / 2, (b.lo[1] + b.hi[1]) / 2, (b.lo[2] + b.hi[2]) / 2};
    const double h = 0.5 * rendermix::norm3(rendermix::sub(b.hi, b.lo));
    const rendermix::P3 w{(b.hi[0] - b.lo[0]) / 2, (b.hi[1] - b.lo[1]) / 2, (b.hi[2] - b.lo[2]) / 2};
    return keptElementsIn(
        els, subset, c, h, rendermix::corners(b),
        [&b](const rendermix::Element& e) { return rendermix::boxElementDistance(b, e); }, cut, slack, &w);
}

// A quadtree over the tiles keeps the host work small: each quadrant tests only its parent's
// elements, and a quadrant that keeps none (everything beyond the cut) leaves its tiles empty at
// once. That is still exact: an element nearest somewhere in a tile is nearest there in every
// rectangle holding the tile too, so each ancestor keeps it (and U over an ancestor's elements
// can only be larger than over all elements, which keeps more, never fewer).
// Gives up (nothing: the pass loops over every element) when the tiles keep more than half the
// elements on average (e.g. many coincident points: the lists would only add work), or past
// kMaxListEntries (the indices are floats, exact below 2^24, and the list stays a modest upload).
constexpr std::size_t kMaxListEntries = std::size_t(1) << 22;

std::optional<Tiles> buildTilesUncached(const std::vector<rendermix::Element>& els, Size size, Space space, double cut);

// The lists depend only on (elements, size, space, cut).
std::optional<Tiles> buildTiles(NodeServices* services, const std::vector<rendermix::Element>& els, Size size,
                                Space space, double cut) {
    Hasher h;
    h.str("render_mix tiles").i64(size.width).i64(size.height).i64(int(space)).f64(cut);
    return recentlyBuilt<Tiles>(
        services, hashElements(h, els).digest(), [&] { return buildTilesUncached(els, size, space, cut); },
        [](Tiles& t, std::uint64_t key) {
            t.table.contentKey = lutKey(key, "table");
            t.list.contentKey = lutKey(key, "list");
        });
}

std::optional<Tiles> buildTilesUncached(const std::vector<rendermix::Element>& els, Size size, Space space,
                                        double cut) {
    Tiles t;
    t.tileSize = std::max(4, (std::max(size.width, size.height) + 255) / 256);  // at most 256 x 256 tiles
    const int T = t.tileSize;
    const int tx = (size.width + T - 1) / T, ty = (size.height + T - 1) / T;
    const double sx = space == Space::Normalized ? 1.0 / size.width : 1.0;
    const double sy = space == Space::Normalized ? 1.0 / size.height : 1.0;
    const double slack = 1e-6 * std::min(sx, sy);
    // The rectangle of the pixel centres in tiles [i0, i1) x [j0, j1).
    auto rect = [&](int i0, int j0, int i1, int j1) {
        return rendermix::Rect{(i0 * T + 0.5) * sx, (j0 * T + 0.5) * sy, (std::min(i1 * T, size.width) - 0.5) * sx,
                               (std::min(j1 * T, size.height) - 0.5) * sy};
    };
    std::vector<int> all(els.size());
    for (std::size_t e = 0; e < els.size(); ++e) all[e] = int(e);
    std::vector<float> table(std::size_t(tx) * ty * 4, 0.0f), list;
    std::size_t total = 0;  // list entries over all tiles, inline ones included
    bool overflow = false;
    std::function<void(const std::vector<int>&, int, int, int, int)> visit = [&](const std::vector<int>& parent, int i0,
                                                                                 int j0, int i1, int j1) {
        if (overflow) return;
        const auto kept = keptElements(els, parent, rect(i0, j0, i1, j1), cut, slack);
        if (kept.empty()) return;  // the table already says 0
        if (i1 - i0 > 1 || j1 - j0 > 1) {
            const int im = i1 - i0 > 1 ? (i0 + i1) / 2 : i1, jm = j1 - j0 > 1 ? (j0 + j1) / 2 : j1;
            visit(kept, i0, j0, im, jm);
            if (im < i1) visit(kept, im, j0, i1, jm);
            if (jm < j1) visit(kept, i0, jm, im, j1);
            if (im < i1 && jm < j1) visit(kept, im, jm, i1, j1);
            return;
        }
        total += kept.size();
        float* cell = &table[(std::size_t(j0) * tx + i0) * 4];
        cell[3] = float(kept.size());
        if (kept.size() <= 3) {
            for (std::size_t k = 0; k < kept.size(); ++k) cell[k] = float(kept[k]);
            return;
        }
        cell[0] = float(kept[0]);
        cell[1] = float(list.size());
        for (std::size_t k = 1; k < kept.size(); ++k) list.push_back(float(kept[k]));
        overflow = list.size() > kMaxListEntries;
    };
    visit(all, 0, 0, tx, ty);
    if (overflow) return std::nullopt;
    if (2 * total > std::size_t(tx) * ty * els.size()) return std::nullopt;
    t.table.samplerName = "u_tiles";
    t.table.dimensions = 2;
    t.table.width = tx;
    t.table.height = ty;
    t.table.channels = 4;
    t.table.data = std::move(table);
    t.table.filter = gpu::Filter::Nearest;
    const int width = int(std::clamp<std::size_t>(list.size(), 1, 4096));
    const int rows = int(std::max<std::size_t>(1, (list.size() + width - 1) / width));
    list.resize(std::size_t(width) * rows, 0.0f);
    t.list.samplerName = "u_list";
    t.list.dimensions = 2;
    t.list.width = width;
    t.list.height = rows;
    t.list.channels = 1;
    t.list.data = std::move(list);
    t.list.filter = gpu::Filter::Nearest;
    return t;
}

}  // namespace gouache::rendermix
