// The blend family (besides `over`, in nodes/blend/Over.cpp): two-input compositing on premultiplied
// RGBA, all in the fragment shader (never GL fixed-function blending): the arithmetic is fp32
// whatever the working format, with no fixed-function clamping or blend-unit precision.
//
//   porter_duff     co = Fa·cs + Fb·cb (all four channels) with the classic Porter–Duff factor
//                   table, plus `plus` (Fa = Fb = 1, not clamped: linear light may exceed 1).
//   blend_equation  the OpenGL blend equations add / subtract / reverse_subtract / min / max with
//                   glBlendFuncSeparate-style factors and a constant colour (glBlendColor);
//                   min and max ignore the factors, as in GL.
//   blend           the W3C Compositing and Blending Level 1 modes (separable and
//                   non-separable), composited with source-over:
//                     co = cs·(1 − αb) + cb·(1 − αs) + αs·αb·B(Cb, Cs),  αo = αs + αb·(1 − αs)
//                   where Cs, Cb are the un-premultiplied colours.
//
// Shared rules (every node of the family, `over` included):
//  * Inputs: `fg` (source), `bg` (backdrop), optional `mask`. Output size = bg's size; fg and
//    mask are placed with their top-left pixel on bg's (0, 0) and are transparent (0,0,0,0)
//    where they do not reach; parts beyond bg's edges are cropped.
//  * `fg_straight` / `bg_straight`: that input holds straight (un-premultiplied) colour; it is
//    premultiplied on read (rgb·a) before anything else.
//  * Opacity and mask: with r = the node's result from fg and bg (both premultiplied),
//      k   = opacity · clamp(mask.a, 0, 1)      (k = opacity when no mask is connected;
//                                                mask.a = 0 outside the mask's extent)
//      out = bg·(1 − k) + r·k                    (all four channels)
//    so opacity 0 or a mask alpha of 0 returns bg exactly, and k = 1 returns r exactly. Only
//    the mask's alpha is used, so the mask needs no straight flag.
//  * Un-premultiplying (blend modes): C = c/α for α > 2^-32, else C = 0. The cs·(1−αb) and
//    cb·(1−αs) terms use the premultiplied values as given, so additive light (α = 0, c > 0)
//    still passes through.
//
// Edge rules of `blend` (beyond the spec's own, chosen so that no NaN or Inf comes out of finite
// input, alpha 0 included, and so that the extensions are continuous with the spec's formulas):
//  * color_dodge: Cb = 0 → 0; Cs ≥ 1 → 1 (the spec's Cs = 1 rule, extended to HDR sources);
//    else min(1, Cb/(1 − Cs)).
//  * color_burn: Cb = 1 → 1; Cs ≤ 2^-32 → 0 (the spec's Cs = 0 rule, extended so the quotient
//    cannot overflow); else 1 − min(1, (1 − Cb)/Cs).
//  * ClipColor (L = Lum(C), n = min, x = max, x taken before the first step as in the spec):
//      n < 0: C = L + (C − L)·k1, k1 = L/(L − n) for L > 0, else 0
//      x > 1: C = L + (C − L)·k2, k2 = (1 − L)/(x − L) for L < 1, else 0
//    Each quotient is in [0, 1] with a denominator at least as large as its numerator, so it
//    never divides by ~0. Where no in-range colour of luminance L exists (n < 0 with L ≤ 0, or
//    x > 1 with L ≥ 1: HDR or negative input) the colour becomes the grey of luminance L, which
//    is also the limit of the spec's formula as L reaches 0 or 1.
//  * SetSat(C, s): (C − Cmin)/(Cmax − Cmin)·s when Cmax − Cmin > 0, else 0 (the spec's
//    Cmax = Cmin case); the quotient is in [0, 1].
// In the half working format a finite result beyond the largest half (65504; e.g. color_burn
// of an HDR backdrop under a near-black source) is stored as ±Inf by the texture format itself.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"
#include "nodes/blend/FamilyParams.h"

