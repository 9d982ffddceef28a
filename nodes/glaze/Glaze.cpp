// The glaze family (watercolor): `glaze`, Kubelka–Munk optical compositing of up to four glazes
// over paper, after Curtis, Anderson, Seims, Fleischer & Salesin 1997, "Computer-Generated
// Watercolor", section 5. The textbook formulas, the reference form and Curtis' inverse (K, S
// from a unit layer's colour over white and over black) are in nodes/glaze/KubelkaMunk.h.
//
// Per pixel and RGB channel, layer i (0 = top … 3 = bottom) has absorption K_i and scattering S_i
// per unit thickness (given, or from Curtis' inverse) and thickness x_i = scale_i · t_i, where t_i
// is one channel (or the Rec. 709 luminance) of input thickness<i>. The stack is composed from
// the paper upward:
//     R ← R_paper;  for i = 3 … 0:  R ← R_i + T_i²·R/(1 − R_i·R)
// which is the two-layer rule R = R1 + T1²R2/(1 − R1R2), T = T1T2/(1 − R1R2) with the paper as a
// bottom layer {R_paper, T = 0}. The `result` param can instead give the stack's own R or T
// (composed the same way from an empty bottom {R = 0, T = 1}): its reflectance over black and its
// transmittance, which is what the tests use to see T.
//
// The shader's layer formula (derived here; the reference uses a different, independent form):
// multiply Curtis' R = sinh u/(a sinh u + b cosh u), T = b/(a sinh u + b cosh u), u = bSx, by S:
// with α = aS = K + S and β = bS = √(K(K + 2S)),
//     R = S·sinh u/(α sinh u + β cosh u),   T = β/(α sinh u + β cosh u),   u = βx.
// With E = e^{−2u}, sinh u = e^u(1 − E)/2 and cosh u = e^u(1 + E)/2, so
//     α sinh u + β cosh u = (e^u/2)·((α + β) − (α − β)E) = (e^u/2)·(2β + (α − β)(1 − E)),
//     R = S(1 − E)/(2β + (α − β)(1 − E)),   T = 2β·e^{−u}/(2β + (α − β)(1 − E))
// (the e^{−2bSx} form, times S). Two more steps remove every cancellation and every division by
// zero: α − β = (α² − β²)/(α + β) = S²/(K + S + β) =: d, computed as S·(S/(K + S + β)); and with
// the effective thickness g = (1 − E)/(2β), which is x for β → 0 and saturates at 1/(2β),
//     R = S·g/(1 + d·g),   T = e^{−u}/(1 + d·g).
// g is evaluated expm1-style: for z = 2u < 0.5 by its series g = x·Σ_{n≥0} (−z)ⁿ/(n + 1)! (8 terms,
// truncation < 1.1e-8 relative), so 1 − E is never formed by subtraction when it is small; for
// z ≥ 0.5, g = (1 − e^{−z})/(2β) where 1 − e^{−z} ≥ 0.39 (the exp error is amplified ≤ 2.5×).
// The limit cases fall out exactly: x = 0 gives g = 0, u = 0: R = 0, T = 1; K = 0 gives β = 0,
// g = x, d = S: R = Sx/(1 + Sx), T = 1/(1 + Sx); S = 0 gives d = 0: R = 0, T = e^{−Kx} (d is 0
// at K = S = 0). Thick layers: only e^{−u} and e^{−z} of non-positive arguments are formed, which
// underflow to 0 instead of overflowing, and g → 1/(2β); sinh and cosh are never formed. With
// x ≤ 1e30 (km::kMaxThickness; NaN and negative thickness → 0) and K, S ≤ 1e6 every intermediate
// stays below ~4e36 (z = 2βx ≤ 3.5e36), finite in fp32. The working format only changes texture
// storage (the shader computes in fp32), and every output lies in [0, 1], so half needs nothing
// more.
// Analytically 0 ≤ R, T and R + T ≤ 1; the shader clamps R and T to [0, 1] against rounding.
// The compositing denominator 1 − R1·R2 is kept ≥ km::kDenomEps (1e-6) in shader and reference.
//
// Output: linear RGB reflectance (or the stack's R or T), alpha 1. Size: the first connected
// thickness input's size; without any, the paper input's, else the graph's. Every connected
// thickness input and the paper must have that size (InvalidGraph naming the ports otherwise).
// A layer whose input is unconnected is absent; so is one with scale 0 or with K = S = 0 in every
// channel (its input is not evaluated). The paper input's RGB is its reflectance, clamped to
// [0, 1] (NaN → 0); its alpha is ignored.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"
#include "nodes/glaze/KubelkaMunk.h"

