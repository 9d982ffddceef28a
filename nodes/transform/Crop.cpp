// crop: the rect (x, y, width, height) of the input as an image of its own (width × height),
// transparent where the rect leaves the input. Output size: width × height (0 = to the input's
// right / bottom edge from x / y). With regions (graph/PlanBuilder.cpp) the input is computed only inside
// the rect, which is what makes `gouache render --roi` cheap.
#include <algorithm>

#include "nodes/Nodes.h"

namespace gouache {

namespace {

const char* kCropGlsl = R"(
uniform sampler2D u_in;
uniform int u_offX;
uniform int u_offY;
void main() {
    ivec2 q = ivec2(gl_FragCoord.xy) + ivec2(u_offX, u_offY);
    bool inside = all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, textureSize(u_in, 0)));
    o_color = inside ? texelFetch(u_in, q, 0) : vec4(0.0);
}
)";

// crop's params, decoded once by every hook.
struct CropParams {
    int x = 0, y = 0;           // the rect's top-left in input pixels
    int width = 0, height = 0;  // 0: up to the input's right / bottom edge

    static CropParams of(const ParamSet& p) {
        return {int(p.getInt("x")), int(p.getInt("y")), int(p.getInt("width")), int(p.getInt("height"))};
    }
    Size sizeFor(Size in) const { return {width ? width : in.width - x, height ? height : in.height - y}; }
};

}  // namespace

void registerCropNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "crop";
    t.family = "transform";
    t.description =
        "The rect (x, y, width, height) of the input as its own image; transparent where the rect leaves "
        "the input (output size width x height)";
    t.inputs = {{"in", false, "the image to crop (premultiplied RGBA)"}};
    t.params = {
        intParam("x", 0, -65536, 65536, "left edge of the rect in input pixels (may lie outside the input)"),
        intParam("y", 0, -65536, 65536, "top edge of the rect in input pixels, from the top row"),
        intParam("width", 0, 0, 65536, "width of the rect; 0 = up to the input's right edge"),
        intParam("height", 0, 0, 65536, "height of the rect; 0 = down to the input's bottom edge"),
    };
    // A copy: exact in float; in half the input's own rounding to half (2^-11 relative, round to
    // nearest) when it arrives in float, as a float file read into the half format does.
    t.toleranceFloat = 0;
    t.toleranceHalf = 0x1p-11;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const Size s = CropParams::of(c.params).sizeFor(c.inputs[0].value());
        if (s.empty())
            return Error(ErrorKind::InvalidGraph, "crop rect is empty (" + std::to_string(s.width) + "x" +
                                                      std::to_string(s.height) + "): x/y lie beyond the input")
                .about("x");
        return std::vector<Size>{s};
    };
    // The whole input at offset (0, 0) with the input's size is the input itself.
    t.passthrough = [](const SizeContext& c) -> std::optional<int> {
        const CropParams p = CropParams::of(c.params);
        if (p.x == 0 && p.y == 0 && p.sizeFor(*c.inputs[0]) == *c.inputs[0]) return 0;
        return std::nullopt;
    };
    t.domain = [](const SizeContext& c, const std::vector<Rect>& in) {
        const CropParams p = CropParams::of(c.params);
        return in.at(0).translate(-p.x, -p.y);
    };
    t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
        const CropParams p = CropParams::of(c.params);
        return r.translate(p.x, p.y);
    };
    t.gpu = [](NodeGpuContext& c) -> Status {
        gpu::PassDesc pass;
        pass.label = "crop";
        pass.fragmentSource = kCropGlsl;
        pass.samplers = {{"u_in", c.input(0)}};
        const CropParams p = CropParams::of(c.params());
        pass.uniforms = {gpu::Uniform::integer("u_offX", p.x), gpu::Uniform::integer("u_offY", p.y)};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        const ImageD& in = *c.inputs[0];
        const Size s = c.outputSizes[0];
        const CropParams p = CropParams::of(c.params);
        const int x0 = p.x, y0 = p.y;
        ImageD out(s.width, s.height);
        for (int y = 0; y < s.height; ++y)
            for (int x = 0; x < s.width; ++x) {
                const int qx = x + x0, qy = y + y0;
                if (qx < 0 || qy < 0 || qx >= in.width || qy >= in.height) continue;  // ImageD starts at 0
                for (int k = 0; k < 4; ++k) out.at(x, y)[k] = in.at(qx, qy)[k];
            }
        return std::vector<ImageD>{std::move(out)};
    };
    t.exercise.params = {
        {"x", std::int64_t(3)}, {"y", std::int64_t(-2)}, {"width", std::int64_t(40)}, {"height", std::int64_t(30)}};
    t.exercise.localParams = NodeType::Exercise::Params{};
    t.exercise.reach = [](const std::string&) { return 0; };  // the identity with the defaults
    registry.add(std::move(t));
}

}  // namespace gouache
