// Two colour nodes of the colour family, both pixel functions on un-premultiplied colour:
//
//   color_matrix  a 3×4 matrix (R, G, B rows of [r g b offset]; alpha kept) or a 4×4 one (R, G,
//                 B, A rows of [r g b a], alpha included), or a preset: `saturation` (Rec. 709
//                 luma: every row lerp(luma weights, the identity row, saturation); 0 is grey) or
//                 `sepia` (the common sepia-tone matrix). Nuke's ColorMatrix, OCIO's
//                 MatrixTransform, oiiotool's --ccmatrix.
//   hsv           hue rotation (degrees), saturation and value scales in the hexcone HSV model
//                 (Smith 1978, as Nuke's HSVTool and OpenCV): h' = h + hue/360, s' = s·saturation,
//                 v' = v·value. A colour whose largest channel is ≤ 0 has no hue or saturation
//                 (s = 0); it is only scaled by value. Negative channels under a positive maximum
//                 follow the model (s > 1) and come back exactly when nothing changes.
//
// With `premultiplied` (the default) both work on c/α where α > 0 and re-premultiply (by the new
// alpha for a 4×4 matrix); pixels with α ≤ 0 pass unchanged: an offset or an alpha row need not
// map 0 to 0, and transparent pixels must not start to glow (grade's rule). Off: the stored RGBA
// is transformed directly. The identity of either node folds onto its input.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"

namespace gouache::color {

namespace {

// ---------------------------------------------------------------------------------------------
// color_matrix

// out = rows · (r, g, b, a) + offset, in un-premultiplied colour when `premultiplied`.
struct MatrixParams {
    std::array<std::array<double, 4>, 4> rows{};  // R, G, B, A rows over (r, g, b, a)
    std::array<double, 4> offset{};
    bool premultiplied = true;

