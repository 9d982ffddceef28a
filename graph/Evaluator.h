// Runs a Plan on a gpu::Backend, with texture lifetimes from the plan and an optional result
// cache keyed by content hash. Also: the fp64 reference evaluator used by the tests.
#pragma once

#include <cstdint>
#include <functional>
#include <list>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/CachePolicy.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache {

class DiskCache;  // graph/DiskCache.h

// Textures kept after their last consumer, keyed by content hash, evicted least recently used
// first once their bytes pass the budget. A budget of 0 turns caching off.
class ResultCache {
public:
    explicit ResultCache(gpu::Backend& backend, std::size_t budgetBytes = 0)
        : backend_(backend), policy_(budgetBytes) {}
    ~ResultCache() { clear(); }
    ResultCache(const ResultCache&) = delete;
    ResultCache& operator=(const ResultCache&) = delete;

    bool enabled() const { return policy_.enabled(); }
    bool contains(std::uint64_t hash) const { return policy_.contains(hash); }
    // Removes the entry and hands its texture to the caller (who gives it back with put()).
    std::optional<gpu::TextureRef> take(std::uint64_t hash) { return policy_.take(hash); }
    // Keeps the texture (or returns it to the pool when caching is off or it does not fit).
    void put(std::uint64_t hash, gpu::TextureRef texture) { release(policy_.put(hash, texture, texture.bytes())); }
    void clear() { release(policy_.clear()); }
    void setBudget(std::size_t bytes) { release(policy_.setBudget(bytes)); }

    std::size_t bytes() const { return policy_.bytes(); }
    std::size_t budget() const { return policy_.budget(); }
    std::size_t entries() const { return policy_.entries(); }
    std::uint64_t evictions() const { return policy_.evictions(); }

private:
    void release(const std::vector<gpu::TextureRef>& textures) {
        for (const auto& t : textures) backend_.releaseTexture(t);
    }
    gpu::Backend& backend_;
    CachePolicy<gpu::TextureRef> policy_;  // graph/CachePolicy.h: shared with `plan`'s model
};

struct EvaluationStats {
    std::vector<std::string> executedNodes;  // in execution order
    std::uint64_t passes = 0;                // GPU passes run by this evaluation
    int cacheHits = 0;                       // values taken from the cache
    int peakLiveTextures = 0;                // measured on the backend, scratch included
    std::size_t peakLiveBytes = 0;
    std::vector<gpu::PassTiming> timings;  // when timing is enabled
    int diskHits = 0;                      // values read back from the disk cache
    int diskStores = 0;                    // values written to the disk cache
};

struct EvaluatorOptions {
    std::size_t cacheBytes = 0;  // 0: no result cache
    bool gpuTiming = false;
    // Runs of pixel-wise nodes as one generated pass each (graph/Fusion.h), as `gouache render`
    // runs them. Content hashes and the cache's keys do not change; links inside a unit are never
    // cached (turn it off to keep every intermediate value cacheable, or to count one pass a node).
    bool fuse = true;
    // Pixel-wise passes write into an input texture that dies there when no cache keeps it
    // (PlanOptions::inPlace): less texture memory, and on llvmpipe fewer fresh pages.
    bool inPlace = true;
    // Constant folding (PlanOptions::foldConstants): pixel-wise nodes with constant inputs are
    // evaluated at plan time. Off by default in the library (tests count passes per node and
    // compare constants made on the GPU); `gouache render` turns it on.
    bool foldConstants = false;
    // 8-bit files stay 8-bit on the GPU where every reader of the read's value is a generated
    // pixel pass (a fused unit or a lone pixel-wise node), which decodes through the file's table
    // as it samples (gpu::Backend::uploadBytes): the same values, without the decode pass and
    // the float texture it writes. Not for requested outputs or values the disk cache keeps; a
    // cached 8-bit value read by anything else is decoded first.
    bool keepBytes = true;
    // Optional persistent cache shared between processes (graph/DiskCache.h; not owned): values
    // whose file is there are uploaded from it instead of computed, and the values its policy
    // picks are written after they are computed.
    DiskCache* diskCache = nullptr;
    // Off: values that can change from frame to frame (Plan::timeDependent) go back to the
    // texture pool instead of the result cache. A frame sequence never asks for frame N's
    // values again, so caching them only pushes static branches out and makes the pool create
    // fresh textures (fresh GPU memory; on llvmpipe in a VM its first touch costs ~3 ms per MiB).
    // `gouache render` turns it off for ranges; on (the default) suits re-evaluating one frame.
    bool cacheTimeDependent = true;
    // Only values computed over their whole extent enter the result cache. Tiled evaluation:
    // a value computed whole in a tile (the input of a node that reads it whole: a recursive
    // blur, a pyramid) is the same value in every tile and, when static, on every frame, so it
    // is computed once; a tile's region is never asked for again in a frame, and keeping every
    // tile's would take what the tiles were cut to save.
    bool cacheWholeValuesOnly = false;
    // Texture memory a plan's peak may take (bytes; 0: the device's own, Backend::limits). A plan
    // beyond it, or beyond the device, is refused before any pass (checkPlanFits, exit 3).
    std::size_t memoryLimit = 0;
    std::string memoryLimitSource = "the memory limit";  // how messages name it ("--memory-limit")
    // Each value's texture stores only its region (gpu::Backend::acquireRegion; Plan's
    // peakRegionBytes is this peak), and same-size scratch only the part the node computes: what
    // tiled evaluation runs with (graph/Tiling.h). Off: every texture is whole, as the regions'
    // first implementation had it. Values read back whole (requested outputs, the disk cache)
    // should be asked for whole.
    bool regionSizedValues = false;
    // Called after each step whose passes ran or whose outputs were cleared (outside its region;
    // with an empty region nothing is cleared; a fused unit: once, at its last step), with the
    // step's output textures (invalid for a port nobody reads) before any is released or
    // overwritten: `render --report` takes its thumbnails here. Not called for cache hits.
    std::function<void(const PlanStep&, const std::vector<gpu::TextureRef>&)> afterStep;
};

