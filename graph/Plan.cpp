// The plan's own small functions: skip reasons, value lookup and hashes, the pixel-wise test the
// phases share, and the check of a built plan against the device's limits. Building it:
// graph/PlanBuilder.cpp.
#include "graph/Plan.h"

#include <algorithm>
#include <cstdio>

namespace gouache {

const char* skipReasonName(SkipReason r) {
    switch (r) {
        case SkipReason::Unreachable: return "unreachable from the requested outputs";
        case SkipReason::CacheHit: return "result cache hit";
        case SkipReason::CoveredByCache: return "not needed: its consumers come from the cache";
        case SkipReason::Folded: return "folded: passes an input through unchanged";
        case SkipReason::NotNeeded: return "not needed by its consumers (e.g. zero weight)";
        case SkipReason::OutsideRegion: return "outside region: nothing it makes is visible in the region asked of it";
        case SkipReason::FoldedInRegion: return "folded in its region: passes an input through unchanged there";
        case SkipReason::FoldedToConstant: return "folded to constant";
    }
    return "?";
}

const ValueInfo* Plan::value(ValueKey k) const {
    // values is sorted by key (build() fills it from a map): a binary search, since every step
    // asks for its inputs and a linear one made a 50,000-node plan quadratic.
    auto it = std::lower_bound(values.begin(), values.end(), k,
                               [](const ValueInfo& v, const ValueKey& key) { return v.key < key; });
    return it != values.end() && it->key == k ? &*it : nullptr;
}

std::uint64_t valueHash(std::uint64_t nodeHash, int output) {
    return Hasher().u64(nodeHash).i64(output).str("value").digest();
}

bool pixelWiseStep(const Graph& graph, const PlanStep& step) {
    const NodeType& t = *graph.nodes()[step.node].type;
    // A step outside its region runs no node pass (the evaluator only clears it).
    return t.pixel && t.outputs.size() == 1 && step.outputs.size() == 1 && !step.outsideRegion;
}

Status checkPlanFits(const Graph& graph, const Plan& plan, const gpu::DeviceLimits& limits, bool regionSized) {
    auto gib = [](std::size_t b) {
        char buf[32];
        std::snprintf(buf, sizeof buf, b >= (std::size_t(1) << 30) ? "%.1f GiB" : "%.0f MiB",
                      b >= (std::size_t(1) << 30) ? double(b) / double(1 << 30) : double(b) / double(1 << 20));
        return std::string(buf);
    };
    const auto& nodes = graph.nodes();
    // A region-sized value's texture is its region (at least its step's; the region bounds it).
    auto storedOf = [&](const ValueInfo& v) {
        if (!regionSized) return v.size;
        const Rect r = gpu::storedRectFor(v.region, v.size);
        return Size{r.w, r.h};
    };
    auto bytesOf = [&](const ValueInfo& v) {
        const Size s = storedOf(v);
        return std::size_t(s.width) * std::size_t(s.height) * gpu::bytesPerPixel(plan.settings.format);
    };
    const std::size_t peak = regionSized ? plan.peakRegionBytes : plan.peakLiveBytes;
    for (const auto& v : plan.values) {
        // A folded constant has no texture until a consumer that is not pixel-wise, or a
        // requested output, materialises it at its size: held to the same limits.
        if (v.fused) continue;  // no texture of its own
        const Size s = storedOf(v);
        const std::string image = nodePointer(nodes[std::size_t(v.key.node)].id) + ": its image is " +
                                  std::to_string(s.width) + "x" + std::to_string(s.height) +
                                  (regionSized && !(s == v.size) ? " in this tile" : "");
        if (limits.maxTextureSide > 0 && (s.width > limits.maxTextureSide || s.height > limits.maxTextureSide))
            return Error(ErrorKind::InvalidGraph, image + ", larger than the largest texture " + limits.sideSource +
                                                      " takes (" + std::to_string(limits.maxTextureSide) + " a side)");
        if (limits.maxTextureBytes > 0 && bytesOf(v) > limits.maxTextureBytes)
            return Error(
                ErrorKind::InvalidGraph,
                image + " " + gpu::formatName(plan.settings.format) + " (" + gib(bytesOf(v)) +
                    "), more than one texture " + limits.sideSource + " takes (" + gib(limits.maxTextureBytes) + ")" +
                    (plan.settings.format == gpu::Format::RGBA32F ? "; use the half working format or a smaller size"
                                                                  : "; use a smaller size"));
    }
    if (limits.memoryBytes > 0 && peak > limits.memoryBytes) {
        std::size_t largest = 0;
        int at = -1;
        for (const auto& v : plan.values)
            if (!v.fused && bytesOf(v) > largest) largest = bytesOf(v), at = v.key.node;
        return Error(ErrorKind::InvalidGraph,
                     "the plan needs " + gib(peak) + " of textures at its peak (" +
                         std::to_string(plan.peakLiveTextures) + " live; the largest, " +
                         (at >= 0 ? "node '" + nodes[std::size_t(at)].id + "', " : std::string()) + gib(largest) +
                         "), more than the " + gib(limits.memoryBytes) + " of " +
                         (limits.memorySource.empty() ? std::string("the limit") : limits.memorySource) +
                         "; lower the size or use the half working format");
    }
    return {};
}

}  // namespace gouache
