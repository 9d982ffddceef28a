// The channel family: the compositor's everyday channel nodes (Nuke's Shuffle, Premult, Unpremult,
// Clamp, Dissolve; oiiotool's --ch, --premult, --unpremult, --clamp). All are pixel functions
// (graph/Fusion.h), so a chain of them and their colour neighbours runs as one pass.
//
//   shuffle        each output channel from any channel of `a` or `b`, or 0 or 1 (routing AOVs
//                  read by `read`'s layers); works on the stored values, premultiplied or not
//   premultiply    rgb · a
//   unpremultiply  rgb / a where a > 2^-32; smaller alphas (0, subnormal, negative) keep their
//                  stored colour, so nothing divides by ~0 and fp32 and fp64 agree on the side
//   clamp          each selected channel to [min, max] (either side optional)
//   mix            a dissolve: out = a·(1 − k) + b·k, k = mix · clamp(mask.a, 0, 1), all four
//                  channels; where k is 0 the output is `a` and where it is 1 `b`, exactly (the
//                  other input is not read there: a NaN in it does not show, and mix 0 or mix 1
//                  without a mask skips it)
//
// `switch` (nodes/channel/Switch.cpp) picks one of its inputs and evaluates no other.
//
// Output size: that of the first input (`a` or `in`); a second input or a mask is placed with its
// top-left pixel on the output's (0, 0) and reads as transparent (0, 0, 0, 0) where it does not
// reach (the blend family's rule).
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"

namespace gouache {

namespace channel {
void registerSwitchNode(NodeRegistry& registry);  // nodes/channel/Switch.cpp
}

namespace {

using Px = std::array<double, 4>;

// The colour of pixel (x, y) of `img`, transparent beyond its extent (placed at the top-left).
Px placedAt(const ImageD* img, int x, int y) {
    if (!img || x >= img->width || y >= img->height) return {0, 0, 0, 0};
    const double* p = img->at(x, y);
    return {p[0], p[1], p[2], p[3]};
}

// out(x, y) = f(a(x, y), b(x, y), mask(x, y)) over a's size; the reference's one loop.
template <class F>
ImageD perPixel(const NodeCpuContext& c, F f) {
    const ImageD& a = *c.inputs[0];
    const ImageD* b = c.inputs.size() > 1 ? c.inputs[1] : nullptr;
    const ImageD* m = c.inputs.size() > 2 ? c.inputs[2] : nullptr;
    ImageD out(a.width, a.height);
    for (int y = 0; y < a.height; ++y)
        for (int x = 0; x < a.width; ++x) {
            const Px r = f(placedAt(&a, x, y), placedAt(b, x, y), m ? placedAt(m, x, y) : Px{1, 1, 1, 1});
            std::copy(r.begin(), r.end(), out.at(x, y));
        }
    return out;
}

// ---------------------------------------------------------------------------------------------
// shuffle

const std::vector<std::string> kSources = {"a.r", "a.g", "a.b", "a.a", "b.r", "b.g", "b.b", "b.a", "0", "1"};
const char* kChannelParams[4] = {"red", "green", "blue", "alpha"};

// shuffle's params: per output channel, its source's index in kSources.
struct ShuffleParams {
    std::array<int, 4> source{0, 1, 2, 3};

