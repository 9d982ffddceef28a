// The paint family: brush strokes drawn onto a plate, after the "Painting" part of the GPU image
// processing seed (soft-edged circular brush, clone brush, liquefy brush, buffer ping-ponging).
//
//   brush        soft round dabs of a colour, composited with over onto the input
//   clone_brush  dabs that paint the image itself, sampled at an offset (ping-pong buffers)
//   liquefy      dabs paint motion into an offset texture; the output samples the input at
//                uv − scale·offset
//
// Every node takes `in` (the plate) and its output has the input's size. Strokes are the
// `strokes` param: a JSON list of stroke objects, checked at load time (problems name the JSON
// pointer, e.g. /nodes/paint/params/strokes with "/0/points/2: ..." in the message):
//   {"points": [[x, y] or [x, y, pressure], ...],  pixels of the input, (0,0) top-left, y down;
//                                                  pressure in [0, 1], 1 when left out
//    "radius": px (default 8), "spacing": fraction of radius between dabs (default 0.25),
//    "opacity": 0..1 (1), "hardness": 0..1 (0.5), "antialias": true | false (true),
//    "pressure": "none" | "radius" | "opacity" | "both" (default "both": what pressure scales),
//    brush:       "color": [r, g, b, a], STRAIGHT colour (premultiplied by the node), default white
//    clone_brush: "offset": [dx, dy], source − destination in pixels (default: the node's `offset`)
//    liquefy:     "strength": −10..10 (default 1),
//    "comment": any string, ignored}
// Unknown keys are errors. At most brush::kMaxDabsPerNode (20000) dabs per node.
// Dab placement and the profile are in nodes/brush/Dabs.h (shared with the references and tests):
// dabs every spacing·radius along the polyline from the first point, the remainder carried across
// segments; α(x) = 1 for x ≤ h, 0 for x ≥ 1, smoothstep((1 − x)/(1 − h)) between, x = distance/radius
// measured from the pixel centre — Jargstorff's profile — with its fall-off widened to at least one
// pixel unless "antialias" is false, so that a hard dab is an antialiased disc (Dabs.h has the rule).
//
// brush. A dab with colour c (straight, alpha A), dab alpha k (opacity × pressure) and profile α is
// the premultiplied fragment src = (c.rgb·A, A)·k·α, and every dab is composited with over onto
// what the dabs before it left: dst = src + dst·(1 − src.a), strokes in order and dabs in order
// within a stroke. So overlapping dabs build up like an airbrush (a stroke at opacity 0.2 gets
// denser where its dabs overlap); that is Jargstorff's "draw the brush with over", with each dab an
// object, and it is what fixed-function blending gives for free.
// GPU: a full-frame copy of the input into the output, then ONE instanced draw of every dab (one
// quad per dab covering its bounding square, instance order = painting order) with GL blending
// ONE, ONE_MINUS_SRC_ALPHA (premultiplied over) on all four channels. GL blends primitives in order,
// and on RGBA32F targets in fp32, so this is the reference's arithmetic in float: see the measured
// tolerances below.
//
// clone_brush. A dab with alpha a = k·α at pixel p reads the image as it was after the previous
// dab, both where it paints and where it copies from: out(p) = a·I(p + offset) + (1 − a)·I(p),
// I bilinear with clamp-to-edge at the (fractional) source position — Jargstorff's manual blend,
// i.e. a lerp towards the source (so cloned transparency is copied too, not laid over). Dabs run
// strictly in order, so a stroke that crosses its own earlier dabs clones what they painted.
// GPU: Jargstorff's "blending using buffer ping-ponging". The output is buffer A (a copy of the
// input), a scratch texture is B. Each step draws the dabs of one batch as quads reading A and
// writing B (no blending: the shader does the lerp), then copies the same quads B → A, so A and B
// agree again wherever a dab wrote — Jargstorff's swap-then-copy, with the result always back in A.
// B is never read outside those quads, so it needs no initial copy. A batch is a run of
// consecutive dabs none of which reads (its square or its source taps) pixels that an earlier dab
// of the same batch writes; then drawing them at once gives exactly the one-by-one result. Dabs
// along a stroke overlap, so a stroke is mostly one batch per dab: 1 + 2·batches passes.
//
// liquefy. Each dab adds motion·strength·k·α to an offset field (x in R, y in G, pixels), where
// motion is its segment direction × the dab step (so the drag follows the path length, whatever
// the spacing); the output is out(p) = I(p − scale·offset(p)), I bilinear with clamp-to-edge and
// offset read at p itself. GPU: an instanced draw into a scratch texture cleared to 0 with
// additive blending (ONE, ONE), then one full-frame pass. The offset texture has the working
// format; added naively, a half texture would round the running offset at every dab (half an ulp,
// 2^-8 px at 8..16 px, times every overlapping dab: 0.09 of a noise plate's contrast measured). So
// each dab's contribution c is split into hi = c rounded to a 1/16 px grid (R, G) and lo = c − hi
// (B, A): sums of grid values are exact in half up to 128 px (11 significant bits), and the lo sums
// stay small, so their roundings are tiny. The warp reads offset = RG + BA.
//
// Bilinear sampling (clone source, liquefy) is done in the shader from four texelFetch taps (texel
// centres at +0.5, the fraction from floor), the same arithmetic as the references, because
// hardware filtering has only ~8-bit weights.
//
// Folding: when no dab reaches a pixel centre of the image with an effect (no strokes, strokes
// entirely outside, zero radius or opacity, a transparent brush colour, a clone offset of (0, 0),
// a liquefy strength or scale of 0) the node is its input (NodeType::passthrough): no pass runs.
#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "nodes/Nodes.h"
#include "nodes/brush/Dabs.h"

