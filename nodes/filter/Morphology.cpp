// Morphology and rank filters of the filter family, per channel on premultiplied RGBA as it is
// (alpha included; a pixel's colour stays within its alpha, since both come from the same
// window's extreme or middle):
//
//   dilate   the largest value in the window, erode the smallest. The window is a square of side
//            2r + 1 (`box`, separable: a horizontal then a vertical pass, exact since a square's
//            extreme is the extreme of its rows' extremes) or a disc, the pixels within distance
//            r of the centre (dx² + dy² ≤ r², one 2-D pass over its rows' spans).
//   median   the middle value of the 3×3 or 5×5 window: the GPU sorts the window in registers with
//            a fixed compare-exchange network (per channel, since min/max are); the reference
//            selects with std::nth_element.
//
// Boundaries as the rest of the family (clamp, wrap, black). No arithmetic: the output is one of
// the input's values, exact in float but for subnormals, which a GPU's min/max may flush to zero
// (an error below 2^-126); in half, the input's own rounding on upload.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/filter/FilterParams.h"
#include "nodes/filter/Kernels.h"

namespace gouache {

namespace {

using filter::Boundary;

constexpr int kMaxMorphRadius = 100;

using filter::boundaryOf;
using filter::boundaryParam;

Rect grownRegion(const SizeContext& c, const Rect& r, int radius) { return filter::grownRegion(c, r, radius, radius); }

// The input pixel (x, y) under the boundary rule; transparent black beyond the edges with `black`.
std::array<double, 4> at(const ImageD& in, int x, int y, Boundary b) {
    const int sx = filter::mapIndex(x, in.width, b), sy = filter::mapIndex(y, in.height, b);
    if (sx < 0 || sy < 0) return {0, 0, 0, 0};
    const double* p = in.at(sx, sy);
    return {p[0], p[1], p[2], p[3]};
}

// ---------------------------------------------------------------------------------------------
// dilate, erode

struct MorphParams {
    int radius = 1;
    bool disc = false;
    Boundary boundary = Boundary::Clamp;

    static MorphParams of(const ParamSet& p) {
        return {int(p.getInt("radius")), p.getString("shape") == "disc", boundaryOf(p)};
    }
};

// Half-width of the disc's row at height dy: the largest dx with dx² + dy² ≤ r² (integers, exact).
int discSpan(int r, int dy) {
    int w = int(std::floor(std::sqrt(double(r) * r - double(dy) * dy)));
    while ((w + 1) * (w + 1) + dy * dy <= r * r) ++w;
    while (w > 0 && w * w + dy * dy > r * r) --w;
    return w;
}

// EXTREME is max (dilate) or min (erode); spans hold the disc's half-widths per row (2-D pass)
// or the pass is one axis of the square.
const char* kMorphAxisGlsl = R"(
uniform int u_axis;
uniform int u_radius;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 d = u_axis == 0 ? ivec2(1, 0) : ivec2(0, 1);
    vec4 v = src(p);
    for (int i = 1; i <= u_radius; ++i) v = EXTREME(v, EXTREME(src(p + i * d), src(p - i * d)));
    o_color = v;
}
)";

const std::string kMorphDiscGlsl = R"(
uniform int u_radius;
uniform int u_span[)" + std::to_string(kMaxMorphRadius + 1) +
                                   R"(];
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 v = src(p);
    for (int dy = -u_radius; dy <= u_radius; ++dy) {
        int w = u_span[abs(dy)];
        for (int dx = -w; dx <= w; ++dx) v = EXTREME(v, src(p + ivec2(dx, dy)));
    }
    o_color = v;
}
)";

std::string morphSource(bool dilate, Boundary b, const std::string& body) {
    return std::string("#define EXTREME ") + (dilate ? "max" : "min") + "\n" + filter::boundaryFetchGlsl(b) + body;
}

