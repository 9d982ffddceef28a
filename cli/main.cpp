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
#include "cli/Commands.h"
#include "cli/Farm.h"
#include "cli/Report.h"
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
using namespace gouache::cli;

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
    render
        ->add_option("--tile", renderSeq.tile,
                     "render in tiles of WxH (auto: the largest whose peak fits --memory-limit, else the device's "
                     "memory or 90% of the host's on a software rasteriser) with textures sized to their regions, into "
                     "tiled EXRs or TIFFs written as tiles finish. Without --tile a frame that does not fit is tiled "
                     "auto when every output is an EXR or TIFF; off: never tile (refuse it)")
        ->check(cli::NonEmpty);
    render->add_flag("--stats", stats, "print skipped nodes, GPU time per pass and peak texture memory");
    render->add_flag("-q,--quiet", quiet, "print nothing on success");
    RenderReportArgs reportArgs;
    render
        ->add_option("--report", reportArgs.report,
                     "write one self-contained HTML page: the graph's picture, a thumbnail of every value, GPU time "
                     "and memory per node, what was skipped and why, tolerances, the command line")
        ->check(cli::NonEmpty);
    render
        ->add_option("--dot", reportArgs.dot,
                     "write the plan as Graphviz DOT with the GPU time of each node (plan --dot)")
        ->check(cli::NonEmpty);
    render->footer(kExitCodes);

    auto* validate = app.add_subcommand("validate", "check a graph (schema, links, cycles, sizes) without rendering");
    addGraphOptions(validate, validateGraph);
    validate->footer(kExitCodes);

    auto* planCmd = app.add_subcommand("plan", "explain what a render would run, skip, free and allocate (no GPU)");
    addGraphOptions(planCmd, planGraph);
    addRoiOption(planCmd, planGraph);
    planCmd->add_flag("--json", planJson, "the same as JSON");
    bool planDot = false;
    std::string planTile;
    planCmd
        ->add_option("--tile", planTile,
                     "plan the output in tiles of WxH (auto: the largest whose peak fits --memory-limit): the grid, "
                     "halo overhead and peak memory per tile with region-sized textures. Without --tile a frame that "
                     "does not fit is planned as render tiles it; off: never tile (refuse it)")
        ->check(cli::NonEmpty);
    planCmd->add_flag("--dot", planDot,
                      "the plan as a Graphviz DOT picture on stdout: types, set params, sizes, links by port, fused "
                      "units as clusters, skipped nodes greyed with the reason (draw it with dot -Tsvg)");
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
        if (*render) {
            reportArgs.commandLine = shellCommandLine(argc, argv);
            return cmdRender(renderGraph, output, gpuOption, cacheMb, stats, quiet, renderSeq, diskArgs, reportArgs);
        }
        if (*validate) return cmdValidate(validateGraph);
        if (*planCmd) return cmdPlan(planGraph, planJson, planFrames, planCacheMb, planDot, planTile);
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
