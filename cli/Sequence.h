// Rendering a graph over a frame range in one process: one GPU context, one evaluator (compiled
// programs and cached static branches stay warm), frame patterns in read/write paths expanded
// at each frame, file I/O on worker threads (nodes/imageio/AsyncIO.h), --skip-existing and
// --progress. Used by `gouache render` and `gouache batch`.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/FrameRange.h"
#include "core/Result.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"

namespace gouache::imageio {
class AsyncIO;
}

namespace gouache::cli {

enum class ProgressMode { None, Bar, Json };
// "bar", "json", "none", or "auto" (a bar when stderr is a terminal, else none).
ProgressMode parseProgress(const std::string& text);

// Result cache budget for sequences when --cache-size is not given: static branches (a
// background plate, a grade of a still) are computed once for the whole range.
inline constexpr double kSequenceCacheMiB = 512;
// The result cache budget in MiB: --cache-size where given (≥ 0), else off for one frame and
// kSequenceCacheMiB for a range.
inline double cacheBudgetMiB(double given, std::size_t frames) {
    return given >= 0 ? given : frames > 1 ? kSequenceCacheMiB : 0;
}

struct FrameOptions {
    std::string frames;                      // --frames, Nuke syntax
    std::optional<std::int64_t> start, end;  // --start/--end
    std::int64_t step = 1;                   // --step (with --start/--end)
    bool given() const { return !frames.empty() || start || end; }
};
// The list from --frames or --start/--end (Usage errors); nullopt when neither was given.
Result<std::optional<FrameList>> framesFromOptions(const FrameOptions& options);

// Indices of the write nodes among the graph's effective outputs.
std::vector<int> outputWriteNodes(const Graph& graph);
// --skip-existing's test: every write's file of the frame exists and decodes; `paths` gets
// them. Images of more than bandAboveFloats values are read in bands of rows where the reader
// reads rows (EXR), so a huge file is checked in little memory.
bool outputFilesComplete(const Graph& graph, const std::vector<int>& writes, int frame, std::vector<std::string>& paths,
                         std::size_t bandAboveFloats = std::size_t(64) << 20);
// A render of several frames whose write path has no frame pattern would overwrite one file:
// a Usage error naming the node (or -o) and the path.
Status checkOutputPatterns(const Graph& graph, const FrameList& frames, bool fromDashO);

struct SequenceOptions {
    FrameList frames;  // at least one frame
    bool skipExisting = false;
    ProgressMode progress = ProgressMode::None;
    bool asyncIO = true;  // worker threads for reads and writes
    bool quiet = false;   // no "wrote ..." lines
    std::string item;     // batch item label for messages and JSON lines ("" for render)
    // The I/O threads to use, already started (render starts them before the GPU, to decode the
    // first frame's files while EGL initialises); null: renderSequence makes its own for a range.
    imageio::AsyncIO* io = nullptr;
};

struct SequenceSummary {
    int rendered = 0;
    int skipped = 0;
    double seconds = 0;
    std::vector<Error> errors;  // the first failed frame's error, and every failed write
};

// The progress of a render (renderSequence's, and render --tile's): per frame a bar on stderr or
// one JSON line per write node on stdout ({"event": "frame", ...}), then {"event": "end", ...}
// with the phases; the bar also moves with the tiles of a tiled frame.
class ProgressImpl;
class FrameProgress {
public:
    FrameProgress(ProgressMode mode, std::size_t frames, std::string item = "");
    ~FrameProgress();
    double elapsed() const;
    // One frame finished ("rendered" or "skipped"); `nodes`/`paths`: its write nodes and files.
    void frame(int frame, const char* status, const std::vector<std::string>& nodes,
               const std::vector<std::string>& paths, double frameSeconds);
    void tile(int frame, std::size_t done, std::size_t total);  // the bar only
    void end(const SequenceSummary& s);

private:
    std::unique_ptr<ProgressImpl> impl_;
};

// Renders `graph` at each frame (graph.settings().frame is set before each evaluation) with
// `evaluate` (normally ev.evaluate(graph)); waits for every queued write before returning.
using EvaluateFn = std::function<Status(const Graph&)>;
// Sets glibc's allocator up for frame-sized buffers (kept in one heap and reused, never mapped
// per frame). Call first thing in main, before any thread starts.
void tuneAllocatorForFrames();
// Gives the heap's free memory back to the system (the trim threshold above keeps it otherwise):
// after an untiled render's buffers go, before a tiled one that must stay small.
void releaseFreedHeap();

SequenceSummary renderSequence(Graph& graph, Evaluator& ev, const EvaluateFn& evaluate, const SequenceOptions& options);

// Prints a possibly multi-line error as "gouache: <prefix><line>" lines; returns its exit code.
int reportError(const std::string& prefix, const Error& error);
// The exit code for several failures: the most severe kind (internal, GPU init, GPU execution,
// write, input, invalid graph, usage — in that order).
int worstExitCode(const std::vector<Error>& errors);

}  // namespace gouache::cli
