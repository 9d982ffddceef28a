// The filter family: blur (Gaussian), box_blur, smooth, sharpen, unsharp_mask, convolve and
// edge_detect; dilate, erode and median in nodes/filter/Morphology.cpp; vector_blur and z_defocus (the render's AOVs)
// in nodes/filter/VectorBlur.cpp and nodes/filter/Defocus.cpp. Every filter keeps its input's size and works
// on premultiplied RGBA as it is (all four channels alike, except edge_detect's alpha, see there). Boundary rules
// (clamp | wrap | black) are the same in GLSL and in the fp64 references (filter::mapIndex).
//
// Kernel maths (Gaussian taps, linear-sampling taps, kernel parsing, rank-1 test, reference
// convolutions) live in nodes/filter/Kernels.h so the tests can use them too.
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/filter/FilterParams.h"
#include "nodes/filter/GaussPasses.h"
#include "nodes/filter/Kernels.h"

namespace gouache {

namespace {

using filter::Boundary;
using filter::Kernel1D;
using filter::Kernel2D;

// ---------------------------------------------------------------------------------------------
// GLSL building blocks.

std::string withFetch(Boundary b, const char* body) { return boundaryFetchGlsl(b) + body; }

const char* kCopyGlsl = R"(
uniform sampler2D u_src;
void main() { o_color = texelFetch(u_src, ivec2(gl_FragCoord.xy), 0); }
)";

// One tap per texel along one axis: Σ_{i=−r..r} w[i + r] · src(p + i·axis).
constexpr int kMaxTaps1D = 2 * filter::kMaxRadius + 1;
const std::string kPass1DGlsl = R"(
uniform int u_axis;
uniform int u_radius;
uniform float u_w[)" + std::to_string(kMaxTaps1D) +
                                R"(];
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 d = u_axis == 0 ? ivec2(1, 0) : ivec2(0, 1);
    vec4 sum = vec4(0.0);
    for (int i = -u_radius; i <= u_radius; ++i) sum += src(p + i * d) * u_w[i + u_radius];
    o_color = sum;
}
)";

// Jargstorff's linear sampling: the centre texel, then merged pairs fetched bilinearly at ±offset.
// The sampler's wrap mode (clamp / repeat / transparent border) applies the boundary rule to
// both texels of each bilinear fetch.
constexpr int kMaxLinearTaps = 1 + (filter::kMaxRadius + 1) / 2;
const std::string kPassLinearGlsl = R"(
uniform sampler2D u_src;
uniform vec2 u_step;   // one texel along the axis, in uv
uniform int u_taps;
uniform float u_off[)" + std::to_string(kMaxLinearTaps) +
                                    R"(];
uniform float u_wt[)" + std::to_string(kMaxLinearTaps) +
                                    R"(];
void main() {
    vec2 uv = gl_FragCoord.xy / vec2(textureSize(u_src, 0));
    vec4 sum = texelFetch(u_src, ivec2(gl_FragCoord.xy), 0) * u_wt[0];
    for (int i = 1; i < u_taps; ++i) {
        vec2 d = u_step * u_off[i];
        sum += (texture(u_src, uv + d) + texture(u_src, uv - d)) * u_wt[i];
    }
    o_color = sum;
}
)";

// A general size × size kernel, row-major, row 0 reaching up (a correlation, see Kernels.h).
constexpr int kMaxTaps2D = filter::kMaxKernelSize * filter::kMaxKernelSize;
const std::string kPass2DGlsl = R"(
uniform int u_size;
uniform float u_k[)" + std::to_string(kMaxTaps2D) +
                                R"(];
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    int r = u_size / 2;
    vec4 sum = vec4(0.0);
    for (int j = 0; j < u_size; ++j)
        for (int i = 0; i < u_size; ++i) sum += src(p + ivec2(i - r, j - r)) * u_k[j * u_size + i];
    o_color = sum;
}
)";

std::vector<float> toFloats(const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); }

// Linear-sampling weights as floats: the centre once, every other fetch at +o and −o.
std::vector<float> linearWeights(const filter::LinearTaps& t) {
    std::vector<int> count(t.weight.size(), 2);
    count[0] = 1;
    return filter::floatWeightsSummingToOne(t.weight, count);
}

// ---------------------------------------------------------------------------------------------
// Passes.

Status copyPass(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const std::string& label) {
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = kCopyGlsl;
    pass.samplers = {{"u_src", from}};
    pass.target = to;
    return c.runPass(std::move(pass));
}

Status pass1D(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const Kernel1D& k, int axis, Boundary b,
              const std::string& label) {
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = withFetch(b, kPass1DGlsl.c_str());
    pass.samplers = {{"u_src", from}};
    pass.uniforms = {gpu::Uniform::integer("u_axis", axis), gpu::Uniform::integer("u_radius", k.radius),
                     gpu::Uniform::floats("u_w", filter::symmetricFloatWeights(k.w))};
    pass.target = to;
    return c.runPass(std::move(pass));
}

Status passLinear(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const Kernel1D& k, int axis, Boundary b,
                  const std::string& label) {
    filter::LinearTaps t = filter::linearTaps(k);
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = kPassLinearGlsl;
    pass.samplers = {{"u_src", from, gpu::Filter::Linear, filter::samplerWrap(b)}};
    pass.uniforms = {
        gpu::Uniform::vec2("u_step", axis == 0 ? 1.0 / from.size.width : 0.0, axis == 1 ? 1.0 / from.size.height : 0.0),
        gpu::Uniform::integer("u_taps", int(t.offset.size())), gpu::Uniform::floats("u_off", toFloats(t.offset)),
        gpu::Uniform::floats("u_wt", linearWeights(t))};
    pass.target = to;
    return c.runPass(std::move(pass));
}

Status pass2D(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const Kernel2D& k, Boundary b,
              const std::string& label) {
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = withFetch(b, kPass2DGlsl.c_str());
    pass.samplers = {{"u_src", from}};
    pass.uniforms = {gpu::Uniform::integer("u_size", k.size), gpu::Uniform::floats("u_k", toFloats(k.k))};
    pass.target = to;
    return c.runPass(std::move(pass));
}

// Horizontal kernel kx then vertical ky, through one scratch texture. An identity axis is
// skipped (one pass); both identity is a copy (one pass).
Status separablePasses(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const Kernel1D& kx,
                       const Kernel1D& ky, Boundary b, bool linear) {
    auto run = [&](gpu::TextureRef s, gpu::TextureRef d, const Kernel1D& k, int axis) {
        const std::string label = axis == 0 ? "horizontal" : "vertical";
        return linear ? passLinear(c, s, d, k, axis, b, label) : pass1D(c, s, d, k, axis, b, label);
    };
    if (kx.identity() && ky.identity()) return copyPass(c, from, to, "copy");
    if (ky.identity()) return run(from, to, kx, 0);
    if (kx.identity()) return run(from, to, ky, 1);
    auto tmp = c.scratch(to.size);
    if (!tmp.ok()) return tmp.error();
    GOUACHE_TRY(run(from, *tmp, kx, 0));
    return run(*tmp, to, ky, 1);
}

ImageD separableReference(const ImageD& in, const Kernel1D& kx, const Kernel1D& ky, Boundary b) {
    ImageD out = kx.identity() ? in : filter::convolve1D(in, kx, 0, b);
    return ky.identity() ? out : filter::convolve1D(out, ky, 1, b);
}

using filter::boundaryOf;
using filter::boundaryParam;
using filter::grownRegion;

