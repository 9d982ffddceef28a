// vector_blur: motion blur along a render's motion-vector layer, of the filter family.
//
// Each output pixel averages the input along its own motion vector over the shutter interval:
//     d    = scale · (v_x, ±v_y)   the pixel's vector in pixels per frame (channels x_channel and
//                                  y_channel of `motion`; +v_y points up the image when y_up, the
//                                  convention of Nuke, Arnold and RenderMan, else down the rows),
//                                  shortened to max_length if it is longer (direction kept)
//     t_i  = t0 + shutter·(i + ½)/N,  i = 0 … N−1 (N = samples), t0 = −shutter/2 (centred),
//                                  0 (start: the frame to the next) or −shutter (end)
//     out  = (1/N) Σ_i in(p + t_i·d)
// where p is the pixel's centre and in(·) is bilinear between texel centres under the boundary
// rule (the family's clamp, wrap, black). A vector with a non-finite component is no motion, and a
// pixel without motion keeps its value exactly. The
// input is premultiplied RGBA, averaged as it is (alpha included), so a moving object's coverage
// spreads with its colour.
//
// What it is not: a gather along each pixel's own vector does not smear a moving object out over
// a still background (those background pixels have no motion of their own); compositors dilate
// the vector layer first for that (`dilate` on the motion input). Nor does it know occlusion.
//
// Precision: the sample offsets t_i·d are small (≤ max_length) and are split into an integer
// texel step and a fraction before they meet the pixel's integer position, so the bilinear
// weights are as accurate far from the origin as near it; the fp64 reference forms the same
// positions in double from the same stored vectors.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/filter/FilterParams.h"
#include "nodes/filter/Kernels.h"

namespace gouache {

namespace {

using filter::Boundary;

constexpr int kMaxSamples = 256;

struct VectorBlurParams {
    int samples = 16;
    double shutter = 0.5;
    double t0 = -0.25;
    double scale = 1.0;
    double maxLength = 128.0;
    int xChannel = 0, yChannel = 1;
    bool yUp = true;
    Boundary boundary = Boundary::Clamp;

    static VectorBlurParams of(const ParamSet& p) {
        VectorBlurParams v;
        v.samples = int(p.getInt("samples"));
        v.shutter = p.getFloat("shutter");
        const std::string& at = p.getString("shutter_position");
        v.t0 = at == "start" ? 0.0 : at == "end" ? -v.shutter : -0.5 * v.shutter;
        v.scale = p.getFloat("scale");
        v.maxLength = p.getFloat("max_length");
        v.xChannel = filter::channelIndex(p.getString("x_channel"));
        v.yChannel = filter::channelIndex(p.getString("y_channel"));
        v.yUp = p.getBool("y_up");
        v.boundary = filter::boundaryOf(p);
        return v;
    }
    double t(int i) const { return t0 + shutter * (i + 0.5) / samples; }
    // The farthest a sample lands from its pixel, in pixels: what the input region grows by.
    int reach() const {
        const double tmax = std::max(std::abs(t0), std::abs(t0 + shutter));
        return int(std::ceil(maxLength * tmax)) + 1;  // + 1: the bilinear neighbour
    }
    bool identity() const { return scale == 0.0 || shutter == 0.0 || maxLength == 0.0; }
};

const char* kVectorBlurGlsl = R"(
uniform sampler2D u_motion;
uniform int u_samples;
uniform float u_t0;
uniform float u_dt;
uniform float u_scale;
uniform float u_max_length;
uniform int u_x_channel;
uniform int u_y_channel;
uniform float u_y_sign;
vec4 motionAt(ivec2 p) {
    ivec2 n = textureSize(u_motion, 0);
    if (any(greaterThanEqual(p, n))) return vec4(0.0);  // placed at the top-left: no motion beyond
    return texelFetch(u_motion, p, 0);
}
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 m = motionAt(p);
    vec2 d = u_scale * vec2(m[u_x_channel], u_y_sign * m[u_y_channel]);
    if (any(isnan(d)) || any(isinf(d))) d = vec2(0.0);
    float len = length(d);
    if (len > u_max_length) d *= u_max_length / len;
    if (d == vec2(0.0)) {  // a still pixel keeps its value exactly (and costs one fetch)
        o_color = src(p);
        return;
    }
    vec4 sum = vec4(0.0);
    for (int i = 0; i < u_samples; ++i) {
        vec2 o = (u_t0 + u_dt * (float(i) + 0.5)) * d;
        vec2 f = floor(o);
        vec2 a = o - f;
        ivec2 q = p + ivec2(f);
        vec4 top = mix(src(q), src(q + ivec2(1, 0)), a.x);
        vec4 bottom = mix(src(q + ivec2(0, 1)), src(q + ivec2(1, 1)), a.x);
        sum += mix(top, bottom, a.y);
    }
    o_color = sum / float(u_samples);
}
)";

