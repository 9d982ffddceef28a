// What the `gouache` subcommands share (cli/main.cpp dispatches): the graph options every
// command that reads a graph takes, their loading, the exit codes, and the commands themselves
// (cli/Render.cpp, cli/PlanCommand.cpp, cli/NodesCommand.cpp; batch and farm in their own files).
#pragma once

#include <CLI/CLI.hpp>

#include <optional>
#include <string>
#include <vector>

#include "cli/Sequence.h"
#include "core/Rect.h"
#include "core/Result.h"
#include "gpu/EglContext.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache::cli {

inline constexpr const char* kExitCodes = R"(Exit codes:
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

// Each line of a (possibly multi-line) message with a prefix; the exit code (cli/Sequence.h).
int report(const std::string& prefix, const Error& e);

// What every command prints to stdout (a plan, a job script, node docs, progress) is an output
// like a file: a write that failed (a full disk, a closed pipe) is exit 6 with a line saying so,
// never a silent exit 0. Returns the exit code to leave with.
int finishStdout(int rc);

std::size_t memoryLimitOf(const GraphOptions& o);

// The texture memory render sizes its tiles to (and tiles a frame beyond it without --tile):
// --memory-limit when given; else what the device reports (NVIDIA's video memory); on a software
// rasteriser, whose textures are host memory, kHostShareForTextures of the host's available
// memory (its cgroup's limit included: Slurm's --mem) less `hostExtras`, what the process needs
// besides textures (its baseline, readbacks, file staging). `device`: the started device's
// limits, or null before one starts (softwareLikely then says whether it will be a software
// rasteriser). bytes 0: not known; a host with nothing left gives 1.
struct MemoryBudget {
    std::size_t bytes = 0;
    std::string source;  // "--memory-limit 2GiB", "90% of the 22.9 GiB of the host's available memory, less …"
    bool given = false;  // from --memory-limit
};
inline constexpr double kHostShareForTextures = 0.9;
MemoryBudget textureBudget(const GraphOptions& o, const gpu::DeviceLimits* device, bool softwareLikely,
                           std::size_t hostExtras);

// Any current GPU's limits, for commands that start none: the largest texture side (32768).
gpu::DeviceLimits anyDeviceLimits();

// Whether passes will run on the CPU (Mesa's llvmpipe): no render node or NVIDIA device to be
// found, or the surfaceless platform asked for.
bool softwareRasteriserLikely(const gpu::EglOptions& o);

// validate and plan start no device: a plan is held to the largest texture of any GPU and to
// --memory-limit when given (render holds it to the device's own limits too).
// regionSized: held to the plan's regions (EvaluatorOptions::regionSizedValues: render --roi).
Status fitsAnyDevice(const Graph& g, const Plan& plan, const GraphOptions& o, bool regionSized = false);

// checkPlanFits' line without its advice ("; lower the size …"): what the plan needs, for a
// line that goes on to say that render tiles it.
std::string withoutAdvice(const Error& e);

void addRoiOption(CLI::App* cmd, GraphOptions& o);

// --roi: a crop node in front of every input of every write and write_layers node (each then
// writes the w×h rect; an EXR records where it sits: data window at x, y in a display window of
// the full frame's size), and the rect as the plan's region of interest for requested values that
// are not written. The regions of graph/PlanBuilder.cpp then compute only what the rect needs.
int applyRoi(Graph& g, const std::string& roi, const std::string& graphPath, std::optional<Rect>& out);

void addGraphOptions(CLI::App* cmd, GraphOptions& o);

// Loads the graph and applies the command-line overrides; prints problems and returns an exit code.
int loadGraph(const GraphOptions& o, std::optional<Graph>& out);

// -o: the one write node's path, or a new write node on the first output when there is none.
int applyOutput(Graph& g, const std::string& output, const std::string& graphPath);

// Sequence options of `render` (cli/Sequence.h).
struct RenderSequenceArgs {
    cli::FrameOptions frames;
    std::string tile;  // --tile WxH|auto: tiled evaluation into tiled EXRs (cli/TiledRender.h)
    bool skipExisting = false;
    std::string progress = "auto";
    bool noAsyncIO = false;
};

// --disk-cache DIR (or $GOUACHE_DISK_CACHE) and its budget (graph/DiskCache.h).
struct DiskCacheArgs {
    std::string dir;
    double sizeMb = 0;  // 0: no limit
};

// --report FILE and --dot FILE (cli/Report.h): written after the last frame, from its plan and timings.
struct RenderReportArgs {
    std::string report, dot;
    std::string commandLine;  // as the report shows it
};

int cmdRender(const GraphOptions& go, const std::string& output, const std::string& gpuOption, double cacheMb,
              bool stats, bool quiet, const RenderSequenceArgs& seq, DiskCacheArgs diskArgs = {},
              const RenderReportArgs& reportArgs = {});

int cmdValidate(const GraphOptions& go);

// Explains what a render would do, without a GPU.
// tile: --tile WxH or auto (sized to --memory-limit); "" : no tiles (graph/Tiling.h).
int cmdPlan(const GraphOptions& go, bool json, const cli::FrameOptions& frameOptions, double cacheMb, bool dot = false,
            const std::string& tile = "");

int cmdNodes(const std::string& only, bool json, bool markdown);

int cmdInfo(const std::string& gpuOption);

}  // namespace gouache::cli