// NodeType::scratchSizes of separablePasses: one intermediate when both axes filter.
std::vector<ScratchTexture> separableScratch(const Kernel1D& kx, const Kernel1D& ky, Size size) {
    if (kx.identity() || ky.identity()) return {};
    return {{size, std::nullopt}};
}

Size inputSize(const SizeContext& c) { return c.inputs.empty() || !c.inputs[0] ? c.settings.size : *c.inputs[0]; }

Result<std::vector<ImageD>> one(ImageD img) { return std::vector<ImageD>{std::move(img)}; }

// ---------------------------------------------------------------------------------------------
// blur

double axisValue(const ParamSet& p, const char* both, const char* axis) {
    double v = p.getFloat(axis);
    return v >= 0 ? v : p.getFloat(both);
}

// blur's params, decoded once by every hook (the schema below names them).
struct BlurParams {
    double sigmaX = 0, sigmaY = 0;  // per axis, `sigma` where sigma_x / sigma_y are -1
    Boundary boundary = Boundary::Clamp;
    std::string algorithm;  // "auto" or a filter::BlurAlgorithm name
    double tolerance = 0;   // for auto

    static BlurParams of(const ParamSet& p) {
        BlurParams b;
        b.sigmaX = axisValue(p, "sigma", "sigma_x");
        b.sigmaY = axisValue(p, "sigma", "sigma_y");
        b.boundary = boundaryOf(p);
        b.algorithm = p.getString("algorithm");
        b.tolerance = p.getFloat("tolerance");
        return b;
    }
    bool picksByTolerance() const { return algorithm == "auto" && tolerance > 0; }
};

// The pyramid (see filter::Pyramid in Gauss.h): k downsamples ×2, the exact blur at level k
// with σ_k per axis, one cubic B-spline upsample into `to`. k + 3 passes.
Status pyramidPasses(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const filter::Pyramid& p,
                     Boundary b) {
    const gpu::Wrap wrap = filter::samplerWrap(b);
    const std::vector<int> margin = filter::pyramidMargins(p);
    gpu::TextureRef level = from;
    Size size = from.size;  // unpadded
    for (int k = 1; k <= p.levels; ++k) {
        size = filter::halfSize(size);
        const int m = margin[std::size_t(k)];
        auto next = c.scratch({size.width + 2 * m, size.height + 2 * m});
        if (!next.ok()) return next.error();
        gpu::PassDesc pass;
        pass.label = "down" + std::to_string(k);
        pass.fragmentSource = filter::kPyramidDownGlsl;
        // Level 0 applies the boundary rule; the margins of coarser levels already hold it.
        pass.samplers = {{"u_src", level, gpu::Filter::Linear, k == 1 ? wrap : gpu::Wrap::Clamp}};
        pass.uniforms = {gpu::Uniform::scalar("u_inMargin", margin[std::size_t(k) - 1]),
                         gpu::Uniform::scalar("u_outMargin", m)};
        pass.target = *next;
        GOUACHE_TRY(c.runPass(std::move(pass)));
        level = *next;
    }
    auto blurred = c.scratch(level.size);
    if (!blurred.ok()) return blurred.error();
    auto tmp = c.scratch(level.size);
    if (!tmp.ok()) return tmp.error();
    GOUACHE_TRY(pass1D(c, level, *tmp, filter::gaussianKernel(p.sigmaX), 0, Boundary::Clamp, "level-horizontal"));
    GOUACHE_TRY(pass1D(c, *tmp, *blurred, filter::gaussianKernel(p.sigmaY), 1, Boundary::Clamp, "level-vertical"));
    gpu::PassDesc up;
    up.label = "upsample";
    up.fragmentSource = filter::kPyramidUpGlsl;
    up.samplers = {{"u_src", *blurred, gpu::Filter::Linear, gpu::Wrap::Clamp}};
    up.uniforms = {gpu::Uniform::scalar("u_scale", std::ldexp(1.0, p.levels)),
                   gpu::Uniform::scalar("u_margin", margin[std::size_t(p.levels)])};
    up.target = to;
    return c.runPass(std::move(up));
}

// What blur runs for these params, format and size, and a line for the plan saying why.
struct BlurRun {
    filter::BlurAlgorithm algorithm = filter::BlurAlgorithm::Exact;
    std::string note;
};

BlurRun blurRun(const BlurParams& p, gpu::Format format, Size size) {
    const double sx = p.sigmaX, sy = p.sigmaY;
    BlurRun r;
    const std::string& name = p.algorithm;
    if (name == "auto") {
        r.algorithm = filter::autoBlurAlgorithm(sx, sy, format, size, p.tolerance, &r.note);
        return r;
    }
    r.algorithm = filter::parseBlurAlgorithm(name).value_or(filter::BlurAlgorithm::Exact);
    r.note = name;
    std::string no = filter::blurInapplicable(r.algorithm, sx, sy, size);
    if (!no.empty()) {
        r.algorithm = filter::BlurAlgorithm::Exact;
        r.note = "exact (" + no + ")";
    } else if (r.algorithm == filter::BlurAlgorithm::Pyramid) {
        auto pl = filter::pyramidPlan(sx, sy, size);
        char buf[96];
        std::snprintf(buf, sizeof buf, "pyramid (%d levels, level sigma %.3g x %.3g)", pl.levels, pl.sigmaX, pl.sigmaY);
        r.note = buf;
    }
    return r;
}

