// The plan: what will run, in which order, which textures live when, and every content hash.
// Built before any GL call, so it is testable with no context at all.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/Rect.h"
#include "core/Result.h"
#include "graph/Graph.h"

namespace gouache {

// One output of one node: (index into Graph::nodes(), output index).
struct ValueKey {
    int node = -1;
    int output = 0;
    bool operator==(const ValueKey&) const = default;
    bool operator<(const ValueKey& o) const { return node != o.node ? node < o.node : output < o.output; }
};

struct ValueInfo {
    ValueKey key;
    Size size;
    std::uint64_t hash = 0;
    bool fromCache = false;  // already in the result cache: the producing node does not run
    bool requested = false;  // a graph output: kept until the end of the evaluation
    // The part computed (union of what its consumers read, ∩ its extent). The texture is full
    // size; outside this rect its contents are undefined. When it is not the whole extent, `hash`
    // (the cache key) includes it, so a partial result never stands in for a whole one.
    Rect region;
    bool fused = false;  // a link inside a fused unit: lives in registers, never allocated
    // Folded to this colour at plan time (PlanOptions::foldConstants): no step makes it.
    // Pixel-wise consumers read it as a constant; any other consumer, and a requested output,
    // gets a texture filled with it (PlanStep::materialize, Plan::materializeOutputs).
    // Kept in double along a folded chain; rounded to float where the GPU reads it.
    std::optional<std::array<double, 4>> constant;
    // Kept as 8-bit texels (PlanOptions::keepBytes): its producer says it comes so, and every
    // reader is a generated pixel pass that decodes as it samples. 4 bytes a pixel in the peak;
    // never written over in place.
    bool keptAsBytes = false;
};

// The bytes a value's texture takes: 4 a pixel kept as 8-bit texels, else the working format's.
inline std::size_t valueBytes(const ValueInfo& v, WorkingFormat format) {
    return std::size_t(v.size.width) * std::size_t(v.size.height) * (v.keptAsBytes ? 4 : bytesPerPixel(format));
}

// A folded value (ValueInfo::constant) read by a pixel-wise consumer: a constant operand of its
// pass (placed at the top-left with the two-input rule when smaller than the consumer's output).
inline bool readsAsConstant(const ValueInfo& v) { return v.constant.has_value(); }

struct PlanStep;
// A step that runs a pixel function (NodeType::pixel) with one output, inside its region: what
// fusion, constant folding and in-place passes act on.
bool pixelWiseStep(const Graph& graph, const PlanStep& step);

struct PlanStep {
    int node = -1;                                // index into Graph::nodes()
    std::vector<std::optional<ValueKey>> inputs;  // per input port of the node's type
    std::vector<ValueKey> outputs;
    // Per output: false where nothing reads it and it is not requested, for a type with
    // NodeType::optionalOutputs (the evaluator does not allocate it; the node skips its passes).
    std::vector<bool> outputUsed;
    std::vector<ValueKey> releaseAfter;  // values whose last consumer is this step
    // The part of the outputs the step computes (its values' regions united); passes into the
    // outputs are scissored to it.
    Rect region;
    // What an evaluation with region-sized textures (EvaluatorOptions::regionSizedValues) stores
    // of the outputs: `region`, or the whole outputs where the step reads an input of their size
    // whole (recursive filters and pyramids compute over the whole image, addressing texels
    // themselves).
    Rect storage;
    // The requested region misses the node's domain (or is empty): the node runs nothing and its
    // outputs are only cleared to transparent inside `region` (listed in Plan::skipped too).
    bool outsideRegion = false;
    std::vector<ScratchTexture> scratch;  // scratch textures the node acquires (NodeType::scratchSizes)
    // Set when the type scissors its scratch passes (NodeType::scissorScratch) and the region is
    // not the whole output: what it reads of its first input, ∩ the output.
    std::optional<Rect> scratchRegion;
    int fusedUnit = -1;  // index into Plan::fused when this step is part of a fused unit
    // Folded values this step needs as textures (it is not pixel-wise): filled before it runs.
    std::vector<ValueKey> materialize;
    // Set (PlanOptions::inPlace) when the step writes its output into the texture of this input,
    // whose last reader it is: the evaluator hands that texture on instead of acquiring one.
    std::optional<ValueKey> inPlaceOf;
};

// Pixel-wise steps run as one generated pass (graph/Fusion.h). The unit runs at the position of
// its last step; the other members run nothing where they stand, and releases of the unit's
// inputs are moved to the last step (they are sampled there).
struct FusedUnit {
    std::vector<int> steps;  // indices into Plan::steps, in execution order; the last makes `output`
    ValueKey output;
    std::vector<ValueKey> inputs;    // values sampled by the generated pass (sampler order)
    std::vector<ValueKey> internal;  // links inside the unit (ValueInfo::fused)
};

struct PlanOptions {
    // Textures will store only their steps' storage (EvaluatorOptions::regionSizedValues): an
    // in-place step then writes into its input only where that input's texture stores enough,
    // and PlanStep::storage of such a step is the input's.
    bool regionSizedValues = false;
    std::vector<PortRef> outputs;  // empty: the graph's effective outputs
    // Tells whether the result cache holds a value with this hash; nodes whose every needed
    // output is cached are not scheduled, and neither is anything only they needed.
    std::function<bool(std::uint64_t)> cacheHas;
    // Group runs of pixel-wise nodes into fused units (graph/Fusion.h). Off by default in the
    // library (tests count passes per node); the CLI turns it on.
    bool fuse = false;
    // Region of interest of the (non-sink) requested outputs, in their pixels; unset: the whole
    // outputs. Each node then computes only what the requested rects need (NodeType::inputRegion).
    std::optional<Rect> roi;
    // In-place pixel passes. A pixel-wise step (a node with NodeType::pixel, or a fused unit's
    // last step) reads each input only at the pixel it writes, which GL allows for the texture
    // being rendered to (ARB_texture_barrier's single-read-and-write rule). So when one of the
    // step's sampled inputs dies at the step, has the output's size, is neither requested nor a
    // cache hit, and inPlace(value, timeDependent) says the caller would not keep it once
    // released (no result cache holds it), the output takes over that input's texture: one
    // image-sized texture less at the step, and on a software rasteriser one less to fault in.
    // Unset: never.
    std::function<bool(const ValueInfo&, bool timeDependent)> inPlace;
    // Constant folding: a pixel-wise node (NodeType::pixel) whose inputs are all constants of its
    // own size (or that has none, as `constant`) is evaluated at plan time on one pixel by its
    // fp64 reference (NodeType::cpu): no pass, and no texture until a consumer that is not
    // pixel-wise needs one. Off by default: the fp64 reference evaluation
    // (evaluateReference) never folds, so that folding is checked against it.
    bool foldConstants = false;
    // 8-bit values stay 8-bit (ValueInfo::keptAsBytes) where their producer says they come so
    // (NodeType::comesAsBytes) and every reader is a generated pixel pass (a fused unit or a lone
    // pixel-wise step) with texture units to spare: each such input takes two, its texels and its
    // table (fusion::generate). Not for requested outputs. The backend must keep bytes
    // (gpu::Backend::keepsBytes); the evaluator sets it from EvaluatorOptions::keepBytes.
    bool keepBytes = false;
};

// Unreachable: no requested output links to it. CacheHit: its result is in the cache.
// CoveredByCache: needed, but everything that needs it comes from the cache.
// Folded: it passes an input through unchanged (NodeType::passthrough), so it runs nothing.
// NotNeeded: linked, but its consumers do not need it (NodeType::inputsNeeded, e.g. zero weight).
// OutsideRegion: the region asked of it is empty or misses its domain (NodeType::domain): no pass.
// FoldedInRegion: it passes an input through unchanged within the region asked of it (a brush
// with no dab there).
// FoldedToConstant: pixel-wise with constant inputs: evaluated at plan time (PlanOptions::foldConstants).
enum class SkipReason {
    Unreachable,
    CacheHit,
    CoveredByCache,
    Folded,
    NotNeeded,
    OutsideRegion,
    FoldedInRegion,
    FoldedToConstant
};
const char* skipReasonName(SkipReason r);

struct SkippedNode {
    int node = -1;
    SkipReason reason = SkipReason::Unreachable;
    // Folded, FoldedInRegion: the value whose pixels its output is (folds followed), and the
    // region its consumers read of it, its whole extent where the plan keeps no region (what
    // --report shows of it under tiles).
    std::optional<ValueKey> passesThrough;
    Rect region;
};

struct Plan {
    GraphSettings settings;
    std::vector<PlanStep> steps;            // execution order
    std::vector<ValueInfo> values;          // every value some step or output touches, sorted by key
    std::vector<ValueKey> outputs;          // requested values (after folding), in request order
    std::vector<std::string> outputNames;   // parallel to outputs: "node.port" as requested
    std::vector<int> sinks;                 // requested sink nodes (they run for their side effects)
    std::vector<SkippedNode> skipped;       // nodes that will not run, and why
    std::vector<std::uint64_t> nodeHashes;  // per graph node (0 where not computed)
    // Per graph node: its output can change from frame to frame (an animated param, a
    // time-varying type, or a needed input that is time-dependent). False where not computed.
    std::vector<bool> timeDependent;
    std::vector<FusedUnit> fused;              // with PlanOptions::fuse: units of two or more steps
    std::vector<ValueKey> materializeOutputs;  // folded requested outputs: filled at the end
    int peakLiveTextures = 0;                  // estimate from the lifetimes, node scratch included
    std::size_t peakLiveBytes = 0;
    // The same peak with every texture covering only its value's region (ValueInfo::region; a
    // scratch texture of the output's size, the step's region): what an evaluation that sizes
    // values to their regions holds, which tiles are planned by (graph/Tiling.h). The evaluator
    // itself still allocates whole-size textures.
    std::size_t peakRegionBytes = 0;