namespace gouache {

namespace {

using brush::Dab;
using brush::PixelRect;
using brush::Stroke;
using brush::StrokeKind;

constexpr int kStride = 16;  // floats per dab instance: rect, (centre, inner, outer), 4 more, (radius, 0, 0, 0)

const char* kCopyShader = R"(
uniform sampler2D u_in;
void main() { o_color = texelFetch(u_in, ivec2(gl_FragCoord.xy), 0); }
)";

// The profile of nodes/brush/Dabs.h without its gain (folded into the dab's alpha on the host);
// dab = (the centre's integer part x, y, inner, outer) in pixels, v_inst3.yz the centre's
// fraction: p − centre is formed from two small exact differences, so a dab far from the origin
// is placed as precisely as one near it.
#define GOUACHE_DAB_ALPHA_GLSL                                 \
    "flat in vec4 v_inst3;  // radius, centre fraction x, y\n" \
    "float dabAlpha(vec2 p, vec4 dab) {\n"                     \
    "    float rho = length((p - dab.xy) - v_inst3.yz);\n"     \
    "    if (rho >= dab.w) return 0.0;\n"                      \
    "    if (rho <= dab.z) return 1.0;\n"                      \
    "    float t = (dab.w - rho) / (dab.w - dab.z);\n"         \
    "    return t * t * (3.0 - 2.0 * t);\n"                    \
    "}\n"

// Bilinear with clamp-to-edge from four taps; q in pixel coordinates (centres at +0.5). One
// function per sampler (bilinear_<S>), not one taking a sampler2D: a region-sized texture is
// placed by its uniform's name (gpu/RegionShader.h).
#define GOUACHE_BILINEAR_GLSL(S)                                     \
    "vec4 bilinear_" #S                                              \
    "(vec2 q) {\n"                                                   \
    "    ivec2 last = textureSize(" #S                               \
    ", 0) - 1;\n"                                                    \
    "    vec2 t = clamp(q, vec2(-1e6), vec2(1e6)) - 0.5;\n"          \
    "    vec2 i0 = floor(t);\n"                                      \
    "    vec2 f = t - i0;\n"                                         \
    "    ivec2 a = clamp(ivec2(i0), ivec2(0), last);\n"              \
    "    ivec2 b = clamp(ivec2(i0) + 1, ivec2(0), last);\n"          \
    "    vec4 c00 = texelFetch(" #S                                  \
    ", ivec2(a.x, a.y), 0);\n"                                       \
    "    vec4 c10 = texelFetch(" #S                                  \
    ", ivec2(b.x, a.y), 0);\n"                                       \
    "    vec4 c01 = texelFetch(" #S                                  \
    ", ivec2(a.x, b.y), 0);\n"                                       \
    "    vec4 c11 = texelFetch(" #S                                  \
    ", ivec2(b.x, b.y), 0);\n"                                       \
    "    return mix(mix(c00, c10, f.x), mix(c01, c11, f.x), f.y);\n" \
    "}\n"

const char* kPaintDabShader =
    "flat in vec4 v_inst1;  // centre's integer part x, y, inner, outer (pixels)\n"
    "flat in vec4 v_inst2;  // premultiplied colour x dab alpha\n" GOUACHE_DAB_ALPHA_GLSL
    "void main() { o_color = v_inst2 * dabAlpha(gl_FragCoord.xy, v_inst1); }\n";

// An image tip: its channel, stretched over the dab's square (side 2·radius), 0 outside it.
const char* kPaintTipShader =
    "uniform sampler2D u_tip;\n"
    "uniform int u_tip_channel;  // 0..3, 4 = Rec. 709 luminance\n"
    "flat in vec4 v_inst1;  // centre's integer part x, y, inner, outer (pixels)\n"
    "flat in vec4 v_inst2;  // premultiplied colour x dab alpha\n"
    "flat in vec4 v_inst3;  // radius, centre fraction x, y\n" GOUACHE_BILINEAR_GLSL(u_tip)
    "void main() {\n"
    "    vec2 rel = ((gl_FragCoord.xy - v_inst1.xy) - v_inst3.yz) / (2.0 * v_inst3.x) + 0.5;\n"
    "    if (any(lessThan(rel, vec2(0.0))) || any(greaterThan(rel, vec2(1.0)))) { o_color = vec4(0.0); return; }\n"
    "    vec4 t = bilinear_u_tip(rel * vec2(textureSize(u_tip, 0)));\n"
    "    float a = u_tip_channel == 4 ? dot(t.rgb, vec3(0.2126, 0.7152, 0.0722)) : t[u_tip_channel];\n"
    "    o_color = v_inst2 * a;\n"
    "}\n";

const char* kCloneDabShader =
    "uniform sampler2D u_img;\n"
    "flat in vec4 v_inst1;  // centre's integer part x, y, inner, outer (pixels)\n"
    "flat in vec4 v_inst2;  // offset x, y (source - destination), dab alpha\n" GOUACHE_DAB_ALPHA_GLSL
        GOUACHE_BILINEAR_GLSL(u_img)
    "void main() {\n"
    "    vec2 p = gl_FragCoord.xy;\n"
    "    float a = v_inst2.z * dabAlpha(p, v_inst1);\n"
    "    vec4 d = texelFetch(u_img, ivec2(p), 0);\n"
    "    vec4 s = bilinear_u_img(p + v_inst2.xy);\n"
    "    o_color = a * s + (1.0 - a) * d;\n"
    "}\n";

// The contribution c is split into hi (on a 1/16 px grid) in RG and the rest, |lo| ≤ 1/32 px, in
// BA: sums of hi stay exact even in half below 128 px, so only the small lo sums round.
const char* kLiquefyDabShader =
    "flat in vec4 v_inst1;  // centre's integer part x, y, inner, outer (pixels)\n"
    "flat in vec4 v_inst2;  // motion x strength x dab alpha (pixels)\n" GOUACHE_DAB_ALPHA_GLSL
    "void main() {\n"
    "    vec2 c = v_inst2.xy * dabAlpha(gl_FragCoord.xy, v_inst1);\n"
    "    vec2 hi = round(c * 16.0) / 16.0;\n"
    "    o_color = vec4(hi, c - hi);\n"
    "}\n";

// FIELD: an offset input is added; OFFSET_OUT: the node writes the field instead of the warp.
const char* kLiquefyWarpShader =
    "uniform sampler2D u_in;\n"
    "uniform sampler2D u_offset;\n"
    "uniform float u_scale;\n"
    "#if FIELD\n"
    "uniform sampler2D u_field;\n"
    "#endif\n" GOUACHE_BILINEAR_GLSL(u_in)
    "void main() {\n"
    "    vec2 p = gl_FragCoord.xy;\n"
    "    vec4 t = texelFetch(u_offset, ivec2(p), 0);\n"
    "    vec2 off = u_scale * (t.xy + t.zw);\n"
    "#if FIELD\n"
    "    vec2 f = all(lessThan(ivec2(p), textureSize(u_field, 0))) ? texelFetch(u_field, ivec2(p), 0).xy : vec2(0.0);\n"
    "    if (any(isnan(f)) || any(isinf(f))) f = vec2(0.0);  // a non-finite offset is no offset\n"
    "    off += f;\n"
    "#endif\n"
    "#if OFFSET_OUT\n"
    "    o_color = vec4(off, 0.0, 1.0);\n"
    "#else\n"
    "    o_color = bilinear_u_in(p - off);\n"
    "#endif\n"
    "}\n";

// ---------------------------------------------------------------------------------------------
// Which dabs do something, per kind, in painting order (shared by GPU, reference and folding).

std::array<double, 2> cloneOffset(const Stroke& s, const ParamSet& p) {
    if (s.offset) return *s.offset;
    const auto& o = p.getVector("offset");
    return {o[0], o[1]};
}

struct Work {
    std::vector<Stroke> strokes;
    std::vector<Dab> dabs;  // the dabs with an effect on the image
};

Work effectiveDabs(const ParamSet& p, StrokeKind kind, Size image) {
    Work w;
    auto parsed = brush::parseStrokes(p.getJson("strokes"), kind);
    if (!parsed.ok()) return w;  // the param's check has rejected it already
    w.strokes = std::move(*parsed);
    const double scale = kind == StrokeKind::Liquefy ? p.getFloat("scale") : 1.0;
    for (const Dab& d : brush::placeDabs(w.strokes)) {
        const Stroke& s = w.strokes[std::size_t(d.stroke)];
        if (!(d.alpha > 0) || !brush::dabTouchesImage(d, image)) continue;
        if (kind == StrokeKind::Paint && !(s.color[3] > 0)) continue;
        if (kind == StrokeKind::Clone) {
            auto o = cloneOffset(s, p);
            if (o[0] == 0 && o[1] == 0) continue;
        }
        if (kind == StrokeKind::Liquefy && (s.strength == 0 || scale == 0 || (d.motionX == 0 && d.motionY == 0)))
            continue;
        w.dabs.push_back(d);
    }
    return w;
}

// The per-dab floats after the rect and the dab (centre, inner, outer); the profile's gain
// scales the dab's alpha.
std::array<double, 4> dabExtra(const Dab& d, const Stroke& s, StrokeKind kind, const ParamSet& p) {
    const double a = d.alpha * brush::dabProfile(d).gain;
    switch (kind) {
        case StrokeKind::Paint: {
            const double k = a * s.color[3];
            return {s.color[0] * k, s.color[1] * k, s.color[2] * k, k};
        }
        case StrokeKind::Clone: {
            auto o = cloneOffset(s, p);
            return {o[0], o[1], a, 0};
        }
        case StrokeKind::Liquefy: return {d.motionX * s.strength * a, d.motionY * s.strength * a, 0, 0};
    }
    return {0, 0, 0, 0};
}

gpu::QuadInstances instances(const Work& w, std::size_t begin, std::size_t end, StrokeKind kind, const ParamSet& p,
                             Size image) {
    gpu::QuadInstances q;
    q.floatsPerInstance = kStride;
    q.count = int(end - begin);
    q.data.reserve(std::size_t(q.count) * kStride);
    for (std::size_t i = begin; i < end; ++i) {
        const Dab& d = w.dabs[i];
        const PixelRect r = brush::dabRect(d, image);
        const auto extra = dabExtra(d, w.strokes[std::size_t(d.stroke)], kind, p);
        const brush::DabProfile f = brush::dabProfile(d);
        const double cx = std::floor(d.x), cy = std::floor(d.y);  // exact in float below 2^24
        const double v[kStride] = {double(r.x0), double(r.y0), double(r.x1), double(r.y1), cx,       cy,
                                   f.inner,      f.outer,      extra[0],     extra[1],     extra[2], extra[3],
                                   d.radius,     d.x - cx,     d.y - cy,     0.0};
        for (double x : v) q.data.push_back(float(x));
    }
    return q;
}

Status copyPass(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, const char* label) {
    gpu::PassDesc pass;
    pass.label = label;
    pass.fragmentSource = kCopyShader;
    pass.samplers = {{"u_in", from}};
    pass.target = to;
    return c.runPass(std::move(pass));
}

// ---------------------------------------------------------------------------------------------
// fp64 helpers for the references.

double profileAt(const Dab& d, int x, int y) {
    return brush::dabAlpha(brush::dabProfile(d), std::hypot(x + 0.5 - d.x, y + 0.5 - d.y));
}

// Bilinear with clamp-to-edge, q in pixel coordinates; writes 4 channels.
void bilinearClamp(const ImageD& img, double qx, double qy, double out[4]) {
    if (std::isnan(qx) || std::isnan(qy)) {  // no place to sample (and no int to convert it to)
        for (int k = 0; k < 4; ++k) out[k] = qx + qy;
        return;
    }
    const double tx = std::clamp(qx, -1e6, 1e6) - 0.5, ty = std::clamp(qy, -1e6, 1e6) - 0.5;
    const double fx0 = std::floor(tx), fy0 = std::floor(ty);
    const double fx = tx - fx0, fy = ty - fy0;
    const int ix = int(fx0), iy = int(fy0);
    const int ax = std::clamp(ix, 0, img.width - 1), bx = std::clamp(ix + 1, 0, img.width - 1);
    const int ay = std::clamp(iy, 0, img.height - 1), by = std::clamp(iy + 1, 0, img.height - 1);
    for (int k = 0; k < 4; ++k) {
        const double top = img.at(ax, ay)[k] * (1 - fx) + img.at(bx, ay)[k] * fx;
        const double bottom = img.at(ax, by)[k] * (1 - fx) + img.at(bx, by)[k] * fx;
        out[k] = top * (1 - fy) + bottom * fy;
    }
}

std::string strokesDescription(StrokeKind kind) {
    std::string s =
        "JSON list of strokes {\"points\": [[x, y] or [x, y, pressure], ...] (input pixels, y down), "
        "\"radius\": px (8), \"spacing\": fraction of radius between dabs (0.25), \"opacity\": 0..1 (1), "
        "\"hardness\": 0..1 (0.5; opaque for distance/radius <= hardness, smooth fall-off to 0 at 1), "
        "\"antialias\": true|false (true: the fall-off at least one pixel wide, so hardness 1 is an antialiased "
        "disc), \"pressure\": none|radius|opacity|both (both)";
    if (kind == StrokeKind::Paint) s += ", \"color\": [r, g, b, a] straight colour (white)";
    if (kind == StrokeKind::Clone) s += ", \"offset\": [dx, dy] source - destination px (the node's offset)";
    if (kind == StrokeKind::Liquefy) s += ", \"strength\": -10..10 drag per unit of path (1)";
    return s + ", \"comment\": ignored}, painted in order; at most 20000 dabs per node";
}

ParamSpec strokesParam(StrokeKind kind) {
    return jsonParam("strokes", "[]", strokesDescription(kind),
                     [kind](const ParamValue& v) { return brush::checkStrokes(std::get<JsonText>(v).text, kind); });
}

NodeType baseType(const char* name, StrokeKind kind, const char* description) {
    NodeType t;
    t.name = name;
    t.family = "paint";
    t.version = 2;  // 2: antialiased profiles (a fall-off at least one pixel wide) by default
    t.description = description;
    t.inputs = {{"in", false, "the plate (premultiplied RGBA); sets the output size"}};
    t.params = {strokesParam(kind)};
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{c.inputs[0].value()};
    };
    // Regions: with no dab inside the region asked of it, the node is its input there.
    t.passthrough = [kind](const SizeContext& c) -> std::optional<int> {
        if (!c.inputs[0]) return std::nullopt;
        const Work w = effectiveDabs(c.params, kind, *c.inputs[0]);
        if (w.dabs.empty()) return 0;
        if (c.region) {
            const PixelRect r{c.region->x, c.region->y, c.region->x1(), c.region->y1()};
            for (const Dab& d : w.dabs)
                if (brush::dabRect(d, *c.inputs[0]).intersects(r)) return std::nullopt;
            return 0;
        }
        return std::nullopt;
    };
    // The input's domain and the dabs' squares (outside them every kind leaves the input alone).
    t.domain = [kind](const SizeContext& c, const std::vector<Rect>& in) {
        Rect d = in.at(0);
        if (!c.inputs[0]) return d;
        for (const Dab& dab : effectiveDabs(c.params, kind, *c.inputs[0]).dabs) {
            const PixelRect r = brush::dabRect(dab, *c.inputs[0]);
            d = d.unite(Rect::corners(r.x0, r.y0, r.x1, r.y1));
        }
        return d;
    };
    return t;
}