    static MatrixParams of(const ParamSet& p) {
        MatrixParams m;
        m.premultiplied = p.getBool("premultiplied");
        for (int i = 0; i < 4; ++i) m.rows[std::size_t(i)][std::size_t(i)] = 1.0;
        const std::string& preset = p.getString("preset");
        if (preset == "saturation") {
            const double s = p.getFloat("saturation");
            const std::array<double, 3> luma{0.2126, 0.7152, 0.0722};  // Rec. 709
            for (std::size_t i = 0; i < 3; ++i)
                for (std::size_t j = 0; j < 3; ++j) m.rows[i][j] = (1.0 - s) * luma[j] + (i == j ? s : 0.0);
        } else if (preset == "sepia") {
            const double sepia[3][3] = {{0.393, 0.769, 0.189}, {0.349, 0.686, 0.168}, {0.272, 0.534, 0.131}};
            for (std::size_t i = 0; i < 3; ++i)
                for (std::size_t j = 0; j < 3; ++j) m.rows[i][j] = sepia[i][j];
        } else {
            const auto& v = p.getVector("matrix");
            if (v.size() == 12) {
                for (std::size_t i = 0; i < 3; ++i) {
                    for (std::size_t j = 0; j < 3; ++j) m.rows[i][j] = v[4 * i + j];
                    m.offset[i] = v[4 * i + 3];
                }
            } else if (v.size() == 16) {
                for (std::size_t i = 0; i < 4; ++i)
                    for (std::size_t j = 0; j < 4; ++j) m.rows[i][j] = v[4 * i + j];
            }
        }
        return m;
    }
    bool identity() const {
        for (std::size_t i = 0; i < 4; ++i) {
            if (offset[i] != 0.0) return false;
            for (std::size_t j = 0; j < 4; ++j)
                if (rows[i][j] != (i == j ? 1.0 : 0.0)) return false;
        }
        return true;
    }
    // The largest row sum of |coefficients| (offset included): how much the matrix can scale an
    // input's rounding, which the tolerance follows.
    double norm() const {
        double n = 0;
        for (std::size_t i = 0; i < 4; ++i) {
            double r = std::abs(offset[i]);
            for (double x : rows[i]) r += std::abs(x);
            n = std::max(n, r);
        }
        return n;
    }
};

std::optional<std::string> checkMatrix(const ParamValue& value) {
    const auto n = std::get<std::vector<double>>(value).size();
    if (n == 12 || n == 16) return std::nullopt;
    return "expected 12 numbers (3 rows of r g b offset) or 16 (4 rows of r g b a), found " + std::to_string(n);
}

const char* kMatrixShader = R"(
uniform vec4 u_$rows[4];
uniform vec4 u_$offset;
uniform int u_$premultiplied;
vec4 $apply(vec4 p) {
    if (u_$premultiplied != 0 && !(p.a > 0.0)) return p;
    bool un = u_$premultiplied != 0;
    vec4 c = un ? vec4(p.rgb / p.a, p.a) : p;
    vec4 o = vec4(dot(u_$rows[0], c), dot(u_$rows[1], c), dot(u_$rows[2], c), dot(u_$rows[3], c)) + u_$offset;
    return un ? vec4(o.rgb * o.a, o.a) : o;
}
)";

void addColorMatrixNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "color_matrix";
    t.family = "color";
    t.description =
        "3x4 (RGB with offsets) or 4x4 (RGBA) colour matrix, or a saturation or sepia preset, on un-premultiplied "
        "colour (output has the input's size).";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {
        enumParam("preset", "matrix", {"matrix", "saturation", "sepia"},
                  "matrix: the `matrix` param; saturation: Rec. 709 luma lerp by `saturation`; sepia: the sepia tone"),
        floatListParam("matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0}, 4, std::nullopt, std::nullopt,
                       "row-major: 12 numbers, rows R, G, B of [r g b offset] (alpha kept), or 16, rows R, G, B, A "
                       "of [r g b a]"),
        floatParam("saturation", 1.0, 0.0, 10.0, "for preset saturation: 1 none, 0 grey (luma), above 1 more"),
        boolParam("premultiplied", true,
                  "un-premultiply (alpha > 0) before and re-premultiply after; alpha <= 0 passes unchanged. Off: "
                  "transform the stored RGBA"),
    };
    t.params[1].check = checkMatrix;
    // Four products and sums in fp32: measured 2.4e-7 at 512² for the sepia and saturation 2.5
    // matrices; the error is that of the inputs' rounding times the matrix's largest row sum
    // of |coefficients| (N), so the bound scales with it. In half the inputs (and c/α) are rounded
    // to 2^-11 and the output once more.
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 4e-3;
    t.toleranceFor = [](const ParamSet& ps) {
        const double n = std::max(1.0, MatrixParams::of(ps).norm());
        return NodeType::Tolerance{1e-6 * n, 4e-3 * n};
    };
    t.toleranceNote = "times max(1, N), N the matrix's largest row sum of |coefficients| (offset included)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (MatrixParams::of(c.params).identity()) return 0;
        return std::nullopt;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kMatrixShader, [](const ParamSet& ps, const GraphSettings&, const std::vector<bool>&) {
            const MatrixParams m = MatrixParams::of(ps);
            std::vector<float> rows;
            for (const auto& r : m.rows)
                for (double x : r) rows.push_back(float(x));
            return std::vector<gpu::Uniform>{gpu::Uniform::vec4s("u_$rows", rows),
                                             gpu::Uniform::vec4("u_$offset", m.offset),
                                             gpu::Uniform::integer("u_$premultiplied", m.premultiplied ? 1 : 0)};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const MatrixParams m = MatrixParams::of(c.params);
        ImageD out = *c.inputs[0];
        for (std::size_t i = 0; i < out.pixels.size(); i += 4) {
            double* p = &out.pixels[i];
            if (m.premultiplied && !(p[3] > 0)) continue;
            std::array<double, 4> v{p[0], p[1], p[2], p[3]};
            if (m.premultiplied)
                for (std::size_t k = 0; k < 3; ++k) v[k] /= p[3];
            std::array<double, 4> o{};
            for (std::size_t r = 0; r < 4; ++r) {
                o[r] = m.offset[r];
                for (std::size_t k = 0; k < 4; ++k) o[r] += m.rows[r][k] * v[k];
            }
            for (std::size_t k = 0; k < 4; ++k) p[k] = m.premultiplied && k < 3 ? o[k] * o[3] : o[k];
        }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {
        {"matrix", std::vector<double>{0.8, 0.3, -0.1, 0.02, 0.1, 0.7, 0.2, 0.0, 0.0, 0.25, 0.9, -0.03}}};
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// hsv

struct HsvParams {
    double hueTurns = 0;  // hue / 360
    double saturation = 1, value = 1;
    bool premultiplied = true;

    static HsvParams of(const ParamSet& p) {
        return {p.getFloat("hue") / 360.0, p.getFloat("saturation"), p.getFloat("value"), p.getBool("premultiplied")};
    }
    bool identity() const { return hueTurns - std::floor(hueTurns) == 0.0 && saturation == 1.0 && value == 1.0; }
    double scale() const { return std::max(1.0, value * std::max(1.0, saturation)); }
};

const char* kHsvShader = R"(
uniform float u_$hue;  // in turns
uniform float u_$saturation;
uniform float u_$value;
uniform int u_$premultiplied;
vec3 $adjust(vec3 c) {
    float M = max(c.r, max(c.g, c.b));
    float m = min(c.r, min(c.g, c.b));
    if (!(M > 0.0)) return c * u_$value;  // no hue, no saturation
    float d = M - m;
    float h = 0.0;
    if (d > 0.0) {
        if (M == c.r) h = (c.g - c.b) / d;
        else if (M == c.g) h = (c.b - c.r) / d + 2.0;
        else h = (c.r - c.g) / d + 4.0;
    }
    h = h / 6.0 + u_$hue;
    h = (h - floor(h)) * 6.0;  // [0, 6)
    float s = d / M * u_$saturation;
    float v = M * u_$value;
    float C = v * s;
    float X = C * (1.0 - abs(mod(h, 2.0) - 1.0));
    vec3 q = h < 1.0 ? vec3(C, X, 0.0) : h < 2.0 ? vec3(X, C, 0.0) : h < 3.0 ? vec3(0.0, C, X)
           : h < 4.0 ? vec3(0.0, X, C) : h < 5.0 ? vec3(X, 0.0, C) : vec3(C, 0.0, X);
    return q + (v - C);
}
vec4 $apply(vec4 p) {
    if (u_$premultiplied == 0) return vec4($adjust(p.rgb), p.a);
    return p.a > 0.0 ? vec4($adjust(p.rgb / p.a) * p.a, p.a) : p;
}
)";

// The reference's hexcone, in double.
std::array<double, 3> hsvAdjust(std::array<double, 3> c, const HsvParams& hp) {
    const double M = std::max({c[0], c[1], c[2]}), m = std::min({c[0], c[1], c[2]});
    if (!(M > 0.0)) return {c[0] * hp.value, c[1] * hp.value, c[2] * hp.value};
    const double d = M - m;
    double h = 0;
    if (d > 0) {
        if (M == c[0]) h = (c[1] - c[2]) / d;
        else if (M == c[1]) h = (c[2] - c[0]) / d + 2.0;
        else h = (c[0] - c[1]) / d + 4.0;
    }
    h = h / 6.0 + hp.hueTurns;
    h = (h - std::floor(h)) * 6.0;
    const double s = d / M * hp.saturation, v = M * hp.value;
    const double C = v * s, X = C * (1.0 - std::abs(std::fmod(h, 2.0) - 1.0));
    std::array<double, 3> q;
    if (h < 1) q = {C, X, 0};
    else if (h < 2) q = {X, C, 0};
    else if (h < 3) q = {0, C, X};
    else if (h < 4) q = {0, X, C};
    else if (h < 5) q = {X, 0, C};
    else q = {C, 0, X};
    for (double& x : q) x += v - C;
    return q;
}

void addHsvNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "hsv";
    t.family = "color";
    t.description =
        "Hue rotation, saturation and value scales in the hexcone HSV model, on un-premultiplied colour (output "
        "has the input's size).";
    t.inputs = {{"in", false, "premultiplied RGBA"}};
    t.params = {floatParam("hue", 0.0, -360.0, 360.0, "hue rotation in degrees (120: red to green)"),
                floatParam("saturation", 1.0, 0.0, 10.0, "scales the saturation: 0 grey, 1 none"),
                floatParam("value", 1.0, 0.0, 10.0, "scales the value (the largest channel)"),
                boolParam("premultiplied", true,
                          "un-premultiply (alpha > 0) before and re-premultiply after; alpha <= 0 passes unchanged. "
                          "Off: adjust the stored RGB")};
    // The hexcone is piecewise linear in RGB for fixed params, and continuous across its sectors,
    // so an input's rounding comes out scaled by at most value·max(1, saturation) (the hue's
    // division by max − min is multiplied back by the chroma, so near-grey colours are not worse).
    // But each channel is rebuilt as q + (v − C) from terms of the colour's largest channel: its
    // error is relative to that channel, not to its own value. Measured (tests/ColorMatrixTest.cpp,
    // noise with near-grey and HDR straight colour up to 4.75): fp32 2.5e-6 (hue −170°), 1.1e-5
    // at saturation 4; fp16 2.6e-3, 8.2e-3 at saturation 4. Bounds for straight colour up to ~5.
    t.toleranceFloat = 4e-6;
    t.toleranceHalf = 4e-3;
    t.toleranceFor = [](const ParamSet& ps) {
        const double k = HsvParams::of(ps).scale();
        return NodeType::Tolerance{4e-6 * k, 4e-3 * k};
    };
    t.toleranceNote =
        "times max(1, value · max(1, saturation)), for straight colour up to about 5 (a channel's error is relative to "
        "the colour's largest)";
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (HsvParams::of(c.params).identity()) return 0;
        return std::nullopt;
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kHsvShader, [](const ParamSet& ps, const GraphSettings&, const std::vector<bool>&) {
            const HsvParams h = HsvParams::of(ps);
            return std::vector<gpu::Uniform>{gpu::Uniform::scalar("u_$hue", h.hueTurns - std::floor(h.hueTurns)),
                                             gpu::Uniform::scalar("u_$saturation", h.saturation),
                                             gpu::Uniform::scalar("u_$value", h.value),
                                             gpu::Uniform::integer("u_$premultiplied", h.premultiplied ? 1 : 0)};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const HsvParams h = HsvParams::of(c.params);
        ImageD out = *c.inputs[0];
        for (std::size_t i = 0; i < out.pixels.size(); i += 4) {
            double* p = &out.pixels[i];
            if (h.premultiplied && !(p[3] > 0)) continue;
            const double a = h.premultiplied ? p[3] : 1.0;
            const auto r = hsvAdjust({p[0] / a, p[1] / a, p[2] / a}, h);
            for (std::size_t k = 0; k < 3; ++k) p[k] = r[k] * a;
        }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"hue", 75.0}, {"saturation", 1.4}, {"value", 0.9}};
    registry.add(std::move(t));
}

}  // namespace

void registerMatrixNodes(NodeRegistry& registry) {
    addColorMatrixNode(registry);
    addHsvNode(registry);
}

}  // namespace gouache::color
