// The `grade` node (colour family): the compositor's linear remap with a gamma, as in Nuke's Grade.
// Per RGB channel, with A = multiply·(gain − lift)/(whitepoint − blackpoint) and
// B = offset + lift − A·blackpoint:
//     v = A·c + B                    blackpoint → lift, whitepoint → gain, then × multiply, + offset
//     v = v^(1/gamma) where v > 0    (values ≤ 0 are left as they are; gamma 1 skips the power)
//     v = max(v, 0) with clamp_black (NaN → 0), min(v, 1) with clamp_white (NaN stays)
// Alpha passes through. With `premultiplied` (the default) the grade works on c/α where α > 0
// and re-premultiplies; a remap need not map 0 to 0 (lift, offset), so pixels with α ≤ 0 pass
// unchanged (transparent pixels must not start to glow), as in the ocio node. whitepoint must
// differ from blackpoint in every channel (an invalid graph naming the node otherwise). The
// identity (A = 1, B = 0, no gamma, no clamp) folds onto its input and runs no pass.
//
// A and B are formed in fp64 on the host and handed to the shader as fp32 uniforms; the fp64
// reference uses the same A and B in double.
#include <array>
#include <cmath>
#include <string>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"

namespace gouache::color {

namespace {

const char* kGradeShader = R"(
uniform vec3 u_$a;
uniform vec3 u_$b;
uniform vec3 u_$exponent;   // 1/gamma
uniform int u_$power;       // some channel has gamma != 1
uniform int u_$clampBlack;
uniform int u_$clampWhite;
uniform int u_$premultiplied;
vec3 $grade(vec3 c) {
    vec3 v = u_$a * c + u_$b;
    if (u_$power != 0) {
        bvec3 positive = greaterThan(v, vec3(0.0));
        bvec3 curved = notEqual(u_$exponent, vec3(1.0));  // gamma 1 channels stay exact
        bvec3 on = bvec3(positive.x && curved.x, positive.y && curved.y, positive.z && curved.z);
        v = mix(v, pow(max(v, vec3(0.0)), u_$exponent), on);
    }
    // Selects, not min/max (which GLSL leaves undefined for NaN): NaN → 0 under clamp_black, kept
    // under clamp_white alone, as the reference does (test ColorGrade.NanUnderTheClampsMatchesTheReference).
    if (u_$clampBlack != 0) v = mix(vec3(0.0), v, greaterThan(v, vec3(0.0)));
    precise vec3 w = v;  // keeps the compiler from turning the select below into min(), which drops NaN
    if (u_$clampWhite != 0) w = mix(v, vec3(1.0), greaterThan(v, vec3(1.0)));
    return w;
}
vec4 $apply(vec4 p) {
    if (u_$premultiplied == 0) return vec4($grade(p.rgb), p.a);
    return p.a > 0.0 ? vec4($grade(p.rgb / p.a) * p.a, p.a) : p;
}
)";

// grade's params as the fold, GPU and reference hooks use them, decoded once: the per-channel line and
// exponent, and the flags (the size and tolerance hooks check the raw points and gammas).
struct GradeCoefficients {
    std::array<double, 3> a{}, b{}, exponent{};
    bool power = false;
    bool clampBlack = false, clampWhite = false, premultiplied = true;
};

GradeCoefficients coefficientsOf(const ParamSet& p) {
    const auto& black = p.getVector("blackpoint");
    const auto& white = p.getVector("whitepoint");
    const auto& lift = p.getVector("lift");
    const auto& gain = p.getVector("gain");
    const auto& multiply = p.getVector("multiply");
    const auto& offset = p.getVector("offset");
    const auto& gamma = p.getVector("gamma");
    GradeCoefficients g;
    for (int k = 0; k < 3; ++k) {
        const double range = white[k] - black[k];
        g.a[k] = range != 0 ? multiply[k] * (gain[k] - lift[k]) / range : 0.0;
        g.b[k] = offset[k] + lift[k] - g.a[k] * black[k];
        g.exponent[k] = 1.0 / gamma[k];
        g.power = g.power || gamma[k] != 1.0;
    }
    g.clampBlack = p.getBool("clamp_black");
    g.clampWhite = p.getBool("clamp_white");
    g.premultiplied = p.getBool("premultiplied");
    return g;
}

double gradeValue(double c, const GradeCoefficients& g, int k, bool clampBlack, bool clampWhite) {
    double v = g.a[k] * c + g.b[k];
    if (v > 0 && g.exponent[k] != 1.0) v = std::pow(v, g.exponent[k]);
    if (clampBlack) v = v > 0 ? v : 0.0;  // NaN → 0
    if (clampWhite) v = v > 1 ? 1.0 : v;  // NaN stays
    return v;
}

const char* const kChannel[3] = {"r", "g", "b"};

}  // namespace

void registerGradeNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "grade";
    t.family = "color";
    t.description =
        "Linear remap with a gamma (Nuke's Grade): blackpoint -> lift, whitepoint -> gain, times multiply, plus "
        "offset, then v^(1/gamma) where v > 0, optional clamps; on un-premultiplied colour (output has the input's "
        "size).";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {
        vec3Param("blackpoint", {0, 0, 0}, std::nullopt, std::nullopt, "input level that becomes lift (per R, G, B)"),
        vec3Param("whitepoint", {1, 1, 1}, std::nullopt, std::nullopt,
                  "input level that becomes gain; must differ from blackpoint in every channel"),
        vec3Param("lift", {0, 0, 0}, std::nullopt, std::nullopt, "output level of blackpoint"),
        vec3Param("gain", {1, 1, 1}, std::nullopt, std::nullopt, "output level of whitepoint"),
        vec3Param("multiply", {1, 1, 1}, std::nullopt, std::nullopt, "scales the remapped value"),
        vec3Param("offset", {0, 0, 0}, std::nullopt, std::nullopt, "added after multiply"),
        vec3Param("gamma", {1, 1, 1}, 0.01, 100.0, "v^(1/gamma) where v > 0; 1 = none"),
        boolParam("clamp_black", false, "clamp results below 0 to 0"),
        boolParam("clamp_white", false, "clamp results above 1 to 1"),
        boolParam("premultiplied", true,
                  "un-premultiply (alpha > 0) before and re-premultiply after; alpha <= 0 passes unchanged. Off: "
                  "grade the stored RGB as it is"),
    };
    // Measured (tests/GradeTest.cpp, llvmpipe; 64² pattern and a ramp of straight colour in
    // [-0.5, 2] with alpha 1/64 .. 1, four settings): fp32 max rel 3.2e-7 (A and B rounded to
    // fp32, one fma, and llvmpipe's pow a few ulp); 2e-6 as for the power curves. fp16 max rel
    // 2.2e-3: c/α with both rounded to half (~2^-10), scaled by the slope A and the exponent, and
    // the output rounded once more; 4e-3 as for the power curves.
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 4e-3;
    // v^(1/gamma) multiplies a relative error of v by 1/gamma: a gamma of 0.01 (the range's edge)
    // turns one ulp into 100 (measured fp32 1.5e-5 there).
    t.toleranceFor = [](const ParamSet& ps) {
        double p = 1;
        for (double g : ps.getVector("gamma")) p = std::max(p, 1.0 / g);
        return NodeType::Tolerance{2e-6 * p, 4e-3 * p};
    };
    t.toleranceNote = "times max(1, 1/gamma) of the smallest gamma (the power amplifies relative errors by 1/gamma)";
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const auto& black = c.params.getVector("blackpoint");
        const auto& white = c.params.getVector("whitepoint");
        for (int k = 0; k < 3; ++k)
            if (white[k] == black[k])
                return Error(ErrorKind::InvalidGraph, "params whitepoint and blackpoint are both " +
                                                          std::to_string(white[k]) + " in channel " + kChannel[k] +
                                                          ": they must differ in every channel")
                    .about("whitepoint");
        return std::vector<Size>{c.inputs[0].value()};
    };
    // The identity grade (the defaults) folds onto its input: no pass, and the plan says so.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const GradeCoefficients g = coefficientsOf(c.params);
        for (int k = 0; k < 3; ++k)
            if (g.a[k] != 1.0 || g.b[k] != 0.0) return std::nullopt;
        if (g.power || g.clampBlack || g.clampWhite) return std::nullopt;
        return 0;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kGradeShader, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            const GradeCoefficients g = coefficientsOf(p);
            return std::vector<gpu::Uniform>{
                gpu::Uniform::vec3("u_$a", g.a[0], g.a[1], g.a[2]),
                gpu::Uniform::vec3("u_$b", g.b[0], g.b[1], g.b[2]),
                gpu::Uniform::vec3("u_$exponent", g.exponent[0], g.exponent[1], g.exponent[2]),
                gpu::Uniform::integer("u_$power", g.power ? 1 : 0),
                gpu::Uniform::integer("u_$clampBlack", g.clampBlack ? 1 : 0),
                gpu::Uniform::integer("u_$clampWhite", g.clampWhite ? 1 : 0),
                gpu::Uniform::integer("u_$premultiplied", g.premultiplied ? 1 : 0)};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const GradeCoefficients g = coefficientsOf(c.params);
        const bool premultiplied = g.premultiplied;
        const bool clampBlack = g.clampBlack, clampWhite = g.clampWhite;
        ImageD out = *c.inputs[0];
        for (std::size_t i = 0; i < out.pixels.size(); i += 4) {
            double* px = &out.pixels[i];
            if (premultiplied && !(px[3] > 0)) continue;  // transparent: unchanged
            for (int k = 0; k < 3; ++k) {
                const double v = premultiplied ? px[k] / px[3] : px[k];
                const double r = gradeValue(v, g, k, clampBlack, clampWhite);
                px[k] = premultiplied ? r * px[3] : r;
            }
        }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {
        {"lift", std::vector<double>{0.05, 0.0, 0.02}},  // the defaults are the identity, which folds away
        {"gain", std::vector<double>{1.2, 0.9, 1.1}},
        {"gamma", std::vector<double>{1.3, 1.0, 0.8}}};
    registry.add(std::move(t));
}

}  // namespace gouache::color
