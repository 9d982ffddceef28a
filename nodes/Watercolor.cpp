// The watercolor family: `watercolor`, the layered shading of Sokol's "Non-photorealistic Volume
// Rendering in Watercolor" (after Lum & Ma 2001, Curtis et al. 1997) as a compositing node.
//
// Sokol's algorithm, per pixel, with its own names:
//   if (perlin)  vol2 = noise, smoothed / sharpened perlin_distortions times   (upstream, in the graph)
//   if (unlit)   SmoothVolume(vol) unlit_distortions times                      (inside this node)
//   color  = transfunc[pixval]·diffthick·(1 − de)                               if (diffuse)
//   color += transfunc[pixval]·unlitthick·(1 − am)                              if (unlit)
//   color += transfunc[vol2]·(unlitthick·(1 − am)·gain + diffthick·(1 − de)·bias)   if (perlin)
//   InverseImageColor:  out = 1 − color
// with transfunc = T (the pigment transfer function), de = Il (diffuse-light colour), am = Ia
// (ambient colour).
//
// Thicknesses — Lum & Ma's inverted subtractive lighting model, as Sokol summarises it ("the
// layer thickness distribution [is calculated] using an inverted subtractive lighting model").
// A lighting model adds light to black: I = Ia·ka + Il·kd·(N·L). Watercolour works the other way:
// the paper is white and every layer of pigment takes light away, so the model is inverted —
// paint goes where light is missing, in proportion to how much is missing, and each layer's
// pigment is filtered by the inverse (1 − colour) of the light it stands for:
//   - the diffuse layer renders the lit shape: thick paint where the diffuse light is dark,
//     none where it is fully lit. With the shading input as the diffuse intensity,
//         diffthick = α · (1 − I_d)            I_d = clamp(s / α, 0, 1)  (straight shading value)
//     α = clamp(shading alpha, 0, 1) is the coverage (premultiplied input: the object is where
//     alpha is), s the chosen channel (Rec.709 luminance by default) of the premultiplied colour.
//     Where α = 0 there is no paint: diffthick = 0.
//   - the unlit wash is the ambient term inverted: light reaches the whole object equally, so the
//     wash is a uniform layer over it, of thickness equal to the coverage of the "volume" after
//     SmoothVolume N times (Sokol: "the more smoothing the more feathered the edges"):
//         unlitthick = clamp(α_N, 0, 1)        (α_N = alpha of the shading smoothed N times)
//   - pixval, the value the transfer function colours, is the shading value v = I_d. The unlit
//     wash is the smoothed volume, so its pigment comes from the smoothed shading, un-premultiplied
//     (pigment and water spread together, the wash's colour bleeding past the edge with it):
//         v_u = clamp(s_N / α_N, 0, 1)         (0 where α_N = 0); v_u = v when N = 0.
//     So unlit_distortions changes only the terms with unlitthick in them (the unlit term and the
//     gain half of the perlin term); diffuse and the bias half never see the smoothing.
// Sokol computes both thicknesses for every pixel whatever is switched on: the switches gate
// their terms only (the perlin term uses diffthick with diffuse off), and with unlit off nothing
// is smoothed (Sokol smooths the volume only `if (unlit)`), so unlitthick = α there.
//
// Colours:
//   T[v]  the pigment transfer function: the `transfer` input (a 1-D LUT image, RGB of its top
//         row, linear interpolation between texel centres with u = v: texel i sits at
//         v = (i + 0.5)/W, clamped to the end texels beyond — exactly the `ramp` whose stops are at
//         the texel centres), else the `ramp` param (stops (v, r, g, b) sorted by v, linear
//         between stops, the end colours beyond them). T is what a unit layer takes away from
//         white paper (its absorbance, in Sokol's inverted colour space): a unit layer under
//         black light looks 1 − T, so a blue paint has T ≈ (0.8, 0.5, 0.2).
//   Il, Ia  the diffuse-light and ambient colours (RGB; alpha ignored): brighter light, less
//         paint; a warm light leaves less red absorbed, i.e. a warmer painting.
//   noise n (vol2): Rec.709 luminance of the `noise` input's RGB as stored, clamped to [0, 1];
//         the noise is placed at the top-left, and where it does not reach there is no perlin
//         layer (its term is 0; likewise with perlin on and no noise connected).
//
// Output: the shading input's size; out.rgb = clamp(1 − color, 0, 1) per channel (paint cannot
// be darker than black nor lighter than the paper), alpha 1: the node paints an opaque sheet of
// paper, white where there is no paint. Stack sheets with `blend` mode multiply (glazes).
//
// Passes: unlit on and N > 0: N passes of the filter family's SmoothVolume, the 3x3 binomial
// 1/16 [1 2 1; 2 4 2; 1 2 1] (nodes/filter/Filter.cpp `smooth`, the same boundary rules, reference
// filter::convolve2D in double) on the premultiplied shading, ping-ponging through scratch
// textures; then one combine pass.
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/filter/Kernels.h"

