// `gouache render GRAPH --report report.html` and `--dot FILE`: what a TD attaches to a ticket.
// The report is one self-contained HTML file (no network: styles inline, images as data URIs):
// the graph's picture (Graphviz's `dot` where installed, with each node's GPU time), a card per
// node with a thumbnail of every value computed, its size, format, texture memory, GPU time and
// tolerance, what was skipped and why, the passes, and the command line.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache::cli {

// A small picture of a value and its range, taken when the value is computed.
struct ValueThumbnail {
    Size size;                       // the value's size
    Rect region;                     // the part computed (what the picture and the numbers cover)
    int width = 0, height = 0;       // the picture's
    std::vector<unsigned char> png;  // 8-bit sRGB, straight alpha
    double min[4]{}, max[4]{}, mean[4]{};
    std::size_t nonFinite = 0;  // NaN or infinite samples
    // Pixels of the region no step gave: tiles that need less of its untiled bounding box, or
    // that compute it inside a fused pass, or fold it onto a value they take from the cache. The
    // picture shows them transparent; the numbers leave them out.
    std::size_t notComputed = 0;
    // Data far outside [0, 1] (depth, positions): the picture maps [shownFrom, shownTo] of RGB to
    // black … white, opaque, instead of showing colour.
    bool stretched = false;
    double shownFrom = 0, shownTo = 1;
};

// Takes thumbnails (EvaluatorOptions::afterStep): each step's outputs are read back, reduced by
// box averaging to at most `side` pixels a side, and kept by "node" ("node.port" past the first).
// A value may come in parts (render's tiles): each thumbnail covers the value's region in the
// frame's untiled plan (setWholePlan), and each step adds only the pixels no earlier step of that
// value added, so the picture and the numbers are the untiled render's.
class ReportRecorder {
public:
    explicit ReportRecorder(gpu::Backend& backend, int side = 160) : backend_(backend), side_(side) {}
    // The untiled plan whose regions the thumbnails cover; without one, a value's first step's.
    void setWholePlan(const Plan* whole) { whole_ = whole; }
    void afterStep(const Graph& graph, const Plan& plan, const PlanStep& step,
                   const std::vector<gpu::TextureRef>& outputs);
    // The thumbnails of what the steps read back (once every step has run).
    void finish();
    const std::map<std::string, ValueThumbnail>& values() const { return values_; }
    const std::string& failure() const { return failure_; }  // the first read-back that failed

private:
    // A thumbnail being summed: per picture pixel the sums of its samples and their count.
    struct Partial {
        std::string node;
        ValueThumbnail thumbnail;  // size, region, width, height, nonFinite
        int stride = 1;
        std::vector<double> sum;
        std::vector<std::uint32_t> count;
        double total[4]{}, min[4], max[4];
        std::size_t finite[4]{};
        std::vector<Rect> added;  // disjoint parts of the region already summed
    };
    void record(const Graph& graph, int node, int output, Size size, gpu::TextureRef texture, Rect region, Rect canvas);
    bool add(Partial& p, gpu::TextureRef texture, Rect part);

    gpu::Backend& backend_;
    int side_;
    const Plan* whole_ = nullptr;
    std::map<std::string, Partial> partial_;
    std::map<std::string, ValueThumbnail> values_;
    std::string failure_;
};

// What the page says about the run besides the graph and its plan.
struct ReportRun {
    std::string graphPath, commandLine, gpu;
    std::string frames;  // "1" or "1-10 (10 frames)"
    double seconds = 0;
    int peakTextures = 0;
    std::size_t peakBytes = 0;
    std::vector<gpu::PassTiming> timings;  // the last frame's (tiled: each pass's label once, summed over the tiles)
    std::string tiling;                    // tiled: "42 tiles of 64x48, halo overhead 3.1%"
    // Tiled, per node id: the tiles that did not run it and why ("in 5 of 42 tiles: folded in its region …").
    std::map<std::string, std::string> tileNotes;
};

// GPU milliseconds per node id from pass labels ("blur1/horizontal", "comp/fused[a+b+comp]"):
// a fused unit's pass counts for the unit's last node, whose id leads its label.
std::map<std::string, double> gpuMsPerNode(const std::vector<gpu::PassTiming>& timings);

// `dot -Tsvg` of the DOT text: the <svg> element, or empty with `why` (no graphviz, dot failed).
std::string drawWithGraphviz(const std::string& dot, std::string& why);

// Writes the page atomically (temporary file in the same folder, renamed when complete).
Status writeReport(const std::string& path, const Graph& graph, const Plan& plan, const ReportRecorder& recorder,
                   const ReportRun& run);

// argv as a POSIX shell would take it back: arguments with characters a shell reads quoted.
std::string shellCommandLine(int argc, const char* const* argv);

// Writes text atomically (the DOT picture of `render --dot`).
Status writeTextFile(const std::string& path, const std::string& text);

}  // namespace gouache::cli
