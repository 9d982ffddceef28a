// See Tiling.h.
#include "graph/Tiling.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <set>
#include <string>

namespace gouache {

namespace {

// The output the tiles cut: the first requested value, or what the first requested sink writes.
Size outputSize(const Plan& plan) {
    if (!plan.outputs.empty())
        if (const ValueInfo* v = plan.value(plan.outputs.front())) return v->size;
    for (int sink : plan.sinks)
        for (const auto& st : plan.steps)
            if (st.node == sink)
                for (const auto& in : st.inputs)
                    if (in)
                        if (const ValueInfo* v = plan.value(*in)) return v->size;
    return plan.settings.size;
}

std::size_t computedPixels(const Plan& plan) {
    std::size_t n = 0;
    for (const auto& v : plan.values)
        if (!v.fromCache && !v.constant) n += v.region.area();
    return n;
}

std::string mib(std::size_t b) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f MiB", double(b) / (1024.0 * 1024.0));
    return buf;
}

// "2048.0 MiB", "2048.0 MiB and textures of at most 16384 a side, 1024.0 MiB".
std::string limitsText(const TilingOptions& o) {
    std::string s = o.memoryLimit ? mib(o.memoryLimit) : std::string();
    if (o.maxTextureSide || o.maxTextureBytes) {
        s += s.empty() ? "textures of at most " : " and textures of at most ";
        if (o.maxTextureSide) s += std::to_string(o.maxTextureSide) + " a side";
        if (o.maxTextureBytes) s += std::string(o.maxTextureSide ? ", " : "") + mib(o.maxTextureBytes);
    }
    return s;
}

struct TilePlans {
    const Graph& graph;
    const PlanOptions& base;
    Result<Plan> at(const Rect& r) const {
        PlanOptions o = base;
        o.roi = r;
        return Plan::build(graph, o);
    }
};

}  // namespace

