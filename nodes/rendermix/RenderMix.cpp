// The render_mix family: `render_mix`, mixing renderings by distance to key points (Boyer &
// Sobczyk, "Enhancing Information on Large Scenes by Mixing Renderings": its formulas are the spec).
//
// For every pixel F:
//   1. d = the distance from F to the key points (nodes/rendermix/Distance.h: modes points,
//      polyline, loop; Boyer & Sobczyk's segment rule). Computed once per pixel, shared by all inputs.
//   2. for each connected rendering k (ports in0..in7), v_k = weight(d, dist_k), Boyer & Sobczyk's
//      trapezoid on dist_k = [dr0, dr1, dr2, dr3] (nodes/rendermix/Weight.h).
//   3. out = Σ v_k · in_k (premultiplied RGBA, every component), clamped to [0, 1] per component
//      (Boyer & Sobczyk's rule; `clamp: false` keeps HDR sums).
//   4. blending with the background (when the `background` input is connected):
//        out = out + background · (1 − clamp(Σ v_k, 0, 1))
//      i.e. the mixed renderings act as a layer whose coverage is the summed weight: where no
//      rendering weighs anything the background shows unchanged, where the weights sum to 1 or
//      more it is hidden. The background is not clamped.
//
// Spaces (param `space`): F and the key points are
//   pixels      pixel centres (x + 0.5, y + 0.5), x right, y down from the top-left corner;
//               distances in pixels
//   normalized  ((x + 0.5)/W, (y + 0.5)/H): (0,0) top-left corner, (1,1) bottom-right;
//               distances in those units (so circles are ellipses on non-square images)
//   world       the xyz (RGB) of the `position` input at the pixel (a P AOV); distances in its
//               units. Its alpha is ignored.
// Key points: `points`, 3 numbers (x, y, z) per point, 1 to 256 points; z is ignored (taken as 0)
// in the image spaces.
//
// Cost. The points are a uniform vec4 array looped over per pixel (Boyer & Sobczyk's loop), never a pass
// per point; two passes in all (out, wb_dist). On llvmpipe the loop is what a pass costs, so it
// is pruned without changing any weight:
//  * image spaces: per tile (4×4 pixels up to 1024², 8×8 at 2048²), the host keeps only the
//    elements that can be nearest somewhere in the tile (see keptElements: a corner bound, a
//    gradient-spread bound that is sharp far from the geometry, and a shared-vertex rule for
//    polylines) or that matter at all (within the largest dr3 in use). Up to 3 indices sit in the
//    tile's own texel and the elements are a uniform array, so the common pixel does one fetch
//    beyond its renderings. Boyer & Sobczyk report that the key-point count does not change the frame
//    rate; with this culling a pixel visits ~1 element whatever the count: on the bench's sine
//    polyline (1024², normalized, max dr3 0.5) 1.00 / 1.01 / 1.10 elements per tile on average
//    for 1 / 4 / 64 key points (it was 1.2 / 2.9 with the corner bound alone).
//  * world space: P is only known on the GPU, so the host tiles space instead of the screen (see
//    buildGrid): a uniform grid over the elements' box widened past the pass's largest dr3, each
//    cell listing the elements the same rule keeps for the cell's box (8 corners, the exact
//    box distance, and a second-order test from the curvature bound of a distance). A P outside
//    the grid or in an empty cell is past every dr3 and loops over nothing. Key geometry in a
//    plane normal to an axis (a path on the ground) gets a 2-D grid in that plane, exact since
//    the nearest element of F is that of F's projection. On the example scene (the path on
//    y = 0) the 7 points and the same path cut into 64 cost the same GPU time (see
//    bench/results/render-mix-keypoints.md); the runs of 8 below cost about 2x for 64, and
//    the grid's cell fetch costs 12-27% more than them on a few points. Not in a plane, the
//    3-D cells (64k in all) can be larger than short segments: a cell that would list more
//    than 2 is refined into a block of sub-cells (a second texture, one more fetch for the
//    pixels in it), split along each axis by how fast the nearest point moves along its
//    elements there; 64 points then cost 1.00-1.17x 4 on the bench's 3-D path (1.7x with the
//    coarse cells alone).
//  * otherwise (image space when tiles would not help, world space when the grid would not):
//    the elements in runs of 8, each with a bounding sphere, skipped when no nearer than the
//    best so far; the search starts just past the largest dr3 of the pass, beyond which every
//    weight is 0.
// Not measured on a GPU (no device here); bench/results/nodes.md has the llvmpipe times.

// Second output `wb_dist` (Boyer & Sobczyk's "wb dist", white-to-black distance): v = weight(d,
// wb_distances); the straight colour is the grey v with alpha v, so it is opaque white inside
// [dr1, dr2] and a darker, more transparent grey towards dr0 and dr3 (alpha in [0, 1) there) and
// transparent black outside [dr0, dr3]. Premultiplied: (v², v², v², v). Over a rendering it makes
// a halo along the key geometry when dr1 is close to dr2.
//
// Size rule: both outputs have the size of the first connected input in port order (in0..in7,
// background, position); every connected input must have that size (an InvalidGraph error from
// the size rule names the ports). With nothing connected: the graph size.
//
// Skipping renderings (NodeType::inputsNeeded): in the image spaces the host bounds d over the
// rectangle of pixel centres (of the requested region, when the plan asks about one) (nodes/rendermix/Distance.h: exact lower bound, proven upper bound);
// a rendering with dr3 below the lower bound or dr0 above the upper bound weighs 0 on every pixel
// and is never evaluated. The position input is not needed in the image spaces. In world space
// the distance depends on the pixels of `position`, so every connected input is needed.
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
#include "nodes/rendermix/Distance.h"
#include "nodes/rendermix/Weight.h"

