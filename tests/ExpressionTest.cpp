// The expression node and its language (nodes/expression/): parse errors with their columns and
// JSON pointers, what reaches the driver (only the compiler's own tokens), every operator and
// function on the GPU against the fp64 interpreter in both formats, the place and frame
// variables, skipped inputs, the cache over frames, and fusion with its neighbours.
#include <gtest/gtest.h>

#include <cmath>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "nodes/expression/PixelExpression.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

using namespace gouache;

namespace {

void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

std::string parseError(const std::string& text) {
    auto p = expr::Program::parse(text);
    return p.ok() ? std::string() : p.error().message;
}

Graph exprGraph(const std::vector<std::pair<std::string, std::string>>& channels, int inputs = 2,
                Size size = {64, 48}) {
    Graph g(test::testNodes());
    g.settings().size = size;
    for (int i = 0; i < inputs; ++i) {
        const std::string id = "p" + std::to_string(i);
        EXPECT_TRUE(g.addNode("pattern", id).ok());
        EXPECT_TRUE(g.setParam(id, "seed", std::int64_t(7 + i)).ok());
    }
    EXPECT_TRUE(g.addNode("expression", "n").ok());
    for (int i = 0; i < inputs; ++i)
        EXPECT_TRUE(g.connect({"p" + std::to_string(i)}, "n", "in" + std::to_string(i)).ok());
    for (const auto& [c, text] : channels) {
        Status s = g.setParam("n", c, text);
        EXPECT_TRUE(s.ok()) << c << " = " << text << ": " << (s.ok() ? "" : s.geterror());
    }
    return g;
}

Result<ImageF> render(const Graph& g, const std::string& out = "n", std::map<std::string, int>* runs = nullptr) {
    Evaluator ev(test::testBackend(), test::unfused());
    Status st = ev.evaluate(g, {PortRef::parse(out)});
    if (!st.ok()) return st.error();
    if (runs) *runs = ev.executionCounts();
    return ev.read(PortRef::parse(out));
}

}  // namespace

TEST(ExpressionLanguage, ErrorsNameTheColumnAndWhatWasFound) {
    EXPECT_EQ(parseError("in0.r + 0.5 * (in1.g - 1)"), "");
    EXPECT_EQ(parseError("in0.r +"), "at column 8: expected a number, a name or '(', found the end");
    EXPECT_EQ(parseError("(r + g"), "at column 7: expected ')', found the end");
    EXPECT_EQ(parseError("r g"), "at column 3: expected an operator or the end, found 'g'");
    EXPECT_EQ(parseError("noise(u)"), "at column 1: unknown function 'noise'");
    EXPECT_EQ(parseError("sin(u, v)"), "at column 1: sin takes 1 argument, found 2");
    EXPECT_EQ(parseError("clamp(u, 0)"), "at column 1: clamp takes 3 arguments, found 2");
    EXPECT_NE(parseError("r * in4.g").find("at column 5: unknown name 'in4.g'"), std::string::npos);
    EXPECT_EQ(parseError("r ? g"), "at column 6: expected ':' of '?', found the end");
    EXPECT_EQ(parseError("1e400"), "at column 1: '1e400' is beyond the range of a 32-bit float");
    EXPECT_EQ(parseError("r # 2"), "at column 3: '#' is not part of the language");
    EXPECT_EQ(parseError("r \xc3\xa9"), "at column 3: byte 0xc3 is not part of the language");
    EXPECT_EQ(parseError(""), "at column 1: expected a number, a name or '(', found the end");
    EXPECT_NE(parseError(std::string(70, '(') + "1" + std::string(70, ')')).find("nests deeper than 64"),
              std::string::npos);
    EXPECT_NE(parseError(std::string(5000, '1')).find("at most 4096"), std::string::npos);
}

TEST(ExpressionLanguage, NoTextOfTheGraphReachesTheShader) {
    // GLSL the language does not have is refused, not passed on.
    for (const char* hostile :
         {"r; discard", "gl_FragCoord.x", "texelFetch(u_in, ivec2(0), 0).r", "r /* */", "vec4(1).x", "r\n#version 450"})
        EXPECT_NE(parseError(hostile), "") << hostile;
    // Numbers are re-formatted from their value, names re-emitted from the compiler's table.
    auto p = expr::Program::parse("  0.10000000000000000555 +r*  pi ");
    ASSERT_TRUE(p.ok());
    EXPECT_EQ(p->glsl(), "(0.100000001 + (in0.r * 3.14159274))");
    auto q = expr::Program::parse("x < width / 2 && !(v > 0.5) ? mod(frame, 4) : smoothstep(0, 1, u)");
    ASSERT_TRUE(q.ok());
    EXPECT_EQ(q->glsl(),
              "(float(float(fx_x < (fx_w / 2.0)) != 0.0 && float(float(fx_v > 0.5) == 0.0) != 0.0) != 0.0 ? "
              "$mod(fx_frame, 4.0) : $smoothstep(0.0, 1.0, fx_u))");
}

