// The `gouache` command: render, validate, plan-free checks, node docs and GPU info.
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
#include "cli/Farm.h"
#include "cli/Sequence.h"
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

using namespace gouache;

namespace {

const char* kExitCodes = R"(Exit codes:
  0  success
  1  internal error (a bug: please report it)
  2  usage error (bad command line, unknown --set target)
  3  invalid graph (JSON syntax, schema, links, cycles, sizes)
  4  missing or unreadable input (the graph file or an image a read node names)
  5  GPU/EGL initialisation failure
  6  an output could not be written (nothing half-written is left behind)
  7  GPU execution failure (shader compile or GL error in a pass)
  8  stopped by SIGTERM, SIGINT or SIGHUP (temporary files removed; finished outputs stay)
  9  a path outside the folders --allow-read / --allow-write permit (refused before it is opened)
Messages go to stderr, one line each, naming the file, JSON pointer or node.)";

// Each line of a (possibly multi-line) message with a prefix; the exit code (cli/Sequence.h).
int report(const std::string& prefix, const Error& e) { return cli::reportError(prefix, e); }

// What every command prints to stdout (a plan, a job script, node docs, progress) is an output
// like a file: a write that failed (a full disk, a closed pipe) is exit 6 with a line saying so,
// never a silent exit 0. Returns the exit code to leave with.
int finishStdout(int rc) {
    if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
        std::fprintf(stderr, "gouache: standard output: write failed: %s\n", std::strerror(errno ? errno : EIO));
        return rc == 0 ? exitCodeFor(ErrorKind::Write) : rc;
    }
    return rc;
}

struct GraphOptions {
    std::string graphPath;
    std::vector<std::string> sets;
    std::string size;
    std::string format;
    std::string ocio;
    std::string roi;                                 // --roi x,y,w,h (render and plan)
    std::vector<std::string> allowRead, allowWrite;  // the sandbox (core/PathPolicy.h); empty: none
    std::string memoryLimit;  // --memory-limit: texture memory a plan's peak may take ("" : the device's)
};

std::size_t memoryLimitOf(const GraphOptions& o) {
    return o.memoryLimit.empty() ? 0 : cli::parseByteSize(o.memoryLimit).value_or(0);
}

// validate and plan start no device: a plan is held to the largest texture of any GPU and to
// --memory-limit when given (render holds it to the device's own limits too).
Status fitsAnyDevice(const Graph& g, const Plan& plan, const GraphOptions& o) {
    gpu::DeviceLimits limits;
    limits.maxTextureSide = kLargestTextureSideOfAnyDevice;
    limits.sideSource = "any current GPU";
    limits.memoryBytes = memoryLimitOf(o);
    limits.memorySource = "--memory-limit " + o.memoryLimit;
    return checkPlanFits(g, plan, limits);
}

void addRoiOption(CLI::App* cmd, GraphOptions& o) {
    cmd->add_option(
        "--roi", o.roi,
        "region of interest x,y,w,h in output pixels (y from the top): only that rect of each output is "
        "computed, and each write and write_layers node writes a w x h image of it (an EXR keeps its place: "
        "data window at x,y in a display window of the full frame)");
}