    const ValueInfo* value(ValueKey k) const;

    // Validation (graph + sizes) happens here; the error lists one problem per line.
    static Result<Plan> build(const Graph& graph, const PlanOptions& options = {});
};

// Refuses, before any work, a plan the device cannot hold: an image a side larger than its
// largest texture, or a peak of live textures beyond its memory (DeviceLimits; 0 checks
// nothing). InvalidGraph (exit 3), naming the node and what would fit.
// regionSized: textures sized to their regions (EvaluatorOptions::regionSizedValues), held to
// the limits by their regions and Plan::peakRegionBytes.
Status checkPlanFits(const Graph& graph, const Plan& plan, const gpu::DeviceLimits& limits, bool regionSized = false);
// The largest texture any current GPU offers (NVIDIA: 32768 a side; llvmpipe 16384): what
// `validate` and `plan`, which start no device, hold images to.
inline constexpr int kLargestTextureSideOfAnyDevice = 32768;

// Content hash of every node of the graph: type, version, working format, params resolved at
// the graph's frame, output sizes, input hashes per port, the type's extra content, and the frame
// itself only for time-varying types (NodeType::timeVarying). So a static node hashes the same
// on every frame, and an animated one whenever its resolved values are the same.
// Unreachable nodes get one too. Fails where sizes or animated values cannot be resolved.
Result<std::vector<std::uint64_t>> computeNodeHashes(const Graph& graph);
// Per node: whether its output can change from frame to frame (see Plan::timeDependent).
Result<std::vector<bool>> computeTimeDependence(const Graph& graph);

std::uint64_t valueHash(std::uint64_t nodeHash, int output);

}  // namespace gouache
