// resize: the image resampled to a new size with one of the filters users compare against
// oiiotool --resize / --fit and OpenImageIO's ImageBufAlgo::resize. Premultiplied RGBA filtered
// as is.
//
// Geometry. The output is W × H: `width` × `height` where both are set; one of them set keeps the
// input's aspect (the other rounded to the nearest pixel); neither set scales both by `scale`.
// With both set, `fit` says how the image sits in W × H: distort stretches it to the box (each axis
// its own scale); fit scales it by one factor to lie inside, centred, transparent around it;
// fill scales it to cover the box, centred, the excess cropped.
//
// Pixel centres: output pixel x (0-based, from the left; rows likewise from the top) has its
// centre at x + 0.5, which maps to u = (x + 0.5 − ox) / s in input pixels (s the axis's scale,
// ox the image's offset in the output: 0 but for fit and fill); input pixel j has its centre at
// j + 0.5. Its weight is k((j + 0.5 − u) / f) with f = max(1, 1/s): downscaling widens the filter
// by the factor (it integrates over the output pixel's footprint), upscaling interpolates. Taps
// beyond the input's edge are left out and the weights of each output pixel normalised to sum to
// 1 (so edges neither darken nor repeat; `edge: renormalize`), or read the edge pixel (`edge:
// clamp`, oiiotool's rule). An output centre outside the image (fit's border) is transparent.
//
// Filters (support R in filter units), each OpenImageIO's definition at its default width, so
// that `oiiotool --resize:filter=NAME` is an oracle (bench/resize_oracle.py): box (R 0.5, closed:
// a tap exactly at ±0.5 counts, so at a tie the two neighbours are averaged), triangle (1),
// gaussian (exp(−2·(x/1.5)²), R 1.5, cut there), catmull-rom (the cubic B = 0, C = 1/2, R 2),
// mitchell (B = C = 1/3, R 2), lanczos3 (sinc(x)·sinc(x/3), R 3). The GPU runs it in two passes (horizontal into a W ×
// inH scratch, then vertical); the fp64 reference sums the 2-D product of the weights directly.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "nodes/Nodes.h"

namespace gouache {

namespace {

const std::vector<std::string> kFilters = {"box", "triangle", "gaussian", "catmull-rom", "mitchell", "lanczos3"};
const double kSupport[] = {0.5, 1.0, 1.5, 2.0, 2.0, 3.0};

enum class Fit { Distort, Fit, Fill };

// One axis of the mapping: output length, and the scale as the ratio num/den of integers (the
// output's and the input's lengths, or for fit and fill the axis that decides), so that positions
// are formed exactly in double (an fp32 position would be off by 2^-24 of the coordinate, which a
// filter turns into that much of the image's local contrast).
struct Axis {
    int in = 1, out = 1;
    std::int64_t num = 1, den = 1;  // scale = num / den output pixels per input pixel
    double scale() const { return double(num) / double(den); }
    // The image's offset in the output, in output pixels: (out − in·scale) / 2 (0 but for fit, fill).
    double offset() const { return (double(out) * double(den) - double(in) * double(num)) / (2.0 * double(den)); }
    bool fills() const { return std::int64_t(out) * den == std::int64_t(in) * num; }  // offset exactly 0
    // Output pixel centre x + 0.5 in input pixels.
    double position(int x) const { return (x + 0.5 - offset()) / scale(); }
};

struct ResizeGeometry {
    Size out;
    Axis x, y;
};

struct ResizeParams {
    int width = 0, height = 0;
    double scale = 1;
    Fit fit = Fit::Distort;
    int filter = 5;
    bool clampEdge = false;

