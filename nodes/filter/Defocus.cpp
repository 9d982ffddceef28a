// z_defocus: depth of field from a render's depth layer, of the filter family.
//
// Circle of confusion. A thin lens focused at depth f images a point at depth z as a disc whose
// radius is proportional to |z − f|/z; with `size` the radius (pixels) of a point at infinity:
//     r(z) = min(max_radius, size·|1 − f/z|)       z > 0 (r(+∞) = min(max_radius, size))
//     r(z) = 0                                     z below 2^-126 (0, negative, subnormal, which
//                                                  a GPU may flush to 0) or NaN: no depth, left sharp
// z is the chosen channel of the `depth` input (camera depth, e.g. the render's Z; placed at the
// top-left, 0 beyond it).
//
// Each pixel q spreads its colour over its bokeh, the disc or regular polygon of radius r_q around
// it, evenly (weight 1/area): a scatter, computed as a gather over the (2R + 1)² window, R =
// max_radius. Output pixel p takes from each q of the window
//     r_e = r_q, or min(r_q, r_p) where q lies behind p (z_q > z_p),
//     w   = coverage(r_e, δ(q − p)) / A(r_e)
//     out = Σ w·in(q) / Σ w
// The min keeps a blurred background from spreading over a sharper object in front of it, while
// an out-of-focus foreground still spreads over what is behind it; it is continuous in depth
// (at z_q = z_p both rules give r_q). coverage(r, δ) = clamp(r − δ + ½, 0, 1) antialiases the
// bokeh's edge over one pixel; δ is the distance to q for the disc, and for the polygon of n
// blades (vertices at angles rotation + 2πk/n) the polygon norm max_k ⟨v, n_k⟩ / cos(π/n) over its
// edge normals n_k, which is r on the polygon's outline. A(r) = π·max(r, ½)² for the disc and
// (n/2)·sin(2π/n)·max(r, ½)² for the polygon. Since a pixel covers itself, Σ w > 0: the output
// is a weighted mean of the input (premultiplied RGBA, alpha alike), and a flat image stays flat.
//
// Cost: (2R + 1)² fetches of both inputs per pixel; R ≤ 64. The fp64 reference visits the same
// window with its own arithmetic (double depths, radii, norms and weights).
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/filter/FilterParams.h"
#include "nodes/filter/Kernels.h"

namespace gouache {

namespace {

using filter::Boundary;

constexpr int kMaxDefocusRadius = 64;
constexpr int kMaxBlades = 16;

struct DefocusParams {
    double focal = 5.0;
    double size = 8.0;
    int maxRadius = 16;
    int channel = 0;
    bool polygon = false;
    int blades = 6;
    double rotation = 0.0;  // degrees
    Boundary boundary = Boundary::Clamp;

    static DefocusParams of(const ParamSet& p) {
        DefocusParams d;
        d.focal = p.getFloat("focal_distance");
        d.size = p.getFloat("size");
        d.maxRadius = int(p.getInt("max_radius"));
        d.channel = filter::channelIndex(p.getString("depth_channel"));
        d.polygon = p.getString("bokeh") == "polygon";
        d.blades = int(p.getInt("blades"));
        d.rotation = p.getFloat("rotation");
        d.boundary = filter::boundaryOf(p);
        return d;
    }
    bool identity() const { return size == 0.0 || maxRadius == 0; }
    // The polygon's outward edge normals: edge k lies between vertices k and k + 1.
    std::vector<std::array<double, 2>> normals() const {
        std::vector<std::array<double, 2>> n;
        const double rot = rotation * std::numbers::pi / 180.0;
        for (int k = 0; k < blades; ++k) {
            const double a = rot + (2.0 * k + 1.0) * std::numbers::pi / blades;
            n.push_back({std::cos(a), std::sin(a)});
        }
        return n;
    }
    double areaFactor() const {
        return polygon ? 0.5 * blades * std::sin(2.0 * std::numbers::pi / blades) : std::numbers::pi;
    }
};

// Image rows grow downwards; the polygon's angles are taken with y up, as a viewer sees them.
const std::string kDefocusGlsl = R"(
uniform sampler2D u_depth;
uniform int u_depth_channel;
uniform int u_radius;
uniform float u_focal;
uniform float u_size;
uniform int u_polygon;
uniform int u_blades;
uniform float u_inv_apothem;  // 1 / cos(pi / n)
uniform vec4 u_normal[)" + std::to_string(kMaxBlades) +
                                 R"(];
uniform float u_area;
float depthAt(ivec2 p) {
    ivec2 n = textureSize(u_depth, 0);
    ivec2 s = p;
#if BOUNDARY == 1
    s = ivec2(wrapIndex(p.x, textureSize(u_src, 0).x), wrapIndex(p.y, textureSize(u_src, 0).y));
#else
    s = clamp(p, ivec2(0), textureSize(u_src, 0) - 1);
#endif
    if (any(greaterThanEqual(s, n))) return 0.0;
    return texelFetch(u_depth, s, 0)[u_depth_channel];
}
// The depth as the rules use it: NaN and z < 2^-126 become 0 (sharp, and in front of everything).
float validDepth(float z) { return (isnan(z) || !(z >= 1.17549435e-38)) ? 0.0 : z; }
float coc(float z) {
    if (z == 0.0) return 0.0;
    if (isinf(z)) return min(float(u_radius), u_size);
    return min(float(u_radius), u_size * abs(1.0 - u_focal / z));
}
float norm(vec2 v) {
    if (u_polygon == 0) return length(v);
    float m = -1e30;
    for (int k = 0; k < u_blades; ++k) m = max(m, dot(v, u_normal[k].xy));
    return m * u_inv_apothem;
}
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    float zp = validDepth(depthAt(p));
    float rp = coc(zp);
    vec4 sum = vec4(0.0);
    float wsum = 0.0;
    for (int dy = -u_radius; dy <= u_radius; ++dy)
        for (int dx = -u_radius; dx <= u_radius; ++dx) {
            ivec2 q = p + ivec2(dx, dy);
            float zq = validDepth(depthAt(q));
            float rq = coc(zq);
            float re = zq > zp ? min(rq, rp) : rq;
            float cover = clamp(re - norm(vec2(float(dx), float(-dy))) + 0.5, 0.0, 1.0);
            if (cover == 0.0) continue;
            float r = max(re, 0.5);
            float w = cover / (u_area * r * r);
            sum += w * src(q);
            wsum += w;
        }
    o_color = sum / wsum;
}
)";

