// The watercolor family: `watercolor`, the layered shading of Sokol's "Non-photorealistic Volume
// Rendering in Watercolor" (after Lum & Ma 2001, Curtis et al. 1997) as a compositing node.
//
// Sokol's algorithm, per pixel, with its own names:
//   if (perlin)  vol2 = noise, smoothed / sharpened perlin_distortions times   (upstream, in the graph)
//   if (unlit)   SmoothVolume(vol) unlit_distortions times                      (inside this node)
//   RenderVolume(vol):
//   color  = transfunc[pixval]·diffthick·(1 − de)                               if (diffuse)
//   color += transfunc[pixval]·unlitthick·(1 − am)                              if (unlit)
//   color += transfunc[vol2]·(unlitthick·(1 − am)·gain + diffthick·(1 − de)·bias)   if (perlin)
//   InverseImageColor:  out = 1 − color
// with transfunc = T (the pigment transfer function), de = Il (diffuse-light colour), am = Ia
// (ambient colour), pixval the volume's data value at the pixel, vol2 the noise.
//
// Thicknesses — Lum & Ma's inverted subtractive lighting model, as Sokol summarises it ("the
// layer thickness distribution [is calculated] using an inverted subtractive lighting model").
// A lighting model adds light to black: I = Ia·ka + Il·kd·(N·L). Watercolour works the other way:
// the paper is white and every layer of pigment takes light away, so the model is inverted —
// paint goes where light is missing, in proportion to how much is missing, and each layer's
// pigment is filtered by the inverse (1 − colour) of the light it stands for. The shading input
// is the rendered "volume": its alpha α the coverage (premultiplied input: the object is where
// alpha is), s the chosen `channel` (Rec.709 luminance by default) of the premultiplied colour,
// and its straight value the diffuse light I = clamp(s / α, 0, 1) (0 where α <= 0).
//   - the diffuse layer renders the lit shape: thick paint where the diffuse light is dark,
//     none where it is fully lit:  diffthick = clamp(α, 0, 1) · (1 − I).  No coverage, no paint.
//   - the unlit wash is the ambient term inverted: light reaches the whole object equally, so the
//     wash is a uniform layer over it, of thickness equal to the coverage:  unlitthick = clamp(α, 0, 1).
// Both are computed for every pixel whatever is switched on: the switches gate their terms only
// (the perlin term uses diffthick with diffuse off).
//
// Smoothing (SmoothVolume, Sokol: "the more smoothing the more feathered the edges"). With unlit
// on and N = unlit_distortions > 0 the volume is smoothed N times: (s_N, α_N) is the premultiplied
// shading after N passes, v_N = clamp(s_N / α_N, 0, 1) (0 where α_N <= 0) its straight light (the
// pigment and water spread together, so the wash's colour bleeds past the edge with it). With
// unlit off nothing is smoothed (Sokol smooths only `if (unlit)`), nor with N = 0: then
// (s_N, α_N) = (s, α). The `smooth` param says which layers render the smoothed volume:
//   - all (the default): Sokol's pseudo-code, `if (unlit) for (...) SmoothVolume(vol);
//     RenderVolume(vol);` — one volume, smoothed, that every layer renders:
//         diffthick = clamp(α_N, 0, 1)·(1 − v_N),  v = v_N,  unlitthick = clamp(α_N, 0, 1),  v_u = v_N
//     so the diffuse, unlit and perlin terms (both halves) all see the smoothing.
//   - unlit (the node's behaviour before version 2): only the unlitthick terms see it:
//         diffthick = clamp(α, 0, 1)·(1 − v),  v = I,  unlitthick = clamp(α_N, 0, 1),  v_u = v_N
//     so unlit_distortions changes only the unlit term and the gain half of the perlin term.
// With N = 0 or unlit off the two modes are the same (the same bits).
//
// pixval, the value the transfer function colours (Sokol's transfunc[pixval]):
//   - without the `data` input: the shading's own value, v for the diffuse term, v_u for the unlit
//     term (the light indexes T, as before the data input existed).
//   - with `data` connected: the volume's data value (density, ID, depth…), separate from the
//     lighting that sets the thicknesses. d = the `data_channel` (luminance, red, green, blue or
//     alpha) of the data input's pixel as stored (a field, not a colour: not un-premultiplied),
//     placed at the top-left, 0 where the data image does not reach. Where the volume is smoothed
//     the data is smoothed with it, riding on its coverage as the pigment does: the smoothed
//     data is d_N = (α·d)_N / α_N ((α·d)_N = the shading's alpha times d, smoothed N times by the
//     same filter and boundary; 0 where α_N <= 0), d_N = d without smoothing; so the feathered
//     wash past the edge keeps the object's data, not the background's. The lookup maps it
//     through data_range = [lo, hi]:  D(x) = clamp((x − lo) / (hi − lo), 0, 1)  (hi < lo
//     reverses the map), and the diffuse term is coloured by T(D(d_N)) with smooth = all (the
//     one smoothed volume), T(D(d)) with smooth = unlit; the unlit term by T(D(d_N)) in both.
//   - the perlin term keeps transfunc[vol2]: T(n), the noise value, either way.
//
// Colours:
//   T[x]  the pigment transfer function: the `transfer` input (a 1-D LUT image, RGB of its top
//         row, linear interpolation between texel centres with u = x: texel i sits at
//         x = (i + 0.5)/W, clamped to the end texels beyond — exactly the `ramp` whose stops are at
//         the texel centres), else the `ramp` param (stops (x, r, g, b) sorted by x, linear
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
// filter::convolve2D in double) ping-ponging through scratch textures — on the premultiplied
// shading, or with `data` connected on one packed texture (s, α·d, 0, α) that a first pass makes,
// so that one chain smooths both; then one combine pass.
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

