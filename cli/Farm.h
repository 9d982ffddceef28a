// `gouache farm`: render a frame range on a render farm, each task running `gouache render` on a
// chunk of frames with --skip-existing (a retried task redoes only what is missing) and
// --progress json (the farm's log shows per-frame progress).
//
//   gouache farm slurm GRAPH --frames 1-1000 --chunk 10 [-o out.####.exr] [--submit]
//       writes an sbatch job-array script: array index i renders chunk i (frames i·N … i·N+N−1
//       of the list, in its order), so a failed chunk is retried with `sbatch --array=i SCRIPT`.
//       With --submit it runs `sbatch SCRIPT` and prints the job id.
//   gouache farm opencue GRAPH [-o ...]     prints the layer command (#FRAME_START# / #FRAME_END#)
//   gouache farm deadline GRAPH [-o ...]    prints the CommandLine job's executable and arguments
//                                           (<STARTFRAME> / <ENDFRAME>)
//
// The graph is loaded and checked (with --set/-o applied) before anything is written, so a typo
// fails here with the usual exit codes instead of in a thousand farm tasks. Paths in the generated
// commands are absolute (farm nodes start elsewhere); the task's exit code is gouache's.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/FrameRange.h"
#include "graph/Graph.h"

namespace gouache::cli {

struct FarmArgs {
    CLI::App* slurm = nullptr;
    CLI::App* opencue = nullptr;
    CLI::App* deadline = nullptr;
    std::string graph;
    std::string frames;  // Nuke syntax (slurm)
    int chunk = 10;
    std::string output;  // -o
    std::vector<std::string> sets;
    std::string size, format, gpu;
    std::vector<std::string> allowRead, allowWrite;  // the sandbox, checked now and passed to every task
    std::string partition, jobName = "gouache", logDir, gouache, script, time;
    bool submit = false;
    // Slurm resources (cmdSlurm): --mem from the plan unless given; --memory-limit also goes to
    // every task's render; --gres (default gpu:1 with --gpu device...); --cpus-per-task.
    std::string mem, memoryLimit, gres, account, qos, dependency;
    int cpusPerTask = 0;                   // 0: 2 on the EGL device platform, 4 on a software rasteriser
    std::vector<std::string> sbatchLines;  // extra #SBATCH lines, e.g. "--exclusive"
};

// What `farm slurm` asks Slurm for, per array task.
struct SlurmResources {
    std::size_t memBytes = 0;  // #SBATCH --mem (0: no line)
    std::string memWhy;        // how it was sized (a comment in the script)
    std::string gres;          // #SBATCH --gres ("" : none)
    int cpusPerTask = 1;
    bool softwareRasteriser = true;  // the tasks render on llvmpipe: LP_NUM_THREADS follows the CPUs
};
// The margin --mem adds to the plan's estimate (cli/RangePlan.h estimateHostMemory): ×1.2, then
// rounded up to a multiple of 64 MiB.
inline constexpr double kSlurmMemMargin = 1.2;
std::size_t slurmMemWithMargin(std::size_t estimate);

// Adds `farm` and its subcommands slurm, opencue, deadline to the app; returns `farm`.
CLI::App* addFarmCommands(CLI::App& app, FarmArgs& args);

// Loads the graph with the args' overrides and -o applied (main.cpp's loadGraph + applyOutput);
// prints its problems and returns an exit code (0: ok).
using FarmLoader = std::function<int(const FarmArgs& args, std::optional<Graph>& out)>;
int cmdFarm(const FarmArgs& args, const FarmLoader& load);

// Pieces of the Slurm script, public for the tests.
// The list cut into consecutive chunks of at most `chunk` frames, in the list's order.
std::vector<std::vector<int>> chunkFrames(const FrameList& list, int chunk);
// Frames as compact Nuke syntax that parseFrameRanges reads back as the same list:
// {1,2,3,4} → "1-4", {1,3,5} → "1-5x2", {10,9,8} → "10-8", {-3,-2} → "-3--2", {1,5} → "1,5".
std::string nukeFrames(const std::vector<int>& frames);
// A word for the shell: 'text' with embedded quotes escaped.
std::string shellQuote(const std::string& text);

}  // namespace gouache::cli