// ---------------------------------------------------------------------------------------------

int tipChannel(const ParamSet& p) {
    const std::string& c = p.getString("tip_channel");
    return c == "red" ? 0 : c == "green" ? 1 : c == "blue" ? 2 : c == "alpha" ? 3 : 4;
}

void registerBrush(NodeRegistry& registry) {
    NodeType t = baseType("brush", StrokeKind::Paint,
                          "Soft round brush strokes, or an image tip, composited with over onto the input, dab after "
                          "dab (output has the input's size).");
    t.inputs.push_back({"tip", true,
                        "optional brush tip: its tip_channel, stretched over each dab's square (side 2*radius, "
                        "bilinear), is the dab's alpha instead of the round profile"});
    t.params.push_back(enumParam("tip_channel", "alpha", {"red", "green", "blue", "alpha", "luminance"},
                                 "the tip image's channel that shapes the dab"));
    // The tip is read whole wherever a dab lands.
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) {
        return port == 1 && c.inputs.size() > 1 && c.inputs[1] ? Rect::of(*c.inputs[1]) : r;
    };
    // Measured (tests/BrushTest.cpp, 96x80 pattern plate, 4 strokes of 1..12 px radius, hardness
    // 0..1, pressure, HDR colour, overlapping build-up): fp32 max rel 8.2e-6, all of it from the
    // smallest soft dabs: the profile's slope is up to 1.5/(radius·(1 − hardness)) per px, and the
    // dab centre and pixel distance carry ~4e-6 px of float rounding near x = 100 (the same error is
    // 4e-7 for radius 20 in the profile test). The fall-off is at least a pixel wide (antialias,
    // the default), so the slope is at most 1.5 per px whatever the hardness; with "antialias":
    // false tiny, nearly hard dabs are aliased discs and can exceed this at their edge pixels
    // (a pixel centre that float places on the other side of the outline). fp16 max rel 2.3e-3
    // (max abs 3.8e-3 on colour 3): the target is rounded to half after every dab, and the
    // roundings of overlapping dabs add up. Dab centres reach the GPU split into integer part and
    // fraction, so placement does not degrade far from the origin (the 512² suites: 2.6e-6). An
    // image tip is sampled at (p − centre)/(2·radius)·(tip side): its position error, 2^-24 of the
    // tip's side in texels, meets the tip's texel-to-texel contrast when a large tip is shrunk onto
    // a small dab (the 512² suite: a 512² noise tip on 12 px dabs, 1.7e-5): the bound holds for
    // tips up to 512 px on a side (past that, in proportion to the side).
    t.toleranceFloat = 2e-5;
    t.toleranceHalf = 5e-3;
    t.gpu = [](NodeGpuContext& c) -> Status {
        const Size size = c.output().size;
        Work w = effectiveDabs(c.params(), StrokeKind::Paint, size);
        GOUACHE_TRY(copyPass(c, c.input(0), c.output(), "copy"));
        gpu::PassDesc pass;
        pass.label = "dabs";
        pass.fragmentSource = kPaintDabShader;
        if (c.hasInput(1)) {
            pass.label = "tip dabs";
            pass.fragmentSource = kPaintTipShader;
            pass.samplers = {{"u_tip", c.input(1)}};
            pass.uniforms = {gpu::Uniform::integer("u_tip_channel", tipChannel(c.params()))};
        }
        pass.quads = instances(w, 0, w.dabs.size(), StrokeKind::Paint, c.params(), size);
        pass.blend = gpu::BlendState::premultipliedOver();
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        ImageD img = *c.inputs[0];
        const Size size{img.width, img.height};
        Work w = effectiveDabs(c.params, StrokeKind::Paint, size);
        const ImageD* tip = c.inputs.size() > 1 ? c.inputs[1] : nullptr;
        const int channel = tipChannel(c.params);
        // The tip's value at pixel (x, y) of a dab: its channel at the pixel centre's place in the
        // dab's square, bilinear with clamp-to-edge; 0 outside the square.
        auto tipAt = [&](const Dab& d, int x, int y) {
            const double rx = (x + 0.5 - d.x) / (2 * d.radius) + 0.5, ry = (y + 0.5 - d.y) / (2 * d.radius) + 0.5;
            if (rx < 0 || rx > 1 || ry < 0 || ry > 1) return 0.0;
            double t[4];
            bilinearClamp(*tip, rx * tip->width, ry * tip->height, t);
            const double v = channel == 4 ? 0.2126 * t[0] + 0.7152 * t[1] + 0.0722 * t[2] : t[channel];
            return brush::dabProfile(d).gain * v;
        };
        for (const Dab& d : w.dabs) {
            const Stroke& s = w.strokes[std::size_t(d.stroke)];
            const double k = d.alpha * s.color[3];
            const double src[4] = {s.color[0] * k, s.color[1] * k, s.color[2] * k, k};
            const PixelRect r = brush::dabRect(d, size);
            for (int y = r.y0; y < r.y1; ++y)
                for (int x = r.x0; x < r.x1; ++x) {
                    const double a = tip ? tipAt(d, x, y) : profileAt(d, x, y);
                    double* o = img.at(x, y);
                    const double keep = 1.0 - src[3] * a;
                    for (int ch = 0; ch < 4; ++ch) o[ch] = src[ch] * a + o[ch] * keep;
                }
        }
        return std::vector<ImageD>{std::move(img)};
    };
    t.exercise.params = {
        {"strokes", JsonText{R"([{"points": [[6, 6], [40, 30]], "radius": 6, "color": [0.9, 0.4, 0.1, 0.8]}])"}}};
    // Dabs over the plate, read at the pixel; a bad tip texel shapes every dab.
    t.exercise.reach = [](const std::string& port) { return port == "tip" ? -1 : 0; };
    registry.add(std::move(t));
}