std::optional<std::string> checkRange(const ParamValue& value) {
    const auto& v = std::get<std::vector<double>>(value);
    if (v.size() == 2 && v[0] == v[1])
        return "data_range [" + std::to_string(v[0]) + ", " + std::to_string(v[1]) +
               "] is empty: lo and hi must differ (hi < lo reverses the map)";
    return std::nullopt;
}

// The shading's channel (luminance, red, green, blue) and the data's (those or alpha).
enum class Channel { Luminance, Red, Green, Blue, Alpha };

Channel parseChannel(const std::string& s) {
    if (s == "red") return Channel::Red;
    if (s == "green") return Channel::Green;
    if (s == "blue") return Channel::Blue;
    if (s == "alpha") return Channel::Alpha;
    return Channel::Luminance;
}

Boundary boundaryOf(const ParamSet& p) { return filter::parseBoundary(p.getString("boundary")); }

// watercolor's params, decoded once by every hook (the GPU passes and the reference alike).
struct WatercolorParams {
    Channel channel = Channel::Luminance, dataChannel = Channel::Luminance;
    Boundary boundary = Boundary::Clamp;
    bool diffuse = false, unlit = false, perlin = false;  // the layers that paint
    // SmoothVolume passes: only with the unlit wash on (Sokol: `if (unlit) for (...) SmoothVolume(vol)`).
    int smoothings = 0;
    bool smoothAll = true;     // smooth = all: every layer renders the smoothed volume; unlit: the unlit terms only
    double lo = 0, hi = 1;     // data_range
    std::vector<double> ramp;  // transfer stops (x, r, g, b)...
    std::array<double, 4> Il{}, Ia{};
    double gain = 1, bias = 0;

