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
// a halo along the key geometry when dr1 is close to dr2. With `wb_mix` it is also a rendering of
// the mix, as Boyer & Sobczyk use it ("fragments are rendered with texture, wb dist and
// material"): step 3 adds (v², v², v², v) to the sum and v to Σ v_k (the weight of a rendering
// built from its own coefficient is that coefficient; it is not weighted twice).
//
// Size rule: both outputs have the size of the first connected input in port order (in0..in7,
// background, position); every connected input must have that size (an InvalidGraph error from
// the size rule names the ports). With nothing connected: the graph size.
//
// Skipping renderings (NodeType::inputsNeeded): in the image spaces the host bounds d over the
// rectangle of pixel centres (of the requested region, when the plan asks about one) (nodes/rendermix/Distance.h: exact
// lower bound, proven upper bound); a rendering with dr3 below the lower bound or dr0 above the upper bound weighs 0 on
// every pixel and is never evaluated. The position input is not needed in the image spaces. In world space the distance
// depends on the pixels of `position`, so every connected input is needed.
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
#include "nodes/rendermix/Shaders.h"
#include "nodes/rendermix/Weight.h"

namespace gouache {

namespace {

using namespace rendermix;

constexpr int kMaxInputs = 8;
constexpr int kBackgroundPort = kMaxInputs;
constexpr int kPositionPort = kMaxInputs + 1;
constexpr std::size_t kMaxPoints = 256;

using Distances = std::array<double, 4>;  // dr0 <= dr1 <= dr2 <= dr3 (Boyer & Sobczyk's ramps)

std::string distName(int k) { return "dist" + std::to_string(k); }
std::string inName(int k) { return "in" + std::to_string(k); }

// render_mix's params, decoded once per hook call and read the same way by every hook (sizes,
// needed inputs, tolerance, GPU and reference).
struct MixParams {
    Space space = Space::Pixels;
    rendermix::Mode mode = rendermix::Mode::Points;
    std::vector<rendermix::P3> points;  // as the distance code sees them: z = 0 in the image spaces
    std::array<Distances, kMaxInputs> dist{};
    Distances wb{};
    bool wbInMix = false;  // wb_dist is one more rendering of the mix
    bool clamp = false;

    static MixParams of(const ParamSet& p) {
        MixParams m;
        const std::string& space = p.getString("space");
        m.space = space == "world" ? Space::World : space == "normalized" ? Space::Normalized : Space::Pixels;
        const std::string& mode = p.getString("mode");
        m.mode = mode == "loop"       ? rendermix::Mode::Loop
                 : mode == "polyline" ? rendermix::Mode::Polyline
                                      : rendermix::Mode::Points;
        const auto& v = p.getVector("points");
        const bool world = m.space == Space::World;
        for (std::size_t i = 0; i + 2 < v.size(); i += 3) m.points.push_back({v[i], v[i + 1], world ? v[i + 2] : 0.0});
        for (int k = 0; k < kMaxInputs; ++k) m.dist[k] = distancesOf(p.getVector(distName(k)));
        m.wb = distancesOf(p.getVector("wb_distances"));
        m.wbInMix = p.getBool("wb_mix");
        m.clamp = p.getBool("clamp");
        return m;
    }