namespace gouache {

namespace {

constexpr int kMaxInputs = 8;
constexpr int kBackgroundPort = kMaxInputs;
constexpr int kPositionPort = kMaxInputs + 1;
constexpr std::size_t kMaxPoints = 256;

// The key points are a uniform array (Boyer & Sobczyk's loop over key points, one per pixel, never a
// pass per point): 256 vec4 = 1024 components, plus 8 vec4 of distances. That is above the GL
// minimum (1024) but within what desktop implementations give a fragment shader (llvmpipe
// 16384, NVIDIA 4096).
const char* kCommon = R"(
uniform vec4 u_points[256];
uniform int u_count;
uniform int u_mode;   // 0 points, 1 polyline, 2 loop
#ifdef WORLD
uniform sampler2D u_position;
#endif

// Boyer & Sobczyk's segment rule; a zero-length segment is its point.
float segmentDistance(vec3 a, vec3 b, vec3 f) {
    vec3 ab = b - a, af = f - a;
    float t = dot(ab, af);
    float l2 = dot(ab, ab);
    if (t < 0.0 || l2 == 0.0) return length(af);
    if (t > l2) return length(f - b);
    return length(cross(ab, af)) / sqrt(l2);
}

float elementDistance(int i, vec3 f) {
    if (u_mode == 0 || u_count == 1) return length(f - u_points[i].xyz);
    int j = i + 1 == u_count ? 0 : i + 1;
    return segmentDistance(u_points[i].xyz, u_points[j].xyz, f);
}

#ifdef TILED
// Image space: the elements that can matter in this pixel's tile (see buildTiles); none means
// every element is farther than every dr3, and the far value gives weight 0 everywhere.
uniform sampler2D u_tiles;  // per tile: (e0, e1, e2, count) for up to 3 elements, else (e0, offset, -, count)
uniform sampler2D u_list;   // elements 1 .. count − 1 of the tiles with more than 3, u_listWidth per row
uniform int u_listWidth;
uniform int u_tileSize;
uniform vec4 u_segs[256];   // element i as (a.xy, b − a); a point has b − a = 0
// Boyer & Sobczyk's three cases folded into one clamp of the projection (the same distance; for a point
// t = 0 and it is |af|), squared: the loop takes one square root in all.
float recordDistance2(vec4 e, vec2 f) {
    vec2 af = f - e.xy;
    float l2 = dot(e.zw, e.zw);
    float t = l2 > 0.0 ? clamp(dot(e.zw, af) / l2, 0.0, 1.0) : 0.0;
    vec2 v = af - t * e.zw;
    return dot(v, v);
}
float keyDistance(vec3 f) {
    vec4 t = texelFetch(u_tiles, ivec2(gl_FragCoord.xy) / u_tileSize, 0);
    int cnt = int(t.w);
    if (cnt == 0) return 3.402823466e38;
    float d2 = recordDistance2(u_segs[int(t.x)], f.xy);
    if (cnt <= 3) {  // the common case: the indices are in the tile's texel, no list fetch
        if (cnt > 1) d2 = min(d2, recordDistance2(u_segs[int(t.y)], f.xy));
        if (cnt > 2) d2 = min(d2, recordDistance2(u_segs[int(t.z)], f.xy));
        return sqrt(d2);
    }
    int off = int(t.y);  // elements 1 .. cnt − 1 are in the list
    for (int k = off; k < off + cnt - 1; ++k)
        d2 = min(d2, recordDistance2(u_segs[int(texelFetch(u_list, ivec2(k % u_listWidth, k / u_listWidth), 0).r)], f.xy));
    return sqrt(d2);
}
#elif defined(GRID)
// World space: the elements that can matter in P's grid cell (see buildGrid); outside the grid,
// or in a cell that lists none, every element is farther than every dr3 (weight 0 everywhere).
uniform sampler2D u_grid;   // cell c at texel (c·u_gridTexelX, c·u_gridTexelY): one integer, see buildGrid
uniform sampler2D u_list;   // the elements of the cells with more than 2, each list ended by −1, u_listWidth per row
uniform int u_listWidth;
uniform vec3 u_gridOrigin, u_gridScale, u_gridCells, u_gridTexelX, u_gridTexelY;
#ifdef FINE
uniform sampler2D u_fine;   // the blocks of the refined cells, texel i at (i & u_fineMask, i >> u_fineShift)
uniform int u_fineMask, u_fineShift;
#endif
#ifdef SEGMENTS
uniform vec4 u_segD[256];   // segment i is u_points[i] → u_points[i] + u_segD[i]
#endif
// Squared, one square root in all; Boyer & Sobczyk's three cases are one clamp of the projection.
// Points and segments are #defines rather than a branch on u_mode: llvmpipe would run both.
float worldDistance2(int i, vec3 f) {
    vec3 af = f - u_points[i].xyz;
#ifdef SEGMENTS
    vec3 d = u_segD[i].xyz;
    float l2 = dot(d, d);
    af -= (l2 > 0.0 ? clamp(dot(d, af) / l2, 0.0, 1.0) : 0.0) * d;
#endif
    return dot(af, af);
}
float keyDistance(vec3 f) {
    vec3 q = (f - u_gridOrigin) * u_gridScale;
    // NaN fails both tests and is far too (the reference: no element is nearer than +inf).
    if (!(all(greaterThanEqual(q, vec3(0.0))) && all(lessThan(q, u_gridCells)))) return 3.402823466e38;
    vec3 c = floor(q);
    // One R32F texel per cell (a quarter of the bytes of an RGBA table to hash and upload):
    // kind + 4·payload; kind 0 empty, 1 and 2 that many elements inline (8 bits each), 3 a list
    // at offset payload.
    int v = int(texelFetch(u_grid, ivec2(dot(c, u_gridTexelX), dot(c, u_gridTexelY)), 0).r);
#ifdef FINE
    // A refined cell (v = −1 − (offset·64 + lb.x + 4·lb.y + 16·lb.z)): its block of 2^lb sub-cells
    // per axis at texel `offset` of u_fine holds texels of the same encoding. (q − c)·2^lb is
    // exact in fp32 (Sterbenz, a power of 2), so the sub-cell is floor(2^lb·q) − 2^lb·c of the
    // fp32 q, as the host assumes. A loop, not an if (see below): only groups with a refined cell
    // pay the second fetch.
    for (int r = -1 - v; r >= 0; r = -1) {
        ivec3 lb = ivec3(r, r >> 2, r >> 4) & 3;  // log2 of the split per axis
        ivec3 s = ivec3(floor((q - c) * vec3(ivec3(1) << lb)));
        int i = (r >> 6) + s.x + (s.y << lb.x) + (s.z << (lb.x + lb.y));
        v = int(texelFetch(u_fine, ivec2(i & u_fineMask, i >> u_fineShift), 0).r);
    }
#endif
    if (v == 0) return 3.402823466e38;
    int kind = v & 3, pay = v >> 2;
    // Loops, not ifs: llvmpipe runs both sides of an if under a mask, but leaves a loop once no
    // pixel of the group needs another turn (most cells list one element, and neighbours share).
    float d2 = 3.402823466e38;
    for (int k = 0; k < (kind == 3 ? 0 : kind); ++k) d2 = min(d2, worldDistance2((pay >> (8 * k)) & 255, f));
    // (Ended by −1 rather than led by a count: a count would be one more fetch for every pixel.)
    for (int k = kind == 3 ? pay : -1; k >= 0; ++k) {
        int e = int(texelFetch(u_list, ivec2(k % u_listWidth, k / u_listWidth), 0).r);
        if (e < 0) break;
        d2 = min(d2, worldDistance2(e, f));
    }
    return sqrt(d2);
}
#else
// Every element, in runs of 8 with a bounding sphere each (groupUniform): a run whose sphere is
// no nearer than the best distance so far cannot improve it and is skipped. The search starts at
// u_cut, just above every dr3 in use: past it every weight is 0 whatever the exact distance.
uniform vec4 u_groups[32];
uniform float u_cut;
float keyDistance(vec3 f) {
    int n = (u_mode == 0 || u_count == 1) ? u_count : (u_mode == 2 ? u_count : u_count - 1);
    float d = u_cut;
    for (int g = 0; g * 8 < n; ++g) {
        vec4 s = u_groups[g];
        if (length(f - s.xyz) - s.w >= d) continue;
        int end = min(n, g * 8 + 8);
        for (int i = g * 8; i < end; ++i) d = min(d, elementDistance(i, f));
    }
    return d;
}
#endif

// Boyer & Sobczyk's trapezoid weight; r = (dr0, dr1, dr2, dr3).
float mixWeight(float d, vec4 r) {
    if (!(d >= r.x && d <= r.w)) return 0.0;
    if (d < r.y) return r.y > r.x ? (d - r.x) / (r.y - r.x) : 1.0;
    if (d <= r.z) return 1.0;
    return r.w > r.z ? (r.w - d) / (r.w - r.z) : 1.0;
}

float pixelDistance() {
#ifdef WORLD
    vec3 f = texelFetch(u_position, ivec2(gl_FragCoord.xy), 0).xyz;
#elif defined(NORMALIZED)
    vec3 f = vec3(gl_FragCoord.xy / u_outSize, 0.0);
#else
    vec3 f = vec3(gl_FragCoord.xy, 0.0);
#endif
    return keyDistance(f);
}
)";

const char* kWbMain = R"(
uniform vec4 u_wb;
void main() {
    float v = mixWeight(pixelDistance(), u_wb);
    o_color = vec4(vec3(v * v), v);
}
)";