void registerBlur(NodeRegistry& registry) {
    NodeType t;
    t.name = "blur";
    t.family = "filter";
    t.description =
        "Gaussian blur (keeps input size). exact: separable taps, radius ceil(3 sigma), weights normalised (the "
        "reference); linear: the same taps merged in pairs into bilinear fetches; box3: three box filters per axis "
        "(running sums, O(1) in sigma; measured max error on hard edges: no blur below sigma 0.8, 14% of the edge "
        "contrast at sigma 1, 5% at 2, 1-2% from 3 up); recursive: Young-van Vliet IIR with Triggs-Sdika edges "
        "(O(1) in sigma, sigma >= 0.5, else exact; 9% at sigma 1, 2.5% at 3-5, 1% at 16; wrap by warm-up); "
        "pyramid: downsample, blur small, B-spline upsample (sigma >= 4.3, else exact; 0.1-0.2%); auto with a "
        "tolerance picks the fastest whose measured error is under it (nodes/filter/BlurChoice.h)";
    t.inputs = {{"in", false, "image to blur (premultiplied RGBA, filtered as is)"}};
    t.params = {
        floatParam("sigma", 2.0, 0.0, filter::kMaxSigma, "standard deviation in pixels on both axes; 0 = no blur"),
        floatParam("sigma_x", -1.0, -1.0, filter::kMaxSigma,
                   "horizontal sigma in pixels; -1 = `sigma`; 0 = no horizontal blur (pass through)"),
        floatParam("sigma_y", -1.0, -1.0, filter::kMaxSigma,
                   "vertical sigma in pixels; -1 = `sigma`; 0 = no vertical blur (pass through)"),
        boundaryParam(),
        enumParam("algorithm", "auto", {"auto", "exact", "linear", "box3", "recursive", "pyramid"},
                  "exact = one tap per texel; linear = pairs of taps merged into one bilinear fetch (half the "
                  "fetches, error up to 2^-8 x neighbour contrast per pass on 8-bit-fraction hardware); box3 = 3 "
                  "running-sum boxes per axis (compute shader); recursive = Young-van Vliet IIR per row and column "
                  "(compute shader, fp32 inside); pyramid = blur a downsampled image (sigma >= 4.3, else exact); "
                  "auto = with tolerance 0: linear in half for radius >= 4, else exact; with a tolerance: the "
                  "fastest algorithm whose measured max error is <= tolerance. `gouache plan` shows the pick"),
        floatParam("tolerance", 0.0, 0.0, 1.0,
                   "for auto: the max abs error (vs the exact Gaussian, on [0,1] content) the pick may have; 0 = "
                   "exact or linear only"),
    };
    // Measured (FilterBlur.*, llvmpipe, premultiplied noise): exact fp32 max rel 1.9e-7 for
    // sigma <= 8, 6.0e-7 at sigma 100 (601 taps); half 9.8e-4 (input, scratch and output each
    // rounded to half). Linear on llvmpipe: fp32 5.3e-7, half 9.1e-4 — its bilinear weights are
    // exact; on 8-bit-fraction hardware linear adds up to the bound in Kernels.h, which the
    // linear tests add to these tolerances (auto in half is covered by toleranceHalf only on
    // devices whose filtering is that precise: an open point for the GPU run).
    // These are the bounds of the default (auto, tolerance 0 = exact/linear). box3, recursive
    // and pyramid approximate the Gaussian: their measured bounds are filter::kBlurBounds
    // (Gauss.h), enforced by tests/BlurAlgorithmsTest.cpp.
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 2e-3;
    t.toleranceFor = [](const ParamSet& ps) {
        NodeType::Tolerance tol{1e-6, 2e-3};
        const BlurParams p = BlurParams::of(ps);
        if (p.algorithm == "auto") {
            const double t = p.tolerance;  // the pick's measured error is at most t
            if (t > 0) tol = {std::max(tol.fp32, t), std::max(tol.fp16, t)};
            return tol;
        }
        const double sigma = std::max(p.sigmaX, p.sigmaY);
        if (auto a = filter::parseBlurAlgorithm(p.algorithm)) {
            if (auto b = filter::blurErrorBound(*a, sigma, gpu::Format::RGBA32F)) tol.fp32 = std::max(tol.fp32, *b);
            if (auto b = filter::blurErrorBound(*a, sigma, gpu::Format::RGBA16F)) tol.fp16 = std::max(tol.fp16, *b);
        }
        return tol;
    };
    t.toleranceNote =
        "algorithm box3, recursive or pyramid: that algorithm's bound at the sigma (filter::kBlurBounds); "
        "auto with a tolerance t > 0: at most t";
    // σ 0 on both axes: the output is the input (no pass; the copy below is the fallback).
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const BlurParams p = BlurParams::of(c.params);
        if (p.sigmaX == 0 && p.sigmaY == 0) return 0;
        return std::nullopt;
    };
    // auto with a tolerance picks from the checked-in table: a regenerated table may change the
    // pick (and the pixels) for the same params, so the table is part of such a node's hash.
    t.hashExtra = [](const ParamSet& p, const GraphSettings&, const std::string&, Hasher& h) {
        if (!BlurParams::of(p).picksByTolerance()) return;
        for (const auto& r : filter::kBlurChoiceRows)
            h.str(r.format).f64(r.sigma).str(r.algorithm).f64(r.maxAbsError).f64(r.gpuMsPerMegapixel);
    };
    t.describe = [](const SizeContext& c) -> std::string {
        Size size = c.inputs.empty() || !c.inputs[0] ? c.settings.size : *c.inputs[0];
        return blurRun(BlurParams::of(c.params), c.settings.format, size).note;
    };
    // Regions: exact and linear read the kernel radius around each pixel; the other algorithms
    // (compute passes, the pyramid) read the whole input. Keep scratchSizes in step with gpu().
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) -> Rect {
        const Size in = inputSize(c);
        const BlurParams p = BlurParams::of(c.params);
        const auto a = blurRun(p, c.settings.format, in).algorithm;
        if (a != filter::BlurAlgorithm::Exact && a != filter::BlurAlgorithm::Linear) return Rect::of(in);
        // linear: a bilinear fetch at the last tap touches the texel beyond it (with weight 0,
        // but 0 x an undefined NaN is NaN): one more pixel.
        const int extra = a == filter::BlurAlgorithm::Linear ? 1 : 0;
        return grownRegion(c, r, filter::gaussianKernel(p.sigmaX).radius + extra,
                           filter::gaussianKernel(p.sigmaY).radius + extra);
    };
    t.scratchSizes = [](const SizeContext& c) -> std::vector<ScratchTexture> {
        const Size in = inputSize(c);
        const BlurParams p = BlurParams::of(c.params);
        const double sx = p.sigmaX, sy = p.sigmaY;
        switch (blurRun(p, c.settings.format, in).algorithm) {
            case filter::BlurAlgorithm::Box3: {
                const Size padded{in.width + 2 * filter::box3Widths(sx).padding(),
                                  in.height + 2 * filter::box3Widths(sy).padding()};
                return {{padded, gpu::Format::RGBA32F}, {padded, gpu::Format::RGBA32F}};
            }
            case filter::BlurAlgorithm::Recursive: return {{in, gpu::Format::RGBA32F}};
            case filter::BlurAlgorithm::Pyramid: {
                // Levels 1..k with their margins (filter::pyramidMargins), then two of level k's size.
                std::vector<ScratchTexture> v;
                const filter::Pyramid pl = filter::pyramidPlan(sx, sy, in);
                const std::vector<int> margin = filter::pyramidMargins(pl);
                Size s = in, padded = in;
                for (int k = 1; k <= pl.levels; ++k) {
                    s = filter::halfSize(s);
                    const int m = margin[std::size_t(k)];
                    padded = {s.width + 2 * m, s.height + 2 * m};
                    v.push_back({padded, {}});
                }
                v.push_back({padded, {}});
                v.push_back({padded, {}});
                return v;
            }
            case filter::BlurAlgorithm::Linear:
            case filter::BlurAlgorithm::Exact: break;
        }
        return separableScratch(filter::gaussianKernel(sx), filter::gaussianKernel(sy), in);
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const BlurParams p = BlurParams::of(c.params());
        const double sx = p.sigmaX, sy = p.sigmaY;
        const Boundary b = p.boundary;
        const filter::BlurAlgorithm algorithm = blurRun(p, c.settings().format, c.input(0).size).algorithm;
        switch (algorithm) {
            case filter::BlurAlgorithm::Box3: return filter::box3Passes(c, c.input(0), c.output(), sx, sy, b);
            case filter::BlurAlgorithm::Recursive: return filter::recursivePasses(c, c.input(0), c.output(), sx, sy, b);
            case filter::BlurAlgorithm::Pyramid:
                return pyramidPasses(c, c.input(0), c.output(), filter::pyramidPlan(sx, sy, c.input(0).size), b);
            case filter::BlurAlgorithm::Linear:
            case filter::BlurAlgorithm::Exact: break;
        }
        const bool linear = algorithm == filter::BlurAlgorithm::Linear;
        return separablePasses(c, c.input(0), c.output(), filter::gaussianKernel(sx), filter::gaussianKernel(sy), b,
                               linear);
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const BlurParams p = BlurParams::of(c.params);
        return one(separableReference(*c.inputs[0], filter::gaussianKernel(p.sigmaX), filter::gaussianKernel(p.sigmaY),
                                      p.boundary));
    };
    t.exercise.reach = [](const std::string&) {
        return 7;
    };  // ceil(3 sigma) = 6 for sigma 2, +1 for the linear algorithm (half)
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// box_blur

int axisRadius(const ParamSet& p, const char* axis) {
    auto v = p.getInt(axis);
    return int(v >= 0 ? v : p.getInt("radius"));
}

// box_blur's params, decoded once by every hook.
struct BoxBlurParams {
    int radiusX = 0, radiusY = 0;  // per axis, `radius` where radius_x / radius_y are -1
    Boundary boundary = Boundary::Clamp;