    static ResizeParams of(const ParamSet& p) {
        ResizeParams r;
        r.clampEdge = p.getString("edge") == "clamp";
        r.width = int(p.getInt("width"));
        r.height = int(p.getInt("height"));
        r.scale = p.getFloat("scale");
        const std::string& f = p.getString("fit");
        r.fit = f == "fit" ? Fit::Fit : f == "fill" ? Fit::Fill : Fit::Distort;
        r.filter = int(std::find(kFilters.begin(), kFilters.end(), p.getString("filter")) - kFilters.begin());
        if (r.filter >= int(kFilters.size())) r.filter = 5;
        return r;
    }

    ResizeGeometry geometry(Size in) const {
        ResizeGeometry g;
        const double iw = in.width, ih = in.height;
        if (width > 0 && height > 0) g.out = {width, height};
        else if (width > 0) g.out = {width, std::max(1, int(std::lround(ih * width / iw)))};
        else if (height > 0) g.out = {std::max(1, int(std::lround(iw * height / ih))), height};
        else g.out = {std::max(1, int(std::lround(iw * scale))), std::max(1, int(std::lround(ih * scale)))};
        g.x = {in.width, g.out.width, g.out.width, in.width};  // extents onto extents
        g.y = {in.height, g.out.height, g.out.height, in.height};
        if (width > 0 && height > 0 && fit != Fit::Distort) {
            // One scale for both axes: the smaller of W/iw and H/ih to fit, the larger to fill.
            const bool widthDecides =
                (std::int64_t(width) * in.height < std::int64_t(height) * in.width) == (fit == Fit::Fit);
            const std::int64_t num = widthDecides ? width : height, den = widthDecides ? in.width : in.height;
            g.x.num = g.y.num = num;
            g.x.den = g.y.den = den;
        }
        return g;
    }
};

// The filters, in filter units (also the reference's: the GPU evaluates the same formulas in fp32).
double cubic(double x, double b, double c) {
    x = std::abs(x);
    if (x < 1) return ((12 - 9 * b - 6 * c) * x * x * x + (-18 + 12 * b + 6 * c) * x * x + (6 - 2 * b)) / 6;
    if (x < 2)
        return ((-b - 6 * c) * x * x * x + (6 * b + 30 * c) * x * x + (-12 * b - 48 * c) * x + (8 * b + 24 * c)) / 6;
    return 0;
}
double sinc(double x) {
    if (x == 0) return 1;
    const double px = 3.14159265358979323846 * x;
    return std::sin(px) / px;
}
double kernel(int filter, double x) {
    switch (filter) {
        case 0: return x >= -0.5 && x <= 0.5 ? 1.0 : 0.0;
        case 1: return std::max(0.0, 1 - std::abs(x));
        case 2: return std::abs(x) < 1.5 ? std::exp(-8.0 / 9.0 * x * x) : 0.0;
        case 3: return cubic(x, 0, 0.5);
        case 4: return cubic(x, 1.0 / 3, 1.0 / 3);
        default: return std::abs(x) < 3 ? sinc(x) * sinc(x / 3) : 0.0;
    }
}

const char* kResizeGlsl = R"(
uniform sampler2D u_src;
uniform int u_axis;
uniform int u_filter;
uniform float u_support;
uniform int u_inLen;   // input pixels on this axis
uniform int u_outLen;  // output pixels
uniform int u_num;     // scale = num / den
uniform int u_den;
uniform int u_clampEdge;  // 1: taps beyond the edge read the edge pixel; 0: they are left out
const float PI = 3.14159265358979;
// Mitchell–Netravali; the outer piece written with its double root at 2, (2 − x)²·(αx + β), so
// that fp32 does not cancel its terms near the support's end.
float cubic(float x, float b, float c) {
    x = abs(x);
    if (x < 1.0) return (((12.0 - 9.0 * b - 6.0 * c) * x + (-18.0 + 12.0 * b + 6.0 * c)) * x * x + (6.0 - 2.0 * b)) / 6.0;
    if (x < 2.0) return (2.0 - x) * (2.0 - x) * ((-b - 6.0 * c) / 6.0 * x + (b + 3.0 * c) / 3.0);
    return 0.0;
}
// sin(pi x) with the argument reduced to [-1/2, 1/2] first: GPU sines lose accuracy with the
// argument's size, and lanczos3 reaches 3 pi.
float sinpi(float x) {
    float n = floor(x + 0.5);
    float s = sin(PI * (x - n));
    return mod(n, 2.0) == 0.0 ? s : -s;
}
float sinc(float x) { return x == 0.0 ? 1.0 : sinpi(x) / (PI * x); }
float weight(float x) {
    if (u_filter == 0) return x >= -0.5 && x <= 0.5 ? 1.0 : 0.0;
    if (u_filter == 1) return max(0.0, 1.0 - abs(x));
    if (u_filter == 2) return abs(x) < 1.5 ? exp(-8.0 / 9.0 * x * x) : 0.0;
    if (u_filter == 3) return cubic(x, 0.0, 0.5);
    if (u_filter == 4) return cubic(x, 1.0 / 3.0, 1.0 / 3.0);
    return abs(x) < 3.0 ? sinc(x) * sinc(x / 3.0) : 0.0;
}
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    int len = u_inLen;
    int pi = u_axis == 0 ? p.x : p.y;
    // The position in double (see Axis): exact enough that only the box's ties need more.
    double scale = double(u_num) / double(u_den);
    double offset = (double(u_outLen) * double(u_den) - double(len) * double(u_num)) / (2.0 * double(u_den));
    double u = (double(pi) + 0.5 - offset) / scale;
    bool fills = double(u_outLen) * double(u_den) == double(len) * double(u_num);
    if (u < 0.0 || u >= double(len)) { o_color = vec4(0.0); return; }
    float f = max(1.0, float(u_den) / float(u_num));
    int lo = int(ceil(float(u) - 0.5 - u_support * f)) - 1;  // one more either side: the weights decide
    int hi = int(floor(float(u) - 0.5 + u_support * f)) + 1;
    if (u_clampEdge == 0) {
        lo = max(0, lo);
        hi = min(len - 1, hi);
    }
    vec4 sum = vec4(0.0);
    float wsum = 0.0;
    for (int j = lo; j <= hi; ++j) {
        float w = weight(float(double(j) + 0.5 - u) / f);
        if (u_filter == 0 && fills) {
            // The box's edges are where an output position lies exactly between two taps (a
            // ratio such as 131/100 puts some there): decided in exact integers, as the reference
            // does. (2j + 1)·out − (2p + 1)·in against ±max(in, out).
            double d = double(2 * j + 1) * double(u_outLen) - double(2 * pi + 1) * double(len);
            double b = double(max(len, u_outLen));
            w = d >= -b && d <= b ? 1.0 : 0.0;
        }
        if (w == 0.0) continue;
        int k = clamp(j, 0, len - 1);
        ivec2 q = u_axis == 0 ? ivec2(k, p.y) : ivec2(p.x, k);
        sum += texelFetch(u_src, q, 0) * w;
        wsum += w;
    }
    o_color = wsum != 0.0 ? sum / wsum : vec4(0.0);
}
)";