namespace gouache {

namespace {

// Alphas at or below this are treated as zero when un-premultiplying (a power of two, so fp32
// and fp64 agree exactly on which side a value is).
constexpr double kAlphaTiny = 2.3283064365386963e-10;  // 2^-32

// ---------------------------------------------------------------------------------------------
// Shared GPU prologue: the family's straight-alpha and opacity rules around each node's
// `vec4 $composite(vec4 s, vec4 b)`. Every node of the family is a pixel function
// (graph/Fusion.h): its inputs arrive already placed (transparent outside their extent), an
// unconnected mask reads as (1, 1, 1, 1) so that k = opacity · 1 = opacity exactly, and `$` marks
// the names the fusion generator makes unique.

const char* kPrologue = R"(
uniform int u_$fgStraight;
uniform int u_$bgStraight;
uniform float u_$opacity;
const float $ALPHA_TINY = 2.3283064365386963e-10;  // 2^-32

vec4 $composite(vec4 s, vec4 b);

vec4 $apply(vec4 s, vec4 b, vec4 mask) {
    if (u_$bgStraight != 0) b.rgb *= b.a;
    if (u_$fgStraight != 0) s.rgb *= s.a;
    float k = u_$opacity * clamp(mask.a, 0.0, 1.0);
    vec4 r = $composite(s, b);
    return b * (1.0 - k) + r * k;
}
)";

constexpr int kFg = 0, kBg = 1, kMask = 2;

std::vector<PortSpec> familyInputs() {
    return {{"fg", false, "source (premultiplied RGBA unless fg_straight), placed at the top-left"},
            {"bg", false, "backdrop (premultiplied RGBA unless bg_straight); sets the output size"},
            {"mask", true,
             "its alpha (clamped to [0, 1], 0 outside its extent, placed at the top-left) "
             "scales the blend: out = lerp(bg, result, opacity * mask.a)"}};
}

std::vector<ParamSpec> familyParams() {
    return {floatParam("opacity", 1.0, 0.0, 1.0, "out = lerp(bg, result, opacity * mask.a); 0 returns bg"),
            boolParam("fg_straight", false, "fg holds straight (un-premultiplied) colour: premultiply it on read"),
            boolParam("bg_straight", false, "bg holds straight (un-premultiplied) colour: premultiply it on read")};
}

// Position of `value` in `values` (the schema has validated it already).
int enumIndex(const std::vector<std::string>& values, const std::string& value) {
    auto it = std::find(values.begin(), values.end(), value);
    return it == values.end() ? 0 : int(it - values.begin());
}

// Makes t a pixel function: prologue + `body` (which defines $composite()), with the node's own
// uniforms from `own` plus the family's.
void useFamilyPixelFunction(NodeType& t, const char* body,
                            std::function<std::vector<gpu::Uniform>(const ParamSet&)> own) {
    auto uniforms = [own = std::move(own)](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
        std::vector<gpu::Uniform> u = own(p);
        const blend::FamilyParams f = blend::FamilyParams::of(p);
        u.push_back(gpu::Uniform::integer("u_$fgStraight", f.fgStraight ? 1 : 0));
        u.push_back(gpu::Uniform::integer("u_$bgStraight", f.bgStraight ? 1 : 0));
        u.push_back(gpu::Uniform::scalar("u_$opacity", f.opacity));
        return u;
    };
    fusion::usePixelFunction(t, PixelFunction::of(std::string(kPrologue) + body, std::move(uniforms)));
}

using Px = std::array<double, 4>;
using CompositeFn = std::function<Px(const Px& s, const Px& b)>;

// The fp64 reference of the shared rules around a per-pixel composite.
Result<std::vector<ImageD>> referenceFamily(const NodeCpuContext& c, const CompositeFn& composite) {
    const ImageD& fg = *c.inputs[kFg];
    const ImageD& bg = *c.inputs[kBg];
    const ImageD* mask = c.inputs.size() > std::size_t(kMask) ? c.inputs[kMask] : nullptr;
    const blend::FamilyParams f = blend::FamilyParams::of(c.params);
    const bool fgStraight = f.fgStraight, bgStraight = f.bgStraight;
    const double opacity = f.opacity;
    ImageD out(bg.width, bg.height);
    for (int y = 0; y < bg.height; ++y)
        for (int x = 0; x < bg.width; ++x) {
            Px b, s{0, 0, 0, 0};
            for (int k = 0; k < 4; ++k) b[k] = bg.at(x, y)[k];
            if (x < fg.width && y < fg.height)
                for (int k = 0; k < 4; ++k) s[k] = fg.at(x, y)[k];
            if (bgStraight)
                for (int k = 0; k < 3; ++k) b[k] *= b[3];
            if (fgStraight)
                for (int k = 0; k < 3; ++k) s[k] *= s[3];
            double kk = opacity;
            if (mask) {
                double m = (x < mask->width && y < mask->height) ? mask->at(x, y)[3] : 0.0;
                kk *= std::clamp(m, 0.0, 1.0);
            }
            Px r = composite(s, b);
            double* o = out.at(x, y);
            for (int k = 0; k < 4; ++k) o[k] = b[k] * (1.0 - kk) + r[k] * kk;
        }
    return std::vector<ImageD>{std::move(out)};
}

Result<std::vector<Size>> bgSize(const SizeContext& c) { return std::vector<Size>{c.inputs[kBg].value()}; }

NodeType familyType(std::string name, std::string description) {
    NodeType t;
    t.name = std::move(name);
    t.family = "blend";
    t.description = std::move(description);
    t.inputs = familyInputs();
    t.params = familyParams();
    t.outputSizes = bgSize;
    // Zero opacity returns bg exactly: fold onto it (no pass, fg and mask never run), unless bg
    // needs premultiplying first.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const blend::FamilyParams f = blend::FamilyParams::of(c.params);
        if (f.opacity == 0.0 && !f.bgStraight) return int(kBg);
        return std::nullopt;
    };
    return t;
}

