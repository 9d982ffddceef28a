// over: Porter–Duff source-over on premultiplied RGBA, out = fg + bg·(1 − αfg), with the blend
// family's opacity and mask (nodes/blend/Blend.cpp): k = opacity · clamp(mask.a, 0, 1) (k = opacity
// without a mask), out = lerp(bg, over(fg, bg), k) = k·fg + bg·(1 − k·αfg), i.e. over of the
// foreground scaled by k. At the defaults (opacity 1, no mask) this is exactly fg + bg·(1 − αfg).
// `fg_straight` / `bg_straight` mark straight-alpha inputs, premultiplied on read.
// Size rule: the output has bg's size; fg (and mask) are placed with their top-left pixel on
// bg's (0,0) and are transparent where they do not reach.
#include <algorithm>

#include "graph/Fusion.h"
#include "nodes/Nodes.h"
#include "nodes/blend/FamilyParams.h"

namespace gouache {

namespace {

// A pixel function (graph/Fusion.h): inputs arrive already placed (transparent outside their
// extent); an unconnected mask reads as (1, 1, 1, 1), so k = opacity · 1 = opacity exactly.
const char* kShader = R"(
uniform int u_$fgStraight;
uniform int u_$bgStraight;
uniform float u_$opacity;
vec4 $apply(vec4 fg, vec4 bg, vec4 mask) {
    if (u_$bgStraight != 0) bg.rgb *= bg.a;
    if (u_$fgStraight != 0) fg.rgb *= fg.a;
    float k = u_$opacity * clamp(mask.a, 0.0, 1.0);
    fg *= k;
    return fg + bg * (1.0 - fg.a);
}
)";

}  // namespace

void registerOverNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "over";
    t.family = "blend";
    t.description = "Porter-Duff source-over of premultiplied fg onto bg (output has bg's size).";
    t.inputs = {{"fg", false, "foreground (premultiplied RGBA unless fg_straight), placed at the top-left"},
                {"bg", false, "background (premultiplied RGBA unless bg_straight); sets the output size"},
                {"mask", true,
                 "its alpha (clamped to [0, 1], 0 outside its extent, placed at the top-left) "
                 "scales fg: out = lerp(bg, over(fg, bg), opacity * mask.a)"}};
    t.params = {floatParam("opacity", 1.0, 0.0, 1.0, "out = lerp(bg, over(fg, bg), opacity * mask.a); 0 returns bg"),
                boolParam("fg_straight", false, "fg holds straight (un-premultiplied) colour: premultiply it on read"),
                boolParam("bg_straight", false, "bg holds straight (un-premultiplied) colour: premultiply it on read")};
    // fp32: one multiply-add in float, ~2 ulp (measured max rel 8.7e-8 at the defaults, 8.9e-8
    // with opacity, mask and straight inputs). fp16: both inputs and the result are rounded to
    // half (2^-11 relative each; measured max rel 9.7e-4 at the defaults, 1.2e-3 with opacity,
    // mask and straight inputs).
    t.toleranceFloat = 1e-6;
    t.toleranceHalf = 2e-3;
    // Zero opacity returns bg exactly: fold onto it, unless bg needs premultiplying first.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const blend::FamilyParams f = blend::FamilyParams::of(c.params);
        if (f.opacity == 0.0 && !f.bgStraight) return 1;
        return std::nullopt;
    };
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{c.inputs[1].value()};
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kShader, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            const blend::FamilyParams f = blend::FamilyParams::of(p);
            return std::vector<gpu::Uniform>{gpu::Uniform::integer("u_$fgStraight", f.fgStraight ? 1 : 0),
                                             gpu::Uniform::integer("u_$bgStraight", f.bgStraight ? 1 : 0),
                                             gpu::Uniform::scalar("u_$opacity", f.opacity)};
        }));
    // The reference follows the family's rule literally: lerp(bg, over(fg, bg), k).
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ImageD& fg = *c.inputs[0];
        const ImageD& bg = *c.inputs[1];
        const ImageD* mask = c.inputs.size() > 2 ? c.inputs[2] : nullptr;
        const blend::FamilyParams f = blend::FamilyParams::of(c.params);
        const bool fgStraight = f.fgStraight, bgStraight = f.bgStraight;
        const double opacity = f.opacity;
        ImageD out(bg.width, bg.height);
        for (int y = 0; y < bg.height; ++y)
            for (int x = 0; x < bg.width; ++x) {
                double b[4], f[4] = {0, 0, 0, 0};
                for (int k = 0; k < 4; ++k) b[k] = bg.at(x, y)[k];
                if (x < fg.width && y < fg.height)
                    for (int k = 0; k < 4; ++k) f[k] = fg.at(x, y)[k];
                if (bgStraight)
                    for (int k = 0; k < 3; ++k) b[k] *= b[3];
                if (fgStraight)
                    for (int k = 0; k < 3; ++k) f[k] *= f[3];
                double kk = opacity;
                if (mask) kk *= std::clamp((x < mask->width && y < mask->height) ? mask->at(x, y)[3] : 0.0, 0.0, 1.0);
                double* o = out.at(x, y);
                for (int k = 0; k < 4; ++k) {
                    double overK = f[k] + b[k] * (1.0 - f[3]);
                    o[k] = b[k] * (1.0 - kk) + overK * kk;
                }
            }
        return std::vector<ImageD>{std::move(out)};
    };
    registry.add(std::move(t));
}

}  // namespace gouache