namespace gouache {

namespace {

constexpr int kLayers = 4;
const char* const kChannelNames[3] = {"r", "g", "b"};

// The pixel function (graph/Fusion.h): glaze runs in fused passes with its pixel-wise neighbours
// (a gamma or an over after it), and its own pass runs the same code. The int uniforms are flags
// the fusion generator writes in as constants, so absent layers and the unused paper branch
// compile away: u_$layers has bit i set where layer i takes part (its input has a value),
// u_$result is 0 over paper, 1 stack reflectance, 2 stack transmittance.
const char* kGlazeGlsl = R"(
uniform vec4 u_$K[4];        // absorption per layer (rgb)
uniform vec4 u_$S[4];        // scattering per layer (rgb)
uniform float u_$scale[4];   // thickness multiplier per layer
uniform int u_$channel;
uniform int u_$layers;
uniform int u_$hasPaper;
uniform int u_$result;
uniform vec3 u_$paper;       // paper reflectance without a paper input

const float $kMaxThickness = 1e30;
const float $kDenomEps = 1e-6;

// u_$channel 0..3: r, g, b, a; 4: Rec. 709 luminance.
float $thickness(vec4 v, float scale) {
    float t = u_$channel == 4 ? dot(v.rgb, vec3(0.2126, 0.7152, 0.0722)) : v[min(u_$channel, 3)];
    float x = t * scale;
    return x > 0.0 ? min(x, $kMaxThickness) : 0.0;  // negative and NaN: no paint
}

// R = S g/(1 + d g), T = e^{-u}/(1 + d g): see the file header of nodes/glaze/Glaze.cpp.
void $kmLayer(vec3 K, vec3 S, float x, out vec3 R, out vec3 T) {
    vec3 beta = sqrt(K * (K + 2.0 * S));
    vec3 u = beta * x;
    vec3 z = 2.0 * u;
    vec3 f = 1.0 - z * (1.0 / 2.0 - z * (1.0 / 6.0 - z * (1.0 / 24.0 - z * (1.0 / 120.0 -
             z * (1.0 / 720.0 - z * (1.0 / 5040.0 - z * (1.0 / 40320.0)))))));
    // mix with a bool vector selects; the unselected side may be NaN (0/0 at beta = 0).
    vec3 g = mix((1.0 - exp(-z)) / (2.0 * beta), x * f, lessThan(z, vec3(0.5)));
    vec3 sum = K + S + beta;
    vec3 d = mix(S * (S / sum), vec3(0.0), equal(sum, vec3(0.0)));
    vec3 den = 1.0 + d * g;
    R = S * g / den;
    T = exp(-u) / den;
}

// Lays layer i, of thickness input v, on top of the stack (R, T) where it takes part.
void $layerOnTop(int i, vec4 v, inout vec3 R, inout vec3 T) {
    if ((u_$layers & (1 << i)) == 0) return;
    vec3 Rl, Tl;
    $kmLayer(u_$K[i].rgb, u_$S[i].rgb, $thickness(v, u_$scale[i]), Rl, Tl);
    vec3 den = max(1.0 - Rl * R, vec3($kDenomEps));
    vec3 Rn = Rl + Tl * Tl * R / den;
    T = Tl * T / den;
    R = Rn;
}

vec4 $apply(vec4 t0, vec4 t1, vec4 t2, vec4 t3, vec4 paper) {
    vec3 R = vec3(0.0);
    vec3 T = vec3(1.0);  // the empty stack
    if (u_$result == 0) {
        R = u_$hasPaper != 0 ? mix(vec3(0.0), min(paper.rgb, vec3(1.0)), greaterThan(paper.rgb, vec3(0.0)))  // NaN -> 0
                             : u_$paper;
        T = vec3(0.0);
    }
    $layerOnTop(3, t3, R, T);
    $layerOnTop(2, t2, R, T);
    $layerOnTop(1, t1, R, T);
    $layerOnTop(0, t0, R, T);
    return vec4(clamp(u_$result == 2 ? T : R, 0.0, 1.0), 1.0);
}
)";

enum class ResultKind { OverPaper = 0, StackReflectance = 1, StackTransmittance = 2 };

ResultKind resultOf(const ParamSet& p) {
    const std::string& r = p.getString("result");
    return r == "stack_reflectance"     ? ResultKind::StackReflectance
           : r == "stack_transmittance" ? ResultKind::StackTransmittance
                                        : ResultKind::OverPaper;
}

int channelOf(const ParamSet& p) {
    const std::string& c = p.getString("thickness_channel");
    return c == "r" ? 0 : c == "g" ? 1 : c == "b" ? 2 : c == "a" ? 3 : 4;
}

std::string idx(const char* name, int i) { return name + std::to_string(i); }

struct LayerSetup {
    std::array<double, 3> K{}, S{};
    double scale = 1;
    bool clear() const {  // K = S = 0 everywhere: R = 0, T = 1 at any thickness
        for (int c = 0; c < 3; ++c)
            if (K[c] != 0 || S[c] != 0) return false;
        return true;
    }
};

// Each layer's K and S (from the params or Curtis' inverse) and scale.
Result<std::array<LayerSetup, kLayers>> layersOf(const ParamSet& p) {
    std::array<LayerSetup, kLayers> layers;
    for (int i = 0; i < kLayers; ++i) {
        LayerSetup& l = layers[i];
        l.scale = p.getFloat(idx("scale", i));
        if (p.getString(idx("mode", i)) == "colors") {
            const auto& w = p.getVector(idx("over_white", i));
            const auto& b = p.getVector(idx("over_black", i));
            for (int c = 0; c < 3; ++c) {
                auto ks = km::fromColors(w[c], b[c],
                                         "layer " + std::to_string(i) + " channel " + kChannelNames[c] + " (" +
                                             idx("over_white", i) + ", " + idx("over_black", i) + ")");
                if (!ks.ok()) return ks.error();
                l.K[c] = ks->K;
                l.S[c] = ks->S;
            }
        } else {
            const auto& k = p.getVector(idx("k", i));
            const auto& s = p.getVector(idx("s", i));
            for (int c = 0; c < 3; ++c) {
                l.K[c] = k[c];
                l.S[c] = s[c];
            }
        }
    }
    return layers;
}

std::string sizeText(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

// Port order: thickness0..3, paper.
constexpr int kPaperPort = kLayers;

Result<std::vector<Size>> glazeSizes(const SizeContext& c) {
    GOUACHE_TRY(layersOf(c.params));  // bad colour pairs are reported at load, before any pass
    int first = -1;
    for (int i = 0; i <= kPaperPort; ++i)
        if (c.inputs[i]) {
            first = i;
            break;
        }
    if (first < 0) return std::vector<Size>{c.settings.size};
    auto portName = [](int i) { return i == kPaperPort ? std::string("paper") : idx("thickness", i); };
    const Size s = *c.inputs[first];
    std::string problems;
    for (int i = first + 1; i <= kPaperPort; ++i)
        if (c.inputs[i] && !(*c.inputs[i] == s))
            problems += (problems.empty() ? "" : ", ") + portName(i) + " is " + sizeText(*c.inputs[i]);
    if (!problems.empty())
        return Error(ErrorKind::InvalidGraph, "glaze inputs must all have one size: " + portName(first) + " is " +
                                                  sizeText(s) + " but " + problems);
    return std::vector<Size>{s};
}

std::vector<bool> glazeInputsNeeded(const SizeContext& c) {
    std::vector<bool> needed(kLayers + 1, true);
    auto layers = layersOf(c.params);
    for (int i = 0; i < kLayers; ++i) needed[i] = !layers.ok() || (layers->at(i).scale > 0 && !layers->at(i).clear());
    needed[kPaperPort] = resultOf(c.params) == ResultKind::OverPaper;
    return needed;
}

// The pixel function's uniforms. Bad colour pairs were reported at load (glazeSizes); should
// one get here, its layers read as absent.
std::vector<gpu::Uniform> glazeUniforms(const ParamSet& p, const GraphSettings&, const std::vector<bool>& connected) {
    auto layers = layersOf(p);
    const ResultKind result = resultOf(p);
    std::vector<float> K(16, 0.0f), S(16, 0.0f), scale(4, 0.0f);
    int present = 0;
    for (int i = 0; i < kLayers; ++i) {
        if (!layers.ok()) break;
        if (std::size_t(i) < connected.size() && connected[std::size_t(i)]) present |= 1 << i;
        for (int ch = 0; ch < 3; ++ch) {
            K[4 * i + ch] = float((*layers)[i].K[ch]);
            S[4 * i + ch] = float((*layers)[i].S[ch]);
        }
        scale[i] = float((*layers)[i].scale);
    }
    const bool hasPaper = result == ResultKind::OverPaper && std::size_t(kPaperPort) < connected.size() &&
                          connected[std::size_t(kPaperPort)];
    const auto& paper = p.getVector("paper_color");
    return {gpu::Uniform::vec4s("u_$K", K),
            gpu::Uniform::vec4s("u_$S", S),
            gpu::Uniform::floats("u_$scale", scale),
            gpu::Uniform::integer("u_$channel", channelOf(p)),
            gpu::Uniform::integer("u_$layers", present),
            gpu::Uniform::integer("u_$hasPaper", hasPaper ? 1 : 0),
            gpu::Uniform::integer("u_$result", int(result)),
            gpu::Uniform::vec3("u_$paper", paper[0], paper[1], paper[2])};
}

// The fp64 reference: km::layer and km::compose per pixel and channel, from the paper up.
Result<std::vector<ImageD>> glazeCpu(const NodeCpuContext& c) {
    auto layers = layersOf(c.params);
    if (!layers.ok()) return layers.error();
    const ResultKind result = resultOf(c.params);
    const int channel = channelOf(c.params);
    const auto& paperColor = c.params.getVector("paper_color");
    const ImageD* paper = result == ResultKind::OverPaper ? c.inputs[kPaperPort] : nullptr;
    const Size size = c.outputSizes[0];
    ImageD out(size.width, size.height);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            double thick[kLayers] = {0, 0, 0, 0};
            for (int i = 0; i < kLayers; ++i)
                if (c.inputs[i]) {
                    const double* v = c.inputs[i]->at(x, y);
                    double t = channel == 4 ? 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2] : v[channel];
                    thick[i] = km::clampThickness(t * (*layers)[i].scale);
                }
            double* o = out.at(x, y);
            for (int ch = 0; ch < 3; ++ch) {
                km::Layer acc{0, 1};  // the empty stack
                if (result == ResultKind::OverPaper) {
                    double rp = paper ? paper->at(x, y)[ch] : paperColor[ch];
                    acc = {rp > 0 ? std::min(rp, 1.0) : 0.0, 0};  // paper: a bottom layer that transmits nothing
                }
                for (int i = kLayers - 1; i >= 0; --i)
                    if (c.inputs[i])
                        acc = km::compose(km::layer((*layers)[i].K[ch], (*layers)[i].S[ch], thick[i]), acc);
                double v = result == ResultKind::StackTransmittance ? acc.T : acc.R;
                o[ch] = std::clamp(v, 0.0, 1.0);
            }
            o[3] = 1;
        }
    return std::vector<ImageD>{std::move(out)};
}