// ---------------------------------------------------------------------------------------------
// porter_duff

const std::vector<std::string> kPorterDuffOps = {"clear",    "src",    "dst",     "src_over", "dst_over",
                                                 "src_in",   "dst_in", "src_out", "dst_out",  "src_atop",
                                                 "dst_atop", "xor",    "plus"};

// (Fa, Fb) of Porter & Duff (1984), table 1, plus `plus` (their "plus", Fa = Fb = 1).
std::array<double, 2> porterDuffFactors(int op, double as, double ab) {
    switch (op) {
        case 0: return {0, 0};             // clear
        case 1: return {1, 0};             // src
        case 2: return {0, 1};             // dst
        case 3: return {1, 1 - as};        // src_over
        case 4: return {1 - ab, 1};        // dst_over
        case 5: return {ab, 0};            // src_in
        case 6: return {0, as};            // dst_in
        case 7: return {1 - ab, 0};        // src_out
        case 8: return {0, 1 - as};        // dst_out
        case 9: return {ab, 1 - as};       // src_atop
        case 10: return {1 - ab, as};      // dst_atop
        case 11: return {1 - ab, 1 - as};  // xor
        default: return {1, 1};            // plus
    }
}

const char* kPorterDuffGlsl = R"(
uniform int u_$op;
vec2 $factors(float as, float ab) {
    switch (u_$op) {
        case 0: return vec2(0.0, 0.0);
        case 1: return vec2(1.0, 0.0);
        case 2: return vec2(0.0, 1.0);
        case 3: return vec2(1.0, 1.0 - as);
        case 4: return vec2(1.0 - ab, 1.0);
        case 5: return vec2(ab, 0.0);
        case 6: return vec2(0.0, as);
        case 7: return vec2(1.0 - ab, 0.0);
        case 8: return vec2(0.0, 1.0 - as);
        case 9: return vec2(ab, 1.0 - as);
        case 10: return vec2(1.0 - ab, as);
        case 11: return vec2(1.0 - ab, 1.0 - as);
        default: return vec2(1.0, 1.0);
    }
}
vec4 $composite(vec4 s, vec4 b) {
    vec2 f = $factors(s.a, b.a);
    return f.x * s + f.y * b;
}
)";

// porter_duff's one param, decoded once for both hooks: the operator's index in kPorterDuffOps.
int porterDuffOperator(const ParamSet& p) { return enumIndex(kPorterDuffOps, p.getString("operator")); }