    static BoxBlurParams of(const ParamSet& p) {
        return {axisRadius(p, "radius_x"), axisRadius(p, "radius_y"), boundaryOf(p)};
    }
};

void registerBoxBlur(NodeRegistry& registry) {
    NodeType t;
    t.name = "box_blur";
    t.family = "filter";
    t.description = "Box blur: the mean of a (2r+1) x (2r+1) window, separable (2 passes; keeps input size)";
    t.inputs = {{"in", false, "image to blur (premultiplied RGBA, filtered as is)"}};
    t.params = {
        intParam("radius", 2, 0, filter::kMaxRadius, "half-width in pixels on both axes; 0 = no blur"),
        intParam("radius_x", -1, -1, filter::kMaxRadius, "horizontal radius; -1 = `radius`; 0 = pass through"),
        intParam("radius_y", -1, -1, filter::kMaxRadius, "vertical radius; -1 = `radius`; 0 = pass through"),
        boundaryParam(),
    };
    // Measured (FilterBoxBlur.*, llvmpipe, noise, radii 3 x 1): fp32 max rel 1.3e-7, half 9.3e-4.
    // Each pass sums 2r + 1 terms in fp32: the rounding grows with the window (measured 5.6e-6 at
    // r = 300, the range's edge), so the float bound is max(1e-6, (2r + 1) · 1.2e-8).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 2e-3;
    t.toleranceFor = [](const ParamSet& ps) {
        const BoxBlurParams bp = BoxBlurParams::of(ps);
        const int r = std::max(bp.radiusX, bp.radiusY);
        return NodeType::Tolerance{std::max(1e-6, (2.0 * r + 1) * 1.2e-8), 2e-3};
    };
    t.toleranceNote = "float: max(1e-6, (2r + 1) x 1.2e-8) for the larger radius r (sums of 2r + 1 terms)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const BoxBlurParams bp = BoxBlurParams::of(c.params);
        if (bp.radiusX == 0 && bp.radiusY == 0) return 0;
        return std::nullopt;
    };
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const BoxBlurParams bp = BoxBlurParams::of(c.params);
        return grownRegion(c, r, bp.radiusX, bp.radiusY);
    };
    t.scratchSizes = [](const SizeContext& c) {
        const BoxBlurParams bp = BoxBlurParams::of(c.params);
        return separableScratch(filter::boxKernel(bp.radiusX), filter::boxKernel(bp.radiusY), inputSize(c));
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const BoxBlurParams p = BoxBlurParams::of(c.params());
        return separablePasses(c, c.input(0), c.output(), filter::boxKernel(p.radiusX), filter::boxKernel(p.radiusY),
                               p.boundary, false);
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const BoxBlurParams p = BoxBlurParams::of(c.params);
        return one(
            separableReference(*c.inputs[0], filter::boxKernel(p.radiusX), filter::boxKernel(p.radiusY), p.boundary));
    };
    t.exercise.reach = [](const std::string&) { return 2; };  // radius 2
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// smooth and sharpen: Sokol's repeated SmoothVolume / SharpVolume on images.
//
//   smooth  S = 1/16 [1 2 1; 2 4 2; 1 2 1]             (the binomial, a discrete Gaussian σ² = 1/2)
//   sharpen P = 2δ − S = 1/16 [−1 −2 −1; −2 28 −2; −1 −2 −1]
// Both sum to 1, so means survive (exactly with wrap). P undoes S to first order and boosts the
// highest frequency by 2 per iteration (a Laplacian sharpen [0 −1 0; −1 5 −1; 0 −1 0] would
// boost it by 9 per iteration and blow up within a few of Sokol's "distortions").

Kernel2D smoothKernel() {
    return {3, {1 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 4 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 1 / 16.0}};
}
Kernel2D sharpenKernel() {
    Kernel2D k = smoothKernel();
    for (double& v : k.k) v = -v;
    k.k[4] += 2.0;
    return k;
}

// N passes of k: input → s0 → s1 → s0 … → output (ping-pong); N = 0 copies.
Status iteratePasses(NodeGpuContext& c, const Kernel2D& k, int n, Boundary b) {
    if (n == 0) return copyPass(c, c.input(0), c.output(), "copy");
    gpu::TextureRef ping[2];
    for (int i = 0; i < std::min(n - 1, 2); ++i) {
        auto s = c.scratch(c.output().size);
        if (!s.ok()) return s.error();
        ping[i] = *s;
    }
    gpu::TextureRef from = c.input(0);
    for (int i = 0; i < n; ++i) {
        gpu::TextureRef to = i == n - 1 ? c.output() : ping[i % 2];
        GOUACHE_TRY(pass2D(c, from, to, k, b, "iteration" + std::to_string(i + 1)));
        from = to;
    }
    return {};
}

// Tolerances are per iteration: every pass rounds to the working format again, and the rounding
// of neighbouring pixels is correlated, so N passes of a smoothing kernel do not average it away.
// The bound for N passes follows from the kernel: the error e_N <= ||K||_1 e_(N-1) + d, with d the
// one-pass bound, so e_N <= d (1 + g + ... + g^(N-1)), g = ||K||_1 (the sum of |weights|): N d for
// the smoothing kernel (g = 1), d (2.5^N - 1) / 1.5 for sharpening (g = 2.5: it amplifies earlier
// rounding as it amplifies detail).
void registerIterated(NodeRegistry& registry, const char* name, Kernel2D (*kernel)(), const char* what, double tolFloat,
                      double tolHalf) {
    NodeType t;
    t.name = name;
    t.family = "filter";
    t.description = what;
    t.inputs = {{"in", false, "image (premultiplied RGBA, filtered as is)"}};
    t.params = {
        intParam("iterations", 1, 0, 100,
                 "how many times the 3x3 kernel is applied (Sokol's distortions); 0 = "
                 "pass through"),
        boundaryParam(),
    };
    t.toleranceFloat = tolFloat;
    t.toleranceHalf = tolHalf;
    double gain = 0;
    for (double w : kernel().k) gain += std::abs(w);
    t.toleranceFor = [tolFloat, tolHalf, gain](const ParamSet& ps) {
        const int n = int(std::max<std::int64_t>(1, ps.getInt("iterations")));
        double growth = 0, power = 1;  // 1 + g + ... + g^(n-1)
        for (int i = 0; i < n; ++i, power *= gain) growth += power;
        return NodeType::Tolerance{tolFloat * growth, tolHalf * growth};
    };
    t.toleranceNote = gain <= 1 + 1e-12 ? "per iteration: N iterations, N times it"
                                        : "per iteration: N iterations, (1 + g + ... + g^(N-1)) times it, g = " +
                                              std::to_string(gain).substr(0, 3) + " (the kernel's sum of |weights|)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (c.params.getInt("iterations") == 0) return 0;
        return std::nullopt;
    };
    // N 3x3 passes read N pixels around; ping-pong scratch as iteratePasses.
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const int n = int(c.params.getInt("iterations"));
        return grownRegion(c, r, n, n);
    };
    t.scratchSizes = [](const SizeContext& c) {
        const int n = int(c.params.getInt("iterations"));
        return std::vector<ScratchTexture>(std::size_t(std::clamp(n - 1, 0, 2)), ScratchTexture{inputSize(c), {}});
    };
    t.gpu = [kernel](NodeGpuContext& c) -> Status {
        return iteratePasses(c, kernel(), int(c.params().getInt("iterations")), boundaryOf(c.params()));
    };
    t.cpu = [kernel](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        ImageD img = *c.inputs[0];
        for (std::int64_t i = 0; i < c.params.getInt("iterations"); ++i)
            img = filter::convolve2D(img, kernel(), boundaryOf(c.params));
        return one(std::move(img));
    };
    t.exercise.reach = [](const std::string&) { return 1; };  // a 3×3 kernel, once at the default iterations
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// unsharp_mask: out = in + amount·(in − blur(in)) where the difference passes the threshold.
//   threshold_mode channel:   per channel c (alpha included), d_c = in_c − blur_c is added
//                             (× amount) where |d_c| > threshold.
//   threshold_mode luminance: the whole difference vector (RGBA) is added where the Rec. 709
//                             luminance of d, |0.2126 d_r + 0.7152 d_g + 0.0722 d_b|, > threshold
//                             — colour and alpha stay together, so premultiplied stays coherent.
// The blur is the exact Gaussian of `blur` (sigma = radius) with the same boundary rule.