    static WatercolorParams of(const ParamSet& p) {
        WatercolorParams w;
        w.channel = parseChannel(p.getString("channel"));
        w.dataChannel = parseChannel(p.getString("data_channel"));
        w.boundary = boundaryOf(p);
        w.diffuse = p.getBool("diffuse");
        w.unlit = p.getBool("unlit");
        w.perlin = p.getBool("perlin");
        w.smoothings = w.unlit ? int(p.getInt("unlit_distortions")) : 0;
        w.smoothAll = p.getString("smooth") == "all";
        const auto& range = p.getVector("data_range");
        w.lo = range[0];
        w.hi = range[1];
        w.ramp = p.getVector("ramp");
        w.Il = p.getColor("Il");
        w.Ia = p.getColor("Ia");
        w.gain = p.getFloat("gain");
        w.bias = p.getFloat("bias");
        return w;
    }
    bool anyLayer() const { return diffuse || unlit || perlin; }
    bool dataUsed() const { return diffuse || unlit; }  // the perlin term is coloured by the noise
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

// The channel choices and the data lookup, shared by the pack and combine passes.
const char* kChannelGlsl = R"(
uniform sampler2D u_data;      // the data input (where u_hasData)
uniform int u_channel;         // the shading's: 0 luminance, 1 red, 2 green, 3 blue
uniform int u_dataChannel;     // the data's: the same, 4 alpha

float channelIn(vec4 c, int ch) {
    if (ch == 1) return c.r;
    if (ch == 2) return c.g;
    if (ch == 3) return c.b;
    if (ch == 4) return c.a;
    return dot(c.rgb, vec3(0.2126, 0.7152, 0.0722));
}
float channelOf(vec4 c) { return channelIn(c, u_channel); }
// d: the data channel as stored, placed at the top-left, 0 beyond the data image.
float dataAt(ivec2 p) {
    return all(lessThan(p, textureSize(u_data, 0))) ? channelIn(texelFetch(u_data, p, 0), u_dataChannel) : 0.0;
}
)";

// With `data` connected and smoothing to do: the volume packed as (s, alpha·d, 0, alpha) for one
// smoothing chain (the combine pass reads it with u_packed).
const std::string kPackGlsl = std::string(kChannelGlsl) + R"(
uniform sampler2D u_shade;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 sh = texelFetch(u_shade, p, 0);
    o_color = vec4(channelOf(sh), sh.a * dataAt(p), 0.0, sh.a);
}
)";

const std::string kCombineGlsl = std::string(kChannelGlsl) + R"(
uniform sampler2D u_shade;     // the shading input
uniform sampler2D u_smooth;    // the shading smoothed unlit_distortions times (or the input)
uniform sampler2D u_noise;
uniform sampler2D u_transfer;
uniform int u_hasNoise;
uniform int u_hasTransfer;
uniform int u_hasData;
uniform int u_packed;          // u_smooth is the packed (s, alpha·d, 0, alpha), smoothed
uniform int u_smoothAll;       // smooth = all: the diffuse term renders the smoothed volume too
uniform int u_diffuse;
uniform int u_unlit;
uniform int u_perlin;
uniform vec3 u_Il;
uniform vec3 u_Ia;
uniform float u_gain;
uniform float u_bias;
uniform float u_lo;            // data_range
uniform float u_hi;
uniform int u_stops;
uniform vec4 u_ramp[)" + std::to_string(kMaxStops) +
                                 R"(];   // (x, r, g, b)

