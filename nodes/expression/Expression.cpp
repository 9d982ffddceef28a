// expression: each output channel an expression over up to four inputs, the pixel's place and the
// frame (the language: nodes/expression/PixelExpression.h). A pixel function, so it fuses with
// its neighbours; its shader is generated from the checked expressions (PixelFunction::code).
// Inputs are placed at the top-left and read as transparent (0, 0, 0, 0) where they do not reach.
// Output size: `width` × `height` where set, else the first connected input's, else the graph's.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"
#include "nodes/expression/PixelExpression.h"

namespace gouache {

namespace {

const char* kChannels[4] = {"r", "g", "b", "a"};

// The four programs, parsed (the params were checked when set, so parsing succeeds here).
struct ExpressionParams {
    std::vector<expr::Program> channel;  // r, g, b, a
    int width = 0, height = 0;

    static Result<ExpressionParams> of(const ParamSet& p) {
        ExpressionParams e;
        for (const char* c : kChannels) {
            auto prog = expr::Program::parse(p.getString(c));
            if (!prog.ok())
                return Error(prog.error().kind, std::string("expression ") + c + ": " + prog.error().message).about(c);
            e.channel.push_back(std::move(*prog));
        }
        e.width = int(p.getInt("width"));
        e.height = int(p.getInt("height"));
        return e;
    }
    bool reads(int input) const {
        for (const auto& c : channel)
            if (c.readsInput(input)) return true;
        return false;
    }
};

std::optional<std::string> checkExpression(const ParamValue& v) {
    auto prog = expr::Program::parse(std::get<std::string>(v));
    if (!prog.ok()) return prog.error().message;
    return std::nullopt;
}

// The language's own definitions where GLSL's differ or leave a choice (PixelExpression.h).
const char* kHelpers = R"(
uniform float u_$frame;
float $fract(float a) { return a - floor(a); }
float $round(float a) { return floor(a + 0.5); }
float $atan2(float y, float x) { return atan(y, x); }
float $pow(float a, float b) { return pow(a, b); }
float $mod(float a, float b) { return a - b * floor(a / b); }
float $step(float e, float x) { return x < e ? 0.0 : 1.0; }
float $clamp(float x, float lo, float hi) { return min(max(x, lo), hi); }
float $mix(float a, float b, float t) { return a * (1.0 - t) + b * t; }
float $smoothstep(float e0, float e1, float x) {
    float t = $clamp((x - e0) / (e1 - e0), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}
)";

std::string shaderOf(const ExpressionParams& e) {
    std::string s = kHelpers;
    s += "vec4 $apply(vec4 in0, vec4 in1, vec4 in2, vec4 in3) {\n"
         "    float fx_x = floor(gl_FragCoord.x), fx_y = floor(gl_FragCoord.y);\n"
         "    float fx_w = fx_size.x, fx_h = fx_size.y;\n"
         "    float fx_u = (fx_x + 0.5) / fx_w, fx_v = (fx_y + 0.5) / fx_h;\n"
         "    float fx_frame = u_$frame;\n"
         "    return vec4(";
    for (int k = 0; k < 4; ++k) s += (k ? ",\n                " : "") + e.channel[std::size_t(k)].glsl();
    return s + ");\n}\n";
}

}  // namespace

void registerExpressionNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "expression";
    t.family = "expression";
    t.description =
        "Each channel an expression over in0..in3 (r g b a of each), x, y, u, v, width, height and frame, "
        "checked at load and compiled to GLSL (output: width x height, else in0's size, else the graph's).";
    for (int i = 0; i < expr::kInputs; ++i)
        t.inputs.push_back({"in" + std::to_string(i), true,
                            "read as in" + std::to_string(i) + ".r ... in" + std::to_string(i) + ".a" +
                                (i == 0 ? " (or r g b a)" : "") + "; placed at the top-left"});
    for (const char* c : kChannels) {
        ParamSpec p =
            stringParam(c, std::string("in0.") + c,
                        std::string("the output's ") + c + ": an expression (the language: docs/expression.md)");
        p.check = checkExpression;
        t.params.push_back(std::move(p));
    }
    t.params.push_back(
        intParam("width", 0, 0, 65536, "output width; 0: the first connected input's, else the graph's"));
    t.params.push_back(
        intParam("height", 0, 0, 65536, "output height; 0: the first connected input's, else the graph's"));
    // The expression's own conditioning decides its error. What is stated: each operation rounds
    // once (2^-24 relative) and a transcendental function as 32 (GPU approximations: llvmpipe's
    // sin/exp/log/pow within a few 1e-7, atan 3.3e-6), asin and acos 1e-3 more each (Mesa's
    // polynomial, measured 3.9e-4), for values of magnitude about 1; in half, the
    // inputs' and the output's rounding (2^-11 each) through an expression that does not amplify
    // them. Measured in tests/ExpressionTest.cpp (every function on the pattern). Beyond it: an
    // expression that cancels large terms, or evaluates a function where its derivative is
    // unbounded (asin and acos near ±1, acosh near 1, atan2 near the origin), as in any fp32
    // implementation; and one with a jump (comparisons, ?:, floor, mod, step, …), where an input's
    // rounding can cross the jump: no bound below the jump's size holds, stated as 1.
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 4e-3;
    t.toleranceFor = [](const ParamSet& ps) {
        auto e = ExpressionParams::of(ps);
        if (!e.ok()) return NodeType::Tolerance{1e-6, 4e-3};
        double fp32 = 1e-6;
        for (const auto& c : e->channel) {
            if (c.discontinuous()) return NodeType::Tolerance{1.0, 1.0};
            fp32 = std::max(
                fp32, std::ldexp(4.0 * (c.operations() + 32 * c.transcendentals()), -24) + c.approximationError());
        }
        return NodeType::Tolerance{fp32, 4e-3 + fp32};
    };
    t.toleranceNote =
        "float: max(1e-6, 4·2^-24·(n + 32 t) + 1e-3 per asin or acos) for n operations and t transcendental calls "
        "in a channel, "
        "half 4e-3 more, for well-conditioned expressions on values about 1; 1 (no bound below a jump's size) for an "
        "expression with a comparison, ?:, logic, floor, ceil, fract, round, trunc, mod, sign or step";
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        auto e = ExpressionParams::of(c.params);
        if (!e.ok()) return e.error();
        for (int k = 0; k < 4; ++k)
            for (int i = 0; i < expr::kInputs; ++i)
                if (e->channel[std::size_t(k)].readsInput(i) && !c.inputs[std::size_t(i)])
                    return Error(ErrorKind::InvalidGraph, std::string("expression ") + kChannels[k] + " reads in" +
                                                              std::to_string(i) + ", which is not connected")
                        .about(kChannels[k]);
        Size s = c.settings.size;
        for (const auto& in : c.inputs)
            if (in) {
                s = *in;
                break;
            }
        if (e->width) s.width = e->width;
        if (e->height) s.height = e->height;
        return std::vector<Size>{s};
    };
    // An input no channel reads is not evaluated.
    t.inputsNeeded = [](const SizeContext& c) {
        std::vector<bool> needed(expr::kInputs, true);
        auto e = ExpressionParams::of(c.params);
        if (e.ok())
            for (int i = 0; i < expr::kInputs; ++i) needed[std::size_t(i)] = e->reads(i);
        return needed;
    };
    t.timeVarying = [](const ParamSet& ps) {
        auto e = ExpressionParams::of(ps);
        if (!e.ok()) return false;
        for (const auto& c : e->channel)
            if (c.readsFrame()) return true;
        return false;
    };
    PixelFunction f;
    f.unconnected = std::vector<std::array<float, 4>>(expr::kInputs, {0, 0, 0, 0});
    f.code = [](const ParamSet& ps, const GraphSettings& settings, const std::string&) -> Result<PixelCode> {
        auto e = ExpressionParams::of(ps);
        if (!e.ok()) return e.error();
        PixelCode code;
        code.glsl = shaderOf(*e);
        code.uniforms = {gpu::Uniform::scalar("u_$frame", double(settings.frame))};
        return code;
    };
    fusion::usePixelFunction(t, std::move(f));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        auto e = ExpressionParams::of(c.params);
        if (!e.ok()) return e.error();
        const Size size = c.outputSizes.at(0);
        ImageD out(size.width, size.height);
        expr::Pixel px;
        px.width = size.width, px.height = size.height, px.frame = double(c.settings.frame);
        for (int y = 0; y < size.height; ++y)
            for (int x = 0; x < size.width; ++x) {
                for (int i = 0; i < expr::kInputs; ++i) {
                    const ImageD* in = std::size_t(i) < c.inputs.size() ? c.inputs[std::size_t(i)] : nullptr;
                    for (int k = 0; k < 4; ++k)
                        px.in[std::size_t(i)][std::size_t(k)] =
                            in && x < in->width && y < in->height ? in->at(x, y)[k] : 0.0;
                }
                px.x = x, px.y = y;
                for (int k = 0; k < 4; ++k) out.at(x, y)[k] = e->channel[std::size_t(k)].evaluate(px);
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"r", std::string("in0.r * 0.5 + in1.g * 0.5")},
                         {"g", std::string("sin(u * 6.2831853) * 0.25 + 0.5 * in2.g")},
                         {"b", std::string("clamp(in2.b - in3.a, 0, 1) + (x > width / 2 ? 0.1 : 0)")},
                         {"a", std::string("max(in0.a, in1.a)")}};
    registry.add(std::move(t));
}

}  // namespace gouache