enum class Space { Pixels, Normalized, World };

Space spaceOf(const ParamSet& p) {
    const std::string& s = p.getString("space");
    return s == "world" ? Space::World : s == "normalized" ? Space::Normalized : Space::Pixels;
}

rendermix::Mode modeOf(const ParamSet& p) {
    const std::string& m = p.getString("mode");
    return m == "loop" ? rendermix::Mode::Loop : m == "polyline" ? rendermix::Mode::Polyline : rendermix::Mode::Points;
}

std::string distName(int k) { return "dist" + std::to_string(k); }
std::string inName(int k) { return "in" + std::to_string(k); }

std::array<double, 4> distancesOf(const ParamSet& p, const std::string& name) {
    const auto& v = p.getVector(name);
    return {v[0], v[1], v[2], v[3]};
}

// Key points as the distance code sees them: z = 0 in the image spaces.
std::vector<rendermix::P3> keyPoints(const ParamSet& p) {
    const auto& v = p.getVector("points");
    const bool world = spaceOf(p) == Space::World;
    std::vector<rendermix::P3> pts;
    for (std::size_t i = 0; i + 2 < v.size(); i += 3) pts.push_back({v[i], v[i + 1], world ? v[i + 2] : 0.0});
    return pts;
}

// The GPU's copy: single points are sorted along their longest extent so that runs of 8 are
// compact (the minimum does not depend on the order); polylines keep theirs.
std::vector<rendermix::P3> gpuKeyPoints(const ParamSet& p) {
    auto pts = keyPoints(p);
    if (modeOf(p) != rendermix::Mode::Points || pts.size() < 2) return pts;
    rendermix::P3 lo = pts[0], hi = pts[0];
    for (const auto& q : pts)
        for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
    int axis = 0;
    for (int k = 1; k < 3; ++k)
        if (hi[k] - lo[k] > hi[axis] - lo[axis]) axis = k;
    std::stable_sort(pts.begin(), pts.end(), [axis](const rendermix::P3& a, const rendermix::P3& b) { return a[axis] < b[axis]; });
    return pts;
}