// The in-place rule an evaluator with these options plans with (PlanOptions::inPlace), for code
// that plans what it will run (`gouache plan`, the CLI's prefaulting): a released value may be
// overwritten where no result cache keeps it. Empty when options.inPlace is off.
std::function<bool(const ValueInfo&, bool timeDependent)> inPlaceRule(const EvaluatorOptions& options);

class Evaluator {
public:
    Evaluator(gpu::Backend& backend, EvaluatorOptions options = {});
    ~Evaluator();

    // Plans and runs the graph's outputs (or `outputs`), keeping requested values readable
    // with read() until the next evaluate(). Errors name the node that failed.
    Status evaluate(const Graph& graph, const std::vector<PortRef>& outputs = {});
    Result<ImageF> read(const PortRef& output) const;
    // The texture of a requested output of the last evaluation.
    Result<gpu::TextureRef> texture(const PortRef& output) const;

    // Region of interest of the requested (non-sink) outputs for the next evaluations (unset: the
    // whole outputs): only that rect of each output is computed, the rest of its texture is
    // undefined (PlanOptions::roi).
    void setRegionOfInterest(std::optional<Rect> roi) { roi_ = roi; }

    const EvaluationStats& lastStats() const { return stats_; }
    const Plan* lastPlan() const { return plan_ ? &*plan_ : nullptr; }
    ResultCache& cache() { return cache_; }
    // What the nodes keep between evaluations and what the caller lends them (graph/NodeServices.h).
    NodeServices& services() { return services_; }
    gpu::Backend& backend() { return backend_; }

    // Executions per node id since the evaluator was made (tests count these).
    const std::map<std::string, int>& executionCounts() const { return executionCounts_; }

private:
    struct Run;  // one evaluate(): its live textures and disk lookups (Evaluator.cpp)
    Status planFor(const Graph& graph, const std::vector<PortRef>& outputs, Run& run);
    Status takeCacheHits(Run& run);
    Status runStep(const Graph& graph, const PlanStep& step, Run& run);
    // runStep's parts, in the order it calls them.
    Result<std::vector<gpu::TextureRef>> acquireOutputs(const PlanStep& step, const Node& node, Run& run);
    Status clearOutsideRegion(const PlanStep& step, const Node& node, const std::vector<gpu::TextureRef>& outs);
    Status runUnit(const Graph& graph, const PlanStep& step, const FusedUnit& unit,
                   const std::vector<gpu::TextureRef>& outs, Run& run);
    Status runNode(const Graph& graph, const PlanStep& step, const std::vector<gpu::TextureRef>& outs, Run& run);
    void storeOnDisk(const Graph& graph, const PlanStep& step, Run& run);
    void releaseAfter(const PlanStep& step, Run& run);
    Status holdOutputs(const Graph& graph, Run& run);
    void releaseHeld();

    gpu::Backend& backend_;
    EvaluatorOptions options_;
    ResultCache cache_;
    NodeServices services_;
    EvaluationStats stats_;
    // Puts the value's texture in the cache, or returns it to the pool (cacheTimeDependent).
    void retire(const Plan& plan, ValueKey k, gpu::TextureRef texture);
    std::optional<Plan> plan_;
    std::map<ValueKey, gpu::TextureRef> held_;   // requested values of the last evaluation (of plan_)
    std::map<std::string, ValueKey> heldNames_;  // "node.port" and "node" → value
    std::map<std::string, int> executionCounts_;
    std::optional<Rect> roi_;
};

// fp64 CPU reference of a whole graph: every node the requested outputs reach, through every
// link, by its `cpu` function at its whole size. It shares none of the plan's decisions (folds,
// skipped inputs, regions, constant folding, caches): the plan only validates the graph. Sinks
// are skipped. Returns the requested values in request order (once per name).
Result<std::vector<ImageD>> evaluateReference(const Graph& graph, const std::vector<PortRef>& outputs = {});

}  // namespace gouache