const char* kUnsharpGlsl = R"(
uniform sampler2D u_src;
uniform sampler2D u_blur;
uniform float u_amount;
uniform float u_threshold;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 a = texelFetch(u_src, p, 0);
    vec4 d = a - texelFetch(u_blur, p, 0);
#if LUMINANCE
    float y = dot(d.rgb, vec3(0.2126, 0.7152, 0.0722));
    o_color = abs(y) > u_threshold ? a + u_amount * d : a;
#else
    o_color = a + u_amount * d * vec4(greaterThan(abs(d), vec4(u_threshold)));
#endif
}
)";

// unsharp_mask's params, decoded once by every hook.
struct UnsharpParams {
    double radius = 0, amount = 0,
           threshold = 0;    // the blur's sigma; the difference's gain; differences up to it are left alone
    bool luminance = false;  // threshold_mode luminance (else per channel)
    Boundary boundary = Boundary::Clamp;

    static UnsharpParams of(const ParamSet& p) {
        return {p.getFloat("radius"), p.getFloat("amount"), p.getFloat("threshold"),
                p.getString("threshold_mode") == "luminance", boundaryOf(p)};
    }
};

void registerUnsharpMask(NodeRegistry& registry) {
    NodeType t;
    t.name = "unsharp_mask";
    t.family = "filter";
    t.description = "Unsharp mask: in + amount x (in - gaussian(in)) where |in - gaussian| > threshold (3 passes)";
    t.inputs = {{"in", false, "image to sharpen (premultiplied RGBA)"}};
    t.params = {
        floatParam("amount", 1.0, 0.0, 100.0, "how much of the difference to add back"),
        floatParam("radius", 2.0, 0.0, filter::kMaxSigma, "sigma of the Gaussian blur, in pixels; 0 = no effect"),
        floatParam("threshold", 0.0, 0.0, 1e6, "differences of at most this size are left alone"),
        enumParam("threshold_mode", "channel", {"channel", "luminance"},
                  "channel = each channel's difference tested on its own; luminance = the Rec.709 luminance of "
                  "the difference decides for all four channels"),
        boundaryParam(),
    };
    // Measured (FilterUnsharpMask.*, llvmpipe, noise, amount 1.5 and 2): fp32 max rel 2.7e-7, half
    // 1.9e-3 (the output adds amount × a half-rounded difference to the half-rounded input).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 3e-3;
    // amount multiplies the difference's error (measured at amount 100, the range's edge: fp32
    // 6.8e-6, half 0.062).
    t.toleranceFor = [](const ParamSet& ps) {
        const double k = std::max(1.0, 0.25 * UnsharpParams::of(ps).amount);
        return NodeType::Tolerance{1e-6 * k, 3e-3 * k};
    };
    t.toleranceNote = "times max(1, amount / 4) (the amount scales the difference's error)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const UnsharpParams p = UnsharpParams::of(c.params);
        if (p.amount == 0 || p.radius == 0) return 0;
        return std::nullopt;
    };
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const int k = filter::gaussianKernel(UnsharpParams::of(c.params).radius).radius;
        return grownRegion(c, r, k, k);
    };
    t.scratchSizes = [](const SizeContext& c) -> std::vector<ScratchTexture> {
        Kernel1D k = filter::gaussianKernel(UnsharpParams::of(c.params).radius);
        if (k.identity()) return {};
        auto v = separableScratch(k, k, inputSize(c));
        v.insert(v.begin(), ScratchTexture{inputSize(c), {}});  // `blurred`, then the separable's own
        return v;
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const UnsharpParams p = UnsharpParams::of(c.params());
        Kernel1D k = filter::gaussianKernel(p.radius);
        if (k.identity()) return copyPass(c, c.input(0), c.output(), "copy");
        auto blurred = c.scratch(c.output().size);
        if (!blurred.ok()) return blurred.error();
        GOUACHE_TRY(separablePasses(c, c.input(0), *blurred, k, k, p.boundary, false));
        gpu::PassDesc pass;
        pass.label = "combine";
        pass.fragmentSource = std::string("#define LUMINANCE ") + (p.luminance ? "1" : "0") + "\n" + kUnsharpGlsl;
        pass.samplers = {{"u_src", c.input(0)}, {"u_blur", *blurred}};
        pass.uniforms = {gpu::Uniform::scalar("u_amount", p.amount), gpu::Uniform::scalar("u_threshold", p.threshold)};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const UnsharpParams p = UnsharpParams::of(c.params);
        const ImageD& in = *c.inputs[0];
        Kernel1D k = filter::gaussianKernel(p.radius);
        ImageD blurred = separableReference(in, k, k, p.boundary);
        const double amount = p.amount, threshold = p.threshold;
        const bool luminance = p.luminance;
        ImageD out = in;
        for (std::size_t i = 0; i < in.pixels.size(); i += 4) {
            double d[4];
            for (int ch = 0; ch < 4; ++ch) d[ch] = in.pixels[i + ch] - blurred.pixels[i + ch];
            double y = 0.2126 * d[0] + 0.7152 * d[1] + 0.0722 * d[2];
            for (int ch = 0; ch < 4; ++ch)
                if (luminance ? std::abs(y) > threshold : std::abs(d[ch]) > threshold)
                    out.pixels[i + ch] += amount * d[ch];
        }
        return one(std::move(out));
    };
    t.exercise.reach = [](const std::string&) { return 6; };  // the blur of radius ceil(3 sigma) for sigma 2
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// convolve
//   kernel   the `kernel` param's numbers, or the `kernel` input: an image whose chosen channel is
//            the kernel, Jargstorff's kernel sampled from a texture (row 0 = the top row, odd
//            width and height up to 15, rectangular allowed; its values are read on the GPU, so it
//            always runs as one 2-D pass, and `normalize` divides by their sum there — a kernel
//            image summing to 0 is applied as it is).
//   sampling exact = one fetch per tap; linear (rank-1 param kernels) = Jargstorff's linear
//            sampling in each 1-D pass: two neighbouring taps of the same sign become one bilinear
//            fetch between them at offset i + w_{i+1}/(w_i + w_{i+1}) with weight w_i + w_{i+1}, a
//            tap next to one of the other sign (or to a 0) stays a fetch of its own on its texel
//            centre, and 0 taps are skipped. The symmetric blur's version is in linearTaps.

Result<Kernel2D> kernelOf(const ParamSet& p) {
    return filter::parseKernel(p.getString("kernel"), int(p.getInt("size")), p.getBool("normalize"));
}