// What a pixel at q means to the reference.
double validDepth(double z) { return (std::isnan(z) || !(z >= 0x1p-126)) ? 0.0 : z; }

}  // namespace

void registerDefocusNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "z_defocus";
    t.family = "filter";
    t.description =
        "Depth of field from a depth layer: each pixel spreads over its circle of confusion, a disc or "
        "polygon bokeh (keeps input size)";
    t.inputs = {{"in", false, "premultiplied RGBA to defocus"},
                {"depth", false, "camera depth (e.g. read's layer \"Z\"), placed at the top-left; 0 beyond it"}};
    t.params = {
        floatParam("focal_distance", 5.0, 1e-6, 1e9, "the depth in focus (the depth layer's units)"),
        floatParam("size", 8.0, 0.0, 1000.0,
                   "circle-of-confusion radius in pixels of a point at infinity: r = size*|1 - focal/z|"),
        intParam("max_radius", 16, 0, kMaxDefocusRadius,
                 "radii are clamped to this; each pixel reads the (2r+1)^2 window around it"),
        enumParam("depth_channel", "red", filter::channelNames(), "the depth input's channel holding the depth"),
        enumParam("bokeh", "disc", {"disc", "polygon"}, "the shape each out-of-focus point spreads into"),
        intParam("blades", 6, 3, kMaxBlades, "polygon bokeh: the number of sides"),
        floatParam("rotation", 0.0, -360.0, 360.0, "polygon bokeh: rotation in degrees (0: a vertex points right)"),
        filter::boundaryParam()};
    // Measured (tests/AovFiltersTest.cpp: 512² to radius 8, disc and polygons, depths with holes,
    // NaN and infinity; 160² at radius 32): fp32 1.6e-6 (radius 8), 1.0e-5 (radius 32); half
    // 7.3e-4 with half-exact depths (the colour's and the output's rounding). The fp32 error grows
    // with the sums over the window: 2e-6 + (2R + 1)²·2^-26, six times the radius-32 measurement.
    // In half a depth that is not half-exact is rounded by up to 2^-11·z, which moves a radius
    // r = size·|1 − f/z| < R by size·(f/z)·2^-11 ≤ (size + R)·2^-11 pixels, and the output by up to
    // twice that (a ring of coverage against the weights' sum): the registry suite's non-half-exact
    // depths (size 3, R 3) measure 2.4e-3 against the 6.9e-3 stated.
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 1e-3;
    t.toleranceFor = [](const ParamSet& ps) -> NodeType::Tolerance {
        const DefocusParams d = DefocusParams::of(ps);
        const double n = 2.0 * d.maxRadius + 1.0;
        return {2e-6 + n * n * 0x1p-26, 1e-3 + 0x1p-10 * (std::min(d.size, 1e6) + d.maxRadius)};
    };
    t.toleranceNote =
        "fp32: 2e-6 + (2·max_radius + 1)²·2^-26 (sums over the window); half: 1e-3 + 2^-10·(size + "
        "max_radius) (a depth rounded to half moves the radius)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (DefocusParams::of(c.params).identity()) return 0;
        return std::nullopt;
    };
    t.inputsNeeded = [](const SizeContext& c) {
        return std::vector<bool>{true, !DefocusParams::of(c.params).identity()};
    };
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const int g = DefocusParams::of(c.params).maxRadius;
        return filter::grownRegion(c, r, g, g);
    };
    t.describe = [](const SizeContext& c) {
        const int r = DefocusParams::of(c.params).maxRadius;
        return std::to_string((2 * r + 1) * (2 * r + 1)) + " taps per pixel (max_radius " + std::to_string(r) + ")";
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const DefocusParams d = DefocusParams::of(c.params());
        std::vector<float> normals(4 * kMaxBlades, 0.0f);  // (x, y, unused, unused) per blade
        const auto n = d.normals();
        for (std::size_t k = 0; k < n.size(); ++k) {
            normals[4 * k] = float(n[k][0]);
            normals[4 * k + 1] = float(n[k][1]);
        }
        gpu::PassDesc pass;
        pass.label = "defocus";
        pass.fragmentSource = filter::boundaryFetchGlsl(d.boundary) + kDefocusGlsl;
        pass.samplers = {{"u_src", c.input(0)}, {"u_depth", c.input(1)}};
        pass.uniforms = {gpu::Uniform::integer("u_depth_channel", d.channel),
                         gpu::Uniform::integer("u_radius", d.maxRadius),
                         gpu::Uniform::scalar("u_focal", d.focal),
                         gpu::Uniform::scalar("u_size", d.size),
                         gpu::Uniform::integer("u_polygon", d.polygon ? 1 : 0),
                         gpu::Uniform::integer("u_blades", d.blades),
                         gpu::Uniform::scalar("u_inv_apothem", 1.0 / std::cos(std::numbers::pi / d.blades)),
                         gpu::Uniform::vec4s("u_normal", normals),
                         gpu::Uniform::scalar("u_area", d.areaFactor())};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const DefocusParams d = DefocusParams::of(c.params);
        const ImageD& in = *c.inputs[0];
        const ImageD* depth = c.inputs[1];
        const auto normals = d.normals();
        const double apothem = std::cos(std::numbers::pi / d.blades), area = d.areaFactor();
        const int R = d.maxRadius;
        // Depth at an input pixel under the boundary rule (black reads the edge's depth: the
        // rule darkens colour, not depth), 0 beyond the depth image.
        auto depthAt = [&](int x, int y) {
            const Boundary b = d.boundary == Boundary::Wrap ? Boundary::Wrap : Boundary::Clamp;
            const int sx = filter::mapIndex(x, in.width, b), sy = filter::mapIndex(y, in.height, b);
            if (!depth || sx >= depth->width || sy >= depth->height) return 0.0;
            return validDepth(depth->at(sx, sy)[d.channel]);
        };
        auto coc = [&](double z) {
            if (z == 0.0) return 0.0;
            if (std::isinf(z)) return std::min(double(R), d.size);
            return std::min(double(R), d.size * std::abs(1.0 - d.focal / z));
        };
        auto norm = [&](double vx, double vy) {
            if (!d.polygon) return std::hypot(vx, vy);
            double m = -1e300;
            for (const auto& n : normals) m = std::max(m, vx * n[0] + vy * n[1]);
            return m / apothem;
        };
        // Each input pixel's radius once.
        const int cw = in.width + 2 * R, ch = in.height + 2 * R;
        std::vector<double> zs(std::size_t(cw) * ch), rs(zs.size());
        for (int y = 0; y < ch; ++y)
            for (int x = 0; x < cw; ++x) {
                const double z = depthAt(x - R, y - R);
                zs[std::size_t(y) * cw + x] = z;
                rs[std::size_t(y) * cw + x] = coc(z);
            }
        ImageD out(in.width, in.height);
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x) {
                const std::size_t pi = std::size_t(y + R) * cw + (x + R);
                const double zp = zs[pi], rp = rs[pi];
                std::array<double, 4> sum{};
                double wsum = 0;
                for (int dy = -R; dy <= R; ++dy)
                    for (int dx = -R; dx <= R; ++dx) {
                        const std::size_t qi = std::size_t(y + dy + R) * cw + (x + dx + R);
                        const double re = zs[qi] > zp ? std::min(rs[qi], rp) : rs[qi];
                        const double cover = std::clamp(re - norm(dx, -dy) + 0.5, 0.0, 1.0);
                        if (cover == 0.0) continue;
                        const double r = std::max(re, 0.5);
                        const double w = cover / (area * r * r);
                        const int sx = filter::mapIndex(x + dx, in.width, d.boundary);
                        const int sy = filter::mapIndex(y + dy, in.height, d.boundary);
                        wsum += w;
                        if (sx < 0 || sy < 0) continue;  // black: transparent beyond the edges
                        const double* v = in.at(sx, sy);
                        for (std::size_t k = 0; k < 4; ++k) sum[k] += w * v[k];
                    }
                for (std::size_t k = 0; k < 4; ++k) out.at(x, y)[k] = sum[k] / wsum;
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"max_radius", std::int64_t(3)}, {"size", 3.0}, {"focal_distance", 0.5}};
    t.exercise.reach = [](const std::string&) { return 3; };
    registry.add(std::move(t));
}

}  // namespace gouache