    // The GPU's copy of the points: single points are sorted along their longest extent so that
    // runs of 8 are compact (the minimum does not depend on the order); polylines keep theirs.
    std::vector<rendermix::P3> gpuPoints() const {
        auto pts = points;
        if (mode != rendermix::Mode::Points || pts.size() < 2) return pts;
        rendermix::P3 lo = pts[0], hi = pts[0];
        for (const auto& q : pts)
            for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
        int axis = 0;
        for (int k = 1; k < 3; ++k)
            if (hi[k] - lo[k] > hi[axis] - lo[axis]) axis = k;
        std::stable_sort(pts.begin(), pts.end(),
                         [axis](const rendermix::P3& a, const rendermix::P3& b) { return a[axis] < b[axis]; });
        return pts;
    }

private:
    // The schema checks for 4 (checkDistances); anything else reads as no ramp at all.
    static Distances distancesOf(const std::vector<double>& v) {
        if (v.size() != 4) return {0.0, 0.0, 0.0, 0.0};
        return {v[0], v[1], v[2], v[3]};
    }
};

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
            r = std::max(
                {r, rendermix::norm3(rendermix::sub(els[i].a, c)), rendermix::norm3(rendermix::sub(els[i].b, c))});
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
    std::string d = space == Space::World        ? "#define WORLD 1\n"
                    : space == Space::Normalized ? "#define NORMALIZED 1\n"
                                                 : "";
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
        t.inputs.push_back(
            {inName(k), true, "rendering " + std::to_string(k) + " (premultiplied RGBA), weighted by " + distName(k)});
    t.inputs.push_back(
        {"background", true,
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
    t.params.push_back(boolParam("wb_mix", false,
                                 "wb_dist takes part in the mix as a rendering of its own (Boyer & Sobczyk's Figure 3: "
                                 "texture, wb dist and material summed): out += (v^2, v^2, v^2, v), and v counts in "
                                 "the summed weight the background sees"));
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
        const auto m = MixParams::of(ps);
        if (m.space != Space::World) return tol;
        double ramp = 1e300;
        auto narrowest = [&](const Distances& d) {
            if (d[1] > d[0]) ramp = std::min(ramp, d[1] - d[0]);
            if (d[3] > d[2]) ramp = std::min(ramp, d[3] - d[2]);
        };
        for (const auto& d : m.dist) narrowest(d);
        narrowest(m.wb);
        if (ramp < 1e300) tol.fp16 += std::ldexp(1.0, -11) * std::sqrt(3.0) * 32.0 / ramp;
        return tol;
    };
    t.toleranceNote =
        "half, world space: plus 2^-11·√3·32 / (the narrowest ramp of the distances), for positions up to "
        "32 units from the origin (the position input is rounded to half)";

    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto s = mixSize(c);
        if (!s.ok()) return s.error();
        if (MixParams::of(c.params).space == Space::World &&
            (c.inputs.size() <= std::size_t(kPositionPort) || !c.inputs[kPositionPort]))
            return Error(ErrorKind::InvalidGraph, "render_mix: space 'world' needs the 'position' input (a P AOV)");
        return std::vector<Size>{*s, *s};
    };

    t.inputsNeeded = [](const SizeContext& c) {
        std::vector<bool> needed(kMaxInputs + 2, true);
        const auto m = MixParams::of(c.params);
        const Space space = m.space;
        if (space == Space::World) return needed;
        needed[kPositionPort] = false;
        auto size = mixSize(c);
        if (!size.ok()) return needed;  // the size rule reports it
        const auto els = rendermix::elements(m.points, m.mode);
        // Over the region the plan asks about (a region of interest), else the whole image.
        if (c.region && c.region->empty()) return needed;
        const auto b = rendermix::distanceBounds(els, centreRect(*size, space, c.region));
        for (int k = 0; k < kMaxInputs; ++k) {
            const auto& dr = m.dist[k];
            if (dr[3] < b.lower || dr[0] > b.upper) needed[k] = false;
        }
        return needed;
    };