constexpr int kMaxLinearKernelTaps = filter::kMaxKernelSize;  // at worst one fetch per tap
const std::string kPassGeneralLinearGlsl = R"(
uniform sampler2D u_src;
uniform vec2 u_step;   // one texel along the axis, in uv
uniform int u_taps;
uniform float u_off[)" + std::to_string(kMaxLinearKernelTaps) +
                                           R"(];
uniform float u_wt[)" + std::to_string(kMaxLinearKernelTaps) +
                                           R"(];
void main() {
    vec2 uv = gl_FragCoord.xy / vec2(textureSize(u_src, 0));
    vec4 sum = vec4(0.0);
    for (int i = 0; i < u_taps; ++i) sum += texture(u_src, uv + u_step * u_off[i]) * u_wt[i];
    o_color = sum;
}
)";

// A kernel image's taps, fetched beside the pixels they weigh.
const char* kPassImageKernelGlsl = R"(
uniform sampler2D u_kernel;
uniform int u_channel;  // 0..3, 4 = Rec. 709 luminance
uniform int u_normalize;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 n = textureSize(u_kernel, 0);
    ivec2 r = n / 2;
    vec4 sum = vec4(0.0);
    float ks = 0.0;
    for (int j = 0; j < n.y; ++j)
        for (int i = 0; i < n.x; ++i) {
            vec4 t = texelFetch(u_kernel, ivec2(i, j), 0);
            float k = u_channel == 4 ? dot(t.rgb, vec3(0.2126, 0.7152, 0.0722)) : t[u_channel];
            sum += src(p + ivec2(i, j) - r) * k;
            ks += k;
        }
    o_color = (u_normalize != 0 && ks != 0.0) ? sum / ks : sum;
}
)";

struct GeneralLinearTaps {
    std::vector<double> offset, weight;
};

GeneralLinearTaps generalLinearTaps(const Kernel1D& k) {
    GeneralLinearTaps t;
    const int r = k.radius;
    for (int i = -r; i <= r;) {
        const double a = k.w[std::size_t(i + r)];
        const double b = i < r ? k.w[std::size_t(i + 1 + r)] : 0.0;
        if (a == 0.0) {
            ++i;
            continue;
        }
        if (b != 0.0 && (a > 0) == (b > 0)) {
            t.offset.push_back(i + b / (a + b));
            t.weight.push_back(a + b);
            i += 2;
        } else {
            t.offset.push_back(i);
            t.weight.push_back(a);
            ++i;
        }
    }
    return t;
}

Status passGeneralLinear(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const Kernel1D& k, int axis,
                         Boundary b, const std::string& label) {
    const GeneralLinearTaps t = generalLinearTaps(k);
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = kPassGeneralLinearGlsl;
    pass.samplers = {{"u_src", from, gpu::Filter::Linear, filter::samplerWrap(b)}};
    pass.uniforms = {
        gpu::Uniform::vec2("u_step", axis == 0 ? 1.0 / from.size.width : 0.0, axis == 1 ? 1.0 / from.size.height : 0.0),
        gpu::Uniform::integer("u_taps", int(t.offset.size())), gpu::Uniform::floats("u_off", toFloats(t.offset)),
        gpu::Uniform::floats("u_wt", toFloats(t.weight))};
    pass.target = to;
    return c.runPass(std::move(pass));
}

constexpr std::size_t kKernelPort = 1;

const std::vector<std::string>& kernelChannelNames() {
    static const std::vector<std::string> names{"red", "green", "blue", "alpha", "luminance"};
    return names;
}

// convolve's params, decoded once by every hook; the kernel input's size comes from the context.
struct ConvolveParams {
    Result<Kernel2D> kernel = Kernel2D{};  // the param kernel (checked even when the input replaces it)
    bool linear = false;
    bool normalize = false;
    int channel = 0;
    Boundary boundary = Boundary::Clamp;

    static ConvolveParams of(const ParamSet& p) {
        ConvolveParams c;
        c.kernel = kernelOf(p);
        c.linear = p.getString("sampling") == "linear";
        c.normalize = p.getBool("normalize");
        const auto& n = kernelChannelNames();
        c.channel = int(std::find(n.begin(), n.end(), p.getString("kernel_channel")) - n.begin());
        c.boundary = boundaryOf(p);
        return c;
    }
};

std::optional<Size> kernelImageSize(const SizeContext& c) {
    return c.inputs.size() > kKernelPort ? c.inputs[kKernelPort] : std::nullopt;
}

// The separable factors the GPU runs for param kernels (none for a kernel image).
std::optional<std::pair<Kernel1D, Kernel1D>> separableFactors(const SizeContext& c) {
    if (kernelImageSize(c)) return std::nullopt;
    auto k = kernelOf(c.params);
    if (!k.ok()) return std::nullopt;
    return filter::separate(*k);
}