void registerPorterDuff(NodeRegistry& registry) {
    NodeType t = familyType("porter_duff",
                            "Porter-Duff operator co = Fa*cs + Fb*cb on premultiplied fg (source) and bg "
                            "(backdrop); output has bg's size.");
    t.params.insert(t.params.begin(),
                    enumParam("operator", "src_over", kPorterDuffOps,
                              "clear, src, dst, src_over, dst_over, src_in, dst_in, src_out, dst_out, src_atop, "
                              "dst_atop, xor (Porter & Duff 1984) or plus (Fa = Fb = 1, unclamped)"));
    // Measured (BlendTest, pattern inputs and the edge-value grid, every operator): fp32 max rel
    // 1.2e-7 (two products and a sum in float, plus the opacity/mask lerp); fp16 max rel 1.5e-3
    // (inputs and result rounded to half, 2^-11 relative each).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 2e-3;
    useFamilyPixelFunction(t, kPorterDuffGlsl, [](const ParamSet& p) {
        return std::vector<gpu::Uniform>{gpu::Uniform::integer("u_$op", porterDuffOperator(p))};
    });
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const int op = porterDuffOperator(c.params);
        return referenceFamily(c, [op](const Px& s, const Px& b) {
            auto f = porterDuffFactors(op, s[3], b[3]);
            Px r;
            for (int k = 0; k < 4; ++k) r[k] = f[0] * s[k] + f[1] * b[k];
            return r;
        });
    };
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// blend_equation

const std::vector<std::string> kEquations = {"add", "subtract", "reverse_subtract", "min", "max"};
const std::vector<std::string> kFactors = {"zero",           "one",
                                           "src_color",      "one_minus_src_color",
                                           "dst_color",      "one_minus_dst_color",
                                           "src_alpha",      "one_minus_src_alpha",
                                           "dst_alpha",      "one_minus_dst_alpha",
                                           "constant_color", "one_minus_constant_color",
                                           "constant_alpha", "one_minus_constant_alpha"};

std::vector<std::string> withSame(const std::vector<std::string>& v) {
    std::vector<std::string> r{"same"};
    r.insert(r.end(), v.begin(), v.end());
    return r;
}

// The GL factor (R, G, B, A) for source S, destination D and constant K (OpenGL 4.5, table 17.2).
Px glFactor(int f, const Px& S, const Px& D, const Px& K) {
    auto all = [](double v) { return Px{v, v, v, v}; };
    auto oneMinus = [](const Px& v) { return Px{1 - v[0], 1 - v[1], 1 - v[2], 1 - v[3]}; };
    switch (f) {
        case 0: return all(0);
        case 1: return all(1);
        case 2: return S;
        case 3: return oneMinus(S);
        case 4: return D;
        case 5: return oneMinus(D);
        case 6: return all(S[3]);
        case 7: return all(1 - S[3]);
        case 8: return all(D[3]);
        case 9: return all(1 - D[3]);
        case 10: return K;
        case 11: return oneMinus(K);
        case 12: return all(K[3]);
        default: return all(1 - K[3]);
    }
}

double glEquation(int e, double s, double d, double sf, double df) {
    switch (e) {
        case 0: return sf * s + df * d;
        case 1: return sf * s - df * d;
        case 2: return df * d - sf * s;
        case 3: return std::min(s, d);  // min and max ignore the factors (GL)
        default: return std::max(s, d);
    }
}

struct EquationSetup {
    int eqRgb, eqAlpha, srcRgb, dstRgb, srcAlpha, dstAlpha;
    Px constant;
};

EquationSetup equationSetup(const ParamSet& p) {
    EquationSetup e;
    e.eqRgb = enumIndex(kEquations, p.getString("equation"));
    int ea = enumIndex(withSame(kEquations), p.getString("alpha_equation"));
    e.eqAlpha = ea == 0 ? e.eqRgb : ea - 1;
    e.srcRgb = enumIndex(kFactors, p.getString("src_factor"));
    e.dstRgb = enumIndex(kFactors, p.getString("dst_factor"));
    int sa = enumIndex(withSame(kFactors), p.getString("src_alpha_factor"));
    int da = enumIndex(withSame(kFactors), p.getString("dst_alpha_factor"));
    e.srcAlpha = sa == 0 ? e.srcRgb : sa - 1;
    e.dstAlpha = da == 0 ? e.dstRgb : da - 1;
    e.constant = p.getColor("constant");
    return e;
}