    t.gpu = [](NodeGpuContext& c) -> Status {
        const auto m = MixParams::of(c.params());
        const Space space = m.space;
        const auto pts = m.gpuPoints();
        const auto els = rendermix::elements(pts, m.mode);
        std::vector<gpu::Uniform> common = {gpu::Uniform::vec4s("u_points", pointUniform(pts)),
                                            gpu::Uniform::integer("u_count", int(pts.size())),
                                            gpu::Uniform::integer("u_mode", int(m.mode))};
        const double wbCut = m.wb[3];
        double mixCut = 0.0;
        for (int k = 0; k < kMaxInputs; ++k)
            if (c.hasInput(std::size_t(k))) mixCut = std::max(mixCut, m.dist[k][3]);
        if (m.wbInMix) mixCut = std::max(mixCut, wbCut);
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
        if (space != Space::World)
            tiles =
                buildTiles(&c.services(), els, c.output(c.hasOutput(0) ? 0 : 1).size, space, std::max(mixCut, wbCut));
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
                    segs.insert(segs.end(),
                                {float(e.a[0]), float(e.a[1]), float(e.b[0] - e.a[0]), float(e.b[1] - e.a[1])});
                su.uniforms.push_back(gpu::Uniform::vec4s("u_segs", std::move(segs)));
                su.luts = {tiles->table, tiles->list};
            } else if (auto grid = space == Space::World ? buildGrid(&c.services(), els, cut) : std::nullopt) {
                lists = Lists::Grid;
                su.uniforms.push_back(gpu::Uniform::integer("u_listWidth", grid->list.width));
                su.uniforms.push_back(
                    gpu::Uniform::vec3("u_gridOrigin", grid->origin[0], grid->origin[1], grid->origin[2]));
                su.uniforms.push_back(
                    gpu::Uniform::vec3("u_gridScale", grid->scale[0], grid->scale[1], grid->scale[2]));
                su.uniforms.push_back(
                    gpu::Uniform::vec3("u_gridCells", grid->cells[0], grid->cells[1], grid->cells[2]));
                su.uniforms.push_back(
                    gpu::Uniform::vec3("u_gridTexelX", grid->texelX[0], grid->texelX[1], grid->texelX[2]));
                su.uniforms.push_back(
                    gpu::Uniform::vec3("u_gridTexelY", grid->texelY[0], grid->texelY[1], grid->texelY[2]));
                if (!els.front().point) {
                    std::vector<float> d;  // element i starts at u_points[i] (elements() keeps that order)
                    for (const auto& e : els)
                        d.insert(d.end(),
                                 {float(e.b[0] - e.a[0]), float(e.b[1] - e.a[1]), float(e.b[2] - e.a[2]), 0.0f});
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
            std::string body = su.prologue + "uniform vec4 u_dist[8];\nuniform int u_clamp;\nuniform vec4 u_wb;\n";
            gpu::PassDesc mix;
            mix.label = "mix";
            mix.samplers = commonSamplers;
            std::string main =
                "void main() {\n    ivec2 p = ivec2(gl_FragCoord.xy);\n    float d = pixelDistance();\n"
                "    vec4 sum = vec4(0.0);\n    float sv = 0.0;\n";
            std::vector<float> dist;
            for (int k = 0; k < kMaxInputs; ++k) {
                for (double x : m.dist[k]) dist.push_back(float(x));
                if (!c.hasInput(std::size_t(k))) continue;
                const std::string s = "u_in" + std::to_string(k);
                body += "uniform sampler2D " + s + ";\n";
                main += "    { float v = mixWeight(d, u_dist[" + std::to_string(k) +
                        "]); if (v > 0.0) { sum += v * texelFetch(" + s + ", p, 0); sv += v; } }\n";
                mix.samplers.push_back({s, c.input(std::size_t(k))});
            }
            if (m.wbInMix)  // the wb dist rendering: its weight v is its colour too (grey v, alpha v)
                main +=
                    "    { float v = mixWeight(d, u_wb); if (v > 0.0) { sum += vec4(vec3(v * v), v); sv += v; } }\n";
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
            mix.uniforms.push_back(gpu::Uniform::integer("u_clamp", m.clamp ? 1 : 0));
            mix.uniforms.push_back(gpu::Uniform::vec4("u_wb", m.wb));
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
        wb.uniforms.push_back(gpu::Uniform::vec4("u_wb", m.wb));
        wb.luts = std::move(su.luts);
        wb.target = c.output(1);
        return c.runPass(std::move(wb));
    };

    // fp64 reference, straight from the formulas (Distance.h, Weight.h).
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const auto m = MixParams::of(c.params);
        const Space space = m.space;
        const auto els = rendermix::elements(m.points, m.mode);
        const Size size = c.outputSizes.at(0);
        auto input = [&](int port) -> const ImageD* {
            return std::size_t(port) < c.inputs.size() ? c.inputs[port] : nullptr;
        };
        const ImageD* position = input(kPositionPort);
        if (space == Space::World && !position)
            return Error(ErrorKind::InvalidGraph, "render_mix: space 'world' needs the 'position' input");
        const auto& dr = m.dist;
        const auto& wbDr = m.wb;
        const bool clampSum = m.clamp;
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
                const double v = rendermix::weight(d, wbDr);
                if (m.wbInMix && v > 0) {
                    for (int ch = 0; ch < 3; ++ch) sum[ch] += v * v;
                    sum[3] += v;
                    sv += v;
                }
                double* o = out.at(x, y);
                for (int ch = 0; ch < 4; ++ch) {
                    o[ch] = clampSum ? std::clamp(sum[ch], 0.0, 1.0) : sum[ch];
                    if (bg) o[ch] += bg->at(x, y)[ch] * (1.0 - std::clamp(sv, 0.0, 1.0));
                }
                double* w = wb.at(x, y);
                w[0] = w[1] = w[2] = v * v;
                w[3] = v;
            }
        std::vector<ImageD> r;
        r.push_back(std::move(out));
        r.push_back(std::move(wb));
        return r;
    };
    t.exercise.reach = [](const std::string&) { return 0; };  // each pixel mixes the renderings at that pixel
    return t;
}

}  // namespace

void registerRenderMixNodes(NodeRegistry& registry) { registry.add(makeRenderMixType()); }

}  // namespace gouache
