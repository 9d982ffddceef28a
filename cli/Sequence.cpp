#include "cli/Sequence.h"

#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/FramePattern.h"
#include "core/ImageFile.h"
#include "core/Phases.h"
#include "nodes/imageio/AsyncIO.h"

namespace gouache::cli {

namespace fs = std::filesystem;

ProgressMode parseProgress(const std::string& text) {
    if (text == "bar") return ProgressMode::Bar;
    if (text == "json") return ProgressMode::Json;
    if (text == "none") return ProgressMode::None;
    return isatty(STDERR_FILENO) ? ProgressMode::Bar : ProgressMode::None;
}

Result<std::optional<FrameList>> framesFromOptions(const FrameOptions& o) {
    if (!o.frames.empty() && (o.start || o.end))
        return Error(ErrorKind::Usage, "give either --frames or --start/--end, not both");
    if (!o.frames.empty()) {
        auto list = parseFrameRanges(o.frames);
        if (!list.ok()) return list.error();
        return std::optional<FrameList>(std::move(*list));
    }
    if (o.start.has_value() != o.end.has_value())
        return Error(ErrorKind::Usage,
                     std::string("--start and --end go together (") + (o.start ? "--end" : "--start") + " is missing)");
    if (o.start) {
        auto list = frameRangeFromStartEnd(*o.start, *o.end, o.step);
        if (!list.ok()) return list.error();
        return std::optional<FrameList>(std::move(*list));
    }
    if (o.step != 1) return Error(ErrorKind::Usage, "--step needs --start and --end");
    return std::optional<FrameList>();
}

std::vector<int> outputWriteNodes(const Graph& g) {
    std::vector<int> out;
    for (const auto& o : g.effectiveOutputs()) {
        int i = g.indexOf(o.node);
        // Every file-writing sink: its path gets the frame-pattern check, --skip-existing and
        // the "wrote" lines.
        if (i >= 0 && (g.nodes()[i].type->name == "write" || g.nodes()[i].type->name == "write_layers") &&
            std::find(out.begin(), out.end(), i) == out.end())
            out.push_back(i);
    }
    return out;
}

Status checkOutputPatterns(const Graph& g, const FrameList& frames, bool fromDashO) {
    if (frames.size() < 2) return {};
    for (int i : outputWriteNodes(g)) {
        const Node& n = g.nodes()[i];
        const std::string& path = n.paramSet(frames.frames[0]).getString("path");
        if (hasFramePattern(path)) continue;
        std::string who = fromDashO ? "-o " + path : "node '" + n.id + "': path '" + path + "'";
        return Error(ErrorKind::Usage, who + " has no frame pattern but " + describeFrames(frames) +
                                           " are rendered (each would overwrite the same file); use #### or %04d, "
                                           "e.g. out.####.exr");
    }
    return {};
}

// Prints each line of a (possibly multi-line) message with a prefix ("gouache: " first); returns
// the exit code for its kind. Every command reports through it.
int reportError(const std::string& prefix, const Error& e) {
    std::size_t start = 0;
    const std::string& m = e.message;
    do {
        std::size_t end = m.find('\n', start);
        std::string line = m.substr(start, end == std::string::npos ? std::string::npos : end - start);
        std::fprintf(stderr, "gouache: %s%s\n", prefix.c_str(), printable(line).c_str());
        start = end == std::string::npos ? m.size() : end + 1;
    } while (start < m.size());
    return exitCodeFor(e.kind);
}

int worstExitCode(const std::vector<Error>& errors) {
    static const ErrorKind order[] = {ErrorKind::Internal,     ErrorKind::Gpu,       ErrorKind::Execution,
                                      ErrorKind::Write,        ErrorKind::Forbidden, ErrorKind::Input,
                                      ErrorKind::InvalidGraph, ErrorKind::Usage};
    for (ErrorKind k : order)
        for (const auto& e : errors)
            if (e.kind == k) return exitCodeFor(k);
    return 0;
}

namespace {

using Clock = std::chrono::steady_clock;

GraphSettings atFrame(const Graph& g, int frame) {
    GraphSettings s = g.settings();
    s.frame = frame;
    return s;
}

// Every output file of the frame exists and opens as an image (outputs are written atomically,
// so a file that is there and has a valid header was written completely).
bool outputsExist(const Graph& g, const std::vector<int>& writes, int frame, std::vector<std::string>& paths,
                  std::size_t bandAboveFloats = std::size_t(64) << 20) {
    paths.clear();
    if (writes.empty()) return false;
    GraphSettings s = atFrame(g, frame);
    for (int i : writes) {
        std::string path = imageio::nodeFilePath(g.nodes()[i].paramSet(frame), s, g.baseDir());
        std::error_code ec;
        if (!fs::is_regular_file(path, ec)) return false;
        // Complete, not merely present: every part decodes (a file cut short by a crash or a full
        // disk under someone else's writer has a good header and missing pixels).
        std::string err;
        auto in = imagefile::openImage(path, err);
        if (!in) return false;
        for (std::size_t p = 0; p < in->parts().size(); ++p) {
            const imagefile::ImagePart& part = in->parts()[p];
            if (part.deep || part.channels.empty()) return false;
            const int nch = int(part.channels.size());
            // A large image in bands of rows where the reader reads rows (an EXR): a 32k² tiled
            // render's file is checked without 16 GiB of floats. Smaller ones are read whole (the
            // EXR reader's fast path decodes on every core).
            constexpr int kBand = 256;
            const std::size_t floats = std::size_t(part.width) * std::size_t(part.height) * std::size_t(nch);
            bool banded = floats > bandAboveFloats;
            std::vector<float> band(banded ? std::size_t(part.width) * std::size_t(kBand) * std::size_t(nch) : 0);
            for (int y = 0; y < part.height && banded; y += kBand) {
                if (in->readRows(int(p), 0, nch, y, std::min(part.height, y + kBand), band.data())) continue;
                if (!in->error().empty()) return false;  // a chunk that does not decode
                banded = false;                          // the reader has no rows: whole
            }
            if (banded) continue;
            std::vector<float> pixels(floats);
            if (!in->read(int(p), 0, nch, imagefile::PixelType::Float, pixels.data())) return false;
        }
        paths.push_back(path);
    }
    return true;
}

// Read nodes whose path names a frame pattern (candidates for prefetching).
std::vector<int> sequenceReads(const Graph& g) {
    std::vector<int> out;
    for (std::size_t i = 0; i < g.nodes().size(); ++i)
        if (g.nodes()[i].type->name == "read" && hasFramePattern(g.nodes()[i].paramSet().getString("path")))
            out.push_back(int(i));
    return out;
}

}  // namespace

// FrameProgress's state (cli/Sequence.h).
class ProgressImpl {
public:
    ProgressImpl(ProgressMode mode, std::size_t total, std::string item)
        : mode_(mode), total_(total), item_(std::move(item)), t0_(Clock::now()) {}