namespace gouache {

namespace {

using filter::Boundary;

constexpr int kMaxStops = 64;  // the shader's uniform array

// A single-pigment ramp (an indigo-to-cerulean blue): deep, dense pigment in the darks, a
// lighter, cooler blue in the lights. As absorbances: 1 − T is the colour a unit layer shows.
const std::vector<double> kDefaultRamp{0.0, 0.88, 0.72, 0.30,  //
                                       0.5, 0.78, 0.52, 0.16,  //
                                       1.0, 0.60, 0.32, 0.06};

std::optional<std::string> checkRamp(const ParamValue& value) {
    const auto& v = std::get<std::vector<double>>(value);
    const std::size_t n = v.size() / 4;
    if (n == 0) return std::string("the ramp needs at least one stop (v, r, g, b)");
    if (n > std::size_t(kMaxStops))
        return "the ramp has " + std::to_string(n) + " stops; at most " + std::to_string(kMaxStops);
    for (std::size_t i = 0; i < n; ++i) {
        if (v[4 * i] > 1.0)
            return "stop " + std::to_string(i + 1) + ": v = " + std::to_string(v[4 * i]) + " is outside [0, 1]";
        if (i > 0 && v[4 * i] < v[4 * (i - 1)])
            return "stop " + std::to_string(i + 1) + ": stops must be sorted by v (found " + std::to_string(v[4 * i]) +
                   " after " + std::to_string(v[4 * (i - 1)]) + ")";
    }
    return std::nullopt;
}

enum class Channel { Luminance, Red, Green, Blue };

Channel channelOf(const ParamSet& p) {
    const std::string& s = p.getString("channel");
    if (s == "red") return Channel::Red;
    if (s == "green") return Channel::Green;
    if (s == "blue") return Channel::Blue;
    return Channel::Luminance;
}

Boundary boundaryOf(const ParamSet& p) { return filter::parseBoundary(p.getString("boundary")); }

// watercolor's params, decoded once by every hook (the GPU passes and the reference alike).
struct WatercolorParams {
    Channel channel = Channel::Luminance;
    Boundary boundary = Boundary::Clamp;
    bool diffuse = false, unlit = false, perlin = false;  // the layers that paint
    int smoothings =
        0;  // SmoothVolume passes: only for the unlit wash (Sokol: `if (unlit) for (...) SmoothVolume(vol)`)
    std::vector<double> ramp;  // transfer stops (v, r, g, b)...
    std::array<double, 4> Il{}, Ia{};
    double gain = 1, bias = 0;

    static WatercolorParams of(const ParamSet& p) {
        WatercolorParams w;
        w.channel = channelOf(p);
        w.boundary = boundaryOf(p);
        w.diffuse = p.getBool("diffuse");
        w.unlit = p.getBool("unlit");
        w.perlin = p.getBool("perlin");
        w.smoothings = w.unlit ? int(p.getInt("unlit_distortions")) : 0;
        w.ramp = p.getVector("ramp");
        w.Il = p.getColor("Il");
        w.Ia = p.getColor("Ia");
        w.gain = p.getFloat("gain");
        w.bias = p.getFloat("bias");
        return w;
    }
    bool anyLayer() const { return diffuse || unlit || perlin; }
};

// ---------------------------------------------------------------------------------------------
// GLSL

// One SmoothVolume pass, after filter::boundaryFetchGlsl (src() under the boundary rule).
const char* kSmoothGlsl = R"(
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    const float w[3] = float[3](1.0, 2.0, 1.0);
    vec4 sum = vec4(0.0);
    for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) sum += src(p + ivec2(i, j)) * (w[i + 1] * w[j + 1] / 16.0);
    o_color = sum;
}
)";