// The pixels a clone dab reads: its own square and the bilinear taps around its source positions.
struct CloneFootprint {
    PixelRect write, source;
};

CloneFootprint cloneFootprint(const Dab& d, std::array<double, 2> off, Size size) {
    CloneFootprint f;
    f.write = brush::dabRect(d, size);
    auto clampI = [](double v, int hi) { return int(std::clamp(v, 0.0, double(hi))); };
    // Source positions p + off for centres p in the square; taps floor(q − 0.5) and one more,
    // clamped to the image (clamp-to-edge).
    f.source.x0 = clampI(std::floor(f.write.x0 + off[0]), size.width - 1);
    f.source.y0 = clampI(std::floor(f.write.y0 + off[1]), size.height - 1);
    f.source.x1 = clampI(std::floor(f.write.x1 - 1 + off[0]) + 2, size.width);
    f.source.y1 = clampI(std::floor(f.write.y1 - 1 + off[1]) + 2, size.height);
    if (f.source.x1 <= f.source.x0) f.source.x1 = f.source.x0 + 1;
    if (f.source.y1 <= f.source.y0) f.source.y1 = f.source.y0 + 1;
    return f;
}

void registerCloneBrush(NodeRegistry& registry) {
    NodeType t = baseType("clone_brush", StrokeKind::Clone,
                          "Clone brush: dabs paint the image itself sampled at an offset, each dab reading the "
                          "result of the previous ones (ping-pong buffers; output has the input's size).");
    t.params.push_back(vec2Param("offset", {0, 0}, -1e6, 1e6,
                                 "source - destination in pixels for strokes without their own \"offset\": a dab at "
                                 "p paints the image found at p + offset"));
    // Measured (tests/BrushTest.cpp, 80x64 pattern plate, 3 strokes crossing their own earlier
    // dabs, fractional offsets, soft and hard edges): fp32 max rel 2.6e-6 (float bilinear weights,
    // positions and profile, compounded as dabs copy earlier dabs); fp16 max rel 2.6e-3 (a half
    // rounding per dab that covers a pixel, carried along by the copies). The exact two-dab case
    // (hard dabs, whole-pixel offset) is bit-exact.
    t.toleranceFloat = 1e-5;
    t.toleranceHalf = 5e-3;
    // Regions: dabs read the output itself at their sources, which may lie outside the region,
    // and each dab reads earlier dabs' results: the whole image, unscissored, once any dab is in.
    t.scissorOutputs = false;
    t.inputRegion = [](const SizeContext& c, const Rect&, int) { return Rect::of(*c.inputs[0]); };
    t.scratchSizes = [](const SizeContext& c) { return std::vector<ScratchTexture>{{*c.inputs[0], {}}}; };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const Size size = c.output().size;
        const ParamSet& p = c.params();
        Work w = effectiveDabs(p, StrokeKind::Clone, size);
        GOUACHE_TRY(copyPass(c, c.input(0), c.output(), "copy"));
        auto scratch = c.scratch(size);
        if (!scratch.ok()) return scratch.error();
        std::size_t begin = 0;
        int batch = 0;
        while (begin < w.dabs.size()) {
            // Grow the batch while no dab reads what an earlier dab of the batch writes.
            std::vector<PixelRect> writes;
            std::size_t end = begin;
            for (; end < w.dabs.size(); ++end) {
                const Dab& d = w.dabs[end];
                auto f = cloneFootprint(d, cloneOffset(w.strokes[std::size_t(d.stroke)], p), size);
                bool conflict = false;
                for (const auto& r : writes)
                    if (r.intersects(f.write) || r.intersects(f.source)) conflict = true;
                if (conflict) break;
                writes.push_back(f.write);
            }
            const std::string n = std::to_string(batch++);
            gpu::PassDesc draw;
            draw.label = "dabs" + n;
            draw.fragmentSource = kCloneDabShader;
            draw.samplers = {{"u_img", c.output()}};
            draw.quads = instances(w, begin, end, StrokeKind::Clone, p, size);
            draw.target = *scratch;
            gpu::PassDesc back;
            back.label = "copy-back" + n;
            back.fragmentSource = kCopyShader;
            back.samplers = {{"u_in", *scratch}};
            back.quads = draw.quads;  // the same squares: exactly the pixels the draw wrote
            back.target = c.output();
            GOUACHE_TRY(c.runPass(std::move(draw)));
            GOUACHE_TRY(c.runPass(std::move(back)));
            begin = end;
        }
        return {};
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        ImageD img = *c.inputs[0];
        const Size size{img.width, img.height};
        Work w = effectiveDabs(c.params, StrokeKind::Clone, size);
        std::vector<double> next;
        for (const Dab& d : w.dabs) {
            const auto off = cloneOffset(w.strokes[std::size_t(d.stroke)], c.params);
            const PixelRect r = brush::dabRect(d, size);
            // The whole dab reads the image as the previous dab left it, then commits.
            next.assign(std::size_t(r.x1 - r.x0) * std::size_t(r.y1 - r.y0) * 4, 0.0);
            double* o = next.data();
            for (int y = r.y0; y < r.y1; ++y)
                for (int x = r.x0; x < r.x1; ++x, o += 4) {
                    const double a = d.alpha * profileAt(d, x, y);
                    double s[4];
                    bilinearClamp(img, x + 0.5 + off[0], y + 0.5 + off[1], s);
                    const double* dst = img.at(x, y);
                    for (int k = 0; k < 4; ++k) o[k] = a * s[k] + (1 - a) * dst[k];
                }
            o = next.data();
            for (int y = r.y0; y < r.y1; ++y)
                for (int x = r.x0; x < r.x1; ++x, o += 4)
                    for (int k = 0; k < 4; ++k) img.at(x, y)[k] = o[k];
        }
        return std::vector<ImageD>{std::move(img)};
    };
    t.exercise.params = {{"strokes", JsonText{R"([{"points": [[10, 10], [36, 28]], "radius": 5}])"}},
                         {"offset", std::vector<double>{6, 4}}};
    t.exercise.reach = [](const std::string&) { return 7; };  // the dabs read the image 6, 4 pixels away (+1 bilinear)
    registry.add(std::move(t));
}