void registerConvolve(NodeRegistry& registry) {
    NodeType t;
    t.name = "convolve";
    t.family = "filter";
    t.description =
        "A general odd-sized kernel (up to 15x15) from numbers or from an image; rank-1 kernels run as 2 separable "
        "passes (exact or linear sampling), others as one 2-D pass (keeps input size)";
    t.inputs = {{"in", false, "image to filter (premultiplied RGBA, filtered as is)"},
                {"kernel", true,
                 "optional kernel image (odd width and height up to 15, row 0 = top): its kernel_channel replaces "
                 "the kernel param"}};
    t.params = {
        intParam("size", 0, 0, filter::kMaxKernelSize,
                 "kernel width = height, odd (1, 3, ..., 15); 0 = from the count of numbers (an odd square)"),
        stringParam("kernel", "0 0 0  0 1 0  0 0 0",
                    "size x size numbers separated by spaces, commas or semicolons, row by row, first row = top. "
                    "Applied as a correlation: entry (row j, col i) weighs the pixel at (x + i - r, y + j - r)"),
        boolParam("normalize", false,
                  "divide the kernel by the sum of its numbers (an error when they sum to 0; a kernel image summing "
                  "to 0 is applied as it is)"),
        enumParam("sampling", "exact", {"exact", "linear"},
                  "separable kernels: exact = one fetch per tap; linear = neighbouring taps of one sign merged into "
                  "one bilinear fetch (Jargstorff's linear sampling; fewer fetches, exact where the hardware's "
                  "filter weights are)"),
        enumParam("kernel_channel", "red", kernelChannelNames(), "the kernel input's channel that holds the kernel"),
        boundaryParam(),
    };
    // Measured (FilterConvolve.*, llvmpipe, noise, 3x3 and 5x5 kernels with sum |k| up to 14):
    // fp32 max rel 3.8e-7, half 2.5e-3. The half error grows with sum |k| (each half-rounded input
    // carries up to 2^-12 relative: bound ~ 2.4e-4 · sum |k|). Separable runs agree with the 2-D
    // reference within the same figures (the rank-1 test's 1e-6 residual is below them); so do
    // kernel images (FilterConvolve.KernelFromAnImage, up to 15x9: fp32 3.8e-7, half 2.0e-3).
    // Linear sampling on llvmpipe, whose bilinear weights are exact, measured fp32 8.6e-6 (64x48,
    // kernels with sum |k| to 81): a merged fetch sits at a normalised coordinate, rounded to
    // 2^-24 of the image's side. On hardware with 8-bit filter fractions it adds up to 2^-8 of
    // each merged weight per pass (Kernels.h): the linear bound below, which covers both.
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 4e-3;
    t.toleranceFor = [](const ParamSet& ps) -> NodeType::Tolerance {
        const ConvolveParams p = ConvolveParams::of(ps);
        NodeType::Tolerance tol{1e-6, 4e-3};
        if (!p.linear || !p.kernel.ok()) return tol;
        auto sep = filter::separate(*p.kernel);
        if (!sep) return tol;
        double merged = 0;
        for (const Kernel1D* k : {&sep->first, &sep->second}) {
            const GeneralLinearTaps taps = generalLinearTaps(*k);
            for (std::size_t i = 0; i < taps.offset.size(); ++i)
                if (taps.offset[i] != std::round(taps.offset[i])) merged += std::abs(taps.weight[i]);
        }
        tol.fp32 += filter::kLinearFractionStep * merged;
        tol.fp16 += filter::kLinearFractionStep * merged;
        return tol;
    };
    t.toleranceNote = "sampling linear: plus 2^-8·Σ|merged weights| over both passes (hardware filter fractions)";
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto k = kernelOf(c.params);
        if (!k.ok()) return Error(k.error()).about("kernel");
        if (auto ks = kernelImageSize(c)) {
            if (ks->width % 2 == 0 || ks->height % 2 == 0 || ks->width > filter::kMaxKernelSize ||
                ks->height > filter::kMaxKernelSize) {
                Error e(ErrorKind::InvalidGraph, "a kernel image must have odd sides up to " +
                                                     std::to_string(filter::kMaxKernelSize) + ", found " +
                                                     std::to_string(ks->width) + "x" + std::to_string(ks->height));
                e.param = "/inputs/kernel";
                return e;
            }
        }
        return std::vector<Size>{c.inputs[0].value()};
    };
    // The identity kernel (a lone 1 in the centre) forwards its input.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (kernelImageSize(c)) return std::nullopt;
        auto k = kernelOf(c.params);
        if (!k.ok()) return std::nullopt;
        for (std::size_t i = 0; i < k->k.size(); ++i)
            if (k->k[i] != (i == k->k.size() / 2 ? 1.0 : 0.0)) return std::nullopt;
        return 0;
    };
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) {
        if (auto ks = kernelImageSize(c)) {
            if (port == int(kKernelPort)) return Rect::of(*ks);
            return grownRegion(c, r, ks->width / 2, ks->height / 2);
        }
        auto k = kernelOf(c.params);
        // linear: a bilinear fetch touches a 2x2 block, so a tap on a texel centre reads its
        // neighbour after it with weight 0 (but 0 x an undefined NaN is NaN), along the pass (the
        // last tap) and across it; the two passes chained: two more pixels.
        const int extra = ConvolveParams::of(c.params).linear && separableFactors(c) ? 2 : 0;
        const int radius = (k.ok() ? k->size / 2 : 0) + extra;
        return grownRegion(c, r, radius, radius);
    };
    t.scratchSizes = [](const SizeContext& c) -> std::vector<ScratchTexture> {
        if (separableFactors(c)) return {{inputSize(c), {}}};
        return {};
    };
    t.describe = [](const SizeContext& c) -> std::string {
        if (auto ks = kernelImageSize(c))
            return std::to_string(ks->width) + "x" + std::to_string(ks->height) + " kernel image: one 2-D pass";
        if (separableFactors(c))
            return std::string("rank 1: two 1-D passes, ") +
                   (ConvolveParams::of(c.params).linear ? "linear sampling" : "exact taps");
        return "one 2-D pass";
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const ConvolveParams p = ConvolveParams::of(c.params());
        if (!p.kernel.ok()) return p.kernel.error();
        const Boundary b = p.boundary;
        if (c.hasInput(kKernelPort)) {
            gpu::PassDesc pass;
            pass.label = "2d kernel image";
            pass.fragmentSource = withFetch(b, kPassImageKernelGlsl);
            pass.samplers = {{"u_src", c.input(0)}, {"u_kernel", c.input(kKernelPort)}};
            pass.uniforms = {gpu::Uniform::integer("u_channel", p.channel),
                             gpu::Uniform::integer("u_normalize", p.normalize ? 1 : 0)};
            pass.target = c.output();
            return c.runPass(std::move(pass));
        }
        if (auto sep = filter::separate(*p.kernel)) {
            // Two passes, always (even when a factor is trivial), so pass counts say what ran.
            auto tmp = c.scratch(c.output().size);
            if (!tmp.ok()) return tmp.error();
            if (p.linear) {
                GOUACHE_TRY(passGeneralLinear(c, c.input(0), *tmp, sep->first, 0, b, "horizontal linear"));
                return passGeneralLinear(c, *tmp, c.output(), sep->second, 1, b, "vertical linear");
            }
            GOUACHE_TRY(pass1D(c, c.input(0), *tmp, sep->first, 0, b, "horizontal"));
            return pass1D(c, *tmp, c.output(), sep->second, 1, b, "vertical");
        }
        return pass2D(c, c.input(0), c.output(), *p.kernel, b, "2d");
    };
    // The reference: a direct 2-D correlation in double with the whole kernel, never separated or
    // merged; a kernel image's taps are read from it in double.
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ConvolveParams p = ConvolveParams::of(c.params);
        if (!p.kernel.ok()) return p.kernel.error();
        const ImageD* kimg = c.inputs.size() > kKernelPort ? c.inputs[kKernelPort] : nullptr;
        if (!kimg) return one(filter::convolve2D(*c.inputs[0], *p.kernel, p.boundary));
        const ImageD& in = *c.inputs[0];
        const int kw = kimg->width, kh = kimg->height, rx = kw / 2, ry = kh / 2;
        std::vector<double> k(std::size_t(kw) * kh);
        double ks = 0;
        for (int j = 0; j < kh; ++j)
            for (int i = 0; i < kw; ++i) {
                const double* t = kimg->at(i, j);
                const double v = p.channel == 4 ? 0.2126 * t[0] + 0.7152 * t[1] + 0.0722 * t[2] : t[p.channel];
                k[std::size_t(j) * kw + i] = v;
                ks += v;
            }
        const double scale = p.normalize && ks != 0.0 ? 1.0 / ks : 1.0;
        ImageD out(in.width, in.height);
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x) {
                double s[4] = {0, 0, 0, 0};
                for (int j = 0; j < kh; ++j)
                    for (int i = 0; i < kw; ++i) {
                        double v[4];
                        filter::sampleAt(in, x + i - rx, y + j - ry, p.boundary, v);
                        for (int ch = 0; ch < 4; ++ch) s[ch] += k[std::size_t(j) * kw + i] * v[ch];
                    }
                for (int ch = 0; ch < 4; ++ch) out.at(x, y)[ch] = s[ch] * scale;
            }
        return one(std::move(out));
    };
    t.exercise.params = {{"kernel", std::string("0 -1 0  -1 5 -1  0 -1 0")}};
    // The 3×3 kernel above, or a 3×3 kernel image (what the registry suites connect); a bad
    // value in the kernel reaches every pixel.
    t.exercise.reach = [](const std::string& port) { return port == "kernel" ? -1 : 1; };
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// edge_detect
//   gradient: Jargstorff's central differences e = |in(x+1,y) − in(x−1,y)| + |in(x,y+1) − in(x,y−1)|
//             per colour channel. (Jargstorff's shader subtracts vdeltav in its u term — a typo; the
//             intent, both terms along their own axis, is what runs here.) No ½ factor, as in Jargstorff's.
//             His vdeltaU / vdeltaV, the offsets of the taps, are `step` pixels along each axis
//             (his shader takes one texel; a larger step finds broader edges and skips fine ones).
//   sobel:    gx = [−1 0 1; −2 0 2; −1 0 1] ⋆ in, gy = its transpose, e = sqrt(gx² + gy²) per channel,
//             its taps `step` pixels apart.
// out.rgb = scale · e on the premultiplied colour; out.a = 1 (alpha "one": an opaque edge map), the
// input's alpha ("keep": rgb may then exceed alpha, i.e. it is no longer a valid premultiplied
// colour — composite it with care) or 0 ("zero": premultiplied light with no coverage, which
// `over` adds to its background — a glow).