const std::string kCombineGlsl = R"(
uniform sampler2D u_shade;     // the shading input
uniform sampler2D u_smooth;    // the shading smoothed unlit_distortions times (or the input)
uniform sampler2D u_noise;
uniform sampler2D u_transfer;
uniform int u_hasNoise;
uniform int u_hasTransfer;
uniform int u_diffuse;
uniform int u_unlit;
uniform int u_perlin;
uniform int u_channel;         // 0 luminance, 1 red, 2 green, 3 blue
uniform vec3 u_Il;
uniform vec3 u_Ia;
uniform float u_gain;
uniform float u_bias;
uniform int u_stops;
uniform vec4 u_ramp[)" + std::to_string(kMaxStops) +
                                 R"(];   // (v, r, g, b)

float channelOf(vec4 c) {
    if (u_channel == 1) return c.r;
    if (u_channel == 2) return c.g;
    if (u_channel == 3) return c.b;
    return dot(c.rgb, vec3(0.2126, 0.7152, 0.0722));
}
// Straight value clamp(s / alpha, 0, 1); 0 where alpha <= 0.
float straightValue(vec4 c) { return c.a > 0.0 ? clamp(channelOf(c) / c.a, 0.0, 1.0) : 0.0; }

vec3 rampT(float v) {
    if (v <= u_ramp[0].x) return u_ramp[0].yzw;
    for (int i = 1; i < u_stops; ++i)
        if (v < u_ramp[i].x) {
            float t = (v - u_ramp[i - 1].x) / (u_ramp[i].x - u_ramp[i - 1].x);
            return mix(u_ramp[i - 1].yzw, u_ramp[i].yzw, t);
        }
    return u_ramp[u_stops - 1].yzw;
}
vec3 lutT(float v) {
    int w = textureSize(u_transfer, 0).x;
    float x = v * float(w) - 0.5;
    float x0 = floor(x);
    float f = x - x0;
    int i0 = clamp(int(x0), 0, w - 1), i1 = clamp(int(x0) + 1, 0, w - 1);
    return mix(texelFetch(u_transfer, ivec2(i0, 0), 0).rgb, texelFetch(u_transfer, ivec2(i1, 0), 0).rgb, f);
}
vec3 T(float v) { return u_hasTransfer != 0 ? lutT(v) : rampT(v); }

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 sh = texelFetch(u_shade, p, 0);
    vec4 sm = texelFetch(u_smooth, p, 0);
    float v = straightValue(sh);
    float diffthick = clamp(sh.a, 0.0, 1.0) * (1.0 - v);
    float unlitthick = clamp(sm.a, 0.0, 1.0);
    float vu = straightValue(sm);
    vec3 diffPaint = diffthick * (vec3(1.0) - u_Il);
    vec3 unlitPaint = unlitthick * (vec3(1.0) - u_Ia);
    vec3 color = vec3(0.0);
    if (u_diffuse != 0) color += T(v) * diffPaint;
    if (u_unlit != 0) color += T(vu) * unlitPaint;
    if (u_perlin != 0 && u_hasNoise != 0 && all(lessThan(p, textureSize(u_noise, 0)))) {
        float n = clamp(dot(texelFetch(u_noise, p, 0).rgb, vec3(0.2126, 0.7152, 0.0722)), 0.0, 1.0);
        color += T(n) * (unlitPaint * u_gain + diffPaint * u_bias);
    }
    o_color = vec4(clamp(vec3(1.0) - color, 0.0, 1.0), 1.0);
}
)";

// ---------------------------------------------------------------------------------------------
// fp64 reference, from the formulas above.

double channelValue(const double* c, Channel ch) {
    switch (ch) {
        case Channel::Red: return c[0];
        case Channel::Green: return c[1];
        case Channel::Blue: return c[2];
        default: return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    }
}

double straightValue(const double* c, Channel ch) {
    return c[3] > 0 ? std::clamp(channelValue(c, ch) / c[3], 0.0, 1.0) : 0.0;
}

using Rgb = std::array<double, 3>;

struct Transfer {
    const ImageD* lut = nullptr;
    std::vector<double> ramp;  // (v, r, g, b)…

    Rgb operator()(double v) const { return lut ? fromLut(v) : fromRamp(v); }

