// switch: the output is input `in<which>`, which may be animated (a shot's take, a version per
// frame range). It is a fold, never a pass: the plan forwards the chosen input (same value, same
// hash, so the cache sees one value) and evaluates none of the others (NodeType::inputsNeeded),
// whatever they would cost.
#include <string>

#include "nodes/Nodes.h"

namespace gouache::channel {

namespace {

constexpr int kInputs = 8;

const char* kCopyGlsl = R"(
uniform sampler2D u_in;
void main() { o_color = texelFetch(u_in, ivec2(gl_FragCoord.xy), 0); }
)";

int chosen(const ParamSet& p) { return int(p.getInt("which")); }

}  // namespace

void registerSwitchNode(NodeRegistry& registry) {
    NodeType t;
    t.name = "switch";
    t.family = "channel";
    t.description =
        "The input in<which> (animatable), passed through; the other inputs are not evaluated (output has "
        "that input's size).";
    for (int k = 0; k < kInputs; ++k)
        t.inputs.push_back({"in" + std::to_string(k), true,
                            k == 0 ? "chosen when which = 0" : "chosen when which = " + std::to_string(k)});
    t.params = {intParam("which", 0, 0, kInputs - 1, "the input passed through: in0 ... in7 (must be connected)")};
    // The input itself: no arithmetic. In half the input's own rounding on upload.
    t.toleranceFloat = 0;
    t.toleranceHalf = 0x1p-10;
    t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
        const int k = chosen(c.params);
        if (!c.inputs.at(std::size_t(k)))
            return Error(ErrorKind::InvalidGraph, "switch: which = " + std::to_string(k) + " chooses input 'in" +
                                                      std::to_string(k) + "', which is not connected")
                .about("which");
        return std::vector<Size>{*c.inputs[std::size_t(k)]};
    };
    t.inputsNeeded = [](const SizeContext& c) {
        std::vector<bool> needed(kInputs, false);
        needed[std::size_t(chosen(c.params))] = true;
        return needed;
    };
    t.passthrough = [](const SizeContext& c) -> std::optional<int> { return chosen(c.params); };
    t.domain = [](const SizeContext& c, const std::vector<Rect>& in) { return in.at(std::size_t(chosen(c.params))); };
    t.inputRegion = [](const SizeContext&, const Rect& r, int) { return r; };
    // Only reached where the plan does not fold (it always does today): a copy.
    t.gpu = [](NodeGpuContext& c) -> Status {
        gpu::PassDesc pass;
        pass.label = "switch";
        pass.fragmentSource = kCopyGlsl;
        pass.samplers = {{"u_in", c.input(std::size_t(chosen(c.params())))}};
        pass.target = c.output();
        return c.runPass(std::move(pass));
    };
    t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
        return std::vector<ImageD>{*c.inputs.at(std::size_t(chosen(c.params)))};
    };
    t.exercise.params = {{"which", std::int64_t(2)}};
    t.exercise.reach = [](const std::string&) { return 0; };
    registry.add(std::move(t));
}

}  // namespace gouache::channel