// --roi: a crop node in front of every input of every write and write_layers node (each then
// writes the w×h rect; an EXR records where it sits: data window at x, y in a display window of
// the full frame's size), and the rect as the plan's region of interest for requested values that
// are not written. The regions of graph/Plan.cpp then compute only what the rect needs.
int applyRoi(Graph& g, const std::string& roi, const std::string& graphPath, std::optional<Rect>& out) {
    if (roi.empty()) return 0;
    int x = 0, y = 0, w = 0, h = 0;
    char extra = 0;
    if (std::sscanf(roi.c_str(), "%d,%d,%d,%d%c", &x, &y, &w, &h, &extra) != 4 || w < 1 || h < 1 || w > 65536 ||
        h > 65536)
        return report("", Error(ErrorKind::Usage, "--roi must be x,y,w,h with w, h in 1..65536, found '" + roi + "'"));
    out = Rect{x, y, w, h};
    // Every input of a sink that writes the rect: (sink id, port, source).
    struct Cut {
        std::string sink, port;
        PortRef from;
    };
    std::vector<Cut> cuts;
    std::vector<PortRef> sources;
    for (const auto& o : g.effectiveOutputs()) {
        const Node* n = g.findNode(o.node);
        if (!n || (n->type->name != "write" && n->type->name != "write_layers")) continue;
        for (const auto& [port, src] : n->inputs) {
            cuts.push_back({o.node, port, src});
            sources.push_back(src);
        }
    }
    // The full frames' sizes (at the graph's frame: callers set the first frame before), for the
    // EXR display windows: one plan of every source, whose outputs are named "node.port"
    // (duplicates and sources that fold to nothing dropped), so each source is found by name. A
    // graph that does not plan reports its problems later, in the render's own plan.
    std::map<std::string, Size> fullSize;
    PlanOptions all;
    all.outputs = sources;
    if (auto plan = Plan::build(g, all); plan.ok()) {
        std::map<std::string, Size> byName;
        for (std::size_t i = 0; i < plan->outputs.size(); ++i)
            if (const ValueInfo* v = plan->value(plan->outputs[i])) byName[plan->outputNames[i]] = v->size;
        for (const PortRef& src : sources) {
            const Node* n = g.findNode(src.node);
            if (!n || n->type->outputs.empty()) continue;
            auto it = byName.find(src.node + "." + (src.port.empty() ? n->type->outputs[0] : src.port));
            if (it != byName.end()) fullSize[src.str()] = it->second;
        }
    }
    // A rect that misses every frame it would cut is a typo (it would write empty images).
    if (!fullSize.empty()) {
        bool meets = false;
        for (const auto& [name, size] : fullSize) meets = meets || !out->intersect(Rect::of(size)).empty();
        if (!meets) {
            const Size s = fullSize.begin()->second;
            return report(
                "", Error(ErrorKind::Usage, "--roi " + roi + " lies wholly outside the " + std::to_string(s.width) +
                                                "x" + std::to_string(s.height) + " frame"));
        }
    }
    int k = 0;
    std::map<std::string, std::string> cropOf;  // source "node.port" → its crop (sinks of one value share it)
    std::set<std::string> placed;               // sinks whose origin and display size are set
    for (const Cut& c : cuts) {
        std::string id;
        if (auto it = cropOf.find(c.from.str()); it != cropOf.end()) {
            id = it->second;
        } else {
            id = "roi_crop";
            while (g.findNode(id)) id = "roi_crop" + std::to_string(++k);
            Status st = g.addNode("crop", id);
            if (st.ok()) st = g.setParam(id, "x", std::int64_t(x));
            if (st.ok()) st = g.setParam(id, "y", std::int64_t(y));
            if (st.ok()) st = g.setParam(id, "width", std::int64_t(w));
            if (st.ok()) st = g.setParam(id, "height", std::int64_t(h));
            if (st.ok()) st = g.connect(c.from, id, "in");
            if (!st.ok()) return report(graphPath + ": ", st.error());
            cropOf[c.from.str()] = id;
        }
        Status st = g.connect({id, ""}, c.sink, c.port);
        if (!st.ok()) return report(graphPath + ": ", st.error());
        if (!placed.insert(c.sink).second) continue;  // write_layers: one origin for all its inputs
        // The rect's place: where the sink already puts its image (its own origin, display size),
        // moved by x, y.
        const Node* sink = g.findNode(c.sink);
        const ParamSet ps = sink->paramSet(g.settings().frame);
        const auto& origin = ps.getVector("origin");
        if (st.ok()) st = g.setParam(c.sink, "origin", std::vector<double>{origin[0] + x, origin[1] + y});
        if (st.ok() && ps.getVector("display_size")[0] == 0)
            if (auto it = fullSize.find(c.from.str()); it != fullSize.end())
                st = g.setParam(c.sink, "display_size",
                                std::vector<double>{double(it->second.width), double(it->second.height)});
        if (!st.ok()) return report(graphPath + ": ", st.error());
    }
    return 0;
}

void addGraphOptions(CLI::App* cmd, GraphOptions& o) {
    cmd->add_option("GRAPH", o.graphPath, "graph file (JSON, format gouache-graph)")->required();
    cmd->add_option("--set", o.sets, "override a param: NODE.PARAM=VALUE (VALUE as JSON, or a plain string)");
    cmd->add_option("--size", o.size, "graph size WxH for generators (overrides settings.width/height)");
    cmd->add_option("--format", o.format, "working format: half (RGBA16F) or float (RGBA32F)")
        ->check(CLI::IsMember({"half", "float"}));
    cmd->add_option("--ocio", o.ocio,
                    "OCIO config for colour nodes without their own (overrides settings.ocio_config)");
    cmd->add_option("--allow-read", o.allowRead,
                    "sandbox: files the graph names may be read only under this folder (repeatable; also allowed: "
                    "the --allow-write folders). Without --allow-read/--allow-write: no restriction")
        ->check(cli::NonEmpty);
    cmd->add_option("--memory-limit", o.memoryLimit,
                    "texture memory the plan's peak may take (8G, 512MiB, bytes); a plan beyond it, or beyond the "
                    "device's memory, is refused before any work (exit 3)")
        ->check(cli::ByteSize);
    cmd->add_option("--allow-write", o.allowWrite,
                    "sandbox: the graph's outputs may be written only under this folder (repeatable); with "
                    "--allow-read alone no output may be written")
        ->check(cli::NonEmpty);
}