    Rgb fromRamp(double v) const {
        const std::size_t n = ramp.size() / 4;
        auto stop = [&](std::size_t i) { return Rgb{ramp[4 * i + 1], ramp[4 * i + 2], ramp[4 * i + 3]}; };
        if (v <= ramp[0]) return stop(0);
        for (std::size_t i = 1; i < n; ++i)
            if (v < ramp[4 * i]) {
                double t = (v - ramp[4 * (i - 1)]) / (ramp[4 * i] - ramp[4 * (i - 1)]);
                Rgb a = stop(i - 1), b = stop(i), r;
                for (int k = 0; k < 3; ++k) r[k] = a[k] + t * (b[k] - a[k]);
                return r;
            }
        return stop(n - 1);
    }

    // Texel i at v = (i + 0.5) / W, linear between, clamped beyond the end texels.
    Rgb fromLut(double v) const {
        const int w = lut->width;
        if (std::isnan(v)) return {v, v, v};  // NaN in, NaN out (no index to take)
        // Beyond the ends the end texels (as the GPU's clamp to edge); clamped first, so that an
        // infinite v never reaches the int conversion.
        double x = std::clamp(v * w - 0.5, -1.0, double(w)), x0 = std::floor(x), f = x - x0;
        int i0 = std::clamp(int(x0), 0, w - 1), i1 = std::clamp(int(x0) + 1, 0, w - 1);
        const double* a = lut->at(i0, 0);
        const double* b = lut->at(i1, 0);
        Rgb r;
        for (int k = 0; k < 3; ++k) r[k] = a[k] + f * (b[k] - a[k]);
        return r;
    }
};

Rgb rgbOf(const std::array<double, 4>& c) { return {c[0], c[1], c[2]}; }

Result<std::vector<ImageD>> reference(const NodeCpuContext& c) {
    const WatercolorParams p = WatercolorParams::of(c.params);
    const ImageD& shade = *c.inputs[0];
    const ImageD* noise = c.inputs.size() > 1 ? c.inputs[1] : nullptr;
    Transfer T;
    T.lut = c.inputs.size() > 2 ? c.inputs[2] : nullptr;
    T.ramp = p.ramp;
    const Channel ch = p.channel;
    const bool diffuse = p.diffuse, unlit = p.unlit, perlin = p.perlin;
    const Rgb Il = rgbOf(p.Il), Ia = rgbOf(p.Ia);
    const double gain = p.gain, bias = p.bias;

    // SmoothVolume N times, in double.
    const filter::Kernel2D binomial{
        3, {1 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 4 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 1 / 16.0}};
    ImageD smooth = shade;
    for (int i = 0; i < p.smoothings; ++i) smooth = filter::convolve2D(smooth, binomial, p.boundary);

    ImageD out(shade.width, shade.height);
    for (int y = 0; y < shade.height; ++y)
        for (int x = 0; x < shade.width; ++x) {
            const double* sh = shade.at(x, y);
            const double* sm = smooth.at(x, y);
            const double v = straightValue(sh, ch);
            const double diffthick = std::clamp(sh[3], 0.0, 1.0) * (1.0 - v);
            const double unlitthick = std::clamp(sm[3], 0.0, 1.0);
            const double vu = straightValue(sm, ch);
            Rgb color{0, 0, 0};
            const Rgb Tv = T(v), Tvu = T(vu);
            for (int k = 0; k < 3; ++k) {
                if (diffuse) color[k] += Tv[k] * diffthick * (1.0 - Il[k]);
                if (unlit) color[k] += Tvu[k] * unlitthick * (1.0 - Ia[k]);
            }
            if (perlin && noise && x < noise->width && y < noise->height) {
                const double n = std::clamp(channelValue(noise->at(x, y), Channel::Luminance), 0.0, 1.0);
                const Rgb Tn = T(n);
                for (int k = 0; k < 3; ++k)
                    color[k] += Tn[k] * (unlitthick * (1.0 - Ia[k]) * gain + diffthick * (1.0 - Il[k]) * bias);
            }
            double* o = out.at(x, y);
            for (int k = 0; k < 3; ++k) o[k] = std::clamp(1.0 - color[k], 0.0, 1.0);
            o[3] = 1.0;
        }
    return std::vector<ImageD>{std::move(out)};
}

// ---------------------------------------------------------------------------------------------
// GPU

Status smoothPass(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, Boundary b, int i) {
    gpu::PassDesc pass;
    pass.label = "smooth" + std::to_string(i);
    pass.fragmentSource = filter::boundaryFetchGlsl(b) + kSmoothGlsl;
    pass.samplers = {{"u_src", from}};
    pass.target = to;
    return c.runPass(std::move(pass));
}