    static ShuffleParams of(const ParamSet& p) {
        ShuffleParams s;
        for (int k = 0; k < 4; ++k) {
            auto it = std::find(kSources.begin(), kSources.end(), p.getString(kChannelParams[k]));
            s.source[std::size_t(k)] = it == kSources.end() ? k : int(it - kSources.begin());
        }
        return s;
    }
    bool reads(int input) const {  // 0: a, 1: b
        return std::any_of(source.begin(), source.end(), [&](int s) { return s / 4 == input && s < 8; });
    }
};

// The sources are integer uniforms, which a fused pass writes into its source as constants: the
// compiler then reduces each channel to one move.
const char* kShuffleShader = R"(
uniform int u_$red;
uniform int u_$green;
uniform int u_$blue;
uniform int u_$alpha;
float $pick(int s, vec4 a, vec4 b) {
    return s < 4 ? a[s] : s < 8 ? b[s - 4] : float(s - 8);
}
vec4 $apply(vec4 a, vec4 b) {
    return vec4($pick(u_$red, a, b), $pick(u_$green, a, b), $pick(u_$blue, a, b), $pick(u_$alpha, a, b));
}
)";

void addShuffleNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "shuffle";
    t.family = "channel";
    t.description =
        "Each output channel from any channel of a or b, or 0 or 1, on the stored values (output has a's size).";
    t.inputs = {{"a", false, "sets the output size"},
                {"b", true, "a second image, placed at the top-left (transparent where it does not reach)"}};
    for (int k = 0; k < 4; ++k)
        t.params.push_back(enumParam(kChannelParams[k], kSources[std::size_t(k)], kSources,
                                     std::string("source of the output's ") + kChannelParams[k] +
                                         ": a channel of a (a.r ... a.a) or of b (b.r ... b.a), or 0 or 1"));
    // A copy of a float: exact in float. In half the input's own rounding to half when it arrives
    // in float (2^-11 relative: llvmpipe truncates).
    t.toleranceFloat = 0;
    t.toleranceHalf = 0x1p-10;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const ShuffleParams s = ShuffleParams::of(c.params);
        if (!c.inputs[1])
            for (int k = 0; k < 4; ++k)
                if (s.source[std::size_t(k)] >= 4 && s.source[std::size_t(k)] < 8)
                    return Error(ErrorKind::InvalidGraph, std::string("shuffle: ") + kChannelParams[k] + " reads '" +
                                                              kSources[std::size_t(s.source[std::size_t(k)])] +
                                                              "', but input 'b' is not connected")
                        .about(kChannelParams[k]);
        return std::vector<Size>{c.inputs[0].value()};
    };
    // An input no channel reads is not evaluated (it still sets the size, from the graph alone).
    t.inputsNeeded = [](const SizeContext& c) {
        const ShuffleParams s = ShuffleParams::of(c.params);
        return std::vector<bool>{s.reads(0), s.reads(1)};
    };
    // The identity on a is a itself.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const ShuffleParams s = ShuffleParams::of(c.params);
        if (s.source == std::array<int, 4>{0, 1, 2, 3}) return 0;
        return std::nullopt;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kShuffleShader, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            const ShuffleParams s = ShuffleParams::of(p);
            std::vector<gpu::Uniform> u;
            for (int k = 0; k < 4; ++k)
                u.push_back(gpu::Uniform::integer(std::string("u_$") + kChannelParams[k], s.source[std::size_t(k)]));
            return u;
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ShuffleParams s = ShuffleParams::of(c.params);
        return std::vector<ImageD>{perPixel(c, [&](const Px& a, const Px& b, const Px&) {
            Px r;
            for (int k = 0; k < 4; ++k) {
                const int src = s.source[std::size_t(k)];
                r[std::size_t(k)] = src < 4 ? a[std::size_t(src)] : src < 8 ? b[std::size_t(src - 4)] : double(src - 8);
            }
            return r;
        })};
    };
    t.exercise.params = {{"red", std::string("b.g")},
                         {"green", std::string("a.a")},
                         {"blue", std::string("1")},
                         {"alpha", std::string("a.r")}};
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// premultiply, unpremultiply

constexpr double kAlphaTiny = 2.3283064365386963e-10;  // 2^-32, a power of two: fp32 and fp64 agree

const char* kPremultiplyShader = R"(
vec4 $apply(vec4 p) { return vec4(p.rgb * p.a, p.a); }
)";

const char* kUnpremultiplyShader = R"(
vec4 $apply(vec4 p) { return p.a > 2.3283064365386963e-10 ? vec4(p.rgb / p.a, p.a) : p; }
)";

NodeType unaryType(std::string name, std::string description) {
    NodeType t;
    t.name = std::move(name);
    t.family = "channel";
    t.description = std::move(description);
    t.inputs = {{"in", false, "RGBA"}};
    return t;
}