void addMorphNode(NodeRegistry& registry, bool dilate) {
    NodeType t;
    t.name = dilate ? "dilate" : "erode";
    t.family = "filter";
    t.description = std::string(dilate ? "Dilate: the largest" : "Erode: the smallest") +
                    " value per channel in a square (separable) or disc window of radius r (keeps input size)";
    t.inputs = {{"in", false, "premultiplied RGBA (every channel alike)"}};
    t.params = {intParam("radius", 1, 0, kMaxMorphRadius, "window radius in pixels; 0 = pass through"),
                enumParam("shape", "box", {"box", "disc"},
                          "box: the (2r+1)^2 square, two passes; disc: the pixels within distance r, one pass of "
                          "about 3r^2 fetches"),
                boundaryParam()};
    t.toleranceFloat = 0x1p-126;  // subnormals flushed to zero
    t.toleranceHalf = 0x1p-10;
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        if (MorphParams::of(c.params).radius == 0) return 0;
        return std::nullopt;
    };
    t.scissorScratch = true;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        return grownRegion(c, r, MorphParams::of(c.params).radius);
    };
    t.scratchSizes = [](const SizeContext& c) {
        const MorphParams m = MorphParams::of(c.params);
        std::vector<ScratchTexture> s;
        if (!m.disc && m.radius > 0) s.push_back({c.inputs[0].value(), std::nullopt});
        return s;
    };
    t.gpu = [dilate](NodeGpuContext& c) -> Status {
        const MorphParams m = MorphParams::of(c.params());
        if (m.disc) {
            std::vector<std::int32_t> spans(kMaxMorphRadius + 1, 0);
            for (int dy = 0; dy <= m.radius; ++dy) spans[std::size_t(dy)] = discSpan(m.radius, dy);
            gpu::PassDesc pass;
            pass.label = "disc";
            pass.fragmentSource = morphSource(dilate, m.boundary, kMorphDiscGlsl);
            pass.samplers = {{"u_src", c.input(0)}};
            pass.uniforms = {gpu::Uniform::integer("u_radius", m.radius), gpu::Uniform::integers("u_span", spans)};
            pass.target = c.output();
            return c.runPass(std::move(pass));
        }
        auto tmp = c.scratch(c.output().size);
        if (!tmp.ok()) return tmp.error();
        for (int axis = 0; axis < 2; ++axis) {
            gpu::PassDesc pass;
            pass.label = axis == 0 ? "horizontal" : "vertical";
            pass.fragmentSource = morphSource(dilate, m.boundary, kMorphAxisGlsl);
            pass.samplers = {{"u_src", axis == 0 ? c.input(0) : *tmp}};
            pass.uniforms = {gpu::Uniform::integer("u_axis", axis), gpu::Uniform::integer("u_radius", m.radius)};
            pass.target = axis == 0 ? *tmp : c.output();
            GOUACHE_TRY(c.runPass(std::move(pass)));
        }
        return {};
    };
    // The reference visits the whole window of every pixel (square or disc), no separation.
    t.cpu = [dilate](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const MorphParams m = MorphParams::of(c.params);
        const ImageD& in = *c.inputs[0];
        const int r = m.radius;
        ImageD out(in.width, in.height);
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x) {
                std::array<double, 4> v = at(in, x, y, m.boundary);
                for (int dy = -r; dy <= r; ++dy)
                    for (int dx = -r; dx <= r; ++dx) {
                        if (m.disc && dx * dx + dy * dy > r * r) continue;
                        const auto q = at(in, x + dx, y + dy, m.boundary);
                        for (std::size_t k = 0; k < 4; ++k) v[k] = dilate ? std::max(v[k], q[k]) : std::min(v[k], q[k]);
                    }
                std::copy(v.begin(), v.end(), out.at(x, y));
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"radius", std::int64_t(2)}, {"shape", std::string("disc")}};
    t.exercise.reach = [](const std::string&) { return 2; };
    registry.add(std::move(t));
}

// ---------------------------------------------------------------------------------------------
// median

int medianSize(const ParamSet& p) { return p.getString("size") == "5x5" ? 5 : 3; }

// Sorts the window's lower half in place by compare-exchanges (fixed indices, so the arrays stay
// in registers), after which v[N / 2] is the median of each channel.
const char* kMedianGlsl = R"(
const int N = SIZE * SIZE;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 v[N];
    for (int j = 0; j < SIZE; ++j)
        for (int i = 0; i < SIZE; ++i) v[j * SIZE + i] = src(p + ivec2(i - SIZE / 2, j - SIZE / 2));
    for (int i = 0; i <= N / 2; ++i)
        for (int j = i + 1; j < N; ++j) {
            vec4 a = v[i], b = v[j];
            v[i] = min(a, b);
            v[j] = max(a, b);
        }
    o_color = v[N / 2];
}
)";

void addMedianNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "median";
    t.family = "filter";
    t.description = "Median per channel of the 3x3 or 5x5 window (keeps input size)";
    t.inputs = {{"in", false, "premultiplied RGBA (every channel alike)"}};
    t.params = {enumParam("size", "3x3", {"3x3", "5x5"}, "the window"), boundaryParam()};
    t.toleranceFloat = 0x1p-126;  // subnormals flushed to zero
    t.toleranceHalf = 0x1p-10;
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        return grownRegion(c, r, medianSize(c.params) / 2);
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const int n = medianSize(c.params());
        gpu::PassDesc pass;
        pass.label = "median " + std::to_string(n) + "x" + std::to_string(n);
        pass.fragmentSource = "#define SIZE " + std::to_string(n) + "\n" +
                              filter::boundaryFetchGlsl(boundaryOf(c.params())) + kMedianGlsl;
        pass.samplers = {{"u_src", c.input(0)}};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const int n = medianSize(c.params), r = n / 2;
        const Boundary b = boundaryOf(c.params);
        const ImageD& in = *c.inputs[0];
        ImageD out(in.width, in.height);
        std::vector<double> w(std::size_t(n * n));
        for (int y = 0; y < in.height; ++y)
            for (int x = 0; x < in.width; ++x)
                for (std::size_t k = 0; k < 4; ++k) {
                    std::size_t i = 0;
                    for (int dy = -r; dy <= r; ++dy)
                        for (int dx = -r; dx <= r; ++dx) w[i++] = at(in, x + dx, y + dy, b)[k];
                    std::nth_element(w.begin(), w.begin() + std::ptrdiff_t(w.size() / 2), w.end());
                    out.at(x, y)[k] = w[w.size() / 2];
                }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"size", std::string("5x5")}};
    t.exercise.reach = [](const std::string&) { return 2; };
    registry.add(std::move(t));
}

}  // namespace

void registerMorphologyNodes(NodeRegistry& registry) {
    addMorphNode(registry, true);
    addMorphNode(registry, false);
    addMedianNode(registry);
}

}  // namespace gouache
