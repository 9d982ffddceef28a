// The colour family: per-pixel colour manipulation (Jargstorff's "Manipulating Color" examples).
//
//   gamma    out = c^gamma per channel (vec3: Jargstorff's per-channel monitor gamma correction), or
//            c^(1/gamma) with `invert`
//   degamma  out = c^gamma with one exponent, 2.2 by default (Jargstorff's De-Gamma: display-encoded
//            values to linear)
//   srgb     the exact piecewise IEC 61966-2-1 sRGB curve, to linear or to sRGB
//   invert   the colour's complement under its alpha: α − c premultiplied (α·(1 − c/α) without the
//            division; transparent stays transparent), 1 − c on the stored values otherwise
//   ocio     OpenColorIO colour spaces, display/view transforms and LUT files (Jargstorff's film
//            stock 3-D LUT): nodes/color/Ocio.cpp
//   grade    the compositor's remap (blackpoint/whitepoint → lift/gain, multiply, offset, gamma,
//            clamps): nodes/color/Grade.cpp
//   color_matrix, hsv  a 3×4 / 4×4 colour matrix (presets: saturation, sepia) and hexcone hue,
//            saturation and value: nodes/color/Matrix.cpp
//
// All keep the input's size and pass alpha through. Input is premultiplied; these curves are
// non-linear, so with `premultiplied` on (the default) they work on un-premultiplied colour:
// c/α where α > 0, apply, times α. gamma, degamma and srgb map 0 to 0, so pixels with α ≤ 0 get the
// curve applied to their stored colour as it is (additive light keeps its shape, transparent black
// stays black) — the convention of `read`'s sRGB decoding. With `premultiplied` off the stored
// values are transformed directly.
//
// Negative values (out-of-gamut colour from matrix conversions) are mirrored: f(−x) = −f(x), for
// both the power curves and sRGB (as in extended-range sRGB); values above 1 follow the curve's
// upper segment unclamped.
#include <array>
#include <cmath>

#include "core/ColorMath.h"
#include "graph/Fusion.h"
#include "nodes/Nodes.h"
#include "nodes/color/Ocio.h"

namespace gouache {

namespace color {
void registerGradeNode(NodeRegistry& registry);    // nodes/color/Grade.cpp
void registerMatrixNodes(NodeRegistry& registry);  // nodes/color/Matrix.cpp: color_matrix, hsv
}  // namespace color

namespace {

// gamma, degamma and srgb are pixel functions (graph/Fusion.h): `$` marks the names the fusion
// generator makes unique; the node's own pass and any fused pass run the same code.
const char* kGammaShader = R"(
uniform vec3 u_$exponent;
uniform int u_$premultiplied;
vec4 $apply(vec4 p) {
    bool un = u_$premultiplied != 0 && p.a > 0.0;
    vec3 c = un ? p.rgb / p.a : p.rgb;
    c = sign(c) * pow(abs(c), u_$exponent);
    return vec4(un ? c * p.a : c, p.a);
}
)";

const char* kSrgbShader = R"(
uniform int u_$toLinear;
uniform int u_$premultiplied;
vec3 $toLinear(vec3 v) {
    vec3 a = abs(v);
    vec3 curve = mix(pow((a + 0.055) / 1.055, vec3(2.4)), a / 12.92, lessThanEqual(a, vec3(0.04045)));
    return sign(v) * curve;
}
// The breakpoints are the normative "v <= 0.04045" and "v <= 0.0031308" on float inputs: 0.04045
// rounds down to a float, but 0.0031308 rounds UP (to 0.00313080009), so the encode test uses the
// largest float below 0.0031308 instead; either way the GPU takes the fp64 reference's branch.
vec3 $toSrgb(vec3 v) {
    vec3 a = abs(v);
    vec3 curve = mix(1.055 * pow(a, vec3(1.0 / 2.4)) - 0.055, a * 12.92, lessThanEqual(a, vec3(3.1307998579e-03)));
    return sign(v) * curve;
}
vec4 $apply(vec4 p) {
    bool un = u_$premultiplied != 0 && p.a > 0.0;
    vec3 c = un ? p.rgb / p.a : p.rgb;
    c = u_$toLinear != 0 ? $toLinear(c) : $toSrgb(c);
    return vec4(un ? c * p.a : c, p.a);
}
)";