const char* kEquationGlsl = R"(
uniform int u_$eqRgb;
uniform int u_$eqAlpha;
uniform int u_$srcRgb;
uniform int u_$dstRgb;
uniform int u_$srcAlpha;
uniform int u_$dstAlpha;
uniform vec4 u_$constant;
vec4 $glFactor(int f, vec4 S, vec4 D) {
    switch (f) {
        case 0: return vec4(0.0);
        case 1: return vec4(1.0);
        case 2: return S;
        case 3: return 1.0 - S;
        case 4: return D;
        case 5: return 1.0 - D;
        case 6: return vec4(S.a);
        case 7: return vec4(1.0 - S.a);
        case 8: return vec4(D.a);
        case 9: return vec4(1.0 - D.a);
        case 10: return u_$constant;
        case 11: return 1.0 - u_$constant;
        case 12: return vec4(u_$constant.a);
        default: return vec4(1.0 - u_$constant.a);
    }
}
vec4 $glEquation(int e, vec4 S, vec4 D, vec4 sf, vec4 df) {
    switch (e) {
        case 0: return sf * S + df * D;
        case 1: return sf * S - df * D;
        case 2: return df * D - sf * S;
        case 3: return min(S, D);
        default: return max(S, D);
    }
}
vec4 $composite(vec4 s, vec4 b) {
    vec4 rgb = $glEquation(u_$eqRgb, s, b, $glFactor(u_$srcRgb, s, b), $glFactor(u_$dstRgb, s, b));
    vec4 a = $glEquation(u_$eqAlpha, s, b, $glFactor(u_$srcAlpha, s, b), $glFactor(u_$dstAlpha, s, b));
    return vec4(rgb.rgb, a.a);
}
)";

void registerBlendEquation(NodeRegistry& registry) {
    NodeType t = familyType("blend_equation",
                            "OpenGL blend equation (glBlendEquationSeparate/glBlendFuncSeparate/glBlendColor) "
                            "of fg (source S) and bg (destination D), evaluated in the shader; output has "
                            "bg's size.");
    std::vector<ParamSpec> own = {
        enumParam("equation", "add", kEquations,
                  "RGB equation: add S*sf + D*df, subtract S*sf - D*df, reverse_subtract D*df - S*sf, "
                  "min(S, D), max(S, D) (min and max ignore the factors)"),
        enumParam("alpha_equation", "same", withSame(kEquations), "alpha equation; same: as `equation`"),
        enumParam("src_factor", "one", kFactors, "RGB source factor sf (GL blend factor)"),
        enumParam("dst_factor", "one_minus_src_alpha", kFactors,
                  "RGB destination factor df; the defaults (one, one_minus_src_alpha) give premultiplied over"),
        enumParam("src_alpha_factor", "same", withSame(kFactors),
                  "alpha source factor (its alpha component is used); same: as src_factor"),
        enumParam("dst_alpha_factor", "same", withSame(kFactors), "alpha destination factor; same: as dst_factor"),
        colorParam("constant", {0, 0, 0, 0},
                   "the constant colour of constant_color / constant_alpha factors (used as given, "
                   "like glBlendColor)"),
    };
    t.params.insert(t.params.begin(), own.begin(), own.end());
    // Measured (BlendTest, pattern inputs, every equation and factor): fp32 max rel 9.3e-8 (two
    // products and a sum in float); fp16 max rel 1.8e-3 (inputs and result rounded to half,
    // 2^-11 relative each; src_color-type factors square the input's rounding).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 3e-3;
    useFamilyPixelFunction(t, kEquationGlsl, [](const ParamSet& p) {
        EquationSetup e = equationSetup(p);
        return std::vector<gpu::Uniform>{
            gpu::Uniform::integer("u_$eqRgb", e.eqRgb),       gpu::Uniform::integer("u_$eqAlpha", e.eqAlpha),
            gpu::Uniform::integer("u_$srcRgb", e.srcRgb),     gpu::Uniform::integer("u_$dstRgb", e.dstRgb),
            gpu::Uniform::integer("u_$srcAlpha", e.srcAlpha), gpu::Uniform::integer("u_$dstAlpha", e.dstAlpha),
            gpu::Uniform::vec4("u_$constant", e.constant)};
    });
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        EquationSetup e = equationSetup(c.params);
        return referenceFamily(c, [e](const Px& S, const Px& D) {
            Px sf = glFactor(e.srcRgb, S, D, e.constant), df = glFactor(e.dstRgb, S, D, e.constant);
            Px sfa = glFactor(e.srcAlpha, S, D, e.constant), dfa = glFactor(e.dstAlpha, S, D, e.constant);
            Px r;
            for (int k = 0; k < 3; ++k) r[k] = glEquation(e.eqRgb, S[k], D[k], sf[k], df[k]);
            r[3] = glEquation(e.eqAlpha, S[3], D[3], sfa[3], dfa[3]);
            return r;
        });
    };
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// blend: W3C Compositing and Blending Level 1, section 10 (blend modes) with simple alpha
// compositing (source-over).

