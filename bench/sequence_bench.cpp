// Frame sequences with a static branch: wall time of frame 1 and of frames 2..N, with the result
// cache on and off. The graph is a static noise plate → blur (the expensive part, hashed the same on
// every frame) screened with turbulence whose z follows the frame (cheap, animated). With the cache
// on, frames 2..N run only the animated nodes. Each frame's output is downloaded, so GPU work is
// finished inside the timed region. Runs alternate cache off / on, so load from other processes hits
// both alike. Writes bench/results/sequence.csv and bench/results/sequence.md.
//
//   sequence_bench [--size 256] [--frames 10] [--reps 3] [--out bench/results]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "bench/RunStamp.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

using namespace gouache;

namespace {

std::string graphJson(int size) {
    std::string s = std::to_string(size);
    return R"({"format": "gouache-graph", "version": 1,
      "settings": {"width": )" +
           s + R"(, "height": )" + s + R"(},
      "nodes": {
        "plate": {"type": "noise", "params": {"mode": "fbm", "octaves": 8, "scale": [4, 4], "seed": 3}},
        "soft":  {"type": "blur", "inputs": {"in": "plate"}, "params": {"sigma": 6}},
        "flow":  {"type": "noise", "params": {"mode": "turbulence", "octaves": 3, "scale": [6, 6],
                                              "z": {"expr": "frame * 0.05"}}},
        "comp":  {"type": "blend", "inputs": {"fg": "flow", "bg": "soft"}, "params": {"mode": "screen"}}
      },
      "outputs": ["comp"]})";
}

struct Run {
    double first = 0;            // seconds for frame 1
    double rest = 0;             // mean seconds per frame over frames 2..N
    int staticExecutions = 0;    // runs of plate + soft over the sequence
    int animatedExecutions = 0;  // runs of flow + comp
};