// Straight value clamp(s / alpha, 0, 1); 0 where alpha <= 0.
float straight(float s, float a) { return a > 0.0 ? clamp(s / a, 0.0, 1.0) : 0.0; }
float straightValue(vec4 c) { return straight(channelOf(c), c.a); }
float dataRange(float d) { return clamp((d - u_lo) / (u_hi - u_lo), 0.0, 1.0); }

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
    // The smoothed volume's light and coverage; the diffuse term's (smoothed with smooth = all).
    float vu = u_packed != 0 ? straight(sm.r, sm.a) : straightValue(sm);
    float v = u_smoothAll != 0 ? vu : straightValue(sh);
    float diffthick = clamp(u_smoothAll != 0 ? sm.a : sh.a, 0.0, 1.0) * (1.0 - v);
    float unlitthick = clamp(sm.a, 0.0, 1.0);
    // pixval: the light, or with data the data value (smoothed with the volume: (alpha·d)_N / alpha_N).
    float xd = v, xu = vu;
    if (u_hasData != 0) {
        float d = dataAt(p);
        float dN = u_packed != 0 ? (sm.a > 0.0 ? sm.g / sm.a : 0.0) : d;
        xu = dataRange(dN);
        xd = u_smoothAll != 0 ? xu : dataRange(d);
    }
    vec3 diffPaint = diffthick * (vec3(1.0) - u_Il);
    vec3 unlitPaint = unlitthick * (vec3(1.0) - u_Ia);
    vec3 color = vec3(0.0);
    if (u_diffuse != 0) color += T(xd) * diffPaint;
    if (u_unlit != 0) color += T(xu) * unlitPaint;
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
        case Channel::Alpha: return c[3];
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
    const ImageD* data = c.inputs.size() > 3 ? c.inputs[3] : nullptr;
    Transfer T;
    T.lut = c.inputs.size() > 2 ? c.inputs[2] : nullptr;
    T.ramp = p.ramp;
    const Channel ch = p.channel;
    const bool diffuse = p.diffuse, unlit = p.unlit, perlin = p.perlin;
    const Rgb Il = rgbOf(p.Il), Ia = rgbOf(p.Ia);
    const double gain = p.gain, bias = p.bias;
    const int n = p.smoothings;

    // d: the data channel as stored, 0 where the data image does not reach; D: through data_range.
    auto dataAt = [&](int x, int y) {
        return x < data->width && y < data->height ? channelValue(data->at(x, y), p.dataChannel) : 0.0;
    };
    auto range = [&](double d) { return std::clamp((d - p.lo) / (p.hi - p.lo), 0.0, 1.0); };

    // SmoothVolume N times, in double: the shading, and the data on its coverage (alpha·d).
    const filter::Kernel2D binomial{
        3, {1 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 4 / 16.0, 2 / 16.0, 1 / 16.0, 2 / 16.0, 1 / 16.0}};
    ImageD smooth = shade;
    for (int i = 0; i < n; ++i) smooth = filter::convolve2D(smooth, binomial, p.boundary);
    ImageD carried;  // (alpha·d, 0, 0, alpha) smoothed N times
    if (data && n > 0) {
        carried = ImageD(shade.width, shade.height);
        for (int y = 0; y < shade.height; ++y)
            for (int x = 0; x < shade.width; ++x) {
                double* o = carried.at(x, y);
                o[0] = shade.at(x, y)[3] * dataAt(x, y);
                o[3] = shade.at(x, y)[3];
            }
        for (int i = 0; i < n; ++i) carried = filter::convolve2D(carried, binomial, p.boundary);
    }

    ImageD out(shade.width, shade.height);
    for (int y = 0; y < shade.height; ++y)
        for (int x = 0; x < shade.width; ++x) {
            const double* sh = shade.at(x, y);
            const double* sm = smooth.at(x, y);
            const double* dv = p.smoothAll ? sm : sh;  // the volume the diffuse term renders
            const double v = straightValue(dv, ch);
            const double diffthick = std::clamp(dv[3], 0.0, 1.0) * (1.0 - v);
            const double unlitthick = std::clamp(sm[3], 0.0, 1.0);
            const double vu = straightValue(sm, ch);
            double xd = v, xu = vu;  // pixval of the diffuse and unlit terms
            if (data) {
                const double d = dataAt(x, y);
                const double* cr = n > 0 ? carried.at(x, y) : nullptr;
                const double dN = cr ? (cr[3] > 0 ? cr[0] / cr[3] : 0.0) : d;
                xu = range(dN);
                xd = p.smoothAll ? xu : range(d);
            }
            Rgb color{0, 0, 0};
            const Rgb Td = T(xd), Tu = T(xu);
            for (int k = 0; k < 3; ++k) {
                if (diffuse) color[k] += Td[k] * diffthick * (1.0 - Il[k]);
                if (unlit) color[k] += Tu[k] * unlitthick * (1.0 - Ia[k]);
            }
            if (perlin && noise && x < noise->width && y < noise->height) {
                const double nz = std::clamp(channelValue(noise->at(x, y), Channel::Luminance), 0.0, 1.0);
                const Rgb Tn = T(nz);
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

// Scratch textures runGpu acquires: the smoothing's ping-pong pair (one for a single pass of the
// shading itself; with data the pack pass fills the first).
int scratchCount(const WatercolorParams& p, bool hasData) {
    if (p.smoothings == 0) return 0;
    return hasData ? 2 : std::min(p.smoothings, 2);
}

Status runGpu(NodeGpuContext& c) {
    const WatercolorParams p = WatercolorParams::of(c.params());
    const int n = p.smoothings;
    const Size size = c.output().size;
    const bool hasData = c.hasInput(3);
    const bool packed = hasData && n > 0;
    const auto channelUniforms = [&] {
        return std::vector<gpu::Uniform>{gpu::Uniform::integer("u_channel", int(p.channel)),
                                         gpu::Uniform::integer("u_dataChannel", int(p.dataChannel))};
    };

    // SmoothVolume N times: input (or its packed copy) → s0 → s1 → s0 …; the combine pass reads
    // the last one.
    gpu::TextureRef smoothed = c.input(0);
    gpu::TextureRef ping[2];
    for (int i = 0; i < scratchCount(p, hasData); ++i) {
        auto s = c.scratch(size);
        if (!s.ok()) return s.error();
        ping[i] = *s;
    }
    int next = 0;
    if (packed) {
        gpu::PassDesc pack;
        pack.label = "pack";
        pack.fragmentSource = kPackGlsl;
        pack.samplers = {{"u_shade", c.input(0)}, {"u_data", c.input(3)}};
        pack.uniforms = channelUniforms();
        pack.target = ping[0];
        GOUACHE_TRY(c.runPass(std::move(pack)));
        smoothed = ping[0];
        next = 1;
    }
    for (int i = 0; i < n; ++i, next ^= 1) {
        GOUACHE_TRY(smoothPass(c, smoothed, ping[next], p.boundary, i + 1));
        smoothed = ping[next];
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
    if (hasData) pass.samplers.push_back({"u_data", c.input(3)});
    pass.uniforms = channelUniforms();
    for (gpu::Uniform u :
         {gpu::Uniform::integer("u_hasNoise", c.hasInput(1) ? 1 : 0),
          gpu::Uniform::integer("u_hasTransfer", c.hasInput(2) ? 1 : 0),
          gpu::Uniform::integer("u_hasData", hasData ? 1 : 0), gpu::Uniform::integer("u_packed", packed ? 1 : 0),
          gpu::Uniform::integer("u_smoothAll", p.smoothAll ? 1 : 0),
          gpu::Uniform::integer("u_diffuse", p.diffuse ? 1 : 0), gpu::Uniform::integer("u_unlit", p.unlit ? 1 : 0),
          gpu::Uniform::integer("u_perlin", p.perlin ? 1 : 0), gpu::Uniform::vec3("u_Il", Il[0], Il[1], Il[2]),
          gpu::Uniform::vec3("u_Ia", Ia[0], Ia[1], Ia[2]), gpu::Uniform::scalar("u_gain", p.gain),
          gpu::Uniform::scalar("u_bias", p.bias), gpu::Uniform::scalar("u_lo", p.lo),
          gpu::Uniform::scalar("u_hi", p.hi), gpu::Uniform::integer("u_stops", int(ramp.size() / 4))})
        pass.uniforms.push_back(std::move(u));
    pass.uniforms.push_back(gpu::Uniform::vec4s("u_ramp", std::move(stops)));
    pass.target = c.output();
    return c.runPass(std::move(pass));
}

}  // namespace

void registerWatercolorNodes(NodeRegistry& registry) {
    NodeType t;
    t.name = "watercolor";
    t.family = "watercolor";
    // 2: the `smooth` param, whose default (all: Sokol's one smoothed volume) changes the diffuse
    // term of graphs that smooth; the `data` input.
    t.version = 2;
    t.description =
        "Watercolor layers (Sokol after Lum & Ma): out = 1 - [T(xd)*diffthick*(1-Il) + T(xu)*unlitthick*(1-Ia) + "
        "T(noise)*(unlitthick*(1-Ia)*gain + diffthick*(1-Il)*bias)], clamped, alpha 1 (white paper), xd and xu "
        "the light or, with `data`, the data value; output has the shading input's size";
    t.inputs = {
        {"shading", false,
         "premultiplied shading (e.g. a render's diffuse lighting), the volume: v = clamp(channel / alpha, 0, 1) is "
         "the light, alpha the coverage; diffthick = alpha*(1 - v), unlitthick = alpha, both after "
         "unlit_distortions smoothings where `smooth` says"},
        {"noise", true,
         "the perlin layer's texture (vol2): luminance of its RGB, clamped to [0, 1], placed at the top-left; no "
         "perlin layer where it does not reach (smooth / sharpen it upstream for Sokol's distortions)"},
        {"transfer", true,
         "a 1-D LUT image replacing `ramp`: T(x) = RGB of its top row at u = x (texel i at x = (i + 0.5)/width, "
         "linear between, clamped beyond)"},
        {"data", true,
         "the volume's data value (density, ID, depth...) that indexes T for the diffuse and unlit terms instead of "
         "the light (Sokol's transfunc[pixval]): d = data_channel as stored, placed at the top-left, 0 beyond; "
         "smoothed with the volume on its coverage, (alpha*d)_N / alpha_N; looked up at clamp((d - lo) / (hi - lo), "
         "0, 1). Absent: T(v) and T(vu)"},
    };
    t.params = {
        boolParam("diffuse", true, "the diffuse layer: T(xd)*diffthick*(1 - Il)"),
        boolParam("unlit", true, "the unlit wash: T(xu)*unlitthick*(1 - Ia); off: no smoothing (unlitthick = alpha)"),
        boolParam("perlin", true,
                  "the perlin layer: T(noise)*(unlitthick*(1 - Ia)*gain + diffthick*(1 - Il)*bias); needs `noise`"),
        intParam("unlit_distortions", 4, 0, 100,
                 "SmoothVolume passes (3x3 binomial 1/16 [1 2 1; 2 4 2; 1 2 1]) on the shading (and data) with the "
                 "unlit wash on: more = more feathered edges"),
        enumParam("smooth", "all", {"all", "unlit"},
                  "which layers render the smoothed volume: all = Sokol's pseudo-code, one smoothed volume for "
                  "every layer (diffthick, v, unlitthick, vu and the data all smoothed); unlit = only the unlitthick "
                  "terms (unlitthick, vu and the unlit term's data smoothed; diffthick, v and the diffuse term's "
                  "data not: the node before version 2)"),
        enumParam("boundary", "clamp", filter::boundaryNames(),
                  "the smoothing beyond the edges: clamp = the edge pixel repeats, wrap = the image tiles, black = "
                  "transparent (the wash fades at the frame)"),
        enumParam("channel", "luminance", {"luminance", "red", "green", "blue"},
                  "which value of the shading is the light: Rec.709 luminance of its RGB, or one channel"),
        enumParam("data_channel", "luminance", {"luminance", "red", "green", "blue", "alpha"},
                  "which value of the `data` input is the data: Rec.709 luminance of its RGB, or one channel, as "
                  "stored (not un-premultiplied)"),
        [] {
            ParamSpec s = vec2Param("data_range", {0.0, 1.0}, -1e9, 1e9,
                                    "[lo, hi] of the data mapped to T's [0, 1]: x = clamp((d - lo) / (hi - lo), 0, 1); "
                                    "hi < lo reverses it; lo = hi is refused");
            s.check = checkRange;
            return s;
        }(),
        colorParam("Il", {0.2, 0.2, 0.2, 1.0},
                   "diffuse light colour (RGB; alpha ignored): the diffuse paint is filtered by 1 - Il"),
        colorParam("Ia", {0.55, 0.55, 0.55, 1.0},
                   "ambient colour (RGB; alpha ignored): the unlit wash is filtered by 1 - Ia"),
        floatParam("gain", 0.6, 0.0, 16.0, "perlin layer: weight of the unlit thickness"),
        floatParam("bias", 0.4, 0.0, 16.0, "perlin layer: weight of the diffuse thickness"),
        [] {
            ParamSpec s = floatListParam(
                "ramp", kDefaultRamp, 4, 0.0, 4.0,
                "pigment transfer function T without a `transfer` input: stops (x, r, g, b), x in [0, 1] sorted "
                "ascending (1 to 64 stops), linear between, end colours beyond; r, g, b = what a unit layer absorbs "
                "from white paper (it looks 1 - T)");
            s.check = checkRamp;
            return s;
        }(),
    };
    // Measured (WatercolorReference.*, llvmpipe, 64x48 / 48x40 / 512x512 pattern shading and data,
    // Perlin noise smoothed 3x / sharpened 2x upstream, 8-texel LUT, unlit_distortions 0 / 3 / 4 /
    // 8 / 40 / 100, every layer alone and all together, each boundary, channel and data channel,
    // smooth all and unlit): fp32 max rel 2.9e-7 (4.4e-7 with gain/bias above 1; 1.0e-6 for data
    // about 500 over the range [480, 520], whose magnification 13 the bound carries); half 1.8e-3
    // up to 4 smoothings (the shading rounded to half before v = s / alpha, each smoothing pass
    // rounded again, the output rounded once more; 7e-4 for one layer alone).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 3e-3;
    // In half every smoothing pass rounds its scratch to half: the error walks with the number of
    // passes (smooth = unlit: 5.7e-3 after 40, 9.1e-3 after 100, the range's edge), and with
    // smooth = all the diffuse term and the perlin term's bias half carry it too (1.2e-2 after
    // 40, 1.9e-2 after 100): twice the bound there. The data rounded to the working format
    // (relative eps: 2^-24, 2^-11) moves T's index by eps·k, k = max(|lo|, |hi|) / |hi - lo|, which
    // T's slope and the thicknesses (about 2 at most) carry to the output: 2·eps·(k − 1) more than
    // the bound of a range within [0, 1] (measured with k = 13: 1.0e-6 float, 4.9e-3 half).
    t.toleranceFor = [](const ParamSet& ps) {
        const WatercolorParams p = WatercolorParams::of(ps);
        const double n = p.smoothings;
        const double k = std::max(1.0, std::max(std::abs(p.lo), std::abs(p.hi)) / std::abs(p.hi - p.lo));
        const double all = p.smoothAll && n > 0 ? 2.0 : 1.0;
        return NodeType::Tolerance{1e-6 + 1.2e-7 * (k - 1),
                                   3e-3 * all * std::max(1.0, std::sqrt(n / 4.0)) + 1e-3 * (k - 1)};
    };
    t.toleranceNote =
        "half: times max(1, sqrt(N / 4)) for N unlit smoothings (each rounds to half), and 2 more with smooth = all "
        "and N > 0 (every term sees them); for data_range [lo, hi] with k = max(|lo|, |hi|) / |hi - lo| > 1 plus "
        "1.2e-7 (k - 1) in float, 1e-3 (k - 1) in half";
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{c.inputs[0].value()};
    };
    // The noise matters only to the perlin layer; the LUT only when some layer paints; the data
    // only to the diffuse and unlit terms.
    t.inputsNeeded = [](const SizeContext& c) {
        const WatercolorParams p = WatercolorParams::of(c.params);
        return std::vector<bool>{true, p.perlin, p.anyLayer(), p.dataUsed()};
    };
    // Regions: the smoothing reads unlit_distortions pixels around (wrap: the far side) of the
    // shading and of the data (in the shading's frame, where the pack pass puts it); noise is read
    // at the pixel; the transfer LUT whole. Scratch: runGpu's ping-pong pair.
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) -> Rect {
        if (port == 1) return r;
        if (port == 2) return Rect::of(c.inputs[2].value_or(Size{}));
        const Size in = c.inputs[0].value();
        const WatercolorParams p = WatercolorParams::of(c.params);
        const int n = p.smoothings;
        if (n == 0) return r;
        Rect g = r.grow(n);
        if (p.boundary == Boundary::Wrap && !g.empty()) {
            if (g.x < 0 || g.x1() > in.width) g = Rect{0, g.y, in.width, g.h};
            if (g.y < 0 || g.y1() > in.height) g = Rect{g.x, 0, g.w, in.height};
        }
        return g;
    };
    t.scratchSizes = [](const SizeContext& c) {
        const bool hasData = c.inputs.size() > 3 && c.inputs[3].has_value();
        return std::vector<ScratchTexture>(std::size_t(scratchCount(WatercolorParams::of(c.params), hasData)),
                                           ScratchTexture{c.inputs[0].value(), {}});
    };
    t.gpu = runGpu;
    t.cpu = reference;
    // 4 smoothings of the shading, data and noise; the transfer LUT is looked up anywhere.
    t.exercise.reach = [](const std::string& port) { return port == "transfer" ? -1 : 4; };
    registry.add(std::move(t));
}

}  // namespace gouache
