// `gouache render`: one frame or a sequence, on the GPU, with the caches and I/O threads.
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
#include "cli/Report.h"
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
#include "nodes/Nodes.h"
#include "nodes/imageio/AsyncIO.h"
#include "serialization/GraphJson.h"
#include "serialization/PlanDot.h"

namespace gouache::cli {

int cmdRender(const GraphOptions& go, const std::string& output, const std::string& gpuOption, double cacheMb,
              bool stats, bool quiet, const RenderSequenceArgs& seq, DiskCacheArgs diskArgs,
              const RenderReportArgs& reportArgs) {
    std::optional<Graph> g;
    if (int rc = loadGraph(go, g)) return rc;
    if (!output.empty())
        if (int rc = applyOutput(*g, output, go.graphPath)) return rc;
    // Frames: --frames or --start/--end, else the graph's own frame; checked before the GPU.
    auto frameList = cli::framesFromOptions(seq.frames);
    if (!frameList.ok()) return report("", frameList.error());
    const FrameList frames = frameList->value_or(FrameList{{g->settings().frame}});
    if (Status fs = cli::checkOutputPatterns(*g, frames, !output.empty()); !fs.ok())
        return report(go.graphPath + ": ", fs.error());
    g->settings().frame = frames.frames.front();
    TiledRenderOptions tiled;
    tiled.gpuOption = gpuOption;
    tiled.stats = stats;
    tiled.progress = cli::parseProgress(seq.progress);
    tiled.quiet = quiet || tiled.progress == cli::ProgressMode::Json;
    tiled.skipExisting = seq.skipExisting;
    tiled.cacheMb = cacheMb;
    tiled.reportPath = reportArgs.report;
    tiled.dotPath = reportArgs.dot;
    tiled.commandLine = reportArgs.commandLine;
    // After the first frame is set: the full frame's size comes from that frame's files. Tiled
    // or not, the writes then write the rect (crops in front of them).
    std::optional<Rect> roi;
    if (int rc = applyRoi(*g, go.roi, go.graphPath, roi)) return rc;
    if (!seq.tile.empty() && seq.tile != "off") {
        tiled.tile = seq.tile;
        return renderTiled(go, *g, frames, std::move(tiled));
    }
    // Without --tile, a frame (or --roi's rect) the device cannot hold whole is rendered in tiles
    // where it can be (canRenderTiled), with --tile auto's tiles; --tile off keeps the untiled
    // render (which refuses it).
    const bool mayTile = seq.tile.empty();
    const cli::ProgressMode progress = cli::parseProgress(seq.progress);
    if (progress == cli::ProgressMode::Json) quiet = true;  // stdout carries JSON lines only
    EvaluatorOptions eo;
    // No --cache-size: off for one frame, kSequenceCacheMiB for a range (static branches once).
    cacheMb = cli::cacheBudgetMiB(cacheMb, frames.size());
    eo.cacheBytes = std::size_t(cacheMb * 1024 * 1024);
    eo.gpuTiming = stats || !reportArgs.report.empty() || !reportArgs.dot.empty();
    eo.fuse = true;                              // runs of pixel-wise nodes as one generated pass each (graph/Fusion.h)
    eo.foldConstants = true;                     // pixel-wise nodes of constants: evaluated at plan time
    eo.cacheTimeDependent = frames.size() == 1;  // a range never asks for an earlier frame's values
    eo.memoryLimit = memoryLimitOf(go);
    eo.memoryLimitSource = "--memory-limit " + go.memoryLimit;
    // The report's thumbnails read every value back: 8-bit files are decoded to the working
    // format as a render without the report does for its outputs.
    if (!reportArgs.report.empty()) eo.keepBytes = false;
    // --roi: every texture stores only its region.
    eo.regionSizedValues = roi.has_value();
    if (eo.regionSizedValues) eo.keepBytes = false;
    // Plan first: a bad graph is reported without starting the GPU. It is the plan the evaluator
    // will make for the first frame (fused, in place), so its peak sizes the prefault below.
    PlanOptions firstPlan;
    firstPlan.roi = roi;
    firstPlan.fuse = eo.fuse;
    firstPlan.foldConstants = eo.foldConstants;
    firstPlan.inPlace = inPlaceRule(eo);
    firstPlan.keepBytes = eo.keepBytes;  // the GL backend keeps 8-bit values (gpu::Backend::keepsBytes)
    firstPlan.regionSizedValues = eo.regionSizedValues;
    auto plan = [&] {
        PhaseScope phase(Phase::LoadPlan);
        return Plan::build(*g, firstPlan);
    }();
    if (!plan.ok()) return report(go.graphPath + ": ", plan.error());
    auto opts = gpu::parseGpuOption(gpuOption);
    if (!opts.ok()) return report("", opts.error());
    // Too large for --memory-limit, the host's share on a software rasteriser (textureBudget) or
    // any device's largest texture: tiled where it can be (judgeUntiled), before the GPU starts
    // and before the prefault below sizes itself by the plan.
    if (mayTile) {
        const UntiledVerdict verdict =
            judgeUntiled(*g, *plan, go, softwareRasteriserLikely(*opts), frames.size(), eo.regionSizedValues);
        if (verdict.kind == UntiledVerdict::Refused) return report(go.graphPath + ": ", verdict.error);
        if (verdict.kind == UntiledVerdict::Tiles) {
            tiled.reason = verdict.reason;
            return renderTiled(go, *g, frames, std::move(tiled));
        }
    }
    // What no device holds is refused before one starts (and before the prefault below sizes
    // itself by the plan); the device's own limits are the evaluator's to check.
    if (Status fits = fitsAnyDevice(*g, *plan, go, eo.regionSizedValues); !fits.ok())
        return report(go.graphPath + ": ", fits.error());

    auto t0 = std::chrono::steady_clock::now();
    // The first frame's files decode on I/O threads (one per file, up to the cores) while EGL and
    // the driver start (~50 ms on llvmpipe), not after; a range keeps the threads for its
    // prefetching and writes. --no-io-threads: everything synchronous, for comparison.
    std::unique_ptr<imageio::AsyncIO> io;
    if (!seq.noAsyncIO) {
        std::vector<int> reads;
        // Not an EXR or TIFF read whose texture stores only part of it (--roi): the read node
        // decodes just the rows it stores, where the prefetch would decode the whole file.
        for (const auto& step : plan->steps) {
            const Node& node = g->nodes()[std::size_t(step.node)];
            if (node.type->name != "read") continue;
            const ValueInfo* v = step.outputs.empty() ? nullptr : plan->value(step.outputs[0]);
            const bool rowReads = imagefile::readsRowsByName(node.paramSet(g->settings().frame).getString("path"));
            if (eo.regionSizedValues && v && rowReads && !step.storage.covers(v->size)) continue;
            reads.push_back(step.node);
        }
        imageio::AsyncIOOptions ioOptions;
        ioOptions.readThreads =
            int(std::clamp<std::size_t>(reads.size(), 1, std::max(1u, std::thread::hardware_concurrency())));
        ioOptions.asyncWrites = frames.size() > 1;
        if (frames.size() > 1 || !reads.empty()) {
            io = std::make_unique<imageio::AsyncIO>(ioOptions);
            if (!reads.empty()) io->prefetch(*g, reads, g->settings(), /*includeStatic=*/true);
        }
    }
    // On a software rasteriser (no GPU device node: Mesa's llvmpipe) textures live in host memory,
    // which llvmpipe takes from malloc and zeroes, and a readback needs a frame-sized buffer too.
    // Fault that memory in on the idle core while EGL starts; the texture allocations then find it
    // (cli::tuneAllocatorForFrames keeps freed heap memory in the heap).
    // Not where one texture is beyond 1 GiB (the most llvmpipe may take: then the frame is tiled
    // below, and the prefault would only raise the peak); at those sizes the faults are a small
    // part of the time anyway.
    std::size_t largestTexture = 0;
    for (const auto& v : plan->values)
        if (!v.fused)
            largestTexture = std::max(largestTexture, std::size_t(v.size.width) * std::size_t(v.size.height) *
                                                          gpu::bytesPerPixel(plan->settings.format));
    std::optional<pixelmemory::Prefault> warm;
    if (softwareRasteriserLikely(*opts) && largestTexture <= (std::size_t(1) << 30)) {
        std::size_t bytes = eo.regionSizedValues ? plan->peakRegionBytes : plan->peakLiveBytes;
        for (int w : cli::outputWriteNodes(*g))
            for (const auto& step : plan->steps)
                if (step.node == w)
                    for (const auto& in : step.inputs) {
                        if (!in || !plan->value(*in)) continue;
                        const Size size = plan->value(*in)->size;
                        const Node& node = g->nodes()[std::size_t(w)];
                        // A range writes on I/O threads from whole RGBA images; one frame stages less.
                        bytes += frames.size() > 1 || node.type->name != "write"
                                     ? std::size_t(size.width) * std::size_t(size.height) * 16
                                     : writeStagingBytes(node.paramSet(g->settings().frame), g->settings(),
                                                         g->baseDir(), size);
                    }
        // Slack for what else lands in that memory first (the driver's texture padding and its
        // small allocations): without it the readback buffer, allocated last, found a few MiB
        // unfaulted and the readback of a 2048² float image took 35 ms instead of 7.
        bytes += (std::size_t(4) << 20) * std::size_t(std::max(1, plan->peakLiveTextures));
        warm.emplace(bytes);
    }
    auto backend = [&] {
        PhaseScope phase(Phase::GpuInit);
        return gpu::GlBackend::create(*opts);
    }();
    if (warm) {
        PhaseScope phase(Phase::Prefault);
        warm->finish();
    }
    if (!backend.ok()) return report("", backend.error());
    if (!quiet) std::printf("gpu: %s\n", (*backend)->describe().c_str());
    // The device's own limits (its largest texture: llvmpipe takes 1 GiB; its video memory): a
    // frame beyond them is tiled on the started device. What the I/O threads and the prefault
    // took for the untiled render goes back first.
    if (mayTile) {
        gpu::DeviceLimits limits = (*backend)->limits();
        // Host memory was judged before the start (the prefault and the I/O threads hold some of
        // it now): here only the device's textures, and its video memory where it has its own.
        if (limits.hostMemoryTextures) limits.memoryBytes = 0;
        limits = limits.cappedAt(eo.memoryLimit, eo.memoryLimitSource);
        if (Status fits = checkPlanFits(*g, *plan, limits); !fits.ok() && canRenderTiled(*g, go).ok()) {
            io.reset();
            warm.reset();
            cli::releaseFreedHeap();
            tiled.backend = std::move(*backend);
            tiled.reason = "untiled, " + withoutAdvice(fits.error()) + ": rendering it in tiles";
            return renderTiled(go, *g, frames, std::move(tiled));
        }
    }

    if (diskArgs.dir.empty())
        if (const char* env = std::getenv("GOUACHE_DISK_CACHE"); env && *env) diskArgs.dir = env;
    std::unique_ptr<DiskCache> disk;
    if (!diskArgs.dir.empty()) {
        auto d = DiskCache::open(diskArgs.dir, std::size_t(diskArgs.sizeMb * 1024 * 1024));
        if (!d.ok()) return report("", d.error());
        disk = std::move(*d);
        eo.diskCache = disk.get();
    }
    std::optional<ReportRecorder> recorder;
    Evaluator* evaluator = nullptr;  // the recorder's hook runs inside evaluate(), after ev exists
    if (!reportArgs.report.empty()) {
        recorder.emplace(**backend);
        // The page shows the last frame: the earlier ones are not read back.
        eo.afterStep = [&](const PlanStep& step, const std::vector<gpu::TextureRef>& outs) {
            if (g->settings().frame == frames.frames.back())
                recorder->afterStep(*g, *evaluator->lastPlan(), step, outs);
        };
    }
    Evaluator ev(**backend, eo);
    evaluator = &ev;
    ev.setRegionOfInterest(roi);
    cli::SequenceOptions so;
    so.frames = frames;
    so.skipExisting = seq.skipExisting;
    so.progress = progress;
    so.asyncIO = !seq.noAsyncIO;
    so.quiet = quiet;
    so.io = io.get();
    // Every frame: graph.settings().frame set, then this (wrote lines come from renderSequence).
    int diskHits = 0, diskStores = 0;
    auto sum = cli::renderSequence(
        *g, ev,
        [&](const Graph& gr) {
            Status st = ev.evaluate(gr);
            diskHits += ev.lastStats().diskHits;
            diskStores += ev.lastStats().diskStores;
            return st;
        },
        so);
    for (const auto& e : sum.errors) report(go.graphPath + ": ", e);
    if (!sum.errors.empty()) return cli::worstExitCode(sum.errors);
    double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!ev.lastPlan()) {  // every frame skipped
        if (!quiet)
            std::printf("skipped %d frame(s): outputs exist%s\n", sum.skipped,
                        reportArgs.report.empty() && reportArgs.dot.empty() ? "" : "; no report: nothing rendered");
        return 0;
    }
    const Plan& p = *ev.lastPlan();
    if (!quiet) {
        if (frames.size() == 1)
            std::printf("rendered %zu node(s), %llu pass(es), %s working format, in %.3f s\n",
                        ev.lastStats().executedNodes.size(), static_cast<unsigned long long>(ev.lastStats().passes),
                        gpu::formatName(g->settings().format), seconds);
        else
            std::printf("rendered %d frame(s), skipped %d, %s working format, in %.3f s (%.3f s/frame)\n", sum.rendered,
                        sum.skipped, gpu::formatName(g->settings().format), seconds,
                        sum.rendered ? seconds / sum.rendered : 0.0);
        if (disk) std::printf("disk cache: %d hit(s), %d stored (%s)\n", diskHits, diskStores, disk->dir().c_str());
    }
    if (!reportArgs.dot.empty()) {
        DotOptions d;
        d.title = std::filesystem::path(go.graphPath).filename().string();
        d.gpuMs = gpuMsPerNode(ev.lastStats().timings);
        if (Status w = writeTextFile(reportArgs.dot, planToDot(*g, p, d)); !w.ok()) return report("--dot: ", w.error());
        if (!quiet) std::printf("wrote %s\n", reportArgs.dot.c_str());
    }
    if (recorder) {
        ReportRun run;
        run.graphPath = go.graphPath;
        run.commandLine = reportArgs.commandLine;
        run.gpu = (*backend)->describe();
        run.frames = frames.size() == 1
                         ? std::to_string(frames.frames.front())
                         : std::to_string(frames.frames.front()) + "-" + std::to_string(frames.frames.back()) + " (" +
                               std::to_string(frames.size()) + " frames)";
        run.seconds = seconds;
        run.peakTextures = ev.lastStats().peakLiveTextures;
        run.peakBytes = ev.lastStats().peakLiveBytes;
        run.timings = ev.lastStats().timings;
        recorder->finish();
        if (Status w = writeReport(reportArgs.report, *g, p, *recorder, run); !w.ok())
            return report("--report: ", w.error());
        if (!quiet) std::printf("wrote %s\n", reportArgs.report.c_str());
    }
    if (stats) {
        for (const auto& s : p.skipped)
            std::printf("skipped %s: %s\n", g->nodes()[s.node].id.c_str(), skipReasonName(s.reason));
        for (const auto& t : ev.lastStats().timings)
            std::printf("pass %-24s %9.3f ms GPU\n", t.label.c_str(), t.gpuMilliseconds);
        std::printf("peak live textures %d (%.1f MiB)\n", ev.lastStats().peakLiveTextures,
                    double(ev.lastStats().peakLiveBytes) / (1024.0 * 1024.0));
        std::fputs(phases::describe(phases::snapshot()).c_str(), stdout);
        std::printf("openimageio module %s\n",
                    imagefile::oiioModuleLoaded() ? "loaded (a file needed it)" : "not loaded");
    }
    // Every output is written and renamed, the I/O threads drained: leave without tearing down
    // the GL context, the texture pool and the images (30-60 ms at 2048² on llvmpipe).
    std::cout.flush();
    std::fflush(nullptr);
    std::_Exit(finishStdout(0));
}

}  // namespace gouache::cli
