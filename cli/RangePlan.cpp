// See RangePlan.h.
#include "cli/RangePlan.h"

#include "core/ImageFile.h"

#include "cli/TiledRender.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <set>
#include <string>

#include "graph/CachePolicy.h"
#include "graph/Evaluator.h"
#include "nodes/imageio/WriteFile.h"

namespace gouache::cli {

namespace fs = std::filesystem;

namespace {

// The result cache as a range render fills it (graph/Evaluator.cpp's ResultCache, with
// cacheTimeDependent off): a frame takes its cache hits out, and every value it releases that does
// not change with the frame goes back in, most recent first; a value larger than the budget is
// refused, and the least recently put ones are evicted to stay within it.
// The result cache as `render --frames` leaves it from frame to frame: the evaluator's policy
// (graph/CachePolicy.h) over the values' sizes, and its retire rule (cacheTimeDependent off for a
// range: only values that do not change with the frame are kept).
class CacheModel {
public:
    explicit CacheModel(std::size_t budget) : policy_(budget) {}
    bool has(std::uint64_t h) const { return policy_.contains(h); }
    std::size_t bytes() const { return policy_.bytes(); }
    // One frame's evaluation of `plan`.
    void run(const Plan& plan) {
        std::set<ValueKey> unused;  // optional outputs nobody reads are never allocated
        for (const auto& st : plan.steps)
            for (std::size_t o = 0; o < st.outputs.size() && o < st.outputUsed.size(); ++o)
                if (!st.outputUsed[o]) unused.insert(st.outputs[o]);
        auto retire = [&](ValueKey k) {
            const ValueInfo* v = plan.value(k);
            if (v && !plan.timeDependent[std::size_t(k.node)] && !unused.count(k))
                policy_.put(v->hash, Held{}, valueBytes(*v, plan.settings.format));
        };
        for (const auto& v : plan.values)
            if (v.fromCache) policy_.take(v.hash);
        for (const auto& st : plan.steps)
            for (auto k : st.releaseAfter) retire(k);
        for (auto k : plan.outputs) retire(k);  // held until the next frame, then retired
    }

private:
    struct Held {};  // a size is all the model needs
    CachePolicy<Held> policy_;
};

}  // namespace

Result<LaterFrames> planLaterFrames(const Graph& g, const Plan& first, const FrameList& frames,
                                    const PlanOptions& options, std::size_t budget) {
    LaterFrames later;
    later.frames = frames.size();
    later.budget = budget;
    later.peakLiveAnyFrame = first.peakLiveBytes;
    if (frames.size() < 2) {
        later.peakTexturesAndCache = first.peakLiveBytes;
        return later;
    }
    later.peakTexturesAndCache = first.peakLiveBytes;
    CacheModel cache(budget);
    cache.run(first);
    later.cachedBytes = cache.bytes();
    Graph next = g;
    for (std::size_t i = 1; i < frames.size(); ++i) {
        next.settings().frame = frames.frames[i];
        PlanOptions o = options;
        o.cacheHas = [&cache](std::uint64_t h) { return cache.has(h); };
        auto plan = Plan::build(next, o);
        if (!plan.ok())
            return Error(plan.error().kind, "frame " + std::to_string(frames.frames[i]) + ": " + plan.error().message);
        for (const auto& st : plan->steps) ++later.runs[st.node];
        for (const auto& sk : plan->skipped)
            if (sk.reason == SkipReason::CacheHit || sk.reason == SkipReason::CoveredByCache)
                ++later.fromCache[sk.node];
        later.peakLiveTextures = std::max(later.peakLiveTextures, plan->peakLiveTextures);
        later.peakLiveBytes = std::max(later.peakLiveBytes, plan->peakLiveBytes);
        later.peakTexturesAndCache = std::max(later.peakTexturesAndCache, cache.bytes() + plan->peakLiveBytes);
        later.peakLiveAnyFrame = std::max(later.peakLiveAnyFrame, plan->peakLiveBytes);
        later.peakCache = std::max(later.peakCache, cache.bytes());
        cache.run(*plan);
        if (i == 1) later.second = std::move(*plan);
    }
    return later;
}

Result<HostMemory> estimateHostMemory(const Graph& g, const FrameList& frames, bool texturesInHostMemory,
                                      std::size_t cacheBudget, std::size_t textureLimit) {
    if (frames.frames.empty()) return Error(ErrorKind::Usage, "no frames");
    Graph first = g;
    first.settings().frame = frames.frames.front();
    EvaluatorOptions rendered;  // as `render --frames` runs
    rendered.cacheBytes = cacheBudget;
    rendered.cacheTimeDependent = frames.size() == 1;
    PlanOptions o;
    o.fuse = o.foldConstants = true;
    o.inPlace = inPlaceRule(rendered);
    o.keepBytes = rendered.keepBytes;
    auto plan = Plan::build(first, o);
    if (!plan.ok()) return plan.error();
    auto later = planLaterFrames(first, *plan, frames, o, cacheBudget);
    if (!later.ok()) return later.error();
    HostMemory m;
    m.baseline = kProcessBaselineBytes;
    // Tiled by render itself: one tile's textures, bands of rows for the writes.
    gpu::DeviceLimits anyDevice;
    anyDevice.maxTextureSide = kLargestTextureSideOfAnyDevice;
    anyDevice.memoryBytes = textureLimit;
    if (!checkPlanFits(first, *plan, anyDevice).ok() && canRenderTiled(first, GraphOptions{}).ok()) {
        MemoryBudget budget;
        budget.bytes = textureLimit;
        budget.given = textureLimit > 0;
        budget.source = "the task's --memory-limit";
        auto t = planTiledRender(first, "auto", budget, &anyDevice);
        if (!t.ok()) return t.error();
        m.tiles = int(t->tiles.size());
        m.tile = t->tile;
        if (texturesInHostMemory) m.textures = t->peakBytesPerTile;
        // Values computed whole in a tile stay in the result cache across tiles, within what the
        // limit leaves beside a tile's peak (cli/TiledRender.cpp).
        if (texturesInHostMemory)
            m.textures += textureLimit ? std::min(t->wholeValueBytes, textureLimit > t->peakBytesPerTile
                                                                          ? textureLimit - t->peakBytesPerTile
                                                                          : std::size_t(0))
                                       : t->wholeValueBytes;
        for (const auto& st : plan->steps) {
            const Node& node = first.nodes()[std::size_t(st.node)];
            // A readback stage of 256 rows of the stored width and the rows handed to the writer,
            // per value written; a write_layers assembles blocks of its layers' rows (one part, or
            // through a colour space: cli/TiledRender.cpp writeMixedTile, at most 32 MiB).
            if (node.type->name == "write" || node.type->name == "write_layers") {
                for (const auto& in : st.inputs)
                    if (in) m.writes += 2 * std::size_t(t->tile.width + 512) * 256 * 16;
                if (node.type->name == "write_layers") m.writes += std::size_t(32) << 20;
                // A PNG or JPEG streams its staged TIFF through a ring of 128 float rows (cli/TiledRender.cpp).
                const std::string ext = imageio::extensionOf(node.paramSet(first.settings().frame).getString("path"));
                if (ext == "png" || ext == "jpg" || ext == "jpeg") m.writes += std::size_t(t->frame.width) * 128 * 16;
            } else if (node.type->name == "read")
                for (auto k : st.outputs)
                    if (const ValueInfo* v = plan->value(k)) {
                        // An EXR, TIFF, PNG or JPEG read in a tile decodes full-width rows of the
                        // tile's height and halo (Read.cpp loadValueRect), kept for the node's next
                        // tile (core/RowBand.h); other files whole.
                        const std::string path = node.paramSet(first.settings().frame).getString("path");
                        const bool rows = imagefile::readsRowsByName(path);
                        const std::size_t height =
                            rows ? std::min(v->size.height, t->tile.height + 256) : v->size.height;
                        // The samples, the float rows and, where values convert, a double copy;
                        // a PNG or JPEG also keeps its decoded rows (core/RowWindow.h: at most 8
                        // bytes a pixel).
                        const std::string ext = imageio::extensionOf(path);
                        const bool window = ext == "png" || ext == "jpg" || ext == "jpeg";
                        m.reads += std::size_t(v->size.width) * std::size_t(height) * (rows ? (window ? 72 : 64) : 32);
                    }
        }
        return m;
    }
    // --memory-limit bounds the live textures of a frame (the render refuses a plan beyond it);
    // the result cache is a budget of its own on top.
    if (texturesInHostMemory)
        m.textures = textureLimit ? std::min(textureLimit, later->peakLiveAnyFrame) + later->peakCache
                                  : later->peakTexturesAndCache;
    const std::size_t queued = std::min<std::size_t>(3, frames.size());
    const auto& nodes = first.nodes();
    for (const auto& st : plan->steps) {
        const Node& n = nodes[std::size_t(st.node)];
        if (n.type->name == "write" || n.type->name == "write_layers") {
            for (const auto& in : st.inputs)
                if (in && plan->value(*in)) {
                    const Size s = plan->value(*in)->size;
                    m.writes += (queued + 1) * std::size_t(s.width) * std::size_t(s.height) * 16;
                }
        } else if (n.type->name == "read") {
            for (auto k : st.outputs)
                if (const ValueInfo* v = plan->value(k))
                    m.reads += 2 * std::size_t(v->size.width) * std::size_t(v->size.height) * 16;
        }
    }
    return m;
}

}  // namespace gouache::cli
