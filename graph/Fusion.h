// Pixel-op fusion: runs of pixel-wise nodes (NodeType::pixel) become one generated fragment pass,
// so the links between them live in registers and never touch memory.
//
// Grouping (findUnits, called by Plan::build with PlanOptions::fuse): a value is a link inside a
// unit when its producer and its consumer are both pixel-wise single-output steps, it has exactly
// one consumer step, it is not a requested output, not a cache hit, and it has the consumer's
// output size (a node that places a smaller input at the top-left keeps that input outside the
// unit: it is sampled with the placement rule instead). A unit stops at anything else: filters and
// other neighbourhood nodes (no pixel function), values read twice, outputs, size changes. A unit
// samples at most kMaxSamplers distinct textures (its members' LUT textures included)
// and holds at most kMaxMembers nodes. Every value a unit samples stays alive until the unit runs,
// so side inputs made between its members pile up:
// a merge that would raise the plan's peak (live textures or bytes) above the unfused plan's is
// not taken, so fusion never costs memory.
//
// Generated source (generate): one `uniform sampler2D fx_in<i>` per sampled value, then each
// member's PixelFunction::glsl with `$` replaced by "m<i>_" (i = position in the unit), then a
// main() that calls m0_apply … in execution order and writes the last result. Member positions,
// not node ids, name things. Integer uniforms (modes, flags) are written into the source as
// constants so that the compiler removes the branches a mode does not take; float params stay
// uniforms. So the same structure and modes always give the same source, and the backend's
// ProgramCache (keyed by source) compiles it once, whatever the float params or the frame. A
// member whose code depends on its params (PixelFunction::code: an OpenColorIO transform) brings
// its own source, uniforms and LUT textures, renamed the same way; its LUTs follow the samplers.
#pragma once

#include <array>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/Graph.h"
#include "graph/NodeType.h"
#include "graph/Plan.h"

namespace gouache::fusion {

constexpr std::size_t kMaxSamplers = 16;  // GL 4.5's guaranteed fragment texture units
constexpr std::size_t kMaxMembers = 64;   // keeps generated sources reasonable

// Groups `steps` into units of two or more; sets PlanStep::fusedUnit and ValueInfo::fused, drops
// releases of fused links and moves releases of values a unit samples to the unit's last step.
std::vector<FusedUnit> findUnits(const Graph& graph, std::vector<PlanStep>& steps,
                                 std::map<ValueKey, ValueInfo>& values, const std::vector<ValueKey>& requested);

// One argument of a member's $apply: a sampled texture, an earlier member's result, or a constant
// (an unconnected optional input's default).
struct Operand {
    enum class Kind { Sampled, Member, Constant } kind = Kind::Constant;
    int index = 0;                 // sampler index (Sampled) or member position (Member)
    std::array<float, 4> value{};  // Constant
    // Constant: a folded value's size when it may be smaller than the pass's target (placed at the
    // top-left, transparent outside); empty: everywhere.
    Size extent;
};

struct Member {
    const PixelFunction* function = nullptr;
    std::string typeName;                // written as a comment into the source
    std::vector<gpu::Uniform> uniforms;  // names still hold `$`
    std::vector<Operand> args;           // one per input port
    std::string glsl;                    // from PixelFunction::code where set (else function->glsl)
    std::vector<gpu::LutTexture> luts;   // from PixelFunction::code; sampler names still hold `$`
};

struct Generated {
    std::string source;                  // fragment body (the backend adds its header)
    std::vector<std::string> samplers;   // fx_in0 …, bind textures in this order
    std::vector<gpu::Uniform> uniforms;  // renamed
    std::vector<gpu::LutTexture> luts;   // renamed, in member order (units after the samplers)
};
// covers[i]: sampler i is at least as large as the target, so it is read without the placement
// rule's bounds test (missing entries: tested). decodes[i] set: sampler i holds 8-bit texels
// (gpu::TextureRef::decode), declared usampler2D and decoded through its table, which takes one
// more texture unit (a LUT after the members' own; the evaluator counts it, lutUnitsOf).
// `target`: the pass's output size, which a member may read as `fx_size` (vec2; the expression
// node's width and height): declared as a constant only where a member uses it.
Generated generate(const std::vector<Member>& members, int samplerCount, const std::vector<bool>& covers = {},
                   const std::vector<const gpu::ByteDecodeTable*>& decodes = {}, Size target = {});

// The texture units a pixel-wise step's LUTs may take (PixelFunction::lutUnits / lutCount).
std::size_t lutUnitsOf(const Graph& graph, const PlanStep& step);

// Runs `unit` of `plan` (of `graph`) as one pass into `target`; `texture` gives the live texture of
// each sampled value; `scissor` limits the written pixels (the output's region).
Status runUnit(const Graph& graph, const Plan& plan, const FusedUnit& unit,
               const std::function<gpu::TextureRef(ValueKey)>& texture, gpu::TextureRef target, gpu::Backend& backend,
               std::optional<Rect> scissor = std::nullopt);

// A pixel-wise node's own pass: the same generator with the node as the only member.
Status runPixelPass(NodeGpuContext& c, const PixelFunction& f, std::size_t ports);

// Sets t.pixel = f and t.gpu to runPixelPass (call after t.inputs is set).
void usePixelFunction(NodeType& t, PixelFunction f);

}  // namespace gouache::fusion
