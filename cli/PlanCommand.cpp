// `gouache validate` and `gouache plan`: what a render would do, without a device.
#include <CLI/CLI.hpp>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <list>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "cli/Batch.h"
#include "cli/Commands.h"
#include "cli/Farm.h"
#include "cli/RangePlan.h"
#include "cli/Sequence.h"
#include "cli/TiledRender.h"
#include "cli/Validators.h"
#include "core/AtomicFile.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "core/PixelAllocator.h"
#include "gpu/GlBackend.h"
#include "graph/DiskCache.h"
#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "graph/Tiling.h"
#include "nodes/Nodes.h"
#include "nodes/imageio/AsyncIO.h"
#include "serialization/GraphJson.h"
#include "serialization/PlanDot.h"

namespace gouache::cli {

int cmdValidate(const GraphOptions& go) {
    std::string tiledNote;
    std::optional<Graph> g;
    if (int rc = loadGraph(go, g)) return rc;
    auto plan = Plan::build(*g);
    if (!plan.ok()) return report(go.graphPath + ": ", plan.error());
    {
        // Its memory as render would plan it (fused, folded, in place).
        PlanOptions asRendered;
        asRendered.fuse = asRendered.foldConstants = true;
        asRendered.inPlace = inPlaceRule(EvaluatorOptions{});
        asRendered.keepBytes = EvaluatorOptions{}.keepBytes;
        auto rendered = Plan::build(*g, asRendered);
        if (!rendered.ok()) return report(go.graphPath + ": ", rendered.error());
        // Too large for one texture, --memory-limit or the host's share: render tiles it where it can.
        const UntiledVerdict verdict = judgeUntiled(*g, *rendered, go, softwareRasteriserLikely(gpu::EglOptions{}), 1);
        if (verdict.kind == UntiledVerdict::Refused) return report(go.graphPath + ": ", verdict.error);
        if (verdict.kind == UntiledVerdict::Tiles)
            tiledNote = " (render tiles it: " + verdict.reason.substr(0, verdict.reason.rfind(':')) + ")";
    }
    std::printf("%s: ok: %zu node(s), %zu will run, %zu unreachable%s\n", go.graphPath.c_str(), g->nodes().size(),
                plan->steps.size(), plan->skipped.size(), tiledNote.c_str());
    return 0;
}

// The node type's own line about this step (NodeType::describe), e.g. the blur algorithm picked.
std::string stepNote(const Graph& g, const Plan& plan, const PlanStep& st) {
    const Node& n = g.nodes()[st.node];
    if (!n.type->describe) return {};
    ParamSet params = n.paramSet(plan.settings.frame);
    std::vector<std::optional<Size>> inputs;
    for (const auto& k : st.inputs) inputs.push_back(k ? std::optional<Size>(plan.value(*k)->size) : std::nullopt);
    SizeContext sc{params, inputs, plan.settings, g.baseDir(), std::nullopt};
    return n.type->describe(sc);
}

// Explains what a render would do, without a GPU.
int cmdPlan(const GraphOptions& go, bool json, const cli::FrameOptions& frameOptions, double cacheMb, bool dot,
            const std::string& tile) {
    std::optional<Graph> g;
    if (int rc = loadGraph(go, g)) return rc;
    auto frameList = cli::framesFromOptions(frameOptions);
    if (!frameList.ok()) return report("", frameList.error());
    const FrameList frames = frameList->value_or(FrameList{{g->settings().frame}});
    // The checks render makes before it starts: a range needs frame patterns in its write paths.
    if (Status fs = cli::checkOutputPatterns(*g, frames, false); !fs.ok())
        return report(go.graphPath + ": ", fs.error());
    g->settings().frame = frames.frames.front();
    cacheMb = cli::cacheBudgetMiB(cacheMb, frames.size());  // render's budget
    EvaluatorOptions rendered;  // as `render` runs it: fused, in place where no cache keeps a value
    rendered.cacheBytes = std::size_t(cacheMb * 1024 * 1024);
    rendered.cacheTimeDependent = frames.size() == 1;
    PlanOptions planOptions;
    planOptions.fuse = true;
    planOptions.foldConstants = true;
    planOptions.inPlace = inPlaceRule(rendered);
    planOptions.keepBytes = rendered.keepBytes;
    if (int rc = applyRoi(*g, go.roi, go.graphPath, planOptions.roi)) return rc;
    auto plan = Plan::build(*g, planOptions);
    if (!plan.ok()) return report(go.graphPath + ": ", plan.error());
    auto later = planLaterFrames(*g, *plan, frames, planOptions, std::size_t(cacheMb * 1024 * 1024));
    if (!later.ok()) return report(go.graphPath + ": ", later.error());
    // Tiles: --tile WxH, or --tile auto for the largest that fits --memory-limit.
    const bool softwareLikely = softwareRasteriserLikely(gpu::EglOptions{});
    std::optional<Tiling> tiling;
    if (!tile.empty() && tile != "off") {
        const MemoryBudget budget = textureBudget(go, nullptr, softwareLikely, kTiledHostExtras);
        PlanOptions tiles = tiledPlanBase(planOptions.outputs);  // as render --tile plans them
        tiles.roi = planOptions.roi;
        auto t = tilingFromOption(*g, tiles, tile, budget);
        if (!t.ok()) return report(t.error().kind == ErrorKind::Usage ? "" : go.graphPath + ": ", t.error());
        tiling = std::move(*t);
    }
    // Untiled, the device must hold the whole plan; tiled, each tile (checked above). Without
    // --tile, the frame render tiles by itself is planned as render plans its tiles (any GPU's
    // largest texture: on llvmpipe render cuts smaller ones, to its 16384 a side).
    std::string tiledBy = "render --tile runs them";
    if (tile.empty()) {
        // As render judges it: --roi's textures are region-sized.
        const UntiledVerdict verdict =
            judgeUntiled(*g, *plan, go, softwareLikely, frames.size(), planOptions.roi.has_value());
        if (verdict.kind == UntiledVerdict::Refused) return report(go.graphPath + ": ", verdict.error);
        if (verdict.kind == UntiledVerdict::Tiles) {
            tiling = verdict.tiling;
            tiledBy = "render runs them: " + verdict.reason.substr(0, verdict.reason.rfind(':'));
        }
    }
    if (!tiling)
        if (Status fits = fitsAnyDevice(*g, *plan, go); !fits.ok()) return report(go.graphPath + ": ", fits.error());
    const auto& nodes = g->nodes();
    // Over frames 2..N: nodes that run on every one, on some (with the count), and nodes of the
    // first frame that never run again (their values come from the cache).
    const std::size_t laterCount = frames.size() > 1 ? frames.size() - 1 : 0;
    std::vector<std::string> every, cachedIds;
    std::vector<std::pair<std::string, std::size_t>> some;
    for (std::size_t n = 0; n < nodes.size(); ++n) {
        auto it = later->runs.find(int(n));
        const std::size_t k = it == later->runs.end() ? 0 : it->second;
        if (k == laterCount && k > 0) every.push_back(nodes[n].id);
        else if (k > 0) some.push_back({nodes[n].id, k});
        else if (later->fromCache.count(int(n))) cachedIds.push_back(nodes[n].id);
    }
    auto sizeText = [](Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); };
    if (dot) {
        DotOptions d;
        d.title = std::filesystem::path(go.graphPath).filename().string();
        std::fputs(planToDot(*g, *plan, d).c_str(), stdout);
        return 0;
    }
    if (json) {
        nlohmann::ordered_json j;
        j["graph"] = go.graphPath;
        j["size"] = {g->settings().size.width, g->settings().size.height};
        j["working_format"] = gpu::formatName(plan->settings.format);
        j["frame"] = plan->settings.frame;
        j["steps"] = nlohmann::ordered_json::array();
        for (const auto& st : plan->steps) {
            const Node& n = nodes[st.node];
            nlohmann::ordered_json sj{{"node", n.id},
                                      {"type", n.type->name},
                                      {"hash", hashToHex(plan->nodeHashes[st.node])},
                                      {"time_dependent", bool(plan->timeDependent[st.node])}};
            sj["outputs"] = nlohmann::ordered_json::array();
            for (auto k : st.outputs) {
                const ValueInfo* v = plan->value(k);
                nlohmann::ordered_json o = {
                    {"port", n.type->outputs[k.output]},
                    {"size", {v->size.width, v->size.height}},
                    {"bytes", std::size_t(v->size.width) * v->size.height *
                                  (v->keptAsBytes ? 4 : gpu::bytesPerPixel(plan->settings.format))}};
                if (v->keptAsBytes) o["kept_as_8_bit"] = true;
                sj["outputs"].push_back(std::move(o));
            }
            if (std::string note = stepNote(*g, *plan, st); !note.empty()) sj["note"] = note;
            // Regions: the rect the step computes, its scratch textures, and whether it only clears.
            sj["region"] = {st.region.x, st.region.y, st.region.w, st.region.h};
            if (st.outsideRegion) sj["outside_region"] = true;
            sj["scratch"] = nlohmann::ordered_json::array();
            for (const auto& sc : st.scratch)
                sj["scratch"].push_back({{"size", {sc.size.width, sc.size.height}},
                                         {"format", gpu::formatName(sc.format.value_or(plan->settings.format))}});
            if (st.inPlaceOf)  // the output is written into this input's texture
                sj["in_place_of"] =
                    nodes[st.inPlaceOf->node].id + "." + nodes[st.inPlaceOf->node].type->outputs[st.inPlaceOf->output];
            sj["releases"] = nlohmann::ordered_json::array();
            for (auto k : st.releaseAfter)
                sj["releases"].push_back(nodes[k.node].id + "." + nodes[k.node].type->outputs[k.output]);
            j["steps"].push_back(sj);
        }
        j["skipped"] = nlohmann::ordered_json::array();
        for (const auto& sk : plan->skipped) {
            nlohmann::ordered_json sj{{"node", nodes[sk.node].id}, {"reason", skipReasonName(sk.reason)}};
            if (const ValueInfo* v = plan->value({sk.node, 0});
                v && v->constant && sk.reason == SkipReason::FoldedToConstant)
                sj["constant"] = {(*v->constant)[0], (*v->constant)[1], (*v->constant)[2], (*v->constant)[3]};
            j["skipped"].push_back(sj);
        }
        j["fused"] = nlohmann::ordered_json::array();  // units run as one generated pass each
        for (const auto& u : plan->fused) {
            nlohmann::ordered_json uj{{"output", nodes[u.output.node].id}};
            uj["nodes"] = nlohmann::ordered_json::array();
            for (int s : u.steps) uj["nodes"].push_back(nodes[plan->steps[s].node].id);
            uj["samples"] = nlohmann::ordered_json::array();
            for (auto k : u.inputs)
                uj["samples"].push_back(nodes[k.node].id + "." + nodes[k.node].type->outputs[k.output]);
            j["fused"].push_back(uj);
        }
        j["peak_live_textures"] = plan->peakLiveTextures;
        j["peak_live_bytes"] = plan->peakLiveBytes;
        j["peak_region_bytes"] = plan->peakRegionBytes;
        if (tiling) {
            nlohmann::ordered_json tj{{"frame", {tiling->frame.width, tiling->frame.height}},
                                      {"tile", {tiling->tile.width, tiling->tile.height}},
                                      {"columns", tiling->columns},
                                      {"rows", tiling->rows},
                                      {"untiled_pixels", tiling->untiledPixels},
                                      {"tiled_pixels", tiling->tiledPixels},
                                      {"halo_overhead", tiling->haloOverhead()},
                                      {"peak_bytes_per_tile", tiling->peakBytesPerTile},
                                      {"untiled_peak_region_bytes", tiling->untiledPeakBytes}};
            tj["whole_input_nodes"] = nlohmann::ordered_json::array();
            for (int n : tiling->wholeInputNodes) tj["whole_input_nodes"].push_back(nodes[std::size_t(n)].id);
            j["tiling"] = std::move(tj);
        }
        if (laterCount > 0) {
            j["frames"] = {{"count", frames.size()}, {"first", frames.frames.front()}, {"last", frames.frames.back()}};
            nlohmann::ordered_json runs = nlohmann::ordered_json::object(), from = nlohmann::ordered_json::object();
            for (const auto& [n, k] : later->runs) runs[nodes[std::size_t(n)].id] = k;
            for (const auto& [n, k] : later->fromCache) from[nodes[std::size_t(n)].id] = k;
            j["later_frames"] = {{"frames", laterCount},
                                 {"runs", runs},        // node → on how many of frames 2..N it runs
                                 {"from_cache", from},  // node → on how many it is a cache skip
                                 {"cache_budget_bytes", later->budget},
                                 {"cached_bytes_after_first", later->cachedBytes},
                                 {"peak_live_textures", later->peakLiveTextures},
                                 {"peak_live_bytes", later->peakLiveBytes}};
        }
        std::printf("%s\n", j.dump(2).c_str());
        return 0;
    }
    std::printf("plan for %s: graph size %s, %s working format, frame %d\n", go.graphPath.c_str(),
                sizeText(g->settings().size).c_str(), gpu::formatName(plan->settings.format), plan->settings.frame);
    int i = 0;
    for (const auto& st : plan->steps) {
        const Node& n = nodes[st.node];
        std::string outs;
        for (auto k : st.outputs) outs += (outs.empty() ? "" : ", ") + sizeText(plan->value(k)->size);
        std::string rel;
        for (auto k : st.releaseAfter) rel += (rel.empty() ? "" : ", ") + nodes[k.node].id;
        const std::string note = stepNote(*g, *plan, st);
        // "time": the node's output can change from frame to frame (animated or fed by something that is).
        std::printf("%3d  %-16s %-12s %-10s hash %s%s%s\n", ++i, n.id.c_str(), n.type->name.c_str(),
                    outs.empty() ? "(sink)" : outs.c_str(), hashToHex(plan->nodeHashes[st.node]).c_str(),
                    plan->timeDependent[st.node] ? "  time" : "", rel.empty() ? "" : ("  frees " + rel).c_str());
        if (!note.empty()) std::printf("     %-16s [%s]\n", "", note.c_str());
        if (st.inPlaceOf)
            std::printf("     %-16s [written in place of %s]\n", "", nodes[st.inPlaceOf->node].id.c_str());
        if (!st.outputs.empty() && plan->value(st.outputs[0])->keptAsBytes)
            std::printf("     %-16s [kept as 8-bit: its readers decode as they sample]\n", "");
        {
            // Regions: what the step computes when it is not the whole output; scratch textures.
            const bool whole = st.outputs.empty() || st.region.covers(plan->value(st.outputs[0])->size);
            std::string sc;
            for (const auto& t : st.scratch)
                sc += (sc.empty() ? "" : ", ") + sizeText(t.size) + " " +
                      gpu::formatName(t.format.value_or(plan->settings.format));
            if (!whole || st.outsideRegion || !sc.empty())
                std::printf("     %-16s [%s%s%s]\n", "", st.outsideRegion ? "outside region: cleared only, " : "",
                            whole ? "region: whole output" : ("region " + st.region.str()).c_str(),
                            sc.empty() ? "" : ("; scratch " + sc).c_str());
        }
        if (st.fusedUnit >= 0 && &st == &plan->steps[plan->fused[st.fusedUnit].steps.back()])
            std::printf("     %-16s [fused unit %d ends: one pass]\n", "", st.fusedUnit + 1);
    }
    for (std::size_t u = 0; u < plan->fused.size(); ++u) {
        std::string ids;
        for (int s : plan->fused[u].steps) ids += (ids.empty() ? "" : " + ") + nodes[plan->steps[s].node].id;
        std::printf("fused %zu: %s  (one generated pass, %zu sampled input(s))\n", u + 1, ids.c_str(),
                    plan->fused[u].inputs.size());
    }
    for (const auto& sk : plan->skipped) {
        std::string colour;
        if (const ValueInfo* v = plan->value({sk.node, 0});
            v && v->constant && sk.reason == SkipReason::FoldedToConstant) {
            char buf[96];
            std::snprintf(buf, sizeof buf, " (%.6g, %.6g, %.6g, %.6g)", (*v->constant)[0], (*v->constant)[1],
                          (*v->constant)[2], (*v->constant)[3]);
            colour = buf;
        }
        std::printf("skip %-16s %s%s\n", nodes[sk.node].id.c_str(), skipReasonName(sk.reason), colour.c_str());
    }
    std::printf("peak: %d live texture(s), %.2f MiB\n", plan->peakLiveTextures,
                double(plan->peakLiveBytes) / (1024.0 * 1024.0));
    if (tiling) {
        std::string whole;
        for (int n : tiling->wholeInputNodes) whole += (whole.empty() ? "" : ", ") + nodes[std::size_t(n)].id;
        std::printf("tiles: %dx%d of %s over %s (%s)\n", tiling->columns, tiling->rows, sizeText(tiling->tile).c_str(),
                    sizeText(tiling->frame).c_str(), tiledBy.c_str());
        std::printf("  halo overhead %.2f%%: the tiles compute %zu pixels, one untiled pass %zu",
                    100.0 * tiling->haloOverhead(), tiling->tiledPixels, tiling->untiledPixels);
        if (tiling->tiledPixelsSharingWhole != tiling->tiledPixels)
            std::printf("; %.2f%% (%zu) with each whole value computed once",
                        100.0 * tiling->haloOverheadSharingWhole(), tiling->tiledPixelsSharingWhole);
        std::printf("\n");
        std::printf("  peak per tile %.2f MiB with textures sized to their regions (untiled: %.2f MiB)\n",
                    double(tiling->peakBytesPerTile) / (1024.0 * 1024.0),
                    double(tiling->untiledPeakBytes) / (1024.0 * 1024.0));
        std::printf("  nodes that read a frame-sized input whole in a tile: %s%s\n",
                    whole.empty() ? "none" : whole.c_str(),
                    whole.empty() ? ""
                                  : " (render computes those inputs once and keeps them across tiles where the "
                                    "memory budget leaves room)");
    }
    if (laterCount > 0) {
        auto join = [](const std::vector<std::string>& ids) {
            std::string out;
            for (const auto& id : ids) out += (out.empty() ? "" : ", ") + id;
            return out.empty() ? std::string("none") : out;
        };
        std::vector<std::string> someText;
        for (const auto& [id, k] : some) someText.push_back(id + " (" + std::to_string(k) + ")");
        std::printf("%zu frames (first %d, last %d), with a %.0f MiB result cache: on the %zu frames after the first\n",
                    frames.size(), frames.frames.front(), frames.frames.back(),
                    double(later->budget) / (1024.0 * 1024.0), laterCount);
        std::printf("  run on every one: %s\n", join(every).c_str());
        if (!some.empty()) std::printf("  run on some (how many): %s\n", join(someText).c_str());
        std::printf("  from the result cache: %s (%.2f MiB held after the first frame)\n", join(cachedIds).c_str(),
                    double(later->cachedBytes) / (1024.0 * 1024.0));
        std::printf(
            "  peak on them: %d live texture(s), %.2f MiB (the cache's own memory aside; the disk cache is not "
            "counted)\n",
            later->peakLiveTextures, double(later->peakLiveBytes) / (1024.0 * 1024.0));
    }
    return 0;
}

}  // namespace gouache::cli