// Loads the graph and applies the command-line overrides; prints problems and returns an exit code.
int loadGraph(const GraphOptions& o, std::optional<Graph>& out) {
    PhaseScope phase(Phase::LoadPlan);
    GraphLoad load = loadGraphFile(o.graphPath, builtinNodes());
    if (!load.ok()) {
        // Problems without a pointer (syntax, unreadable file) already start with the file name.
        for (const auto& p : load.problems)
            if (p.where.empty()) std::fprintf(stderr, "gouache: %s\n", printable(p.message).c_str());
            else std::fprintf(stderr, "gouache: %s: %s\n", o.graphPath.c_str(), printable(p.line()).c_str());
        return exitCodeFor(load.kind);
    }
    Graph g = std::move(*load.graph);
    for (const auto& s : o.sets) {
        Status st = applyParamOverride(g, s);
        if (!st.ok()) return report(o.graphPath + ": ", st.error());
    }
    if (!o.size.empty()) {
        int w = 0, h = 0;
        char x = 0, extra = 0;
        if (std::sscanf(o.size.c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || (x != 'x' && x != 'X') || w < 1 ||
            h < 1 || w > 65536 || h > 65536)
            return report("", Error(ErrorKind::Usage, "--size must be WxH with 1..65536 each, found '" + o.size + "'"));
        g.settings().size = {w, h};
    }
    if (!o.format.empty()) g.settings().format = *gpu::parseFormat(o.format);
    if (!o.ocio.empty()) g.settings().ocioConfig = std::filesystem::absolute(o.ocio).string();
    if (!o.allowRead.empty() || !o.allowWrite.empty()) {
        auto policy = PathPolicy::make(o.allowRead, o.allowWrite);
        if (!policy.ok()) return report("", policy.error());
        if (!o.ocio.empty()) policy->allowFile(g.settings().ocioConfig, false);  // the operator's own choice
        g.settings().paths = std::make_shared<const PathPolicy>(std::move(*policy));
    }
    out = std::move(g);
    return 0;
}

// -o: the one write node's path, or a new write node on the first output when there is none.
int applyOutput(Graph& g, const std::string& output, const std::string& graphPath) {
    std::string abs = std::filesystem::absolute(output).string();
    std::vector<std::string> writes;
    for (const auto& o : g.effectiveOutputs())
        if (const Node* n = g.findNode(o.node); n && n->type->name == "write") writes.push_back(n->id);
    if (writes.size() > 1)
        return report(graphPath + ": ",
                      Error(ErrorKind::Usage, "-o is ambiguous: the graph writes " + std::to_string(writes.size()) +
                                                  " files; use --set NODE.path=FILE instead"));
    if (writes.size() == 1) {
        Status st = g.setParam(writes[0], "path", abs);
        return st.ok() ? 0 : report(graphPath + ": ", st.error());
    }
    auto outs = g.effectiveOutputs();
    if (outs.empty()) return report(graphPath + ": ", Error(ErrorKind::InvalidGraph, "/outputs: nothing to write"));
    std::string id = "cli_output";
    Status st = g.addNode("write", id);
    if (st.ok()) st = g.setParam(id, "path", abs);
    if (st.ok()) st = g.connect(outs[0], id, "in");
    if (!st.ok()) return report(graphPath + ": ", st.error());
    g.clearOutputs();
    g.addOutput({id, ""});
    return 0;
}

// Sequence options of `render` (cli/Sequence.h).
struct RenderSequenceArgs {
    cli::FrameOptions frames;
    bool skipExisting = false;
    std::string progress = "auto";
    bool noAsyncIO = false;
};

// --disk-cache DIR (or $GOUACHE_DISK_CACHE) and its budget (graph/DiskCache.h).
struct DiskCacheArgs {
    std::string dir;
    double sizeMb = 0;  // 0: no limit
};

// Whether passes will run on the CPU (Mesa's llvmpipe): no render node or NVIDIA device to be
// found, or the surfaceless platform asked for.
bool softwareRasteriserLikely(const gpu::EglOptions& o) {
    if (o.platform == gpu::EglOptions::Platform::Surfaceless) return true;
    std::error_code ec;
    if (std::filesystem::exists("/dev/nvidia0", ec)) return false;
    for (const auto& e : std::filesystem::directory_iterator("/dev/dri", ec))
        if (e.path().filename().string().rfind("renderD", 0) == 0) return false;
    return true;
}

int cmdRender(const GraphOptions& go, const std::string& output, const std::string& gpuOption, double cacheMb,
              bool stats, bool quiet, const RenderSequenceArgs& seq, DiskCacheArgs diskArgs = {}) {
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
    // After the first frame is set: the full frame's size comes from that frame's files.
    std::optional<Rect> roi;
    if (int rc = applyRoi(*g, go.roi, go.graphPath, roi)) return rc;
    const cli::ProgressMode progress = cli::parseProgress(seq.progress);
    if (progress == cli::ProgressMode::Json) quiet = true;  // stdout carries JSON lines only
    EvaluatorOptions eo;
    // No --cache-size: off for one frame, kSequenceCacheMiB for a range (static branches once).
    cacheMb = cli::cacheBudgetMiB(cacheMb, frames.size());
    eo.cacheBytes = std::size_t(cacheMb * 1024 * 1024);
    eo.gpuTiming = stats;
    eo.fuse = true;                              // runs of pixel-wise nodes as one generated pass each (graph/Fusion.h)
    eo.foldConstants = true;                     // pixel-wise nodes of constants: evaluated at plan time
    eo.cacheTimeDependent = frames.size() == 1;  // a range never asks for an earlier frame's values
    eo.memoryLimit = memoryLimitOf(go);
    eo.memoryLimitSource = "--memory-limit " + go.memoryLimit;
    // Plan first: a bad graph is reported without starting the GPU. It is the plan the evaluator
    // will make for the first frame (fused, in place), so its peak sizes the prefault below.
    PlanOptions firstPlan;
    firstPlan.roi = roi;
    firstPlan.fuse = eo.fuse;
    firstPlan.foldConstants = eo.foldConstants;
    firstPlan.inPlace = inPlaceRule(eo);
    firstPlan.keepBytes = eo.keepBytes;  // the GL backend keeps 8-bit values (gpu::Backend::keepsBytes)
    auto plan = [&] {
        PhaseScope phase(Phase::LoadPlan);
        return Plan::build(*g, firstPlan);
    }();
    if (!plan.ok()) return report(go.graphPath + ": ", plan.error());
    // What no device holds is refused before one starts (and before the prefault below sizes
    // itself by the plan); the device's own limits are the evaluator's to check.
    if (Status fits = fitsAnyDevice(*g, *plan, go); !fits.ok()) return report(go.graphPath + ": ", fits.error());

    auto opts = gpu::parseGpuOption(gpuOption);
    if (!opts.ok()) return report("", opts.error());
    auto t0 = std::chrono::steady_clock::now();
    // The first frame's files decode on I/O threads (one per file, up to the cores) while EGL and
    // the driver start (~50 ms on llvmpipe), not after; a range keeps the threads for its
    // prefetching and writes. --no-io-threads: everything synchronous, for comparison.
    std::unique_ptr<imageio::AsyncIO> io;
    if (!seq.noAsyncIO) {
        std::vector<int> reads;
        for (const auto& step : plan->steps)
            if (g->nodes()[std::size_t(step.node)].type->name == "read") reads.push_back(step.node);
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
    std::optional<pixelmemory::Prefault> warm;
    if (softwareRasteriserLikely(*opts)) {
        std::size_t bytes = plan->peakLiveBytes;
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

    if (diskArgs.dir.empty())
        if (const char* env = std::getenv("GOUACHE_DISK_CACHE"); env && *env) diskArgs.dir = env;
    std::unique_ptr<DiskCache> disk;
    if (!diskArgs.dir.empty()) {
        auto d = DiskCache::open(diskArgs.dir, std::size_t(diskArgs.sizeMb * 1024 * 1024));
        if (!d.ok()) return report("", d.error());
        disk = std::move(*d);
        eo.diskCache = disk.get();
    }
    Evaluator ev(**backend, eo);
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
        if (!quiet) std::printf("skipped %d frame(s): outputs exist\n", sum.skipped);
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

int cmdValidate(const GraphOptions& go) {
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
        if (Status fits = fitsAnyDevice(*g, *rendered, go); !fits.ok())
            return report(go.graphPath + ": ", fits.error());
    }
    std::printf("%s: ok: %zu node(s), %zu will run, %zu unreachable\n", go.graphPath.c_str(), g->nodes().size(),
                plan->steps.size(), plan->skipped.size());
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

// What frames 2..N of a range do, as `render --frames` runs them: each frame planned with the
// result cache the frames before it left (CacheModel), so values that do not change with the frame
// come from the cache once computed, within the budget.
struct LaterFrames {
    std::size_t frames = 0;                // the whole list's length
    std::optional<Plan> second;            // the second frame's plan
    std::map<int, std::size_t> runs;       // graph node → on how many of frames 2..N it runs
    std::map<int, std::size_t> fromCache;  // graph node → on how many it is a cache skip
    std::size_t cachedBytes = 0;           // what the cache holds after the first frame
    std::size_t budget = 0;
    int peakLiveTextures = 0;  // the largest over frames 2..N
    std::size_t peakLiveBytes = 0;
};

Result<LaterFrames> planLaterFrames(const Graph& g, const Plan& first, const FrameList& frames,
                                    const PlanOptions& options, std::size_t budget) {
    LaterFrames later;
    later.frames = frames.size();
    later.budget = budget;
    if (frames.size() < 2) return later;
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
        cache.run(*plan);
        if (i == 1) later.second = std::move(*plan);
    }
    return later;
}

// Explains what a render would do, without a GPU.
int cmdPlan(const GraphOptions& go, bool json, const cli::FrameOptions& frameOptions, double cacheMb) {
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
    if (Status fits = fitsAnyDevice(*g, *plan, go); !fits.ok()) return report(go.graphPath + ": ", fits.error());
    auto later = planLaterFrames(*g, *plan, frames, planOptions, std::size_t(cacheMb * 1024 * 1024));
    if (!later.ok()) return report(go.graphPath + ": ", later.error());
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

nlohmann::ordered_json paramJson(const ParamValue& v) {
    return std::visit(
        [](const auto& x) {
            if constexpr (std::is_same_v<std::decay_t<decltype(x)>, JsonText>)
                return nlohmann::ordered_json::parse(x.text);
            else return nlohmann::ordered_json(x);
        },
        v);
}

// docs/nodes.md is this output; a test keeps the file in step with the schema.
int printNodesMarkdown(const std::vector<const NodeType*>& types) {
    auto cell = [](std::string s) {
        std::string out;
        for (char c : s) out += c == '|' ? std::string("\\|") : std::string(1, c);
        return out;
    };
    std::printf(
        "# Node reference\n\nGenerated from the node schema by `gouache nodes --markdown`; do not edit by hand.\n"
        "Tolerances bound |GPU − fp64 reference| ≤ tol · max(1, |ref|) per working format.\n");
    std::string family;
    for (const NodeType* t : types) {
        if (t->family != family) {
            family = t->family;
            std::printf("\n## %s\n", family.c_str());
        }
        std::printf("\n### `%s`\n\n%s\n\n", t->name.c_str(), t->description.c_str());
        if (!t->inputs.empty()) {
            std::printf("Inputs:\n");
            for (const auto& p : t->inputs)
                std::printf("- `%s`%s: %s\n", p.name.c_str(), p.optional ? " (optional)" : "", p.description.c_str());
            std::printf("\n");
        }
        std::printf("%s\n", t->outputs.empty() ? "Outputs: none (a sink: it writes files).\n" : "Outputs:");
        for (const auto& o : t->outputs) std::printf("- `%s`\n", o.c_str());
        if (!t->outputs.empty()) std::printf("\n");
        if (!t->params.empty()) {
            std::printf("| param | type | default | range | description |\n|---|---|---|---|---|\n");
            for (const auto& p : t->params) {
                std::string range;
                char b[64];
                if (p.min || p.max) {
                    std::string lo = p.min ? (std::snprintf(b, sizeof b, "%g", *p.min), std::string(b)) : "";
                    std::string hi = p.max ? (std::snprintf(b, sizeof b, "%g", *p.max), std::string(b)) : "";
                    range = "[" + lo + ", " + hi + "]";
                }
                for (std::size_t i = 0; i < p.enumValues.size(); ++i) range += (i ? ", " : "") + p.enumValues[i];
                std::printf("| `%s` | %s | `%s` | %s | %s |\n", p.name.c_str(), paramTypeName(p.type),
                            cell(paramValueToString(p.defaultValue)).c_str(), cell(range).c_str(),
                            cell(p.description).c_str());
            }
            std::printf("\n");
        }
        std::printf("Tolerance (max |GPU - fp64 reference| / max(1, |reference|)): %g (float), %g (half)%s.\n",
                    t->toleranceFloat, t->toleranceHalf,
                    t->toleranceNote.empty() ? "" : ("; " + t->toleranceNote).c_str());
    }
    return 0;
}

int cmdNodes(const std::string& only, bool json, bool markdown) {
    auto types = builtinNodes().all();
    std::erase_if(types, [&](const NodeType* t) { return !only.empty() && t->name != only; });
    if (types.empty())
        return report("",
                      Error(ErrorKind::Usage, "unknown node type '" + only + "'; run `gouache nodes` for the list"));
    if (markdown) return printNodesMarkdown(types);
    if (json) {
        nlohmann::ordered_json out = nlohmann::ordered_json::array();
        for (const NodeType* t : types) {
            nlohmann::ordered_json j;
            j["name"] = t->name;
            j["family"] = t->family;
            j["description"] = t->description;
            j["inputs"] = nlohmann::ordered_json::array();
            for (const auto& p : t->inputs)
                j["inputs"].push_back({{"name", p.name}, {"optional", p.optional}, {"description", p.description}});
            j["outputs"] = t->outputs;
            j["params"] = nlohmann::ordered_json::array();
            for (const auto& p : t->params) {
                nlohmann::ordered_json pj{
                    {"name", p.name}, {"type", paramTypeName(p.type)}, {"default", paramJson(p.defaultValue)}};
                if (p.min) pj["min"] = *p.min;
                if (p.max) pj["max"] = *p.max;
                if (!p.enumValues.empty()) pj["values"] = p.enumValues;
                pj["description"] = p.description;
                j["params"].push_back(pj);
            }
            j["tolerance"] = {{"float", t->toleranceFloat}, {"half", t->toleranceHalf}};
            if (!t->toleranceNote.empty()) j["tolerance"]["note"] = t->toleranceNote;
            out.push_back(j);
        }
        std::printf("%s\n", out.dump(2).c_str());
        return 0;
    }
    std::string family;
    for (const NodeType* t : types) {
        if (t->family != family) {
            family = t->family;
            std::printf("%s[%s]\n", family.empty() ? "" : "\n", family.c_str());
        }
        std::printf("%s — %s\n", t->name.c_str(), t->description.c_str());
        for (const auto& p : t->inputs)
            std::printf("  input  %-12s %s%s\n", p.name.c_str(), p.optional ? "(optional) " : "",
                        p.description.c_str());
        for (const auto& o : t->outputs) std::printf("  output %s\n", o.c_str());
        for (const auto& p : t->params) {
            std::string range;
            if (p.min || p.max) {
                auto num = [](double v) {
                    char b[32];
                    std::snprintf(b, sizeof b, "%g", v);
                    return std::string(b);
                };
                range = " [" + (p.min ? num(*p.min) : "") + ".." + (p.max ? num(*p.max) : "") + "]";
            }
            if (!p.enumValues.empty()) {
                range = " {";
                for (std::size_t i = 0; i < p.enumValues.size(); ++i) range += (i ? "|" : "") + p.enumValues[i];
                range += "}";
            }
            std::printf("  param  %-12s %-6s = %s%s — %s\n", p.name.c_str(), paramTypeName(p.type),
                        paramValueToString(p.defaultValue).c_str(), range.c_str(), p.description.c_str());
        }
        std::printf("  tolerance vs fp64 reference: %.2g (float), %.2g (half)%s\n", t->toleranceFloat, t->toleranceHalf,
                    t->toleranceNote.empty() ? "" : ("; " + t->toleranceNote).c_str());
    }
    return 0;
}

int cmdInfo(const std::string& gpuOption) {
    auto opts = gpu::parseGpuOption(gpuOption);
    if (!opts.ok()) return report("", opts.error());
    auto ctx = gpu::EglContext::create(*opts);
    if (!ctx.ok()) return report("", ctx.error());
    const auto& c = **ctx;
    std::printf("gouache %s\n", GOUACHE_VERSION);
    std::printf("EGL platform: %s%s\n", c.platform().c_str(),
                c.platform() == "device" ? (" (device " + std::to_string(c.deviceIndex()) + ")").c_str() : "");
    if (!c.selectionNote().empty()) std::printf("selection:    %s\n", c.selectionNote().c_str());
    if (!c.deviceInfo().empty()) std::printf("device:       %s\n", c.deviceInfo().c_str());
    std::printf("EGL:          %s (%s)\n", c.eglVersion().c_str(), c.eglVendor().c_str());
    std::printf("GL renderer:  %s\n", c.glRenderer().c_str());
    std::printf("GL version:   %s\n", c.glVersion().c_str());
    std::printf("GL vendor:    %s\n", c.glVendor().c_str());
    return 0;
}

}  // namespace

int run(int argc, char** argv);

int main(int argc, char** argv) {
    // A reader that goes away (`| head`) makes writes to stdout fail with EPIPE instead of
    // killing the process mid-render with its temporaries left behind.
    std::signal(SIGPIPE, SIG_IGN);
    return finishStdout(run(argc, argv));
}

int run(int argc, char** argv) {
    // render and batch touch hundreds of MiB of fresh memory (images, and the driver's textures,
    // which llvmpipe allocates with malloc and zeroes): on 4 KiB pages that first touch costs more
    // than the passes. glibc gives malloc'd memory transparent huge pages only when told at exec
    // time, so these two commands re-execute themselves once with glibc.malloc.hugetlb=1 (~4 ms).
    if (argc > 1 && (std::strcmp(argv[1], "render") == 0 || std::strcmp(argv[1], "batch") == 0))
        phases::reexecWithHugePages(argv);
    phases::markMain();             // first: the start-up phase is the time before this line
    cli::tuneAllocatorForFrames();  // before any thread (EGL, I/O threads): cli/Sequence.h
    // A file-size limit (ulimit -f, a farm's quota) makes writes past it fail with EFBIG, which
    // every encoder reports as a failed write (exit 6, temporary removed), instead of a signal
    // that kills the process mid-write and leaves the temporary behind.
    std::signal(SIGXFSZ, SIG_IGN);
    removeTemporariesOnSignals();  // SIGTERM, SIGINT, SIGHUP: temporaries removed, exit 8
    CLI::App app{"Gouache: a node-based compositing graph engine on the GPU (headless EGL + OpenGL)", "gouache"};
    app.footer(kExitCodes);
    app.set_version_flag("--version", std::string("gouache ") + GOUACHE_VERSION);
    app.require_subcommand(1);

    GraphOptions renderGraph, validateGraph, planGraph;
    bool planJson = false;
    std::string output, gpuOption = "auto", infoGpu = "auto", nodeType;
    double cacheMb = -1;  // not given
    bool stats = false, quiet = false, nodesJson = false, nodesMarkdown = false;

    auto* render = app.add_subcommand("render", "render a graph's outputs to files");
    addGraphOptions(render, renderGraph);
    addRoiOption(render, renderGraph);
    render
        ->add_option("-o,--output", output,
                     "output file: sets the path of the graph's one write node, or writes its first output")
        ->check(cli::NonEmpty);
    render->add_option("--gpu", gpuOption, "EGL platform: auto, surfaceless, device or device:N (or $GOUACHE_GPU)");
    render
        ->add_option("--cache-size", cacheMb,
                     "result cache budget in MiB (0: off; default 0 for one frame, 512 for a range)")
        ->check(cli::FiniteNonNegative);
    RenderSequenceArgs renderSeq;
    DiskCacheArgs diskArgs;
    render->add_option("--disk-cache", diskArgs.dir,
                       "persistent cache folder shared between processes (or $GOUACHE_DISK_CACHE): static values are "
                       "stored as EXR files and read back by later renders");
    render
        ->add_option("--disk-cache-size", diskArgs.sizeMb,
                     "disk cache budget in MiB, oldest files pruned first (0: no limit)")
        ->check(cli::FiniteNonNegative);
    render
        ->add_option("--frames", renderSeq.frames.frames, "frames in Nuke's syntax: 1-100, 1-100x2, 1,5,10-20, -10--5")
        ->check(cli::NonEmpty);
    render->add_option("--start", renderSeq.frames.start, "first frame (with --end; farm templates' #FRAME_START#)");
    render->add_option("--end", renderSeq.frames.end, "last frame, inclusive (with --start)");
    render->add_option("--step", renderSeq.frames.step, "frame step with --start/--end (default 1)");
    render->add_flag("--skip-existing", renderSeq.skipExisting,
                     "skip frames whose every output file exists and opens as an image (retried farm tasks)");
    render
        ->add_option("--progress", renderSeq.progress,
                     "bar (stderr), json (JSON lines on stdout) or none; default: bar on a terminal, else none")
        ->check(CLI::IsMember({"auto", "bar", "json", "none"}));
    render->add_flag("--no-io-threads", renderSeq.noAsyncIO, "read and write files on the GPU thread (for benchmarks)");
    render->add_flag("--stats", stats, "print skipped nodes, GPU time per pass and peak texture memory");
    render->add_flag("-q,--quiet", quiet, "print nothing on success");
    render->footer(kExitCodes);

    auto* validate = app.add_subcommand("validate", "check a graph (schema, links, cycles, sizes) without rendering");
    addGraphOptions(validate, validateGraph);
    validate->footer(kExitCodes);

    auto* planCmd = app.add_subcommand("plan", "explain what a render would run, skip, free and allocate (no GPU)");
    addGraphOptions(planCmd, planGraph);
    addRoiOption(planCmd, planGraph);
    planCmd->add_flag("--json", planJson, "the same as JSON");
    cli::FrameOptions planFrames;
    planCmd
        ->add_option("--frames", planFrames.frames,
                     "plan the first frame of this list (Nuke's syntax), then say what frames 2..N run again and "
                     "what comes from the result cache")
        ->check(cli::NonEmpty);
    planCmd->add_option("--start", planFrames.start, "first frame (with --end)");
    planCmd->add_option("--end", planFrames.end, "last frame, inclusive (with --start)");
    planCmd->add_option("--step", planFrames.step, "frame step with --start/--end (default 1)");
    double planCacheMb = -1;
    planCmd
        ->add_option(
            "--cache-size", planCacheMb,
            "the result cache budget render would have, in MiB (default as render: 0 for one frame, 512 for a range)")
        ->check(cli::FiniteNonNegative);
    planCmd->footer(kExitCodes);

    auto* nodes = app.add_subcommand("nodes", "list node types with their ports and params");
    nodes->add_option("TYPE", nodeType, "show only this type");
    nodes->add_flag("--json", nodesJson, "machine-readable schema");
    nodes->add_flag("--markdown", nodesMarkdown, "the reference page docs/nodes.md");

    cli::BatchArgs batchArgs;
    auto* batch =
        app.add_subcommand("batch", "render many graphs, or one graph's variants from a manifest, in one process");
    cli::addBatchOptions(batch, batchArgs);
    batch->footer(kExitCodes);

    cli::FarmArgs farmArgs;
    cli::addFarmCommands(app, farmArgs)->footer(kExitCodes);

    auto* info = app.add_subcommand("info", "show the EGL platform, device and OpenGL renderer in use");
    info->add_option("--gpu", infoGpu, "EGL platform: auto, surfaceless, device or device:N");
    info->footer(kExitCodes);

    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForAllHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        // CLI11 quotes the arguments it did not expect: a newline in one stays on this line.
        std::fprintf(stderr, "gouache: %s\n", printable(e.what()).c_str());
        std::fprintf(stderr, "gouache: run `gouache --help` or `gouache COMMAND --help`\n");
        return exitCodeFor(ErrorKind::Usage);
    }
    try {
        if (*render) return cmdRender(renderGraph, output, gpuOption, cacheMb, stats, quiet, renderSeq, diskArgs);
        if (*validate) return cmdValidate(validateGraph);
        if (*planCmd) return cmdPlan(planGraph, planJson, planFrames, planCacheMb);
        if (*nodes) return cmdNodes(nodeType, nodesJson, nodesMarkdown);
        if (*info) return cmdInfo(infoGpu);
        if (farmArgs.slurm && (*farmArgs.slurm || *farmArgs.opencue || *farmArgs.deadline))
            return cli::cmdFarm(farmArgs, [](const cli::FarmArgs& fa, std::optional<Graph>& g) {
                GraphOptions go;
                go.graphPath = fa.graph;
                go.sets = fa.sets;
                go.size = fa.size;
                go.format = fa.format;
                go.allowRead = fa.allowRead;  // refused now, not on the farm
                go.allowWrite = fa.allowWrite;
                if (int rc = loadGraph(go, g)) return rc;
                return fa.output.empty() ? 0 : applyOutput(*g, fa.output, fa.graph);
            });
        if (*batch)
            return cli::cmdBatch(batchArgs, [](const cli::BatchItem& item, std::optional<Graph>& g) {
                GraphOptions go;
                go.graphPath = item.graph;
                go.sets = item.sets;
                go.allowRead = item.allowRead;
                go.allowWrite = item.allowWrite;
                if (int rc = loadGraph(go, g)) return rc;
                return item.output.empty() ? 0 : applyOutput(*g, item.output, item.graph);
            });
    } catch (const std::exception& e) {
        return report("", Error(ErrorKind::Internal, std::string("unexpected: ") + e.what()));
    }
    return exitCodeFor(ErrorKind::Usage);
}