    double elapsed() const { return std::chrono::duration<double>(Clock::now() - t0_).count(); }

    // One frame finished (rendered or skipped); `nodes`/`paths`: its write nodes and files.
    void frame(int frame, const char* status, const std::vector<std::string>& nodes,
               const std::vector<std::string>& paths, double frameSeconds) {
        ++done_;
        if (std::string(status) == "rendered") renderSeconds_ += frameSeconds, ++rendered_;
        const double el = elapsed();
        // Skipped frames cost nothing: the estimate uses the time of rendered ones.
        const double per = rendered_ ? renderSeconds_ / rendered_ : 0.0;
        const double eta = per * double(total_ - done_);
        if (mode_ == ProgressMode::Json) {
            std::size_t n = std::max<std::size_t>(nodes.size(), 1);
            for (std::size_t i = 0; i < n; ++i) {
                nlohmann::ordered_json j;
                j["event"] = "frame";
                if (!item_.empty()) j["item"] = item_;
                j["frame"] = frame;
                j["node"] = i < nodes.size() ? nlohmann::ordered_json(nodes[i]) : nlohmann::ordered_json(nullptr);
                j["path"] = i < paths.size() ? nlohmann::ordered_json(paths[i]) : nlohmann::ordered_json(nullptr);
                j["status"] = status;
                j["done"] = done_;
                j["total"] = total_;
                j["frame_seconds"] = round3(frameSeconds);
                j["elapsed"] = round3(el);
                j["eta"] = round3(eta);
                std::printf("%s\n", j.dump().c_str());
            }
            std::fflush(stdout);
        } else if (mode_ == ProgressMode::Bar) {
            const int width = 30;
            int fill = total_ ? int(double(done_) / double(total_) * width) : width;
            std::fprintf(stderr, "\r%s[%.*s%*s] %zu/%zu frame %d  %.1fs elapsed, eta %.1fs   ",
                         item_.empty() ? "" : (item_ + " ").c_str(), fill, "##############################",
                         width - fill, "", done_, total_, frame, el, eta);
            if (done_ == total_) std::fprintf(stderr, "\n");
            std::fflush(stderr);
        }
    }
    // A bar only: the tiles of the frame under way (render --tile).
    void tile(int frame, std::size_t done, std::size_t total) {
        if (mode_ != ProgressMode::Bar || !total) return;
        const int width = 30;
        const int fill =
            int((double(done_) + double(done) / double(total)) / double(std::max<std::size_t>(total_, 1)) * width);
        std::fprintf(stderr, "\r%s[%.*s%*s] %zu/%zu frame %d tile %zu/%zu  %.1fs elapsed   ",
                     item_.empty() ? "" : (item_ + " ").c_str(), fill, "##############################", width - fill,
                     "", done_, total_, frame, done, total, elapsed());
        std::fflush(stderr);
    }
    void end(const SequenceSummary& s) {
        if (mode_ == ProgressMode::Bar && done_ != total_) std::fprintf(stderr, "\n");
        if (mode_ != ProgressMode::Json) return;
        nlohmann::ordered_json j;
        j["event"] = "end";
        if (!item_.empty()) j["item"] = item_;
        j["rendered"] = s.rendered;
        j["skipped"] = s.skipped;
        j["failed"] = !s.errors.empty();
        j["exit_code"] = worstExitCode(s.errors);
        j["elapsed"] = round3(elapsed());
        if (!s.errors.empty()) j["error"] = s.errors.front().message;
        // Where the process's time went so far (core/Phases.h), in seconds.
        const PhaseTotals t = phases::snapshot();
        nlohmann::ordered_json ph, bg;
        for (int i = 0; i < int(Phase::Count); ++i) {
            ph[phaseName(Phase(i))] = std::round(t.mainThread[i] * 1e6) / 1e6;
            if (t.background[i] > 0) bg[phaseName(Phase(i))] = std::round(t.background[i] * 1e6) / 1e6;
        }
        ph["unaccounted"] = std::round(t.unaccounted() * 1e6) / 1e6;
        ph["wall"] = std::round(t.wall * 1e6) / 1e6;
        j["phases"] = ph;
        if (!bg.empty()) j["io_thread_phases"] = bg;
        std::printf("%s\n", j.dump().c_str());
        std::fflush(stdout);
    }

private:
    static double round3(double v) { return std::round(v * 1000.0) / 1000.0; }
    ProgressMode mode_;
    std::size_t total_, done_ = 0;
    int rendered_ = 0;
    double renderSeconds_ = 0;
    std::string item_;
    Clock::time_point t0_;
};

FrameProgress::FrameProgress(ProgressMode mode, std::size_t frames, std::string item)
    : impl_(std::make_unique<ProgressImpl>(mode, frames, std::move(item))) {}
FrameProgress::~FrameProgress() = default;
double FrameProgress::elapsed() const { return impl_->elapsed(); }
void FrameProgress::frame(int frame, const char* status, const std::vector<std::string>& nodes,
                          const std::vector<std::string>& paths, double frameSeconds) {
    impl_->frame(frame, status, nodes, paths, frameSeconds);
}
void FrameProgress::tile(int frame, std::size_t done, std::size_t total) { impl_->tile(frame, done, total); }
void FrameProgress::end(const SequenceSummary& s) { impl_->end(s); }

bool outputFilesComplete(const Graph& g, const std::vector<int>& writes, int frame, std::vector<std::string>& paths,
                         std::size_t bandAboveFloats) {
    return outputsExist(g, writes, frame, paths, bandAboveFloats);
}

void tuneAllocatorForFrames() {
    // Frame-sized buffers (33 MB for 1080p RGBA float: the decoded read, the download, OIIO's
    // half conversion) are above glibc's largest mmap threshold (32 MB), so each one would be
    // mmapped and unmapped again every frame, and every frame would pay the page faults and the
    // kernel's zeroing of fresh pages (a third of a frame's CPU time, measured with perf). Served
    // from the heap and kept there, they are reused from frame to frame. One arena: the I/O
    // threads allocate frames that other threads free, and a per-thread arena (at most 64 MB,
    // two frames) would map and unmap a fresh heap for them every frame instead. The arena
    // limit only holds for threads started afterwards, hence "before any thread".
    mallopt(M_MMAP_MAX, 0);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    mallopt(M_ARENA_MAX, 1);
}

void releaseFreedHeap() { malloc_trim(0); }

SequenceSummary renderSequence(Graph& g, Evaluator& ev, const EvaluateFn& evaluate, const SequenceOptions& o) {
    SequenceSummary sum;
    FrameProgress progress(o.progress, o.frames.size(), o.item);
    const std::vector<int> writes = outputWriteNodes(g);
    std::vector<std::string> writeIds;
    for (int i : writes) writeIds.push_back(g.nodes()[i].id);
    // "wrote" lines: always for one frame; with a bar or JSON the progress says it instead.
    const bool printWrites = !o.quiet && (o.frames.size() == 1 || o.progress == ProgressMode::None);

    std::unique_ptr<imageio::AsyncIO> owned;
    // One frame has nothing to overlap with: plain synchronous I/O, errors in order.
    if (!o.io && o.asyncIO && o.frames.size() > 1) owned = std::make_unique<imageio::AsyncIO>();
    imageio::AsyncIO* io = o.io ? o.io : owned.get();
    Loan<imageio::AsyncIO> loan(ev.services(), io);
    std::vector<int> reads = sequenceReads(g);

    const auto& frames = o.frames.frames;
    std::vector<std::string> paths;
    for (std::size_t i = 0; i < frames.size(); ++i) {
        const int frame = frames[i];
        auto t0 = Clock::now();
        if (o.skipExisting && outputsExist(g, writes, frame, paths)) {
            ++sum.skipped;
            if (!o.quiet && o.progress == ProgressMode::None)
                std::printf("skipped frame %d: its output%s exist%s\n", frame, paths.size() == 1 ? "" : "s",
                            paths.size() == 1 ? "s" : "");
            progress.frame(frame, "skipped", writeIds, paths, 0.0);
            continue;
        }
        g.settings().frame = frame;
        // Decode the next frame's files while this one is on the GPU.
        if (io && i + 1 < frames.size() && !reads.empty()) io->prefetch(g, reads, atFrame(g, frames[i + 1]));
        Status st = evaluate(g);
        if (io) io->discardFrame(frame);
        if (!st.ok()) {
            sum.errors.push_back(Error(st.error().kind, "frame " + std::to_string(frame) + ": " + st.error().message));
            break;
        }
        // Prefetch only what the plan actually reads.
        if (const Plan* plan = ev.lastPlan()) {
            std::vector<int> used;
            for (const auto& step : plan->steps)
                if (std::find(reads.begin(), reads.end(), step.node) != reads.end()) used.push_back(step.node);
            reads = std::move(used);
        }
        ++sum.rendered;
        paths.clear();
        GraphSettings s = atFrame(g, frame);
        for (int w : writes) paths.push_back(imageio::nodeFilePath(g.nodes()[w].paramSet(frame), s, g.baseDir()));
        if (printWrites)
            for (const auto& p : paths) std::printf("wrote %s\n", p.c_str());
        progress.frame(frame, "rendered", writeIds, paths, std::chrono::duration<double>(Clock::now() - t0).count());
        if (io) {
            // Stop at the first failed write: later frames would most likely fail the same way.
            auto errs = io->takeWriteErrors();
            if (!errs.empty()) {
                sum.errors.insert(sum.errors.end(), errs.begin(), errs.end());
                break;
            }
        }
    }
    if (io) {
        auto errs = io->drain();
        sum.errors.insert(sum.errors.end(), errs.begin(), errs.end());
    }
    sum.seconds = progress.elapsed();
    progress.end(sum);
    return sum;
}

}  // namespace gouache::cli