// The input at integer texel (x, y) under the boundary rule, transparent black beyond with black.
std::array<double, 4> texel(const ImageD& in, int x, int y, Boundary b) {
    const int sx = filter::mapIndex(x, in.width, b), sy = filter::mapIndex(y, in.height, b);
    if (sx < 0 || sy < 0) return {0, 0, 0, 0};
    const double* q = in.at(sx, sy);
    return {q[0], q[1], q[2], q[3]};
}

}  // namespace

void registerVectorBlurNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "vector_blur";
    t.family = "filter";
    t.description =
        "Motion blur along a motion-vector layer: each pixel averages the input along its own vector "
        "over the shutter (keeps input size)";
    t.inputs = {{"in", false, "premultiplied RGBA to blur"},
                {"motion", false,
                 "motion vectors in pixels per frame (e.g. read's layer \"motion\"), placed at the top-left; none "
                 "beyond it"}};
    t.params = {
        intParam("samples", 16, 1, kMaxSamples, "samples along each vector over the shutter interval"),
        floatParam("shutter", 0.5, 0.0, 2.0,
                   "how long the shutter is open, in frames (0.5: a 180-degree shutter); 0 = no blur"),
        enumParam("shutter_position", "centred", {"centred", "start", "end"},
                  "where the interval lies around the frame: centred = [-s/2, s/2], start = [0, s] (towards the "
                  "next frame, where the vectors point), end = [-s, 0]"),
        floatParam("scale", 1.0, 0.0, 100.0, "multiplies the vectors (e.g. for vectors stored per second)"),
        floatParam("max_length", 128.0, 0.0, 1024.0,
                   "longest vector in pixels after scale; longer ones are shortened to it (direction kept); "
                   "bounds what each pixel reads"),
        enumParam("x_channel", "red", filter::channelNames(),
                  "motion's channel holding the vectors' x (pixels, rightwards)"),
        enumParam("y_channel", "green", filter::channelNames(), "motion's channel holding the vectors' y"),
        boolParam("y_up", true, "the vectors' y points up the image (Nuke, Arnold, RenderMan); off: down the rows"),
        filter::boundaryParam()};
    // Measured (tests/AovFiltersTest.cpp, 512², vectors up to 40 px (60 scaled), 1 … 64 samples,
    // every boundary): fp32 5.7e-7, half 7.1e-4 with half-exact vectors (the colour's and the
    // output's rounding). The fp32 bound leaves room for offsets of up to max_length pixels: their
    // rounding, 2^-24·max_length of a pixel, times at most a unit jump between neighbouring texels,
    // counted twice. In half a vector that is not half-exact is rounded by up to 2^-11 of its length,
    // which moves the farthest sample by 2^-11·max_length·max|t| pixels.
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 1e-3;
    t.toleranceFor = [](const ParamSet& ps) -> NodeType::Tolerance {
        const VectorBlurParams v = VectorBlurParams::of(ps);
        const double tmax = std::max(std::abs(v.t0), std::abs(v.t0 + v.shutter));
        return {1e-6 + 2.0 * 0x1p-24 * v.maxLength, 1e-3 + 0x1p-11 * v.maxLength * tmax};
    };
    t.toleranceNote =
        "fp32: 1e-6 + 2·2^-24·max_length (the offsets' rounding over a unit step between texels); half: "
        "1e-3 + 2^-11·max_length·max|t| (a vector rounded to half moves the samples)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (VectorBlurParams::of(c.params).identity()) return 0;
        return std::nullopt;
    };
    t.inputsNeeded = [](const SizeContext& c) {
        return std::vector<bool>{true, !VectorBlurParams::of(c.params).identity()};
    };
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) {
        if (port == 1) return r;  // each pixel reads its own vector only
        const int g = VectorBlurParams::of(c.params).reach();
        return filter::grownRegion(c, r, g, g);
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const VectorBlurParams v = VectorBlurParams::of(c.params());
        gpu::PassDesc pass;
        pass.label = "vector blur";
        pass.fragmentSource = filter::boundaryFetchGlsl(v.boundary) + kVectorBlurGlsl;
        pass.samplers = {{"u_src", c.input(0)}, {"u_motion", c.input(1)}};
        pass.uniforms = {gpu::Uniform::integer("u_samples", v.samples),
                         gpu::Uniform::scalar("u_t0", float(v.t0)),
                         gpu::Uniform::scalar("u_dt", float(v.shutter / v.samples)),
                         gpu::Uniform::scalar("u_scale", float(v.scale)),
                         gpu::Uniform::scalar("u_max_length", float(v.maxLength)),
                         gpu::Uniform::integer("u_x_channel", v.xChannel),
                         gpu::Uniform::integer("u_y_channel", v.yChannel),
                         gpu::Uniform::scalar("u_y_sign", v.yUp ? -1.0f : 1.0f)};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    // The reference: positions in double, bilinear from the four texels by its own weights.
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const VectorBlurParams v = VectorBlurParams::of(c.params);
        const ImageD& in = *c.inputs[0];
        const ImageD* motion = c.inputs[1];
        ImageD out(in.width, in.height);
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x) {
                double dx = 0, dy = 0;
                if (motion && x < motion->width && y < motion->height) {
                    const double* m = motion->at(x, y);
                    dx = v.scale * m[v.xChannel];
                    dy = (v.yUp ? -1.0 : 1.0) * v.scale * m[v.yChannel];
                }
                if (!std::isfinite(dx) || !std::isfinite(dy)) dx = dy = 0;
                const double len = std::hypot(dx, dy);
                if (len > v.maxLength) {
                    dx *= v.maxLength / len;
                    dy *= v.maxLength / len;
                }
                if (dx == 0 && dy == 0) {
                    const auto q = texel(in, x, y, v.boundary);
                    std::copy(q.begin(), q.end(), out.at(x, y));
                    continue;
                }
                std::array<double, 4> sum{};
                for (int i = 0; i < v.samples; ++i) {
                    // Sample point in pixel-centre coordinates: (x + ½, y + ½) + t·d; texel centres
                    // sit at half-integers, so the bilinear cell starts at floor(point − ½).
                    const double sx = x + v.t(i) * dx, sy = y + v.t(i) * dy;
                    const double fx = std::floor(sx), fy = std::floor(sy);
                    const double ax = sx - fx, ay = sy - fy;
                    const int ix = int(fx), iy = int(fy);
                    const auto a = texel(in, ix, iy, v.boundary), b = texel(in, ix + 1, iy, v.boundary);
                    const auto d = texel(in, ix, iy + 1, v.boundary), e = texel(in, ix + 1, iy + 1, v.boundary);
                    for (std::size_t k = 0; k < 4; ++k)
                        sum[k] += (1 - ay) * ((1 - ax) * a[k] + ax * b[k]) + ay * ((1 - ax) * d[k] + ax * e[k]);
                }
                for (std::size_t k = 0; k < 4; ++k) out.at(x, y)[k] = sum[k] / v.samples;
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"samples", std::int64_t(8)}, {"scale", 6.0}, {"max_length", 8.0}};
    t.exercise.reach = [](const std::string& port) { return port == "motion" ? 0 : 4 + 1; };
    registry.add(std::move(t));
}

}  // namespace gouache
