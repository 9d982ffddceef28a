// Distance to the key points of `render_mix` (Boyer & Sobczyk, section 2.1), in double precision,
// and bounds of that distance over an image rectangle (what NodeType::inputsNeeded uses to skip
// renderings whose weight is 0 on every pixel).
//
// Modes:
//   points    d = min_i |P_i F|
//   polyline  d = min over segments P_i P_i+1, i in [0, n − 2]
//   loop      the polyline plus the closing segment P_n−1 P_0
// Segment rule (Boyer & Sobczyk's): t = P_iP_i+1 · P_iF; t < 0 → |P_iF|; t > |P_iP_i+1|² → |P_i+1F|;
// else |P_iP_i+1 × P_iF| / |P_iP_i+1|. A zero-length segment (repeated point) is the point |P_iF|
// (Boyer & Sobczyk's rule would divide 0 by 0). With one key point every mode is the point itself.
// Image space uses the same 3-D formulas with z = 0, so the cross product's norm is |z component|.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

namespace gouache::rendermix {

using P3 = std::array<double, 3>;

enum class Mode { Points, Polyline, Loop };

inline P3 sub(const P3& a, const P3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline double dot3(const P3& a, const P3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline double norm3(const P3& a) { return std::sqrt(dot3(a, a)); }
inline P3 cross3(const P3& a, const P3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// Boyer & Sobczyk's segment distance, literally.
inline double segmentDistance(const P3& a, const P3& b, const P3& f) {
    const P3 ab = sub(b, a), af = sub(f, a);
    const double t = dot3(ab, af);
    const double l2 = dot3(ab, ab);
    if (t < 0.0 || l2 == 0.0) return norm3(af);
    if (t > l2) return norm3(sub(f, b));
    return norm3(cross3(ab, af)) / std::sqrt(l2);
}

// The key geometry as a list of elements: points (a == b) or segments a→b.
struct Element {
    P3 a, b;
    bool point;
};

inline std::vector<Element> elements(const std::vector<P3>& pts, Mode mode) {
    std::vector<Element> e;
    const std::size_t n = pts.size();
    if (mode == Mode::Points || n == 1) {
        for (const P3& p : pts) e.push_back({p, p, true});
        return e;
    }
    const std::size_t segs = mode == Mode::Loop ? n : n - 1;
    for (std::size_t i = 0; i < segs; ++i) e.push_back({pts[i], pts[(i + 1) % n], false});
    return e;
}

inline double elementDistance(const Element& e, const P3& f) {
    return e.point ? norm3(sub(f, e.a)) : segmentDistance(e.a, e.b, f);
}

// d(F): +infinity without key points (every weight is then 0).
inline double keyDistance(const std::vector<Element>& els, const P3& f) {
    double d = std::numeric_limits<double>::infinity();
    for (const Element& e : els) d = std::min(d, elementDistance(e, f));
    return d;
}

// ---------------------------------------------------------------------------------------------
// Bounds of d over an axis-aligned rectangle R = [x0, x1] × [y0, y1] (image space, z = 0).

struct Rect {
    double x0, y0, x1, y1;
};

inline double rectPointDistance(const Rect& r, const P3& q) {
    const double dx = std::max({r.x0 - q[0], 0.0, q[0] - r.x1});
    const double dy = std::max({r.y0 - q[1], 0.0, q[1] - r.y1});
    return std::hypot(dx, dy);
}

// Liang–Barsky: does the segment a→b meet the (closed) rectangle?
inline bool segmentMeetsRect(const Rect& r, const P3& a, const P3& b) {
    double t0 = 0.0, t1 = 1.0;
    const double d[2] = {b[0] - a[0], b[1] - a[1]};
    const double lo[2] = {r.x0, r.y0}, hi[2] = {r.x1, r.y1};
    for (int k = 0; k < 2; ++k) {
        if (d[k] == 0.0) {
            if (a[k] < lo[k] || a[k] > hi[k]) return false;
            continue;
        }
        double ta = (lo[k] - a[k]) / d[k], tb = (hi[k] - a[k]) / d[k];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
        if (t0 > t1) return false;
    }
    return true;
}

inline std::array<P3, 4> corners(const Rect& r) {
    return {P3{r.x0, r.y0, 0}, P3{r.x1, r.y0, 0}, P3{r.x0, r.y1, 0}, P3{r.x1, r.y1, 0}};
}

// min over R of the distance to one element. 0 when they meet; otherwise the closest pair of two
// disjoint convex polygons (a segment is a degenerate one) can be taken with one point a vertex
// of either polygon, so the minimum is over the segment's end points against R and R's corners
// against the segment.
inline double rectElementDistance(const Rect& r, const Element& e) {
    if (e.point) return rectPointDistance(r, e.a);
    if (segmentMeetsRect(r, e.a, e.b)) return 0.0;
    double m = std::min(rectPointDistance(r, e.a), rectPointDistance(r, e.b));
    for (const P3& c : corners(r)) m = std::min(m, segmentDistance(e.a, e.b, c));
    return m;
}

// ---------------------------------------------------------------------------------------------
// Distance from an axis-aligned box B = [lo, hi] (world space) to an element, exact: what the
// world-space grid of nodes/rendermix/RenderMix.cpp culls with.

struct Box {
    P3 lo, hi;
};

inline double boxPointDistance(const Box& b, const P3& q) {
    double s = 0.0;
    for (int k = 0; k < 3; ++k) {
        const double g = std::max({b.lo[k] - q[k], 0.0, q[k] - b.hi[k]});
        s += g * g;
    }
    return std::sqrt(s);
}

inline std::array<P3, 8> corners(const Box& b) {
    std::array<P3, 8> c;
    for (int i = 0; i < 8; ++i)
        c[i] = {(i & 1) ? b.hi[0] : b.lo[0], (i & 2) ? b.hi[1] : b.lo[1], (i & 4) ? b.hi[2] : b.lo[2]};
    return c;
}

// min over B of the distance to one element. Along the segment p(t) = a + t(b − a), t in [0, 1],
// the squared distance to B is a sum over the axes of 0 (inside the slab) or the squared gap to
// the slab's nearer face; which case holds changes only where p(t) crosses one of the six face
// planes. Between those (at most 6) parameters it is one quadratic in t, so the minimum is at a
// breakpoint or at a clamped vertex of one of these quadratics: no iteration, exact up to
// rounding (0 when the segment meets B).
inline double boxElementDistance(const Box& b, const Element& e) {
    if (e.point) return boxPointDistance(b, e.a);
    const P3 d = sub(e.b, e.a);
    double ts[8];
    int n = 0;
    ts[n++] = 0.0;
    ts[n++] = 1.0;
    for (int k = 0; k < 3; ++k) {
        if (d[k] == 0.0) continue;
        for (double plane : {b.lo[k], b.hi[k]}) {
            const double t = (plane - e.a[k]) / d[k];
            if (t > 0.0 && t < 1.0) ts[n++] = t;
        }
    }
    // (At most 8: an insertion sort; std::sort inlined here draws a false -Warray-bounds.)
    for (int i = 1; i < n; ++i)
        for (int j = i; j > 0 && ts[j - 1] > ts[j]; --j) std::swap(ts[j - 1], ts[j]);
    auto at = [&](double t) {
        return boxPointDistance(b, P3{e.a[0] + t * d[0], e.a[1] + t * d[1], e.a[2] + t * d[2]});
    };
    double m = at(0.0);
    for (int i = 0; i + 1 < n; ++i) {
        m = std::min(m, at(ts[i + 1]));
        const double t0 = ts[i], t1 = ts[i + 1], tm = 0.5 * (t0 + t1);
        // The quadratic A t² + B t + C of this interval: the axes outside their slab at tm.
        double qa = 0.0, qb = 0.0;
        for (int k = 0; k < 3; ++k) {
            const double x = e.a[k] + tm * d[k];
            const double face = x < b.lo[k] ? b.lo[k] : x > b.hi[k] ? b.hi[k] : x;
            if (face == x) continue;
            const double g = e.a[k] - face;
            qa += d[k] * d[k];
            qb += 2.0 * g * d[k];
        }
        if (qa > 0.0) m = std::min(m, at(std::clamp(-qb / (2.0 * qa), t0, t1)));
    }
    return m;
}

// The world-space candidate grid of render_mix (nodes/rendermix/RenderMix.cpp) for a pass whose largest
// dr3 is `cut`, as its shader sees it (for tests): cell index = floor((P − origin) · scale) per
// axis, `cells` per axis (a planar grid has scale 0 and 1 cell on its flat axis); listedCells
// cells list at least one element, entries elements in all. Empty when the pass falls back to
// the runs of 8. `els` in the GPU's order (points sorted, see MixParams::gpuPoints; the layout and the
// counts do not depend on it).
// Refinement: refinedCells cells are split into 2^lb_k sub-cells along axis k, lb chosen per cell
// (sub-cell index = floor(2^lb_k · (P − origin) · scale) − 2^lb_k · cell); `split` is the largest
// 2^lb_k of the grid (1: none refined, and each sub-cell face is at a multiple of 1/split of a
// cell, so tests can put P on them). The leaves are the unrefined listed cells
// and the non-empty sub-cells: leafCells of them, leafEntries elements in all, and
// leafVolumeMean the elements a P spread evenly over the leaves' volume (area, in a plane) sees.
struct WorldGridInfo {
    std::array<float, 3> origin, scale;
    std::array<int, 3> cells;
    std::size_t listedCells = 0, entries = 0;
    int split = 1;
    std::size_t refinedCells = 0, leafCells = 0, leafEntries = 0;
    double leafVolumeMean = 0.0;
};
std::optional<WorldGridInfo> worldGridInfo(const std::vector<Element>& els, double cut);

// The elements the shader of that grid loops over at each P of `ps` (the same fp32 cell and
// sub-cell index): empty where it returns "farther than the cut". Empty optional when there is
// no grid.
std::optional<std::vector<std::vector<int>>> worldGridCandidates(const std::vector<Element>& els, double cut,
                                                                 const std::vector<std::array<float, 3>>& ps);

struct DistanceBounds {
    double lower = 0;  // <= d(F) for every F in R
    double upper = 0;  // >= d(F) for every F in R
};

// Why `upper` is a true upper bound (d = min_e dist(·, e) is not convex, so its maximum over R
// need not be at a corner, and "max over corners of d" is NOT a bound: four key points on R's
// corners give 0 there and more at the centre). Two bounds, the smaller is kept:
//  (1) dist(·, e) to a convex set e (point or segment) is convex, and a convex function on the
//      polytope R peaks at a vertex: max_R dist(·, e) = max over corners. Since d <= dist(·, e)
//      for each e, max_R d <= min_e max_corners dist(c, e).
//  (2) d is 1-Lipschitz (a min of 1-Lipschitz functions). Cut R into G×G cells: every F lies in a
//      cell whose centre s has |F − s| <= h (the cells' half diagonal), so d(F) <= d(s) + h and
//      max_R d <= max_s d(s) + h.
// `lower` is exact: min_e min_R dist(·, e) (see rectElementDistance).
inline DistanceBounds distanceBounds(const std::vector<Element>& els, const Rect& r, int grid = 32) {
    DistanceBounds b;
    if (els.empty()) {
        b.lower = b.upper = std::numeric_limits<double>::infinity();
        return b;
    }
    b.lower = std::numeric_limits<double>::infinity();
    double ub1 = std::numeric_limits<double>::infinity();
    const auto cs = corners(r);
    for (const Element& e : els) {
        b.lower = std::min(b.lower, rectElementDistance(r, e));
        double far = 0.0;
        for (const P3& c : cs) far = std::max(far, elementDistance(e, c));
        ub1 = std::min(ub1, far);
    }
    const double cw = (r.x1 - r.x0) / grid, ch = (r.y1 - r.y0) / grid;
    const double h = 0.5 * std::hypot(cw, ch);
    double ub2 = 0.0;
    for (int j = 0; j < grid; ++j)
        for (int i = 0; i < grid; ++i)
            ub2 = std::max(ub2, keyDistance(els, P3{r.x0 + (i + 0.5) * cw, r.y0 + (j + 0.5) * ch, 0.0}));
    b.upper = std::min(ub1, ub2 + h);
    // Widen by a few ulps so rounding in this arithmetic cannot turn a bound into a near miss.
    b.lower = std::max(0.0, b.lower * (1.0 - 1e-12) - 1e-12);
    b.upper = b.upper * (1.0 + 1e-12) + 1e-12;
    return b;
}

}  // namespace gouache::rendermix