// One axis's taps of the reference: input index and weight, normalised; empty outside the image.
struct Taps {
    std::vector<int> index;
    std::vector<double> weight;
};
Taps tapsFor(int filter, int outIndex, const Axis& axis, bool clampEdge) {
    Taps t;
    const double u = axis.position(outIndex);
    const int len = axis.in;
    if (u < 0 || u >= len) return t;
    const double f = std::max(1.0, 1.0 / axis.scale()), r = kSupport[filter] * f;
    double sum = 0;
    const int first = int(std::ceil(u - 0.5 - r)) - 1, last = int(std::floor(u - 0.5 + r)) + 1;
    for (int j = clampEdge ? first : std::max(0, first); j <= (clampEdge ? last : std::min(len - 1, last)); ++j) {
        double w = kernel(filter, (j + 0.5 - u) / f);
        if (filter == 0 && axis.fills()) {  // the box's edges in exact integers (see the shader)
            const std::int64_t d = std::int64_t(2 * j + 1) * axis.out - std::int64_t(2 * outIndex + 1) * len;
            const std::int64_t b = std::max(len, axis.out);
            w = d >= -b && d <= b ? 1.0 : 0.0;
        }
        if (w == 0) continue;
        t.index.push_back(std::clamp(j, 0, len - 1));
        t.weight.push_back(w);
        sum += w;
    }
    if (sum == 0) return {};
    for (double& w : t.weight) w /= sum;
    return t;
}

}  // namespace

void registerResizeNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "resize";
    t.family = "transform";
    t.version = 2;  // 2: OpenImageIO's gaussian (width 3) and closed box
    t.description =
        "Resample to width x height (one of them: the aspect kept; neither: by scale), distort / fit / fill, "
        "with box, triangle, gaussian, catmull-rom, mitchell or lanczos3 (output: the new size).";
    t.inputs = {{"in", false, "premultiplied RGBA (filtered as is)"}};
    t.params = {intParam("width", 0, 0, 65536, "output width; 0: from height and the input's aspect, or by scale"),
                intParam("height", 0, 0, 65536, "output height; 0: from width and the input's aspect, or by scale"),
                floatParam("scale", 1.0, 1.0 / 64, 64.0, "both axes' scale when width and height are 0"),
                enumParam("fit", "distort", {"distort", "fit", "fill"},
                          "with width and height both set: distort = stretch to the box; fit = inside it, centred, "
                          "transparent around; fill = cover it, centred, cropped"),
                enumParam("filter", "lanczos3", kFilters,
                          "box, triangle, gaussian (exp(-2(x/1.5)^2) within 1.5: OpenImageIO's, width 3), "
                          "catmull-rom, mitchell (B = C = 1/3), lanczos3; widened by the factor when downscaling"),
                enumParam("edge", "renormalize", {"renormalize", "clamp"},
                          "taps beyond the input's edge: renormalize = left out, the others' weights renormalised "
                          "(edges neither darken nor repeat); clamp = they read the edge pixel (oiiotool's rule)")};
    // Measured (tests/ResizeTest.cpp, pattern noise, 8x down to 4x up and a mixed 2.6x down / 1.31x
    // up, every filter): fp32 max rel 4.1e-7 (weights formed in fp32 at positions formed in double,
    // normalised by their fp32 sum); half 1.9e-3 (the inputs' and the intermediate pass's rounding,
    // times the negative lobes' gain of lanczos3 and catmull-rom). Downscales far beyond 16x add
    // taps to each fp32 sum, and its rounding grows with their number.
    t.toleranceFloat = 2e-6;
    t.toleranceHalf = 4e-3;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const ResizeGeometry g = ResizeParams::of(c.params).geometry(c.inputs[0].value());
        return std::vector<Size>{g.out};
    };
    // The same size, unmoved, with a filter that is 1 at 0 and 0 at the other integers, is the input.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const ResizeParams p = ResizeParams::of(c.params);
        const ResizeGeometry g = p.geometry(c.inputs[0].value());
        const bool interpolating = p.filter == 0 || p.filter == 1 || p.filter == 3 || p.filter == 5;
        const bool same = g.x.num == g.x.den && g.y.num == g.y.den && g.x.fills() && g.y.fills();
        if (g.out == *c.inputs[0] && same && interpolating) return 0;
        return std::nullopt;
    };
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const ResizeParams p = ResizeParams::of(c.params);
        const ResizeGeometry g = p.geometry(c.inputs[0].value());
        auto span = [&](int a0, int a1, const Axis& axis) {
            const double reach = kSupport[p.filter] * std::max(1.0, 1.0 / axis.scale()) + 2;
            const int lo = int(std::floor(axis.position(a0) - reach)),
                      hi = int(std::ceil(axis.position(a1 - 1) + reach));
            return std::pair<int, int>{std::clamp(lo, 0, axis.in), std::clamp(hi + 1, 0, axis.in)};
        };
        if (r.empty()) return r;
        const auto [x0, x1] = span(r.x, r.x1(), g.x);
        const auto [y0, y1] = span(r.y, r.y1(), g.y);
        return Rect{x0, y0, x1 - x0, y1 - y0};
    };
    t.scratchSizes = [](const SizeContext& c) {
        const ResizeGeometry g = ResizeParams::of(c.params).geometry(c.inputs[0].value());
        return std::vector<ScratchTexture>{{Size{g.out.width, c.inputs[0]->height}, std::nullopt}};
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const ResizeParams p = ResizeParams::of(c.params());
        const Size in = c.input(0).size;
        const ResizeGeometry g = p.geometry(in);
        auto tmp = c.scratch({g.out.width, in.height});
        if (!tmp.ok()) return tmp.error();
        for (int axis = 0; axis < 2; ++axis) {
            const Axis& ax = axis == 0 ? g.x : g.y;
            gpu::PassDesc pass;
            pass.label = axis == 0 ? "horizontal" : "vertical";
            pass.fragmentSource = kResizeGlsl;
            pass.samplers = {{"u_src", axis == 0 ? c.input(0) : *tmp}};
            pass.uniforms = {gpu::Uniform::integer("u_axis", axis),
                             gpu::Uniform::integer("u_filter", p.filter),
                             gpu::Uniform::scalar("u_support", kSupport[p.filter]),
                             gpu::Uniform::integer("u_inLen", ax.in),
                             gpu::Uniform::integer("u_outLen", ax.out),
                             gpu::Uniform::integer("u_num", int(ax.num)),
                             gpu::Uniform::integer("u_den", int(ax.den)),
                             gpu::Uniform::integer("u_clampEdge", p.clampEdge ? 1 : 0)};
            pass.target = axis == 0 ? *tmp : c.output();
            GOUACHE_TRY(c.runPass(std::move(pass)));
        }
        return {};
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ResizeParams p = ResizeParams::of(c.params);
        const ImageD& in = *c.inputs[0];
        const ResizeGeometry g = p.geometry(in.size());
        ImageD out(g.out.width, g.out.height);
        std::vector<Taps> cols(std::size_t(g.out.width)), rows(std::size_t(g.out.height));
        for (int x = 0; x < g.out.width; ++x) cols[std::size_t(x)] = tapsFor(p.filter, x, g.x, p.clampEdge);
        for (int y = 0; y < g.out.height; ++y) rows[std::size_t(y)] = tapsFor(p.filter, y, g.y, p.clampEdge);
        for (int y = 0; y < g.out.height; ++y)
            for (int x = 0; x < g.out.width; ++x) {
                const Taps& tx = cols[std::size_t(x)];
                const Taps& ty = rows[std::size_t(y)];
                double acc[4] = {0, 0, 0, 0};
                for (std::size_t b = 0; b < ty.index.size(); ++b)
                    for (std::size_t a = 0; a < tx.index.size(); ++a) {
                        const double w = tx.weight[a] * ty.weight[b];
                        const double* q = in.at(tx.index[a], ty.index[b]);
                        for (int k = 0; k < 4; ++k) acc[k] += w * q[k];
                    }
                std::copy(acc, acc + 4, out.at(x, y));
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {
        {"width", std::int64_t(30)}, {"height", std::int64_t(52)}, {"filter", std::string("mitchell")}};
    // At the input's size and scale 1, mitchell's taps reach 1 pixel either side (weight 0 at 2).
    t.exercise.localParams = NodeType::Exercise::Params{{"filter", std::string("mitchell")}};
    t.exercise.reach = [](const std::string&) { return 2; };
    registry.add(std::move(t));
}

}  // namespace gouache