Status runGpu(NodeGpuContext& c) {
    const WatercolorParams p = WatercolorParams::of(c.params());
    const int n = p.smoothings;
    const Size size = c.output().size;

    // SmoothVolume N times: input → s0 → s1 → s0 …; the combine pass reads the last one.
    gpu::TextureRef smoothed = c.input(0);
    gpu::TextureRef ping[2];
    for (int i = 0; i < std::min(n, 2); ++i) {
        auto s = c.scratch(size);
        if (!s.ok()) return s.error();
        ping[i] = *s;
    }
    for (int i = 0; i < n; ++i) {
        GOUACHE_TRY(smoothPass(c, smoothed, ping[i % 2], p.boundary, i + 1));
        smoothed = ping[i % 2];
    }

    const auto& ramp = p.ramp;
    std::vector<float> stops(std::size_t(kMaxStops) * 4, 0.0f);
    std::copy(ramp.begin(), ramp.end(), stops.begin());
    const auto Il = p.Il, Ia = p.Ia;

    gpu::PassDesc pass;
    pass.label = "combine";
    pass.fragmentSource = kCombineGlsl;
    pass.samplers = {{"u_shade", c.input(0)}, {"u_smooth", smoothed}};
    if (c.hasInput(1)) pass.samplers.push_back({"u_noise", c.input(1)});
    if (c.hasInput(2)) pass.samplers.push_back({"u_transfer", c.input(2)});
    pass.uniforms = {gpu::Uniform::integer("u_hasNoise", c.hasInput(1) ? 1 : 0),
                     gpu::Uniform::integer("u_hasTransfer", c.hasInput(2) ? 1 : 0),
                     gpu::Uniform::integer("u_diffuse", p.diffuse ? 1 : 0),
                     gpu::Uniform::integer("u_unlit", p.unlit ? 1 : 0),
                     gpu::Uniform::integer("u_perlin", p.perlin ? 1 : 0),
                     gpu::Uniform::integer("u_channel", int(p.channel)),
                     gpu::Uniform::vec3("u_Il", Il[0], Il[1], Il[2]),
                     gpu::Uniform::vec3("u_Ia", Ia[0], Ia[1], Ia[2]),
                     gpu::Uniform::scalar("u_gain", p.gain),
                     gpu::Uniform::scalar("u_bias", p.bias),
                     gpu::Uniform::integer("u_stops", int(ramp.size() / 4)),
                     gpu::Uniform::vec4s("u_ramp", std::move(stops))};
    pass.target = c.output();
    return c.runPass(std::move(pass));
}

}  // namespace