void addPremultiplyNodes(NodeRegistry& registry) {
    {
        NodeType t = unaryType("premultiply",
                               "rgb · alpha: straight colour to premultiplied (output has the "
                               "input's size).");
        // One product, rounded once: in float 2^-24 of the result; in half the output's rounding
        // (2^-11, llvmpipe truncates) and the input's own on upload (measured 1.2e-3 at 512²).
        t.toleranceFloat = 1e-7;
        t.toleranceHalf = 2e-3;
        fusion::usePixelFunction(t, PixelFunction::of(kPremultiplyShader, nullptr));
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{perPixel(c, [](Px p, const Px&, const Px&) {
                for (int k = 0; k < 3; ++k) p[std::size_t(k)] *= p[3];
                return p;
            })};
        };
        registry.add(std::move(t));
    }
    {
        NodeType t = unaryType("unpremultiply",
                               "rgb / alpha where alpha > 2^-32 (other pixels keep their stored colour): "
                               "premultiplied colour to straight (output has the input's size).");
        // One quotient, rounded once: in float within 2^-24 relative (llvmpipe's division is a
        // reciprocal and a product: 2 ulp; measured 3.0e-8 at 512²). In half the colour and the
        // alpha are each rounded to half on upload and the quotient once more: 2^-11 relative each
        // while alpha is a normal half (>= 2^-14; measured 1.6e-3, tests/ChannelTest.cpp). A smaller
        // alpha is a half subnormal, held to 2^-25 absolute, so c/alpha carries a relative error
        // of up to 2^-25/alpha: 0.5 for the smallest. No bound below 1 holds for every input in
        // half (8.9e-3 on the bench's noise, which has such alphas), as for blend's color_dodge.
        t.toleranceFloat = 3e-7;
        t.toleranceHalf = 1.0;
        t.toleranceNote =
            "half: 3e-3 where alpha >= 2^-14; below, alpha is a half subnormal and c/alpha carries its rounding "
            "(up to 2^-25/alpha), so no bound below 1 holds for every input";
        fusion::usePixelFunction(t, PixelFunction::of(kUnpremultiplyShader, nullptr));
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{perPixel(c, [](Px p, const Px&, const Px&) {
                if (p[3] > kAlphaTiny)
                    for (int k = 0; k < 3; ++k) p[std::size_t(k)] /= p[3];
                return p;
            })};
        };
        registry.add(std::move(t));
    }
}

// ---------------------------------------------------------------------------------------------
// clamp

struct ClampParams {
    double min = 0, max = 1;
    bool clampMin = true, clampMax = true;
    std::array<bool, 4> channels{true, true, true, true};

    static ClampParams of(const ParamSet& p) {
        ClampParams c{p.getFloat("min"), p.getFloat("max"), p.getBool("clamp_min"), p.getBool("clamp_max"), {}};
        const std::string& ch = p.getString("channels");
        c.channels = ch == "rgb"     ? std::array<bool, 4>{true, true, true, false}
                     : ch == "alpha" ? std::array<bool, 4>{false, false, false, true}
                                     : std::array<bool, 4>{true, true, true, true};
        return c;
    }
};

// A NaN stays NaN, as in the reference: neither GLSL's clamp() nor min/max promise that.
const char* kClampShader = R"(
uniform float u_$min;
uniform float u_$max;
uniform int u_$clampMin;
uniform int u_$clampMax;
uniform int u_$channels;  // bit k: channel k is clamped
vec4 $apply(vec4 p) {
    vec4 r = p;
    if (u_$clampMin != 0) r = mix(r, vec4(u_$min), lessThan(r, vec4(u_$min)));
    if (u_$clampMax != 0) r = mix(r, vec4(u_$max), greaterThan(r, vec4(u_$max)));
    bvec4 chosen = bvec4((u_$channels & 1) != 0, (u_$channels & 2) != 0, (u_$channels & 4) != 0,
                         (u_$channels & 8) != 0);
    // The compiler may turn the selects above into min/max, which drop a NaN: put it back.
    return mix(mix(p, r, chosen), p, isnan(p));
}
)";