const std::vector<std::string> kModes = {
    "normal",     "multiply",   "screen",     "overlay",   "darken", "lighten",    "color_dodge", "color_burn",
    "hard_light", "soft_light", "difference", "exclusion", "hue",    "saturation", "color",       "luminosity"};

using Rgb = std::array<double, 3>;

double multiplyB(double cb, double cs) { return cb * cs; }
double screenB(double cb, double cs) { return cb + cs - cb * cs; }
double hardLightB(double cb, double cs) { return cs <= 0.5 ? multiplyB(cb, 2 * cs) : screenB(cb, 2 * cs - 1); }
double softLightD(double cb) { return cb <= 0.25 ? ((16 * cb - 12) * cb + 4) * cb : std::sqrt(cb); }
double softLightB(double cb, double cs) {
    return cs <= 0.5 ? cb - (1 - 2 * cs) * cb * (1 - cb) : cb + (2 * cs - 1) * (softLightD(cb) - cb);
}
double colorDodgeB(double cb, double cs) {
    if (cb == 0) return 0;
    if (cs >= 1) return 1;
    return std::min(1.0, cb / (1 - cs));
}
double colorBurnB(double cb, double cs) {
    if (cb == 1) return 1;
    if (cs <= kAlphaTiny) return 0;
    return 1 - std::min(1.0, (1 - cb) / cs);
}

double separableB(int mode, double cb, double cs) {
    switch (mode) {
        case 0: return cs;                  // normal
        case 1: return multiplyB(cb, cs);   // multiply
        case 2: return screenB(cb, cs);     // screen
        case 3: return hardLightB(cs, cb);  // overlay = HardLight with the roles swapped
        case 4: return std::min(cb, cs);    // darken
        case 5: return std::max(cb, cs);    // lighten
        case 6: return colorDodgeB(cb, cs);
        case 7: return colorBurnB(cb, cs);
        case 8: return hardLightB(cb, cs);
        case 9: return softLightB(cb, cs);
        case 10: return std::abs(cb - cs);      // difference
        default: return cb + cs - 2 * cb * cs;  // exclusion
    }
}

double lum(const Rgb& c) { return 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2]; }
double cmin(const Rgb& c) { return std::min({c[0], c[1], c[2]}); }
double cmax(const Rgb& c) { return std::max({c[0], c[1], c[2]}); }

Rgb clipColor(Rgb c) {
    const double l = lum(c), n = cmin(c), x = cmax(c);
    if (n < 0) {
        double k = l > 0 ? l / (l - n) : 0.0;
        for (double& v : c) v = l + (v - l) * k;
    }
    if (x > 1) {
        double k = l < 1 ? (1 - l) / (x - l) : 0.0;
        for (double& v : c) v = l + (v - l) * k;
    }
    return c;
}

Rgb setLum(Rgb c, double l) {
    const double d = l - lum(c);
    for (double& v : c) v += d;
    return clipColor(c);
}

double sat(const Rgb& c) { return cmax(c) - cmin(c); }

Rgb setSat(const Rgb& c, double s) {
    const double mn = cmin(c), range = cmax(c) - mn;
    if (!(range > 0)) return {0, 0, 0};
    Rgb r;
    for (int k = 0; k < 3; ++k) r[k] = (c[k] - mn) / range * s;
    return r;
}

Rgb blendB(int mode, const Rgb& cb, const Rgb& cs) {
    switch (mode) {
        case 12: return setLum(setSat(cs, sat(cb)), lum(cb));  // hue
        case 13: return setLum(setSat(cb, sat(cs)), lum(cb));  // saturation
        case 14: return setLum(cs, lum(cb));                   // color
        case 15: return setLum(cb, lum(cs));                   // luminosity
        default: {
            Rgb r;
            for (int k = 0; k < 3; ++k) r[k] = separableB(mode, cb[k], cs[k]);
            return r;
        }
    }
}

