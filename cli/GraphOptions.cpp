// The graph options of render, validate, plan, batch and farm: loading, --set, --size, --roi, -o.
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
#include "cli/Sequence.h"
#include "cli/Validators.h"
#include "core/AtomicFile.h"
#include "core/HostMemory.h"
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

namespace gouache::cli {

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

std::size_t memoryLimitOf(const GraphOptions& o) {
    return o.memoryLimit.empty() ? 0 : cli::parseByteSize(o.memoryLimit).value_or(0);
}

MemoryBudget textureBudget(const GraphOptions& o, const gpu::DeviceLimits* device, bool softwareLikely,
                           std::size_t hostExtras) {
    MemoryBudget b;
    if (const std::size_t given = memoryLimitOf(o)) {
        b.bytes = given;
        b.source = "--memory-limit " + o.memoryLimit;
        b.given = true;
        return b;
    }
    if (device && !device->hostMemoryTextures) {
        b.bytes = device->memoryBytes;
        b.source = device->memorySource;
        return b;
    }
    if (device ? device->hostMemoryTextures : softwareLikely) {
        const AvailableMemory host = hostMemoryAvailable();
        if (!host.known) return b;
        const double share = double(host.availableBytes) * kHostShareForTextures;
        b.bytes = share > double(hostExtras) ? std::size_t(share - double(hostExtras)) : 1;
        char text[160];
        std::snprintf(text, sizeof text, "%.0f%% of the %.1f GiB of ", 100.0 * kHostShareForTextures,
                      double(host.availableBytes) / double(1ull << 30));
        char less[96];
        std::snprintf(less, sizeof less, ", less %.0f MiB for the process and its file buffers",
                      double(hostExtras) / double(1 << 20));
        b.source = text + host.source + less;
    }
    return b;
}

gpu::DeviceLimits anyDeviceLimits() {
    gpu::DeviceLimits limits;
    limits.maxTextureSide = kLargestTextureSideOfAnyDevice;
    limits.sideSource = "any current GPU";
    return limits;
}

bool softwareRasteriserLikely(const gpu::EglOptions& o) {
    if (o.platform == gpu::EglOptions::Platform::Surfaceless) return true;
    std::error_code ec;
    if (std::filesystem::exists("/dev/nvidia0", ec)) return false;
    for (const auto& e : std::filesystem::directory_iterator("/dev/dri", ec))
        if (e.path().filename().string().rfind("renderD", 0) == 0) return false;
    return true;
}

// validate and plan start no device: a plan is held to the largest texture of any GPU and to
// --memory-limit when given (render holds it to the device's own limits too).
Status fitsAnyDevice(const Graph& g, const Plan& plan, const GraphOptions& o, bool regionSized) {
    gpu::DeviceLimits limits = anyDeviceLimits();
    limits.memoryBytes = memoryLimitOf(o);
    limits.memorySource = "--memory-limit " + o.memoryLimit;
    return checkPlanFits(g, plan, limits, regionSized);
}

std::string withoutAdvice(const Error& e) {
    const std::size_t advice = e.message.rfind("; ");
    return advice == std::string::npos ? e.message : e.message.substr(0, advice);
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
// are not written. The regions of graph/PlanBuilder.cpp then compute only what the rect needs.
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
        // Problems without a pointer (syntax, unreadable file) mostly start with the file name;
        // the rest (a top level that is not an object) get it here.
        for (const auto& p : load.problems)
            if (p.where.empty())
                std::fprintf(stderr, "gouache: %s%s\n",
                             p.message.rfind(o.graphPath + ":", 0) == 0 ? "" : (o.graphPath + ": ").c_str(),
                             printable(p.message).c_str());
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

}  // namespace gouache::cli