const char* kEdgeGlsl = R"(
uniform float u_scale;
uniform int u_step;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 du = ivec2(u_step, 0), dv = ivec2(0, u_step);
#if SOBEL
    vec4 tl = src(p - du - dv), t = src(p - dv), tr = src(p + du - dv);
    vec4 l = src(p - du), r = src(p + du);
    vec4 bl = src(p - du + dv), b = src(p + dv), br = src(p + du + dv);
    vec3 gx = ((tr + 2.0 * r + br) - (tl + 2.0 * l + bl)).rgb;
    vec3 gy = ((bl + 2.0 * b + br) - (tl + 2.0 * t + tr)).rgb;
    vec3 e = sqrt(gx * gx + gy * gy);
#else
    vec3 e = abs((src(p + du) - src(p - du)).rgb) + abs((src(p + dv) - src(p - dv)).rgb);
#endif
    o_color = vec4(u_scale * e, ALPHA == 1 ? texelFetch(u_src, p, 0).a : float(ALPHA == 0));
}
)";

// ALPHA in the shader: 0 one, 1 keep, 2 zero.
// edge_detect's params, decoded once by both hooks.
struct EdgeParams {
    bool sobel = false;  // mode sobel, else gradient
    std::string alpha;   // the output's alpha: "one", "keep" (the input's) or "zero"
    double scale = 1;
    Boundary boundary = Boundary::Clamp;
    int step = 1;  // Jargstorff's vdeltaU / vdeltaV, in pixels

    static EdgeParams of(const ParamSet& p) {
        return {p.getString("mode") == "sobel", p.getString("alpha"), p.getFloat("scale"), boundaryOf(p),
                int(p.getInt("step"))};
    }
    const char* alphaCode() const { return alpha == "keep" ? "1" : alpha == "zero" ? "2" : "0"; }
};

void registerEdgeDetect(NodeRegistry& registry) {
    NodeType t;
    t.name = "edge_detect";
    t.family = "filter";
    t.description = "Edge magnitude per colour channel: Jargstorff's |du|+|dv| gradient or Sobel (keeps input size)";
    t.inputs = {{"in", false, "image (premultiplied RGBA)"}};
    t.params = {
        enumParam("mode", "gradient", {"gradient", "sobel"},
                  "gradient = |in(x+1)-in(x-1)| + |in(y+1)-in(y-1)|; sobel = sqrt(gx^2 + gy^2) of the 3x3 Sobel "
                  "kernels"),
        enumParam("alpha", "one", {"one", "keep", "zero"},
                  "output alpha: one = opaque edge map; keep = the input's alpha; zero = additive light (over adds "
                  "it to the background)"),
        floatParam("scale", 1.0, 0.0, 1000.0, "multiplies the edge magnitude"),
        intParam("step", 1, 1, 64,
                 "pixels between a tap and the centre along each axis (Jargstorff's vdeltaU, vdeltaV: one texel in "
                 "his shader); larger steps find broader edges"),
        boundaryParam(),
    };
    // Measured (FilterEdgeDetect.*, llvmpipe, noise, both modes): fp32 max rel 3.2e-7, half 1.9e-3
    // (the rounding of up to 8 half inputs enters the differences).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 3e-3;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const int s = EdgeParams::of(c.params).step;
        return grownRegion(c, r, s, s);
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const EdgeParams p = EdgeParams::of(c.params());
        std::string defs =
            std::string("#define SOBEL ") + (p.sobel ? "1" : "0") + "\n#define ALPHA " + p.alphaCode() + "\n";
        gpu::PassDesc pass;
        pass.label = "edges";
        pass.fragmentSource = defs + withFetch(p.boundary, kEdgeGlsl);
        pass.samplers = {{"u_src", c.input(0)}};
        pass.uniforms = {gpu::Uniform::scalar("u_scale", p.scale), gpu::Uniform::integer("u_step", p.step)};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const EdgeParams p = EdgeParams::of(c.params);
        const int h = p.step;
        const ImageD& in = *c.inputs[0];
        const Boundary b = p.boundary;
        const bool sobel = p.sobel;
        const std::string alpha = p.alpha;
        const double scale = p.scale;
        ImageD out(in.width, in.height);
        auto px = [&](int x, int y, int ch) {
            double v[4];
            filter::sampleAt(in, x, y, b, v);
            return v[ch];
        };
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x) {
                double* o = out.at(x, y);
                for (int ch = 0; ch < 3; ++ch) {
                    double e;
                    if (sobel) {
                        double gx = 0, gy = 0;
                        for (int d = -h; d <= h; d += h) {
                            double w = d == 0 ? 2.0 : 1.0;
                            gx += w * (px(x + h, y + d, ch) - px(x - h, y + d, ch));
                            gy += w * (px(x + d, y + h, ch) - px(x + d, y - h, ch));
                        }
                        e = std::sqrt(gx * gx + gy * gy);
                    } else {
                        e = std::abs(px(x + h, y, ch) - px(x - h, y, ch)) +
                            std::abs(px(x, y + h, ch) - px(x, y - h, ch));
                    }
                    o[ch] = scale * e;
                }
                o[3] = alpha == "keep" ? in.at(x, y)[3] : alpha == "one" ? 1.0 : 0.0;
            }
        return one(std::move(out));
    };
    t.exercise.reach = [](const std::string&) { return 1; };  // a 3×3 kernel
    registry.add(std::move(t));
}

}  // namespace

void registerMorphologyNodes(NodeRegistry& registry);  // nodes/filter/Morphology.cpp: dilate, erode, median
void registerVectorBlurNode(NodeRegistry& registry);   // nodes/filter/VectorBlur.cpp
void registerDefocusNode(NodeRegistry& registry);      // nodes/filter/Defocus.cpp: z_defocus

void registerFilterNodes(NodeRegistry& registry) {
    registerBlur(registry);
    registerBoxBlur(registry);
    // Measured (FilterSmooth.*, llvmpipe, noise): fp32 max rel 1.1e-7 / 1.3e-7 / 1.2e-7 after 1 / 4 /
    // 16 iterations (fp32 rounding stays put); half 7.3e-4 / 1.5e-3 / 4.1e-3 (grows ~ N·2^-12).
    registerIterated(registry, "smooth", smoothKernel,
                     "Applies the 3x3 binomial 1/16 [1 2 1; 2 4 2; 1 2 1] N times, one pass each (Jargstorff's "
                     "SmoothVolume; keeps input size; tolerance per iteration)",
                     1e-6, 1e-3);
    // Measured (FilterSharpen.*, llvmpipe, noise): fp32 2.0e-7 / 7.2e-7, half 1.7e-3 / 4.1e-3 after
    // 1 / 3 iterations (sharpening also amplifies earlier rounding, by up to 2 per iteration).
    registerIterated(
        registry, "sharpen", sharpenKernel,
        "Applies the 3x3 sharpening kernel 2 delta - smooth = 1/16 [-1 -2 -1; -2 28 -2; -1 -2 -1] N times, "
        "one pass each (Sokol's SharpVolume; keeps input size; tolerance per iteration)",
        1e-6, 2.5e-3);
    registerUnsharpMask(registry);
    registerConvolve(registry);
    registerEdgeDetect(registry);
    registerMorphologyNodes(registry);
    registerVectorBlurNode(registry);
    registerDefocusNode(registry);
}

}  // namespace gouache