Rgb unpremultiply(const Px& p) {
    if (!(p[3] > kAlphaTiny)) return {0, 0, 0};
    return {p[0] / p[3], p[1] / p[3], p[2] / p[3]};
}

const char* kBlendGlsl = R"(
uniform int u_$mode;

// A plain division: correctly rounded on llvmpipe (checked: 65536 random quotients, and a/a is
// exactly 1), so the edge rules at 0, 0.5 and 1 see the values fp64 sees. (A Newton step on the
// residual made it worse there: GLSL's fma() need not be fused.)
vec3 $unpremultiply(vec4 p) {
    if (!(p.a > $ALPHA_TINY)) return vec3(0.0);
    return p.rgb / p.a;
}

float $multiplyB(float cb, float cs) { return cb * cs; }
float $screenB(float cb, float cs) { return cb + cs - cb * cs; }
float $hardLightB(float cb, float cs) { return cs <= 0.5 ? $multiplyB(cb, 2.0 * cs) : $screenB(cb, 2.0 * cs - 1.0); }
float $softLightD(float cb) { return cb <= 0.25 ? ((16.0 * cb - 12.0) * cb + 4.0) * cb : sqrt(cb); }
float $softLightB(float cb, float cs) {
    return cs <= 0.5 ? cb - (1.0 - 2.0 * cs) * cb * (1.0 - cb) : cb + (2.0 * cs - 1.0) * ($softLightD(cb) - cb);
}
float $colorDodgeB(float cb, float cs) {
    if (cb == 0.0) return 0.0;
    if (cs >= 1.0) return 1.0;
    return min(1.0, cb / (1.0 - cs));
}
float $colorBurnB(float cb, float cs) {
    if (cb == 1.0) return 1.0;
    if (cs <= $ALPHA_TINY) return 0.0;
    return 1.0 - min(1.0, (1.0 - cb) / cs);
}
float $separableB(float cb, float cs) {
    switch (u_$mode) {
        case 0: return cs;
        case 1: return $multiplyB(cb, cs);
        case 2: return $screenB(cb, cs);
        case 3: return $hardLightB(cs, cb);
        case 4: return min(cb, cs);
        case 5: return max(cb, cs);
        case 6: return $colorDodgeB(cb, cs);
        case 7: return $colorBurnB(cb, cs);
        case 8: return $hardLightB(cb, cs);
        case 9: return $softLightB(cb, cs);
        case 10: return abs(cb - cs);
        default: return cb + cs - 2.0 * cb * cs;
    }
}

float $lum(vec3 c) { return 0.3 * c.r + 0.59 * c.g + 0.11 * c.b; }
float $cmin(vec3 c) { return min(c.r, min(c.g, c.b)); }
float $cmax(vec3 c) { return max(c.r, max(c.g, c.b)); }
vec3 $clipColor(vec3 c) {
    float l = $lum(c), n = $cmin(c), x = $cmax(c);
    if (n < 0.0) {
        float k = l > 0.0 ? l / (l - n) : 0.0;
        c = l + (c - l) * k;
    }
    if (x > 1.0) {
        float k = l < 1.0 ? (1.0 - l) / (x - l) : 0.0;
        c = l + (c - l) * k;
    }
    return c;
}
vec3 $setLum(vec3 c, float l) { return $clipColor(c + (l - $lum(c))); }
float $sat(vec3 c) { return $cmax(c) - $cmin(c); }
vec3 $setSat(vec3 c, float s) {
    float mn = $cmin(c), range = $cmax(c) - mn;
    if (!(range > 0.0)) return vec3(0.0);
    return (c - mn) / range * s;
}
vec3 $blendB(vec3 cb, vec3 cs) {
    switch (u_$mode) {
        case 12: return $setLum($setSat(cs, $sat(cb)), $lum(cb));
        case 13: return $setLum($setSat(cb, $sat(cs)), $lum(cb));
        case 14: return $setLum(cs, $lum(cb));
        case 15: return $setLum(cb, $lum(cs));
        default: return vec3($separableB(cb.r, cs.r), $separableB(cb.g, cs.g), $separableB(cb.b, cs.b));
    }
}
vec4 $composite(vec4 s, vec4 b) {
    vec3 B = $blendB($unpremultiply(b), $unpremultiply(s));
    vec3 co = s.rgb * (1.0 - b.a) + b.rgb * (1.0 - s.a) + (s.a * b.a) * B;
    return vec4(co, s.a + b.a * (1.0 - s.a));
}
)";