const char* kInvertShader = R"(
uniform int u_$premultiplied;
vec4 $apply(vec4 p) {
    return vec4((u_$premultiplied != 0 ? vec3(p.a) : vec3(1.0)) - p.rgb, p.a);
}
)";

// fp64 references, from the formulas.
double signedPow(double v, double e) { return std::copysign(std::pow(std::abs(v), e), v); }

// The curve mirrored for negative values: f(−x) = −f(x).
double srgbToLinear(double v) { return std::copysign(srgbDecode(std::abs(v)), v); }

double linearToSrgb(double v) { return std::copysign(srgbEncode(std::abs(v)), v); }

// Applies f(value, channel) to RGB with the family's premultiplication rule.
template <class F>
ImageD mapColour(const ImageD& in, bool premultiplied, F f) {
    ImageD out = in;
    for (std::size_t i = 0; i < out.pixels.size(); i += 4) {
        double* p = &out.pixels[i];
        const bool un = premultiplied && p[3] > 0.0;
        for (int k = 0; k < 3; ++k) {
            double v = f(un ? p[k] / p[3] : p[k], k);
            p[k] = un ? v * p[3] : v;
        }
    }
    return out;
}

// Params decoded once per hook call, the same way for the GPU and the reference.
struct PowerParams {
    std::array<double, 3> exponent;  // per channel; 1/gamma already taken for gamma's `invert`
    bool premultiplied;

    static PowerParams of(const ParamSet& ps, bool perChannel) {
        PowerParams p{{}, ps.getBool("premultiplied")};
        if (perChannel) {
            const auto& g = ps.getVector("gamma");
            for (int k = 0; k < 3; ++k) p.exponent[k] = ps.getBool("invert") ? 1.0 / g[k] : g[k];
        } else {
            p.exponent.fill(ps.getFloat("gamma"));
        }
        return p;
    }
};

struct SrgbParams {
    bool toLinear;
    bool premultiplied;

    static SrgbParams of(const ParamSet& ps) {
        return {ps.getString("direction") == "to-linear", ps.getBool("premultiplied")};
    }
};

const char* kPremultipliedHelp =
    "input is premultiplied: work on colour/alpha where alpha > 0 and re-premultiply; off: transform the stored RGB";

// gamma and degamma share the shader and differ in their params.
void addPowerNode(NodeRegistry& registry, bool perChannel) {
    NodeType t;
    t.family = "color";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    if (perChannel) {
        t.name = "gamma";
        t.description =
            "Per-channel power curve out = c^gamma (or c^(1/gamma)) on un-premultiplied colour, sign "
            "mirrored (output has the input's size).";
        t.params = {vec3Param("gamma", {2.2, 2.2, 2.2}, 0.05, 20.0, "exponent per channel (R, G, B)"),
                    boolParam("invert", false, "use 1/gamma: encode for a display of that gamma"),
                    boolParam("premultiplied", true, kPremultipliedHelp)};
    } else {
        t.name = "degamma";
        t.description =
            "De-gamma out = c^gamma (2.2: display-encoded to linear) on un-premultiplied colour, sign "
            "mirrored (output has the input's size).";
        t.params = {floatParam("gamma", 2.2, 0.05, 20.0, "the encoding's gamma (the exponent applied)"),
                    boolParam("premultiplied", true, kPremultipliedHelp)};
    }
    // Measured (tests/ColorTest.cpp, llvmpipe; 64² pattern and a 64² ramp of straight colour in
    // [-2, 4] with alpha 1/64 .. 1): fp32 max rel 5.2e-7 (gamma [2.2, 1.8, 0.45], inverted,
    // straight; degamma 2.2 and 2.6), llvmpipe's pow being a few ulp. fp16 max rel 3.1e-3 (degamma
    // 2.6 on the ramp): colour and alpha each rounded to half (2^-11) make c/α off by ~2^-10, the
    // exponent multiplies that, and the output is rounded once more. Larger exponents scale it.
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 4e-3;
    fusion::usePixelFunction(
        t, PixelFunction::of(
               kGammaShader, [perChannel](const ParamSet& ps, const GraphSettings&, const std::vector<bool>&) {
                   const auto p = PowerParams::of(ps, perChannel);
                   const auto& e = p.exponent;
                   return std::vector<gpu::Uniform>{gpu::Uniform::vec3("u_$exponent", e[0], e[1], e[2]),
                                                    gpu::Uniform::integer("u_$premultiplied", p.premultiplied ? 1 : 0)};
               }));
    t.cpu = [perChannel](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const auto p = PowerParams::of(c.params, perChannel);
        return std::vector<ImageD>{
            mapColour(*c.inputs[0], p.premultiplied, [&](double v, int k) { return signedPow(v, p.exponent[k]); })};
    };
    registry.add(std::move(t));
}

void addSrgbNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "srgb";
    t.family = "color";
    t.description =
        "Exact piecewise IEC 61966-2-1 sRGB curve, to linear or to sRGB, on un-premultiplied colour "
        "(output has the input's size).";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {enumParam("direction", "to-linear", {"to-linear", "to-srgb"},
                          "to-linear: decode sRGB-encoded values; to-srgb: encode linear values"),
                boolParam("premultiplied", true, kPremultipliedHelp)};
    // Measured (tests/ColorTest.cpp, llvmpipe; 64² pattern and the [-2, 4] ramp): fp32 max rel
    // 7.2e-7 (to linear), 3.0e-7 (to sRGB). fp16 max rel 2.9e-3 (to linear on the ramp: the slope
    // 2.4 of the power segment times the ~2^-10 error of c/α in half, plus the output rounding).
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 4e-3;
    fusion::usePixelFunction(
        t, PixelFunction::of(kSrgbShader, [](const ParamSet& ps, const GraphSettings&, const std::vector<bool>&) {
            const auto p = SrgbParams::of(ps);
            return std::vector<gpu::Uniform>{gpu::Uniform::integer("u_$toLinear", p.toLinear ? 1 : 0),
                                             gpu::Uniform::integer("u_$premultiplied", p.premultiplied ? 1 : 0)};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const auto p = SrgbParams::of(c.params);
        return std::vector<ImageD>{mapColour(*c.inputs[0], p.premultiplied, [&](double v, int) {
            return p.toLinear ? srgbToLinear(v) : linearToSrgb(v);
        })};
    };
    registry.add(std::move(t));
}

void addInvertNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "invert";
    t.family = "color";
    t.description =
        "The colour's complement under its alpha, alpha kept: alpha − c on premultiplied colour (1 − c "
        "on the stored values with premultiplied off); output has the input's size.";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {boolParam("premultiplied", true,
                          "input is premultiplied: alpha − c, the straight colour's 1 − c/alpha re-premultiplied "
                          "without a division; off: 1 − c on the stored RGB")};
    // One subtraction, rounded once in fp32; in half the output's rounding (llvmpipe truncates:
    // one half ulp, 2^-11) plus the inputs' own rounding to half on upload (2^-12 each).
    t.toleranceFloat = 1e-7;
    t.toleranceHalf = 1.5e-3;
    fusion::usePixelFunction(
        t, PixelFunction::of(kInvertShader, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            return std::vector<gpu::Uniform>{
                gpu::Uniform::integer("u_$premultiplied", p.getBool("premultiplied") ? 1 : 0)};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const bool premultiplied = c.params.getBool("premultiplied");
        ImageD out = *c.inputs[0];
        for (std::size_t i = 0; i < out.pixels.size(); i += 4)
            for (std::size_t k = 0; k < 3; ++k)
                out.pixels[i + k] = (premultiplied ? out.pixels[i + 3] : 1.0) - out.pixels[i + k];
        return std::vector<ImageD>{std::move(out)};
    };
    registry.add(std::move(t));
}

}  // namespace

void registerColorNodes(NodeRegistry& registry) {
    addPowerNode(registry, true);
    addPowerNode(registry, false);
    addSrgbNode(registry);
    addInvertNode(registry);
    color::registerOcioNode(registry);
    color::registerGradeNode(registry);
    color::registerMatrixNodes(registry);
}

}  // namespace gouache