TEST(ExpressionLanguage, TheInterpreterFollowsTheLanguagesDefinitions) {
    expr::Pixel px;
    px.in[0] = {0.25, 0.5, 0.75, 1.0};
    px.x = 3, px.y = 2, px.width = 8, px.height = 4, px.frame = 7;
    auto eval = [&](const std::string& t) {
        auto p = expr::Program::parse(t);
        EXPECT_TRUE(p.ok()) << t;
        return p.ok() ? p->evaluate(px) : NAN;
    };
    EXPECT_EQ(eval("r + g * b"), 0.25 + 0.5 * 0.75);
    EXPECT_EQ(eval("u"), 3.5 / 8);
    EXPECT_EQ(eval("v"), 2.5 / 4);
    EXPECT_EQ(eval("mod(-1, 4)"), 3.0);
    EXPECT_EQ(eval("round(2.5) + round(-2.5)"), 3.0 + -2.0);  // floor(x + 0.5)
    EXPECT_EQ(eval("fract(-0.25)"), 0.75);
    EXPECT_EQ(eval("step(0.5, r) + step(0.5, g)"), 1.0);
    EXPECT_EQ(eval("1 < 2 && 2 < 1 || !0"), 1.0);
    EXPECT_EQ(eval("frame > 5 ? 10 : 20"), 10.0);
    EXPECT_EQ(eval("-2 * -3 - -1"), 7.0);
    EXPECT_EQ(eval("8 / 2 / 2"), 2.0);  // left-associative
    EXPECT_TRUE(std::isnan(eval("pow(-2, 2)")));
    EXPECT_EQ(eval("clamp(3, 0, 1) + mix(0, 10, 0.25)"), 1.0 + 2.5);
}

GPU_TEST(Expression, EveryContinuousFunctionMatchesTheReferenceInBothFormats) {
    // Each function inside its domain, away from where its derivative is unbounded (the bound is
    // for well-conditioned expressions), on the pattern's values in [0, 1].
    const std::vector<std::string> expressions = {
        "sin(r * 6) + cos(g * 6) + tan(b - 0.5)",
        "asin(r * 1.6 - 0.8) + acos(g * 1.6 - 0.8) + atan(b * 4 - 2)",
        "sinh(r) + cosh(g) + tanh(b * 3 - 1.5)",
        "asinh(r * 4 - 2) + acosh(1.5 + g * 3) + atanh(b * 1.6 - 0.8)",
        "exp(r) + exp2(g * 2) + log(b + 0.1)",
        "log2(r + 0.5) + sqrt(g + 0.1) + inversesqrt(b + 0.25)",
        "abs(r - 0.5) + radians(g * 90) + degrees(b) / 60",
        "atan2(r + 0.5, g + 0.5) + pow(b + 0.1, 2.2)",
        "min(g, b) + max(r, a) + clamp(g * 2 - 0.5, 0, 1) + mix(b, a, 0.3) + smoothstep(0.2, 0.8, r)",
        "-r * 0.5 + g / (b + 1) - in1.a * 2",
        "x / width + y / height + u * v + frame / 100"};
    for (const auto& e : expressions) {
        SCOPED_TRACE(e);
        Graph g = exprGraph({{"r", e}, {"g", "in1.b"}, {"b", "0.25"}, {"a", "1"}});
        for (const auto& f : test::checkAgainstReference(g, "n", "expression"))
            EXPECT_LE(f.tolerance, f.format == gpu::Format::RGBA32F ? 3e-3 : 8e-3) << "a continuous bound";
    }
}

// A jump (a comparison, floor, mod, …) has no error bound below its size, where rounding an input
// crosses it; elsewhere such expressions are as exact as the continuous ones: at most 1% of the
// pixels beyond the continuous bound, in each format.
GPU_TEST(Expression, ExpressionsWithJumpsDifferOnlyWhereAnInputsRoundingCrossesAJump) {
    const std::vector<std::string> expressions = {
        "sign(g - 0.5) + floor(b * 4) / 4", "ceil(r * 3) / 3 + fract(g * 5) + round(b * 7) / 7 + trunc(r * 5 - 2.5)",
        "mod(r * 10, 3) / 3 + step(0.5, r)", "(g < b) + (g <= b) + (g > b) + (g >= b) + (g == g) + (g != b)",
        "(r > 0.5 && g > 0.5) + (r > 0.5 || g > 0.5) + !(b > 0.5) + (a > 0.5 ? in1.r : -in1.g)"};
    for (const auto& e : expressions) {
        SCOPED_TRACE(e);
        Graph g = exprGraph({{"r", e}});
        auto ref = evaluateReference(g, {PortRef::parse("n")});
        ASSERT_TRUE(ref.ok()) << ref.error().message;
        const NodeType::Tolerance tol = g.findNode("n")->type->tolerance(g.findNode("n")->paramSet(1));
        EXPECT_EQ(tol.fp32, 1.0);
        for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            g.settings().format = f;
            auto img = render(g);
            ASSERT_TRUE(img.ok());
            const double bound = f == gpu::Format::RGBA32F ? 1e-6 : 4e-3;
            std::size_t beyond = 0;
            for (std::size_t i = 0; i < img->pixels.size(); i += 4) {
                const double want = (*ref)[0].pixels[i], got = img->pixels[i];
                beyond += std::abs(got - want) > bound * std::max(1.0, std::abs(want));
            }
            EXPECT_LE(double(beyond), 0.01 * double(img->pixels.size() / 4)) << gpu::formatName(f);
        }
    }
}

