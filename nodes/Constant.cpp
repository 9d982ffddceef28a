// constant: a flat colour at a given size (a generator). The colour is given straight
// (un-premultiplied) unless `premultiplied` says it already is; the output is premultiplied.
#include "graph/Fusion.h"
#include "nodes/Nodes.h"

namespace gouache {

namespace {

std::array<double, 4> outputColor(const ParamSet& p) {
    auto c = p.getColor("color");
    if (!p.getBool("premultiplied"))
        for (int i = 0; i < 3; ++i) c[i] *= c[3];
    return c;
}

// Pixel function (graph/Fusion.h): the node's own pass and any fused pass run this.
const char* kPixelGlsl = R"(
uniform vec4 u_$color;
vec4 $apply() { return u_$color; }
)";

}  // namespace

void registerConstantNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "constant";
    t.family = "generator";
    t.description = "A flat colour; its size comes from width/height or the graph's size.";
    t.params = {
        colorParam("color", {0, 0, 0, 1}, "RGBA colour, straight alpha unless `premultiplied` is set"),
        intParam("width", 0, 0, 65536, "width in pixels; 0 takes the graph's width"),
        intParam("height", 0, 0, 65536, "height in pixels; 0 takes the graph's height"),
        boolParam("premultiplied", false, "`color` is already premultiplied by its alpha"),
    };
    // The only error is rounding the colour to the working format: fp32 is exact to 2^-24
    // relative, fp16 to 2^-11 relative.
    t.toleranceFloat = 1e-7;
    t.toleranceHalf = 5e-4;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        Size s = c.settings.size;
        if (auto w = c.params.getInt("width")) s.width = int(w);
        if (auto h = c.params.getInt("height")) s.height = int(h);
        return std::vector<Size>{s};
    };
    fusion::usePixelFunction(
        t, PixelFunction::of(kPixelGlsl, [](const ParamSet& p, const GraphSettings&, const std::vector<bool>&) {
            return std::vector<gpu::Uniform>{gpu::Uniform::vec4("u_$color", outputColor(p))};
        }));
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        auto col = outputColor(c.params);
        ImageD img(c.outputSizes[0].width, c.outputSizes[0].height);
        for (std::size_t i = 0; i < img.pixels.size(); i += 4)
            for (int k = 0; k < 4; ++k) img.pixels[i + k] = col[k];
        return std::vector<ImageD>{std::move(img)};
    };
    registry.add(std::move(t));
}

}  // namespace gouache