Result<Tiling> planTiling(const Graph& graph, const PlanOptions& requested, const TilingOptions& options) {
    // A region of interest applies to values, not to sinks: the tiles are of what the requested
    // sinks write (each tile's rect is written where it sits, as `render --roi` writes its rect).
    PlanOptions base = requested;
    base.regionSizedValues = true;  // as the tiles are evaluated (Plan::peakRegionBytes)
    base.keepBytes = false;         // region-sized floats, not whole 8-bit textures
    base.outputs.clear();
    for (const PortRef& o : requested.outputs.empty() ? graph.effectiveOutputs() : requested.outputs) {
        const Node* n = graph.findNode(o.node);
        if (n && n->type->isSink())
            for (const auto& [port, src] : n->inputs) base.outputs.push_back(src);
        else base.outputs.push_back(o);
    }
    PlanOptions whole = base;
    whole.roi.reset();
    auto untiled = Plan::build(graph, whole);
    if (!untiled.ok()) return untiled.error();
    Tiling t;
    t.frame = outputSize(*untiled);
    t.untiledPixels = computedPixels(*untiled);
    t.untiledPeakBytes = untiled->peakRegionBytes;
    const TilePlans plans{graph, base};
    std::map<int, int> wholeCount;  // node → tiles in which it reads a frame-sized input whole

    // Halved sides round up to a unit: the alignment (a file's own tiles must be whole in each
    // tile), or a larger power of two up to kPreferredTileUnit where that adds at most a quarter
    // (render --tile's EXR tiles are then 256, not the 16 that 6000 = 16 × 375 would allow).
    const int align = std::max(1, options.align);
    auto halve = [align](Size& s) {
        int& side = s.width >= s.height ? s.width : s.height;
        const int half = (side + 1) / 2;
        int unit = align;
        while (unit * 2 <= kPreferredTileUnit && unit * 2 <= half / 4) unit *= 2;
        side = (half + unit - 1) / unit * unit;
    };
    Size tile = options.tile;
    const bool chosen = tile.width <= 0 || tile.height <= 0;
    gpu::DeviceLimits textures;
    textures.maxTextureSide = options.maxTextureSide;
    textures.maxTextureBytes = options.maxTextureBytes;
    textures.sideSource = "the device";
    const bool bounded = options.memoryLimit || options.maxTextureSide || options.maxTextureBytes;
    // A tile's plan fits: its peak within the limit, each of its textures within the device's.
    // Where a tile's textures, not its peak, are what does not fit: what checkPlanFits says.
    auto whyNot = [&](const Plan& p) {
        const Status st = checkPlanFits(graph, p, textures, /*regionSized=*/true);
        return st.ok() ? std::string() : " (" + st.error().message + ")";
    };
    std::optional<Plan> lastMisfit;
    auto fits = [&](const Plan& p) {
        return (!options.memoryLimit || p.peakRegionBytes <= options.memoryLimit) &&
               checkPlanFits(graph, p, textures, /*regionSized=*/true).ok();
    };
    if (chosen) {
        // From the whole frame down, halving the longer side, until the tile at the frame's centre
        // (a full tile with halo on every side, usually the costliest) fits; the grid below checks
        // every tile and halves again where one does not.
        tile = t.frame;
        while (true) {
            const Rect probe{std::max(0, (t.frame.width - tile.width) / 2),
                             std::max(0, (t.frame.height - tile.height) / 2), tile.width, tile.height};
            auto p = plans.at(probe);
            if (!p.ok()) return p.error();
            if (!bounded || fits(*p)) break;
            if (std::max(tile.width, tile.height) <= kSmallestTileSide)
                return Error(ErrorKind::Usage, "no tile fits " + limitsText(options) + ": a " +
                                                   std::to_string(tile.width) + "x" + std::to_string(tile.height) +
                                                   " tile needs " + mib(p->peakRegionBytes) + whyNot(*p));
            halve(tile);
        }
    }
    while (true) {
        t.tile = {std::min(tile.width, t.frame.width), std::min(tile.height, t.frame.height)};
        t.columns = (t.frame.width + t.tile.width - 1) / t.tile.width;
        t.rows = (t.frame.height + t.tile.height - 1) / t.tile.height;
        if (std::size_t(t.columns) * std::size_t(t.rows) > kMostTiles)
            return Error(ErrorKind::Usage, std::to_string(t.tile.width) + "x" + std::to_string(t.tile.height) +
                                               " tiles cut the frame into " +
                                               std::to_string(std::size_t(t.columns) * std::size_t(t.rows)) +
                                               " tiles, more than " + std::to_string(kMostTiles) +
                                               ": take larger ones");
        t.tiles.clear();
        t.tiledPixels = t.tiledPixelsSharingWhole = t.peakBytesPerTile = t.wholeValueBytes = 0;
        std::set<std::uint64_t> wholeSeen;  // hashes of the whole values a tile has computed
        bool allFit = true;
        lastMisfit.reset();
        wholeCount.clear();
        for (int r = 0; r < t.rows; ++r)
            for (int c = 0; c < t.columns; ++c) {
                const Rect rect =
                    Rect::corners(c * t.tile.width, r * t.tile.height, std::min(t.frame.width, (c + 1) * t.tile.width),
                                  std::min(t.frame.height, (r + 1) * t.tile.height));
                auto p = plans.at(rect);
                if (!p.ok()) return p.error();
                PlannedTile pt{rect, computedPixels(*p), p->peakRegionBytes};
                if (chosen && bounded && !fits(*p)) allFit = false, lastMisfit = *p;
                t.tiledPixels += pt.computedPixels;
                for (const auto& v : p->values) {
                    if (v.fromCache || v.constant) continue;
                    const bool whole = v.region.covers(v.size);
                    if (!whole || wholeSeen.insert(v.hash).second) t.tiledPixelsSharingWhole += v.region.area();
                    else continue;
                    if (whole) t.wholeValueBytes += v.region.area() * bytesPerPixel(p->settings.format);
                }
                t.peakBytesPerTile = std::max(t.peakBytesPerTile, pt.peakBytes);
                t.tiles.push_back(pt);
                if (rect.area() == std::size_t(t.frame.width) * std::size_t(t.frame.height)) continue;
                for (const auto& st : p->steps)
                    for (const auto& in : st.inputs) {
                        const ValueInfo* v = in ? p->value(*in) : nullptr;
                        if (v && !v->constant && v->size == t.frame &&
                            v->region.area() == std::size_t(v->size.width) * std::size_t(v->size.height)) {
                            ++wholeCount[st.node];
                            break;
                        }
                    }
            }
        // A chosen tile: every tile must fit, not only the centre one (a brush dab near an edge).
        if (!chosen || !bounded || allFit) break;
        if (std::max(tile.width, tile.height) <= kSmallestTileSide)
            return Error(ErrorKind::Usage, "no tile fits " + limitsText(options) + ": with " +
                                               std::to_string(t.tile.width) + "x" + std::to_string(t.tile.height) +
                                               " tiles one needs " + mib(t.peakBytesPerTile) +
                                               (lastMisfit ? whyNot(*lastMisfit) : std::string()));
        halve(tile);
    }
    if (t.tiles.size() > 1)
        for (const auto& [node, n] : wholeCount) t.wholeInputNodes.push_back(node);
    else t.wholeValueBytes = 0;  // one tile: nothing comes again
    return t;
}

}  // namespace gouache