GPU_TEST(Expression, PlaceVariablesCountFromTheTopLeftAndFrameIsTheGraphs) {
    Graph g = exprGraph({{"r", "x"}, {"g", "y"}, {"b", "u"}, {"a", "frame"}}, 0, {7, 5});
    g.settings().frame = 12;
    auto img = render(g);
    ASSERT_TRUE(img.ok()) << img.error().message;
    ASSERT_EQ(img->size(), (Size{7, 5}));
    for (int y = 0; y < 5; ++y)
        for (int x = 0; x < 7; ++x) {
            EXPECT_EQ(img->at(x, y)[0], float(x));
            EXPECT_EQ(img->at(x, y)[1], float(y)) << "row " << y << " from the top";
            EXPECT_FLOAT_EQ(img->at(x, y)[2], (x + 0.5f) / 7.0f);
            EXPECT_EQ(img->at(x, y)[3], 12.0f);
        }
}

GPU_TEST(Expression, ErrorsCarryTheirJsonPointer) {
    const std::string graph = R"({"format": "gouache-graph", "version": 1, "nodes": {
        "e": {"type": "expression", "params": {"r": "0.5 * (x +", "g": "0", "b": "0", "a": "1"}}},
        "outputs": ["e"]})";
    auto l = loadGraphString(graph, builtinNodes());
    ASSERT_FALSE(l.ok());
    const std::string m = l.message();
    EXPECT_NE(m.find("/nodes/e/params/r"), std::string::npos) << m;
    EXPECT_NE(m.find("at column 11"), std::string::npos) << m;
    // An input a channel reads must be connected: at plan time, at the channel's pointer.
    Graph g = exprGraph({{"g", "in1.r"}}, 1);
    PlanOptions po;
    po.outputs = {PortRef::parse("n")};
    auto plan = Plan::build(g, po);
    ASSERT_FALSE(plan.ok());
    EXPECT_NE(plan.error().message.find("/nodes/n/params/g: expression g reads in1, which is not connected"),
              std::string::npos)
        << plan.error().message;
}

GPU_TEST(Expression, InputsNoChannelReadsAreNotEvaluated) {
    Graph g = exprGraph({{"r", "in1.r"}, {"g", "in1.g"}, {"b", "in1.b"}, {"a", "in1.a"}});
    std::map<std::string, int> runs;
    auto img = render(g, "n", &runs);
    ASSERT_TRUE(img.ok());
    EXPECT_EQ(runs.count("p0"), 0u);
    EXPECT_EQ(runs.at("p1"), 1);
}

GPU_TEST(Expression, AStaticExpressionIsCachedOverFramesAndOneReadingFrameIsNot) {
    Graph g = exprGraph({{"r", "in0.r * 0.5"}}, 1);
    Evaluator ev(test::testBackend(), test::unfused(64 << 20));
    for (int f = 1; f <= 4; ++f) {
        g.settings().frame = f;
        must(ev.evaluate(g, {PortRef::parse("n")}));
    }
    EXPECT_EQ(ev.executionCounts().at("n"), 1);
    must(g.setParam("n", "g", std::string("frame / 4")));
    for (int f = 1; f <= 4; ++f) {
        g.settings().frame = f;
        must(ev.evaluate(g, {PortRef::parse("n")}));
        auto img = ev.read(PortRef::parse("n"));
        ASSERT_TRUE(img.ok());
        EXPECT_EQ(img->at(3, 3)[1], float(f) / 4.0f);
    }
    EXPECT_EQ(ev.executionCounts().at("n"), 1 + 4);
}

GPU_TEST(Expression, FusesWithItsNeighbours) {
    Graph g = exprGraph({{"r", "1 - in0.r"}, {"g", "in0.g * in1.a"}}, 2);
    must(g.addNode("gamma", "gam"));
    must(g.connect({"n"}, "gam", "in"));
    PlanOptions po;
    po.outputs = {PortRef::parse("gam")};
    po.fuse = true;
    auto plan = Plan::build(g, po);
    ASSERT_TRUE(plan.ok()) << plan.error().message;
    const auto units = test::fusedUnitIds(g, *plan);
    ASSERT_EQ(units.size(), 1u);
    EXPECT_EQ(units[0], (std::vector<std::string>{"n", "gam"}));
    test::checkAgainstReference(g, "gam", "gamma");
}