Run runSequence(gpu::Backend& backend, Graph& g, int frames, bool cache) {
    EvaluatorOptions eo;
    eo.cacheBytes = cache ? std::size_t(256) << 20 : 0;
    eo.cacheTimeDependent = false;  // as `gouache render` runs a range
    Evaluator ev(backend, eo);
    Run r;
    double restTotal = 0;
    for (int f = 1; f <= frames; ++f) {
        g.settings().frame = f;
        auto t0 = std::chrono::steady_clock::now();
        Status st = ev.evaluate(g);
        if (!st.ok()) {
            std::fprintf(stderr, "sequence_bench: frame %d: %s\n", f, st.geterror().c_str());
            std::exit(1);
        }
        auto img = ev.read({"comp", ""});  // waits for the GPU
        if (!img.ok()) {
            std::fprintf(stderr, "sequence_bench: %s\n", img.geterror().c_str());
            std::exit(1);
        }
        double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (f == 1) r.first = s;
        else restTotal += s;
    }
    r.rest = frames > 1 ? restTotal / (frames - 1) : 0;
    const auto& c = ev.executionCounts();
    auto count = [&](const char* id) { return c.count(id) ? c.at(id) : 0; };
    r.staticExecutions = count("plate") + count("soft");
    r.animatedExecutions = count("flow") + count("comp");
    return r;
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
    int size = 256, frames = 10, reps = 3;
    std::string out = std::string(GOUACHE_SOURCE_DIR) + "/bench/results";
    for (int i = 1; i < argc; ++i) {
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "sequence_bench: %s needs a value\n", argv[i]);
                std::exit(2);
            }
            return argv[++i];
        };
        if (!std::strcmp(argv[i], "--size")) size = std::stoi(next());
        else if (!std::strcmp(argv[i], "--frames")) frames = std::max(2, std::stoi(next()));
        else if (!std::strcmp(argv[i], "--reps")) reps = std::max(1, std::stoi(next()));
        else if (!std::strcmp(argv[i], "--out")) out = next();
        else {
            std::fprintf(stderr, "usage: sequence_bench [--size N] [--frames N] [--reps N] [--out DIR]\n");
            return 2;
        }
    }
    auto load = loadGraphString(graphJson(size), builtinNodes());
    if (!load.ok()) {
        std::fprintf(stderr, "sequence_bench: %s\n", load.message().c_str());
        return 1;
    }
    Graph g = std::move(*load.graph);
    auto opts = gpu::parseGpuOption("auto");
    auto backend = opts.ok() ? gpu::GlBackend::create(*opts) : Result<std::unique_ptr<gpu::GlBackend>>(opts.error());
    if (!backend.ok()) {
        std::fprintf(stderr, "sequence_bench: %s\n", backend.geterror().c_str());
        return 5;
    }
    std::string device = (*backend)->describe();
    std::printf("device: %s\nsize %dx%d, %d frames, %d reps (alternating cache off / on)\n", device.c_str(), size, size,
                frames, reps);

    runSequence(**backend, g, 2, false);  // warm-up: shader compiles and the texture pool
    std::vector<double> firstOff, restOff, firstOn, restOn;
    Run lastOff, lastOn;
    for (int r = 0; r < reps; ++r) {
        lastOff = runSequence(**backend, g, frames, false);
        lastOn = runSequence(**backend, g, frames, true);
        firstOff.push_back(lastOff.first);
        restOff.push_back(lastOff.rest);
        firstOn.push_back(lastOn.first);
        restOn.push_back(lastOn.rest);
        std::printf("rep %d: off %.1f / %.1f ms, on %.1f / %.1f ms (frame 1 / mean of 2..N)\n", r + 1,
                    lastOff.first * 1e3, lastOff.rest * 1e3, lastOn.first * 1e3, lastOn.rest * 1e3);
    }

    std::filesystem::create_directories(out);
    struct Row {
        const char* cache;
        double first, rest;
        Run counts;
    } rows[] = {{"off", median(firstOff), median(restOff), lastOff}, {"on", median(firstOn), median(restOn), lastOn}};
    const bench::RunStamp stamp = bench::runStamp();
    std::ofstream csv(out + "/sequence.csv");
    csv << "size,frames,cache,frame1_ms,frames2toN_mean_ms,static_executions,animated_executions,commit,date\n";
    for (const Row& row : rows)
        csv << size << "," << frames << "," << row.cache << "," << row.first * 1e3 << "," << row.rest * 1e3 << ","
            << row.counts.staticExecutions << "," << row.counts.animatedExecutions << "," << stamp.commit << ","
            << stamp.date << "\n";
    std::ofstream md(out + "/sequence.md");
    char line[512];
    md << "# Frame sequence with a static branch\n\n"
       << stamp.line() << "\n\n"
       << "Generated by `sequence_bench` (bench/sequence_bench.cpp). Graph: static `noise` (fBm, 8 octaves) → `blur` "
          "(σ 6), screened (`blend`) with `noise` (turbulence, 3 octaves) whose `z` is `{\"expr\": \"frame * 0.05\"}`. "
          "Wall time per frame including the download of the output; median of "
       << reps << " runs, cache off and on alternating.\n\n"
       << "Device: " << device << ". Size " << size << "×" << size << ", " << frames << " frames.\n\n"
       << "Absolute times depend on what else ran (the load average above); the two rows of one run are "
          "interleaved, so compare them with each other.\n\n"
       << "| cache | frame 1 (ms) | frames 2..N, mean (ms) | plate+blur runs | flow+blend runs |\n"
       << "|---|---:|---:|---:|---:|\n";
    for (const Row& row : rows) {
        std::snprintf(line, sizeof line, "| %s | %.1f | %.1f | %d | %d |\n", row.cache, row.first * 1e3, row.rest * 1e3,
                      row.counts.staticExecutions, row.counts.animatedExecutions);
        md << line;
    }
    std::snprintf(line, sizeof line,
                  "\nFrames 2..N with the cache: %.2f× faster than without (the static branch is hashed the same on "
                  "every frame, so it runs once).\n",
                  rows[1].rest > 0 ? rows[0].rest / rows[1].rest : 0.0);
    md << line;
    std::printf("%s", line + 1);
    std::printf("wrote %s/sequence.md and sequence.csv\n", out.c_str());
    return 0;
}