// Default pigments, one per layer (a transparent rose, a blue, a yellow, an umber), given both
// ways; `mode` picks which one is used.
struct Pigment {
    std::array<double, 3> K, S, overWhite, overBlack;
};
constexpr Pigment kDefaultPigments[kLayers] = {
    {{0.12, 0.95, 0.40}, {0.03, 0.01, 0.02}, {0.85, 0.20, 0.48}, {0.03, 0.01, 0.02}},
    {{0.95, 0.60, 0.12}, {0.02, 0.03, 0.06}, {0.18, 0.32, 0.78}, {0.02, 0.03, 0.06}},
    {{0.04, 0.12, 1.20}, {0.15, 0.12, 0.02}, {0.95, 0.82, 0.12}, {0.13, 0.10, 0.01}},
    {{0.40, 0.75, 1.10}, {0.06, 0.05, 0.03}, {0.50, 0.26, 0.13}, {0.05, 0.04, 0.02}},
};

}  // namespace

void registerGlazeNodes(NodeRegistry& registry) {
    NodeType t;
    t.name = "glaze";
    t.family = "watercolor";
    t.description =
        "Kubelka-Munk glazes over paper (Curtis et al. 1997): up to 4 layers, thickness0 on top; linear RGB "
        "reflectance, alpha 1, at the first connected thickness input's size (else paper's, else the graph's)";
    for (int i = 0; i < kLayers; ++i)
        t.inputs.push_back({idx("thickness", i), true,
                            "layer " + std::to_string(i) +
                                (i == 0   ? " (top)"
                                 : i == 3 ? " (bottom)"
                                          : "") +
                                ": thickness per pixel from `thickness_channel`, times scale" + std::to_string(i) +
                                "; unconnected: no such layer"});
    t.inputs.push_back({"paper", true, "paper reflectance (RGB, clamped to [0, 1]; alpha ignored); else paper_color"});

    for (int i = 0; i < kLayers; ++i) {
        const Pigment& pg = kDefaultPigments[i];
        const std::string L = "layer " + std::to_string(i) + ": ";
        t.params.push_back(enumParam(idx("mode", i), "ks", {"ks", "colors"},
                                     L + "ks = absorption " + idx("k", i) + " and scattering " + idx("s", i) +
                                         " per unit thickness; colors = Curtis' inverse from " + idx("over_white", i) +
                                         " and " + idx("over_black", i)));
        t.params.push_back(vec3Param(idx("k", i), pg.K, 0.0, km::kMaxCoefficient,
                                     L + "absorption K per unit thickness, per RGB channel"));
        t.params.push_back(vec3Param(idx("s", i), pg.S, 0.0, km::kMaxCoefficient,
                                     L + "scattering S per unit thickness, per RGB channel"));
        t.params.push_back(vec3Param(idx("over_white", i), pg.overWhite, 0.0, 1.0,
                                     L + "colours mode: linear reflectance of a unit-thickness layer over white "
                                         "(must be above over_black in every channel)"));
        t.params.push_back(vec3Param(idx("over_black", i), pg.overBlack, 0.0, 1.0,
                                     L + "colours mode: linear reflectance of a unit-thickness layer over black "
                                         "(0 = no scattering)"));
        t.params.push_back(floatParam(idx("scale", i), 1.0, 0.0, 1e6,
                                      L + "thickness = scale x input channel (clamped to [0, 1e30]); 0 = no layer"));
    }
    t.params.push_back(enumParam("thickness_channel", "luminance", {"luminance", "r", "g", "b", "a"},
                                 "which channel of each thickness input is the thickness "
                                 "(luminance = Rec. 709 of RGB)"));
    t.params.push_back(vec3Param("paper_color", {0.92, 0.89, 0.82}, 0.0, 1.0,
                                 "paper reflectance (linear RGB) when the paper input is not connected"));
    t.params.push_back(enumParam("result", "over_paper", {"over_paper", "stack_reflectance", "stack_transmittance"},
                                 "over_paper = the glazes over the paper; stack_reflectance / stack_transmittance = "
                                 "R or T of the glaze stack alone (paper unused)"));
    // Measured (GlazeTest, llvmpipe), max |gpu − ref| (outputs lie in [0, 1], so this is the
    // relative bound too): fp32 6.6e-7 with four layers over a paper image (thickness up to 6),
    // 2.0e-7 on the KM stress grid (K, S, x over {0, 1e-6, 1, 1e4}), 3.9e-7 for two layers against
    // the explicit formula — a few ulps per layer and composite step; 2e-6 leaves room for the exp
    // and sqrt of other GPUs (not yet measured on one). Half: 5.9e-4 with four layers, 7.6e-4 on
    // the stress grid, from the thickness inputs stored in half (1e-6 becomes the subnormal
    // 1.013e-6, other values move by up to 2^-11 relative) and the output's rounding (up to
    // 2^-12 in [0.5, 1)).
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 1.5e-3;
    t.outputSizes = glazeSizes;
    t.inputsNeeded = glazeInputsNeeded;
    // Pixel-wise (every output pixel reads its inputs at that pixel), so it fuses with neighbours.
    fusion::usePixelFunction(t, PixelFunction::of(kGlazeGlsl, glazeUniforms));
    t.cpu = glazeCpu;
    registry.add(std::move(t));
}

}  // namespace gouache