std::optional<std::string> checkDistances(const ParamValue& value) {
    const auto& v = std::get<std::vector<double>>(value);
    if (v.size() != 4)
        return "expected 4 distances [dr0, dr1, dr2, dr3], found " + std::to_string(v.size()) + " numbers";
    if (!(v[0] <= v[1] && v[1] <= v[2] && v[2] <= v[3]))
        return "expected dr0 <= dr1 <= dr2 <= dr3, found " + paramValueToString(value);
    return std::nullopt;
}

std::optional<std::string> checkPoints(const ParamValue& value) {
    const std::size_t n = std::get<std::vector<double>>(value).size() / 3;
    if (n < 1) return std::string("expected at least one key point (x, y, z), found none");
    if (n > kMaxPoints)
        return "expected at most " + std::to_string(kMaxPoints) + " key points, found " + std::to_string(n);
    return std::nullopt;
}

std::string portName(std::size_t port) {
    if (port < std::size_t(kMaxInputs)) return inName(int(port));
    return port == std::size_t(kBackgroundPort) ? "background" : "position";
}

std::string sizeText(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

// The output size: the first connected input's; every connected input must match it.
Result<Size> mixSize(const SizeContext& c) {
    std::optional<Size> size;
    std::string first;
    for (std::size_t p = 0; p < c.inputs.size(); ++p) {
        if (!c.inputs[p]) continue;
        if (!size) {
            size = *c.inputs[p];
            first = portName(p);
        } else if (!(*c.inputs[p] == *size)) {
            return Error(ErrorKind::InvalidGraph, "render_mix: input '" + portName(p) + "' is " +
                                                      sizeText(*c.inputs[p]) + " but '" + first + "' is " +
                                                      sizeText(*size) + " (all connected inputs must have one size)");
        }
    }
    return size ? *size : c.settings.size;
}

// The rectangle spanned by the pixel centres of `part` (default: the whole image), in the key
// points' units.
rendermix::Rect centreRect(Size s, Space space, std::optional<Rect> part = std::nullopt) {
    const Rect p = part ? *part : Rect{0, 0, s.width, s.height};
    rendermix::Rect r{p.x + 0.5, p.y + 0.5, p.x1() - 0.5, p.y1() - 0.5};
    if (space == Space::Normalized) {
        r.x0 /= s.width;
        r.x1 /= s.width;
        r.y0 /= s.height;
        r.y1 /= s.height;
    }
    return r;
}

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

// The elements of `subset` that the rule keeps for rectangle r.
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
                                const Lower& lower, double cut, double slack, const rendermix::P3* halfWidths = nullptr) {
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

std::vector<int> keptElements(const std::vector<rendermix::Element>& els, const std::vector<int>& subset,
                              const rendermix::Rect& r, double cut, double slack) {
    const rendermix::P3 c{(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, 0.0};
    const double h = 0.5 * std::hypot(r.x1 - r.x0, r.y1 - r.y0);
    return keptElementsIn(els, subset, c, h, rendermix::corners(r),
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

// Adds the elements to `h` (what the tiles and the grid are built from, with their own params).
Hasher& hashElements(Hasher& h, const std::vector<rendermix::Element>& els) {
    for (const auto& e : els) {
        for (double v : e.a) h.f64(v);
        for (double v : e.b) h.f64(v);
        h.i64(e.point ? 1 : 0);
    }
    return h;
}

// The last 4 results of a build by key, one list per T in the evaluator's services (shared by its
// render_mix nodes, graph/NodeServices.h): the tiles and the grid cost ms of host work and depend
// only on what their key hashes, so re-evaluating with the same key points (other params changed,
// a frame sequence, interactive edits of the renderings) reuses them.
template <class T>
struct RecentlyBuilt {
    std::mutex mutex;
    std::list<std::pair<std::uint64_t, std::optional<T>>> recent;  // front = newest
};

// `keyTextures(T&, key)` stamps the LUTs with content keys derived from the key, so the backend
// need not hash their data every pass. Without services (the host-side inspection helpers) it
// builds every time.
template <class T, class Build, class KeyTextures>
std::optional<T> recentlyBuilt(NodeServices* services, std::uint64_t key, const Build& build,
                               const KeyTextures& keyTextures) {
    RecentlyBuilt<T>* memo = services ? &services->cache<RecentlyBuilt<T>>() : nullptr;
    if (memo) {
        std::lock_guard<std::mutex> lock(memo->mutex);
        for (auto it = memo->recent.begin(); it != memo->recent.end(); ++it)
            if (it->first == key) {
                memo->recent.splice(memo->recent.begin(), memo->recent, it);
                return memo->recent.front().second;
            }
    }
    std::optional<T> built = build();
    if (built) keyTextures(*built, key);
    if (!memo) return built;
    std::lock_guard<std::mutex> lock(memo->mutex);
    memo->recent.emplace_front(key, built);
    if (memo->recent.size() > 4) memo->recent.pop_back();
    return built;
}

std::uint64_t lutKey(std::uint64_t key, const char* which) { return Hasher().u64(key).str(which).digest(); }

// The lists depend only on (elements, size, space, cut).
std::optional<Tiles> buildTiles(NodeServices* services, const std::vector<rendermix::Element>& els, Size size, Space space,
                                double cut) {
    Hasher h;
    h.str("render_mix tiles").i64(size.width).i64(size.height).i64(int(space)).f64(cut);
    return recentlyBuilt<Tiles>(
        services, hashElements(h, els).digest(), [&] { return buildTilesUncached(els, size, space, cut); },
        [](Tiles& t, std::uint64_t key) {
            t.table.contentKey = lutKey(key, "table");
            t.list.contentKey = lutKey(key, "list");
        });
}

std::optional<Tiles> buildTilesUncached(const std::vector<rendermix::Element>& els, Size size, Space space, double cut) {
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
    std::array<float, 3> texelX{}, texelY{};  // cell c is texel (c·texelX, c·texelY) of the table
    std::size_t listedCells = 0, entries = 0;  // coarse cells
    // Refined cells (see buildGridUncached): `split` the finest split of a block along an axis
    // (1: none), `fineShift` = log2 of fine's width.
    int split = 1, fineShift = 0;
    std::size_t refinedCells = 0, leafCells = 0, leafEntries = 0;
    double leafVolumeMean = 0.0;
    gpu::LutTexture table, list, fine;
};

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

// Above every dr3 in `dr3s` (and finite distances): where no element is nearer, every weight is 0.
double searchCut(double maxDr3) { return maxDr3 * (1.0 + 1e-5) + 1e-20; }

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
    side = std::max(side, flat >= 0 ? std::sqrt(volume / double(kGridMaxCells)) : std::cbrt(volume / double(kGridMaxCells)));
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
        [&](const std::vector<int>& parent, const Res& lb, std::size_t base, int i0, int j0, int k0, int i1, int j1, int k1) {
            const Res res{1 << lb[0], 1 << lb[1], 1 << lb[2]};
            const rendermix::Box b = box(res, i0, j0, k0, i1, j1, k1);
            const auto kept = keptElements(els, parent, b, cut, slack);
            if (kept.empty()) return;
            auto texel = [&](int i, int j, int k) {
                return base + std::size_t(i % res[0]) + (std::size_t(j % res[1]) << lb[0]) + (std::size_t(k % res[2]) << (lb[0] + lb[1]));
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
                leafCells = leavesBefore, leafEntries = entriesBefore, leafVolume = volumeBefore, leafWeighted = weightedBefore;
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
    auto dot = [](const std::array<float, 3>& a, const std::array<float, 3>& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
    int v = int(g.table.data[std::size_t(dot(c, g.texelY)) * std::size_t(g.table.width) + std::size_t(dot(c, g.texelX))]);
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

// Bounding spheres of the runs of 8 consecutive elements the untiled shader walks: centre = the
// middle of the run's bounding box, radius = the farthest end point (a segment lies in any ball
// holding its ends), widened so that fp32 rounding cannot skip a run that holds the nearest one.
std::vector<float> groupUniform(const std::vector<rendermix::Element>& els) {
    std::vector<float> f;
    for (std::size_t g = 0; g < els.size(); g += 8) {
        rendermix::P3 lo = els[g].a, hi = els[g].a;
        const std::size_t end = std::min(els.size(), g + 8);
        for (std::size_t i = g; i < end; ++i)
            for (const auto& q : {els[i].a, els[i].b})
                for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
        const rendermix::P3 c{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
        double r = 0.0;
        for (std::size_t i = g; i < end; ++i)
            r = std::max({r, rendermix::norm3(rendermix::sub(els[i].a, c)), rendermix::norm3(rendermix::sub(els[i].b, c))});
        r = r * (1.0 + 1e-5) + 1e-5 * rendermix::norm3(c) + 1e-30;
        f.insert(f.end(), {float(c[0]), float(c[1]), float(c[2]), float(r)});
    }
    return f;
}

std::vector<float> pointUniform(const std::vector<rendermix::P3>& pts) {
    std::vector<float> f;
    for (const auto& p : pts) f.insert(f.end(), {float(p[0]), float(p[1]), float(p[2]), 0.0f});
    return f;
}

enum class Lists { None, Tiles, Grid };

std::string defines(Space space, Lists lists, bool segments, bool fine) {
    std::string d = space == Space::World ? "#define WORLD 1\n" : space == Space::Normalized ? "#define NORMALIZED 1\n" : "";
    if (lists == Lists::Tiles) d += "#define TILED 1\n";
    if (lists == Lists::Grid) d += segments ? "#define GRID 1\n#define SEGMENTS 1\n" : "#define GRID 1\n";
    if (lists == Lists::Grid && fine) d += "#define FINE 1\n";
    return d;
}

NodeType makeRenderMixType() {
    NodeType t;
    t.name = "render_mix";
    t.family = "render_mix";
    t.description =
        "Mixes up to 8 renderings by distance to key points (points, polyline or loop; in pixels, normalized "
        "image coordinates or world space through a P input), with Boyer & Sobczyk's trapezoid weights; second output "
        "wb_dist (white-to-black distance halo). Output size: the first connected input's.";
    t.version = 1;
    for (int k = 0; k < kMaxInputs; ++k)
        t.inputs.push_back({inName(k), true,
                            "rendering " + std::to_string(k) + " (premultiplied RGBA), weighted by " + distName(k)});
    t.inputs.push_back({"background", true,
                        "shown where the renderings' summed weight is below 1: out += background * (1 - clamp(sum v, 0, 1))"});
    t.inputs.push_back({"position", true,
                        "world-space position per pixel in RGB (a P AOV); needed for space 'world', unused otherwise"});
    t.outputs = {"out", "wb_dist"};
    t.optionalOutputs = true;  // each output is its own pass: one nobody reads is not drawn

    t.params = {
        enumParam("space", "normalized", {"pixels", "normalized", "world"},
                  "where key points and distances live: pixels (pixel centres, y down), normalized ([0,1]^2, (0,0) "
                  "top-left), world (the position input's xyz)"),
        enumParam("mode", "points", {"points", "polyline", "loop"},
                  "d = distance to the nearest point, to the polyline through the points, or to the closed loop"),
        floatListParam("points", {0.5, 0.5, 0.0}, 3, std::nullopt, std::nullopt,
                       "key points, (x, y, z) each, 1 to 256 points; z is ignored in the image spaces"),
    };
    t.params.back().check = checkPoints;
    for (int k = 0; k < kMaxInputs; ++k) {
        t.params.push_back(floatListParam(distName(k), {0.0, 0.0, 0.25, 0.5}, 4, 0.0, std::nullopt,
                                          "[dr0, dr1, dr2, dr3] of " + inName(k) +
                                              ": weight 0 outside [dr0, dr3], ramps up on [dr0, dr1), 1 on "
                                              "[dr1, dr2], ramps down on (dr2, dr3]"));
        t.params.back().check = checkDistances;
    }
    t.params.push_back(floatListParam("wb_distances", {0.0, 0.0, 0.1, 0.2}, 4, 0.0, std::nullopt,
                                      "[dr0, dr1, dr2, dr3] of the wb_dist output: premultiplied (v^2, v^2, v^2, v)"));
    t.params.back().check = checkDistances;
    t.params.push_back(boolParam("clamp", true,
                                 "clamp the weighted sum to [0, 1] per component (Boyer & Sobczyk's rule) before the "
                                 "background is added"));

    // Distance and weights are fp32 in both working formats; a distance error δ moves a weight by
    // δ / (ramp width), so the bound holds for ramps (dr1 − dr0, dr3 − dr2) wider than ~1% of the
    // distance (the tests' are; a ramp of 0.3% measured 2e-5). Measured (tests/RenderMixTest.cpp,
    // every space and mode, out and wb_dist, random geometry included): fp32 max rel 2.4e-6,
    // fp16 max rel 1.2e-3 clamped, 1.6e-3 with clamp off (sums above 1: the rounding of the
    // inputs and of the result add up).
    t.toleranceFloat = 5e-6;
    t.toleranceHalf = 2e-3;
    // In world space the position input is itself an image, and in half it is rounded to half
    // when it is not half-exact (a P AOV read from a float file, a generated one): each coordinate
    // moves by up to 2^-11·|p|, the distance by √3 times that, and a weight by that over the ramp's
    // width. Stated for positions up to 32 units from the origin (in proportion beyond): the bench's
    // generated P on a 512² frame measures 9.1e-3 with ramps of 0.4.
    t.toleranceFor = [](const ParamSet& ps) {
        NodeType::Tolerance tol{5e-6, 2e-3};
        if (ps.getString("space") != "world") return tol;
        double ramp = 1e300;
        auto narrowest = [&](const std::vector<double>& d) {
            if (d.size() != 4) return;
            if (d[1] > d[0]) ramp = std::min(ramp, d[1] - d[0]);
            if (d[3] > d[2]) ramp = std::min(ramp, d[3] - d[2]);
        };
        for (int k = 0; k < kMaxInputs; ++k) narrowest(ps.getVector(distName(k)));
        narrowest(ps.getVector("wb_distances"));
        if (ramp < 1e300) tol.fp16 += std::ldexp(1.0, -11) * std::sqrt(3.0) * 32.0 / ramp;
        return tol;
    };
    t.toleranceNote = "half, world space: plus 2^-11·√3·32 / (the narrowest ramp of the distances), for positions up to "
                      "32 units from the origin (the position input is rounded to half)";

    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto s = mixSize(c);
        if (!s.ok()) return s.error();
        if (spaceOf(c.params) == Space::World &&
            (c.inputs.size() <= std::size_t(kPositionPort) || !c.inputs[kPositionPort]))
            return Error(ErrorKind::InvalidGraph, "render_mix: space 'world' needs the 'position' input (a P AOV)");
        return std::vector<Size>{*s, *s};
    };

    t.inputsNeeded = [](const SizeContext& c) {
        std::vector<bool> needed(kMaxInputs + 2, true);
        const Space space = spaceOf(c.params);
        if (space == Space::World) return needed;
        needed[kPositionPort] = false;
        auto size = mixSize(c);
        if (!size.ok()) return needed;  // the size rule reports it
        const auto els = rendermix::elements(keyPoints(c.params), modeOf(c.params));
        // Over the region the plan asks about (a region of interest), else the whole image.
        if (c.region && c.region->empty()) return needed;
        const auto b = rendermix::distanceBounds(els, centreRect(*size, space, c.region));
        for (int k = 0; k < kMaxInputs; ++k) {
            const auto dr = distancesOf(c.params, distName(k));
            if (dr[3] < b.lower || dr[0] > b.upper) needed[k] = false;
        }
        return needed;
    };

    t.gpu = [](NodeGpuContext& c) -> Status {
        const ParamSet& p = c.params();
        const Space space = spaceOf(p);
        const auto pts = gpuKeyPoints(p);
        const auto els = rendermix::elements(pts, modeOf(p));
        std::vector<gpu::Uniform> common = {gpu::Uniform::vec4s("u_points", pointUniform(pts)),
                                            gpu::Uniform::integer("u_count", int(pts.size())),
                                            gpu::Uniform::integer("u_mode", int(modeOf(p)))};
        const double wbCut = p.getVector("wb_distances")[3];
        double mixCut = 0.0;
        for (int k = 0; k < kMaxInputs; ++k)
            if (c.hasInput(std::size_t(k))) mixCut = std::max(mixCut, p.getVector(distName(k))[3]);
        std::vector<gpu::SamplerBinding> commonSamplers;
        if (space == Space::World) commonSamplers.push_back({"u_position", c.input(kPositionPort)});
        // How a pass with this cut finds its elements: tiles (image spaces, one set for both
        // passes), a grid (world space, per cut: the grid box depends on it), else the runs of 8.
        struct Setup {
            std::string prologue;
            std::vector<gpu::Uniform> uniforms;
            std::vector<gpu::LutTexture> luts;
        };
        std::optional<Tiles> tiles;
        if (space != Space::World) tiles = buildTiles(&c.services(), els, c.output(c.hasOutput(0) ? 0 : 1).size, space, std::max(mixCut, wbCut));
        auto setup = [&](double cut) {
            Setup su;
            su.uniforms = common;
            Lists lists = Lists::None;
            bool fine = false;
            if (tiles) {
                lists = Lists::Tiles;
                su.uniforms.push_back(gpu::Uniform::integer("u_tileSize", tiles->tileSize));
                su.uniforms.push_back(gpu::Uniform::integer("u_listWidth", tiles->list.width));
                std::vector<float> segs;
                for (const auto& e : els)
                    segs.insert(segs.end(), {float(e.a[0]), float(e.a[1]), float(e.b[0] - e.a[0]), float(e.b[1] - e.a[1])});
                su.uniforms.push_back(gpu::Uniform::vec4s("u_segs", std::move(segs)));
                su.luts = {tiles->table, tiles->list};
            } else if (auto grid = space == Space::World ? buildGrid(&c.services(), els, cut) : std::nullopt) {
                lists = Lists::Grid;
                su.uniforms.push_back(gpu::Uniform::integer("u_listWidth", grid->list.width));
                su.uniforms.push_back(gpu::Uniform::vec3("u_gridOrigin", grid->origin[0], grid->origin[1], grid->origin[2]));
                su.uniforms.push_back(gpu::Uniform::vec3("u_gridScale", grid->scale[0], grid->scale[1], grid->scale[2]));
                su.uniforms.push_back(gpu::Uniform::vec3("u_gridCells", grid->cells[0], grid->cells[1], grid->cells[2]));
                su.uniforms.push_back(gpu::Uniform::vec3("u_gridTexelX", grid->texelX[0], grid->texelX[1], grid->texelX[2]));
                su.uniforms.push_back(gpu::Uniform::vec3("u_gridTexelY", grid->texelY[0], grid->texelY[1], grid->texelY[2]));
                if (!els.front().point) {
                    std::vector<float> d;  // element i starts at u_points[i] (elements() keeps that order)
                    for (const auto& e : els) d.insert(d.end(), {float(e.b[0] - e.a[0]), float(e.b[1] - e.a[1]), float(e.b[2] - e.a[2]), 0.0f});
                    su.uniforms.push_back(gpu::Uniform::vec4s("u_segD", std::move(d)));
                }
                su.luts = {std::move(grid->table), std::move(grid->list)};
                if (grid->refinedCells > 0) {
                    fine = true;
                    su.uniforms.push_back(gpu::Uniform::integer("u_fineMask", (1 << grid->fineShift) - 1));
                    su.uniforms.push_back(gpu::Uniform::integer("u_fineShift", grid->fineShift));
                    su.luts.push_back(std::move(grid->fine));
                }
            } else {
                su.uniforms.push_back(gpu::Uniform::vec4s("u_groups", groupUniform(els)));
                su.uniforms.push_back(gpu::Uniform::scalar("u_cut", searchCut(cut)));
            }
            su.prologue = defines(space, lists, !els.empty() && !els.front().point, fine) + kCommon;
            return su;
        };

        // The mix: one fetch per rendering, and only where it weighs something.
        if (c.hasOutput(0)) {
            Setup su = setup(mixCut);
            std::string body = su.prologue + "uniform vec4 u_dist[8];\nuniform int u_clamp;\n";
            gpu::PassDesc mix;
            mix.label = "mix";
            mix.samplers = commonSamplers;
            std::string main = "void main() {\n    ivec2 p = ivec2(gl_FragCoord.xy);\n    float d = pixelDistance();\n"
                               "    vec4 sum = vec4(0.0);\n    float sv = 0.0;\n";
            std::vector<float> dist;
            for (int k = 0; k < kMaxInputs; ++k) {
                for (double x : distancesOf(p, distName(k))) dist.push_back(float(x));
                if (!c.hasInput(std::size_t(k))) continue;
                const std::string s = "u_in" + std::to_string(k);
                body += "uniform sampler2D " + s + ";\n";
                main += "    { float v = mixWeight(d, u_dist[" + std::to_string(k) + "]); if (v > 0.0) { sum += v * texelFetch(" +
                        s + ", p, 0); sv += v; } }\n";
                mix.samplers.push_back({s, c.input(std::size_t(k))});
            }
            main += "    if (u_clamp != 0) sum = clamp(sum, 0.0, 1.0);\n";
            if (c.hasInput(kBackgroundPort)) {
                body += "uniform sampler2D u_bg;\n";
                main += "    sum += texelFetch(u_bg, p, 0) * (1.0 - clamp(sv, 0.0, 1.0));\n";
                mix.samplers.push_back({"u_bg", c.input(kBackgroundPort)});
            }
            main += "    o_color = sum;\n}\n";
            mix.fragmentSource = body + main;
            mix.uniforms = std::move(su.uniforms);
            mix.uniforms.push_back(gpu::Uniform::vec4s("u_dist", dist));
            mix.uniforms.push_back(gpu::Uniform::integer("u_clamp", p.getBool("clamp") ? 1 : 0));
            mix.luts = std::move(su.luts);
            mix.target = c.output(0);
            GOUACHE_TRY(c.runPass(std::move(mix)));
        }
        if (!c.hasOutput(1)) return {};

        Setup su = setup(wbCut);
        gpu::PassDesc wb;
        wb.label = "wb_dist";
        wb.fragmentSource = su.prologue + kWbMain;
        wb.samplers = commonSamplers;
        wb.uniforms = std::move(su.uniforms);
        wb.uniforms.push_back(gpu::Uniform::vec4("u_wb", distancesOf(p, "wb_distances")));
        wb.luts = std::move(su.luts);
        wb.target = c.output(1);
        return c.runPass(std::move(wb));
    };

    // fp64 reference, straight from the formulas (Distance.h, Weight.h).
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ParamSet& p = c.params;
        const Space space = spaceOf(p);
        const auto els = rendermix::elements(keyPoints(p), modeOf(p));
        const Size size = c.outputSizes.at(0);
        auto input = [&](int port) -> const ImageD* {
            return std::size_t(port) < c.inputs.size() ? c.inputs[port] : nullptr;
        };
        const ImageD* position = input(kPositionPort);
        if (space == Space::World && !position)
            return Error(ErrorKind::InvalidGraph, "render_mix: space 'world' needs the 'position' input");
        std::array<std::array<double, 4>, kMaxInputs> dr;
        for (int k = 0; k < kMaxInputs; ++k) dr[k] = distancesOf(p, distName(k));
        const auto wbDr = distancesOf(p, "wb_distances");
        const bool clampSum = p.getBool("clamp");
        const ImageD* bg = input(kBackgroundPort);

        ImageD out(size.width, size.height), wb(size.width, size.height);
        for (int y = 0; y < size.height; ++y)
            for (int x = 0; x < size.width; ++x) {
                rendermix::P3 f;
                if (space == Space::World) {
                    const double* q = position->at(x, y);
                    f = {q[0], q[1], q[2]};
                } else if (space == Space::Normalized) {
                    f = {(x + 0.5) / size.width, (y + 0.5) / size.height, 0.0};
                } else {
                    f = {x + 0.5, y + 0.5, 0.0};
                }
                const double d = rendermix::keyDistance(els, f);
                double sum[4] = {0, 0, 0, 0}, sv = 0;
                for (int k = 0; k < kMaxInputs; ++k) {
                    const ImageD* in = input(k);
                    if (!in) continue;
                    const double v = rendermix::weight(d, dr[k]);
                    if (v <= 0) continue;
                    for (int ch = 0; ch < 4; ++ch) sum[ch] += v * in->at(x, y)[ch];
                    sv += v;
                }
                double* o = out.at(x, y);
                for (int ch = 0; ch < 4; ++ch) {
                    o[ch] = clampSum ? std::clamp(sum[ch], 0.0, 1.0) : sum[ch];
                    if (bg) o[ch] += bg->at(x, y)[ch] * (1.0 - std::clamp(sv, 0.0, 1.0));
                }
                const double v = rendermix::weight(d, wbDr);
                double* w = wb.at(x, y);
                w[0] = w[1] = w[2] = v * v;
                w[3] = v;
            }
        std::vector<ImageD> r;
        r.push_back(std::move(out));
        r.push_back(std::move(wb));
        return r;
    };
    return t;
}

}  // namespace

void registerRenderMixNodes(NodeRegistry& registry) { registry.add(makeRenderMixType()); }

std::optional<rendermix::WorldGridInfo> rendermix::worldGridInfo(const std::vector<Element>& els, double cut) {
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
std::optional<std::vector<std::vector<int>>> rendermix::worldGridCandidates(const std::vector<Element>& els, double cut,
                                                                            const std::vector<std::array<float, 3>>& ps) {
    const auto g = buildGrid(nullptr, els, cut);
    if (!g) return std::nullopt;
    std::vector<std::vector<int>> all;
    for (const auto& p : ps) all.push_back(gridCandidates(*g, p));
    return all;
}

}  // namespace gouache