void addClampNode(NodeRegistry& registry) {
    NodeType t = unaryType("clamp",
                           "Each selected channel to [min, max], either side optional; NaN stays NaN "
                           "(output has the input's size).");
    t.params = {floatParam("min", 0.0, std::nullopt, std::nullopt, "lower bound (with clamp_min)"),
                floatParam("max", 1.0, std::nullopt, std::nullopt, "upper bound (with clamp_max)"),
                boolParam("clamp_min", true, "raise values below min to min"),
                boolParam("clamp_max", true, "lower values above max to max"),
                enumParam("channels", "rgba", {"rgba", "rgb", "alpha"}, "the channels clamped; the others pass")};
    // Comparisons and copies: in float only the bounds' own rounding to float (2^-24 relative);
    // in half the stored value's and the bound's rounding to half (2^-11 each).
    t.toleranceFloat = 1e-7;
    t.toleranceHalf = 0x1p-10;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const ClampParams p = ClampParams::of(c.params);
        if (p.clampMin && p.clampMax && !(p.min <= p.max))
            return Error(ErrorKind::InvalidGraph, "clamp: max (" + paramValueToString(p.max) + ") is below min (" +
                                                      paramValueToString(p.min) + ")")
                .about("max");
        return std::vector<Size>{c.inputs[0].value()};
    };
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const ClampParams p = ClampParams::of(c.params);
        if ((!p.clampMin && !p.clampMax) || p.channels == std::array<bool, 4>{}) return 0;
        return std::nullopt;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kClampShader, [](const ParamSet& ps, const GraphSettings&, const std::vector<bool>&) {
            const ClampParams p = ClampParams::of(ps);
            const auto& ch = p.channels;
            return std::vector<gpu::Uniform>{
                gpu::Uniform::scalar("u_$min", p.min), gpu::Uniform::scalar("u_$max", p.max),
                gpu::Uniform::integer("u_$clampMin", p.clampMin ? 1 : 0),
                gpu::Uniform::integer("u_$clampMax", p.clampMax ? 1 : 0),
                gpu::Uniform::integer("u_$channels",
                                      (ch[0] ? 1 : 0) | (ch[1] ? 2 : 0) | (ch[2] ? 4 : 0) | (ch[3] ? 8 : 0))};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ClampParams p = ClampParams::of(c.params);
        const double lo = p.min, hi = p.max;
        return std::vector<ImageD>{perPixel(c, [&](Px v, const Px&, const Px&) {
            for (int k = 0; k < 4; ++k) {
                if (!p.channels[std::size_t(k)]) continue;
                double& x = v[std::size_t(k)];
                if (p.clampMin && x < lo) x = lo;
                if (p.clampMax && x > hi) x = hi;
            }
            return v;
        })};
    };
    t.exercise.params = {{"min", 0.2}, {"max", 0.7}};
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// mix

const char* kMixShader = R"(
uniform float u_$mix;
vec4 $apply(vec4 a, vec4 b, vec4 mask) {
    float k = u_$mix * clamp(mask.a, 0.0, 1.0);
    return k <= 0.0 ? a : k >= 1.0 ? b : a * (1.0 - k) + b * k;
}
)";

void addMixNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "mix";
    t.family = "channel";
    t.description = "Dissolve: a·(1 − k) + b·k with k = mix · mask.a, all four channels (output has a's size).";
    t.inputs = {{"a", false, "shown at mix 0; sets the output size"},
                {"b", false, "shown at mix 1; placed at the top-left, transparent where it does not reach"},
                {"mask", true, "its alpha (clamped to [0, 1], 0 outside its extent) scales mix"}};
    t.params = {floatParam("mix", 0.5, 0.0, 1.0, "0: a, 1: b (where the mask's alpha is 1)")};
    // Two products and a sum in float (measured 1.2e-7); in half the inputs' and the output's
    // rounding (2^-11 each).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 2e-3;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{c.inputs[0].value()};
    };
    // mix 0 is a (b and the mask are not evaluated); mix 1 without a mask is b where b covers a.
    t.inputsNeeded = [](const SizeContext& c) {
        const double k = c.params.getFloat("mix");
        return std::vector<bool>{k < 1.0 || c.inputs[2].has_value(), k > 0.0, k > 0.0};
    };
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const double k = c.params.getFloat("mix");
        if (k == 0.0) return 0;
        if (k == 1.0 && !c.inputs[2] && c.inputs[1] == c.inputs[0]) return 1;
        return std::nullopt;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kMixShader, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            return std::vector<gpu::Uniform>{gpu::Uniform::scalar("u_$mix", p.getFloat("mix"))};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const double mix = c.params.getFloat("mix");
        return std::vector<ImageD>{perPixel(c, [&](const Px& a, const Px& b, const Px& m) {
            const double k = mix * std::clamp(m[3], 0.0, 1.0);
            if (k <= 0.0) return a;  // exactly, so that a NaN in the other input does not show
            if (k >= 1.0) return b;
            Px r;
            for (std::size_t i = 0; i < 4; ++i) r[i] = a[i] * (1.0 - k) + b[i] * k;
            return r;
        })};
    };
    registry.add(std::move(t));
}

}  // namespace

void registerChannelNodes(NodeRegistry& registry) {
    addShuffleNode(registry);
    addPremultiplyNodes(registry);
    addClampNode(registry);
    addMixNode(registry);
    channel::registerSwitchNode(registry);
}

}  // namespace gouache