void registerWatercolorNodes(NodeRegistry& registry) {
    NodeType t;
    t.name = "watercolor";
    t.family = "watercolor";
    t.description =
        "Watercolor layers (Sokol after Lum & Ma): out = 1 - [T(v)*diffthick*(1-Il) + T(vu)*unlitthick*(1-Ia) + "
        "T(noise)*(unlitthick*(1-Ia)*gain + diffthick*(1-Il)*bias)], clamped, alpha 1 (white paper); output has "
        "the shading input's size";
    t.inputs = {
        {"shading", false,
         "premultiplied shading (e.g. a render's diffuse lighting): v = clamp(channel / alpha, 0, 1) is the light, "
         "alpha the coverage; diffthick = alpha*(1 - v), unlitthick = alpha after unlit_distortions smoothings"},
        {"noise", true,
         "the perlin layer's texture (vol2): luminance of its RGB, clamped to [0, 1], placed at the top-left; no "
         "perlin layer where it does not reach (smooth / sharpen it upstream for Sokol's distortions)"},
        {"transfer", true,
         "a 1-D LUT image replacing `ramp`: T(v) = RGB of its top row at u = v (texel i at v = (i + 0.5)/width, "
         "linear between, clamped beyond)"},
    };
    t.params = {
        boolParam("diffuse", true, "the diffuse layer: T(v)*diffthick*(1 - Il)"),
        boolParam("unlit", true, "the unlit wash: T(vu)*unlitthick*(1 - Ia); off: no smoothing (unlitthick = alpha)"),
        boolParam("perlin", true,
                  "the perlin layer: T(noise)*(unlitthick*(1 - Ia)*gain + diffthick*(1 - Il)*bias); needs `noise`"),
        intParam("unlit_distortions", 4, 0, 100,
                 "SmoothVolume passes (3x3 binomial 1/16 [1 2 1; 2 4 2; 1 2 1]) on the shading for the unlit wash: "
                 "more = more feathered edges"),
        enumParam("boundary", "clamp", filter::boundaryNames(),
                  "the smoothing beyond the edges: clamp = the edge pixel repeats, wrap = the image tiles, black = "
                  "transparent (the wash fades at the frame)"),
        enumParam("channel", "luminance", {"luminance", "red", "green", "blue"},
                  "which value of the shading is the light: Rec.709 luminance of its RGB, or one channel"),
        colorParam("Il", {0.2, 0.2, 0.2, 1.0},
                   "diffuse light colour (RGB; alpha ignored): the diffuse paint is filtered by 1 - Il"),
        colorParam("Ia", {0.55, 0.55, 0.55, 1.0},
                   "ambient colour (RGB; alpha ignored): the unlit wash is filtered by 1 - Ia"),
        floatParam("gain", 0.6, 0.0, 16.0, "perlin layer: weight of the unlit thickness"),
        floatParam("bias", 0.4, 0.0, 16.0, "perlin layer: weight of the diffuse thickness"),
        [] {
            ParamSpec s = floatListParam(
                "ramp", kDefaultRamp, 4, 0.0, 4.0,
                "pigment transfer function T without a `transfer` input: stops (v, r, g, b), v in [0, 1] sorted "
                "ascending (1 to 64 stops), linear between, end colours beyond; r, g, b = what a unit layer absorbs "
                "from white paper (it looks 1 - T)");
            s.check = checkRamp;
            return s;
        }(),
    };
    // Measured (WatercolorReference.*, llvmpipe, 64x48 / 48x40 pattern shading, Perlin noise
    // smoothed 3x / sharpened 2x upstream, 8-texel LUT, unlit_distortions 0 / 3 / 4, every layer
    // alone and all together, each boundary and channel): fp32 max rel 4.4e-7 (1.1e-7 to 1.8e-7
    // without gain/bias above 1); half 1.9e-3 (the shading rounded to half before v = s / alpha,
    // each smoothing pass rounded again, the output rounded once more; 7e-4 for one layer alone).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 3e-3;
    // In half every smoothing pass rounds its scratch to half: the error walks with the number of
    // passes (measured 9.0e-3 after 100, the range's edge).
    t.toleranceFor = [](const ParamSet& ps) {
        return NodeType::Tolerance{1e-6, 3e-3 * std::max(1.0, std::sqrt(WatercolorParams::of(ps).smoothings / 4.0))};
    };
    t.toleranceNote = "half: times max(1, sqrt(N / 4)) for N unlit smoothings (each rounds to half)";
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{c.inputs[0].value()};
    };
    // The noise matters only to the perlin layer; the LUT only when some layer paints.
    t.inputsNeeded = [](const SizeContext& c) {
        const WatercolorParams p = WatercolorParams::of(c.params);
        return std::vector<bool>{true, p.perlin, p.anyLayer()};
    };
    // Regions: the unlit smoothing reads unlit_distortions pixels around (wrap: the far side);
    // noise is read at the pixel; the transfer LUT whole. Scratch: runGpu's ping-pong pair.
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) -> Rect {
        if (port == 1) return r;
        const Size in = port == 0 ? c.inputs[0].value() : c.inputs[port].value_or(Size{});
        if (port == 2) return Rect::of(in);
        const WatercolorParams p = WatercolorParams::of(c.params);
        const int n = p.smoothings;
        Rect g = r.grow(n);
        if (p.boundary == Boundary::Wrap && !g.empty()) {
            if (g.x < 0 || g.x1() > in.width) g = Rect{0, g.y, in.width, g.h};
            if (g.y < 0 || g.y1() > in.height) g = Rect{g.x, 0, g.w, in.height};
        }
        return g;
    };
    t.scratchSizes = [](const SizeContext& c) {
        return std::vector<ScratchTexture>(std::size_t(std::min(WatercolorParams::of(c.params).smoothings, 2)),
                                           ScratchTexture{c.inputs[0].value(), {}});
    };
    t.gpu = runGpu;
    t.cpu = reference;
    // 4 smoothings of the shading and noise; the transfer LUT is looked up anywhere.
    t.exercise.reach = [](const std::string& port) { return port == "transfer" ? -1 : 4; };
    registry.add(std::move(t));
}

}  // namespace gouache