// liquefy's offset field: F(p) = offset input(p) + scale·painted(p), in pixels (R = x, G = y; the
// input placed at the top-left, 0 beyond it; a non-finite input offset counts as 0). out(p) = in(p − F(p)), or, with
// `output: offset`, the field itself as (F.x, F.y, 0, 1): saved (e.g. to a float EXR) and fed back into another
// liquefy's offset input, with no strokes, it repeats the warp whatever that node's scale.
constexpr std::size_t kFieldPort = 1;

bool writesField(const ParamSet& p) { return p.getString("output") == "offset"; }

void registerLiquefy(NodeRegistry& registry) {
    NodeType t = baseType("liquefy", StrokeKind::Liquefy,
                          "Liquefy brush: strokes paint motion into an offset field (plus an optional offset input) "
                          "and the input is resampled at p - offset, dragging colour along; or the field itself "
                          "(output has the input's size).");
    t.inputs.push_back({"offset", true,
                        "optional offset field in pixels (R = x, G = y), added to the painted one: a displacement "
                        "saved from output 'offset' or made elsewhere"});
    t.params.push_back(floatParam("scale", 1.0, -100.0, 100.0,
                                  "multiplies the painted offsets (pixels): F = offset input + scale*painted; out(p) "
                                  "= in(p - F(p)), bilinear, clamp-to-edge"));
    t.params.push_back(enumParam("output", "image", {"image", "offset"},
                                 "image = the warped input; offset = the field F as (x, y, 0, 1), to save and reuse"));
    {
        // The plate folds through only when there is nothing to warp it by and it is what is written.
        auto base = t.passthrough;
        t.passthrough = [base](const SizeContext& c) -> std::optional<int> {
            if (writesField(c.params) || (c.inputs.size() > kFieldPort && c.inputs[kFieldPort])) return std::nullopt;
            return base(c);
        };
        auto baseDomain = t.domain;
        t.domain = [baseDomain](const SizeContext& c, const std::vector<Rect>& in) {
            if (writesField(c.params) || (c.inputs.size() > kFieldPort && c.inputs[kFieldPort]) || !c.inputs[0])
                return c.inputs[0] ? Rect::of(*c.inputs[0]) : Rect{};
            return baseDomain(c, in);
        };
    }
    // Measured (tests/BrushTest.cpp, 96x80 pattern plate, 2 strokes, scale 1.5, offsets up to
    // ~9 px): fp32 max rel 4.6e-6 (float sampling positions near 100 px carry ~1e-5 px, times the
    // noise plate's contrast between neighbours, up to 1); fp16 max rel 1.25e-3 with the hi/lo
    // split of the offsets (0.09 when the offsets were added to half directly): what is left is
    // the plate and the result rounded to half, and the lo sums' roundings. At 512² (bench, 100
    // dabs, positions up to 512 px) fp32 2.2e-5: the float bound is stated for sampling positions
    // up to 1000 px and grows in proportion beyond, as the transforms' does.
    t.toleranceFloat = 4e-5;
    t.toleranceHalf = 3e-3;
    // |scale| multiplies the half offsets' rounding (measured half 4.0e-3 at scale ±100, the edge).
    t.toleranceFor = [](const ParamSet& ps) {
        return NodeType::Tolerance{4e-5, 3e-3 * std::max(1.0, std::abs(ps.getFloat("scale")) / 50.0)};
    };
    t.toleranceNote =
        "float: for sampling positions up to 1000 px from the origin; beyond, in proportion to the "
        "distance; half: times max(1, |scale| / 50)";
    // Regions: the warp may fetch from anywhere the offsets reach: the whole input; the field is
    // read where the output is.
    t.inputRegion = [](const SizeContext& c, const Rect& r, int port) {
        return port == int(kFieldPort) ? r : Rect::of(*c.inputs[0]);
    };
    t.scratchSizes = [](const SizeContext& c) { return std::vector<ScratchTexture>{{*c.inputs[0], {}}}; };
    t.gpu = [](NodeGpuContext& c) -> Status {
        const Size size = c.output().size;
        const ParamSet& p = c.params();
        Work w = effectiveDabs(p, StrokeKind::Liquefy, size);
        auto offsets = c.scratch(size);
        if (!offsets.ok()) return offsets.error();
        gpu::PassDesc paint;
        paint.label = "offsets";
        paint.fragmentSource = kLiquefyDabShader;
        paint.quads = instances(w, 0, w.dabs.size(), StrokeKind::Liquefy, p, size);
        paint.blend = gpu::BlendState::additive();
        paint.clear = std::array<float, 4>{0, 0, 0, 0};
        paint.target = *offsets;
        GOUACHE_TRY(c.runPass(std::move(paint)));
        const bool field = c.hasInput(kFieldPort), out = writesField(p);
        gpu::PassDesc warp;
        warp.label = out ? "field" : "warp";
        warp.fragmentSource = std::string("#define FIELD ") + (field ? "1" : "0") + "\n#define OFFSET_OUT " +
                              (out ? "1" : "0") + "\n" + kLiquefyWarpShader;
        warp.samplers = {{"u_offset", *offsets}};
        if (!out) warp.samplers.push_back({"u_in", c.input(0)});
        if (field) warp.samplers.push_back({"u_field", c.input(kFieldPort)});
        warp.uniforms = {gpu::Uniform::scalar("u_scale", p.getFloat("scale"))};
        warp.target = c.output();
        return c.runPass(std::move(warp));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ImageD& in = *c.inputs[0];
        const Size size{in.width, in.height};
        Work w = effectiveDabs(c.params, StrokeKind::Liquefy, size);
        std::vector<double> off(std::size_t(size.width) * std::size_t(size.height) * 2, 0.0);
        for (const Dab& d : w.dabs) {
            // The dab's drag, motion × strength × alpha (profileAt carries the profile's gain).
            const double strength = w.strokes[std::size_t(d.stroke)].strength;
            const double m[2] = {d.motionX * strength * d.alpha, d.motionY * strength * d.alpha};
            const PixelRect r = brush::dabRect(d, size);
            for (int y = r.y0; y < r.y1; ++y)
                for (int x = r.x0; x < r.x1; ++x) {
                    const double a = profileAt(d, x, y);
                    double* o = &off[(std::size_t(y) * std::size_t(size.width) + std::size_t(x)) * 2];
                    o[0] += m[0] * a;
                    o[1] += m[1] * a;
                }
        }
        const double scale = c.params.getFloat("scale");
        const ImageD* field = c.inputs.size() > kFieldPort ? c.inputs[kFieldPort] : nullptr;
        const bool writeField = writesField(c.params);
        ImageD out(size.width, size.height);
        for (int y = 0; y < size.height; ++y)
            for (int x = 0; x < size.width; ++x) {
                const double* o = &off[(std::size_t(y) * std::size_t(size.width) + std::size_t(x)) * 2];
                double fx = scale * o[0], fy = scale * o[1];
                if (field && x < field->width && y < field->height) {
                    const double ix = field->at(x, y)[0], iy = field->at(x, y)[1];
                    if (std::isfinite(ix) && std::isfinite(iy)) {  // a non-finite offset is no offset
                        fx += ix;
                        fy += iy;
                    }
                }
                if (writeField) {
                    double* v = out.at(x, y);
                    v[0] = fx, v[1] = fy, v[2] = 0, v[3] = 1;
                } else {
                    bilinearClamp(in, x + 0.5 - fx, y + 0.5 - fy, out.at(x, y));
                }
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {{"strokes", JsonText{R"([{"points": [[8, 20], [38, 20]], "radius": 6, "strength": 0.5}])"}}};
    // The painted drag (at most the stroke's radius, 6) + the offset input's (the suites' patterns,
    // up to 1 px) + bilinear; a bad offset moves only its own pixel's sample.
    t.exercise.reach = [](const std::string& port) { return port == "offset" ? 0 : 9; };
    registry.add(std::move(t));
}

}  // namespace

void registerBrushNodes(NodeRegistry& registry) {
    registerBrush(registry);
    registerCloneBrush(registry);
    registerLiquefy(registry);
}

}  // namespace gouache