// blend's one param, decoded once for both hooks: the mode's index in kModes.
int blendMode(const ParamSet& p) { return enumIndex(kModes, p.getString("mode")); }

void registerBlend(NodeRegistry& registry) {
    NodeType t = familyType("blend",
                            "W3C blend mode B(Cb, Cs) of fg (source) onto bg (backdrop) with source-over "
                            "compositing; output has bg's size.");
    t.params.insert(t.params.begin(),
                    enumParam("mode", "normal", kModes,
                              "W3C Compositing and Blending Level 1 mode: separable normal ... exclusion, "
                              "non-separable hue, saturation, color, luminosity"));
    // Measured (BlendTest). fp32: ≤ 5.2e-7 on pattern inputs (worst color_burn; most modes
    // ~1e-7), 9.5e-7 on the edge-value grid (color/luminosity with α = 2, where co is a
    // difference of terms 4× larger than itself). fp16: the inputs are rounded to half
    // (2^-11 relative) and some modes amplify that: color_burn 7.8e-3, saturation 4.6e-3,
    // color_dodge 3.1e-3 (quotients near their poles, SetSat on near-grey colours); every other
    // mode ≤ 1.4e-3, which the tests check separately; the grid (half-exact values) ≤ 9.6e-4.
    //
    // Per mode (toleranceFor), measured at 512² on noise that is not half-exact (bench/results/
    // nodes.csv): the separable polynomial modes stay within 1.5e-3 in half and 2e-7 in float.
    // color_dodge and color_burn are quotients with a pole (dodge at Cs = 1, burn at Cs = 0) and a
    // jump beside it (Cb = 0, Cb = 1): rounding an input to half can move the result across the
    // whole clamp range, so in half no bound below 1 holds for every input (0.14 measured on
    // noise). hue and saturation divide by max − min of a colour (SetSat), which rounding to half
    // changes by its whole size on near-grey colours: no bound below the colour's own range holds
    // (1.2e-2 measured); color and luminosity only shift by a luminance (2.6e-3).
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 1e-2;
    t.toleranceFor = [](const ParamSet& ps) {
        const std::string& mode = ps.getString("mode");
        if (mode == "color_dodge" || mode == "color_burn" || mode == "hue" || mode == "saturation")
            return NodeType::Tolerance{4e-6, 1.0};
        if (mode == "color" || mode == "luminosity") return NodeType::Tolerance{2e-6, 1e-2};
        return NodeType::Tolerance{1e-6, 3e-3};
    };
    t.toleranceNote =
        "by mode: the separable polynomial modes 1e-6 (float), 3e-3 (half); color, luminosity 2e-6, 1e-2; "
        "color_dodge, color_burn, hue, saturation 4e-6 in float and no bound below 1 in half (a pole or "
        "a division by a colour's range that rounding an input to half can cross)";
    useFamilyPixelFunction(t, kBlendGlsl, [](const ParamSet& p) {
        return std::vector<gpu::Uniform>{gpu::Uniform::integer("u_$mode", blendMode(p))};
    });
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const int mode = blendMode(c.params);
        return referenceFamily(c, [mode](const Px& s, const Px& b) {
            Rgb B = blendB(mode, unpremultiply(b), unpremultiply(s));
            Px r;
            for (int k = 0; k < 3; ++k) r[k] = s[k] * (1 - b[3]) + b[k] * (1 - s[3]) + s[3] * b[3] * B[k];
            r[3] = s[3] + b[3] * (1 - s[3]);
            return r;
        });
    };
    registry.add(std::move(t));
}

}  // namespace

void registerBlendNodes(NodeRegistry& registry) {
    registerPorterDuff(registry);
    registerBlendEquation(registry);
    registerBlend(registry);
}

}  // namespace gouache
