// Regions of interest (graph/PlanBuilder.cpp regions): the cost of rendering a 1/16 crop of the frame
// against the whole frame, on a realistic chain: noise (fbm) → blur (exact, σ 4) → blend
// (multiply, with a second noise) → gamma, at N² (default 2048²). The crop is what
// `gouache render --roi` builds: a crop node in front of the output, so only the rect (plus the
// blur's margin) is computed and read back. GPU time: GL_TIME_ELAPSED timer queries summed over
// the evaluation's passes; wall: evaluate + read back the output. Median of the repetitions after
// a warm-up, full and crop interleaved per repetition (machine load hits both alike); no result
// cache, so every repetition runs everything. Target: crop ≤ 1/8 of the full frame.
// Writes <out>/roi.csv and <out>/roi.md.
//
//   roi_bench [--size 2048] [--reps 5] [--out bench/results]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "bench/RunStamp.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "nodes/Nodes.h"

using namespace gouache;

namespace {

void must(const Status& s) {
    if (!s.ok()) {
        std::fprintf(stderr, "roi_bench: %s\n", s.geterror().c_str());
        std::exit(1);
    }
}

// The full-frame chain plus branches the output does not need: an unreachable heavy branch (noise
// → exact blur σ 24, read by nothing) and a blend with opacity 0 whose fg is another heavy branch
// (the plan folds the blend to its bg and never runs the fg). Output "zero": the folded blend.
Graph chain(int n, bool crop);
Graph withDeadBranches(int n) {
    Graph g = chain(n, false);
    g.clearOutputs();
    for (const char* b : {"dead", "hidden"}) {
        const std::string noise = std::string(b) + "_noise", blur = std::string(b) + "_blur";
        must(g.addNode("noise", noise));
        must(g.setParam(noise, "octaves", std::int64_t(8)));
        must(g.addNode("blur", blur));
        must(g.setParam(blur, "sigma", 24.0));
        must(g.setParam(blur, "algorithm", std::string("exact")));
        must(g.connect({noise}, blur, "in"));
    }
    must(g.addNode("over", "zero"));
    must(g.setParam("zero", "opacity", 0.0));
    must(g.connect({"grade"}, "zero", "bg"));
    must(g.connect({"hidden_blur"}, "zero", "fg"));
    g.addOutput({"zero"});
    return g;
}

Graph chain(int n, bool crop) {
    Graph g(builtinNodes());
    g.settings().size = {n, n};
    g.settings().format = gpu::Format::RGBA32F;
    must(g.addNode("noise", "n1"));
    must(g.setParam("n1", "octaves", std::int64_t(4)));
    must(g.addNode("noise", "n2"));
    must(g.setParam("n2", "octaves", std::int64_t(2)));
    must(g.setParam("n2", "seed", std::int64_t(7)));
    must(g.addNode("blur", "soft"));
    must(g.setParam("soft", "sigma", 4.0));
    must(g.setParam("soft", "algorithm", std::string("exact")));
    must(g.connect({"n1"}, "soft", "in"));
    must(g.addNode("blend", "mix"));
    must(g.setParam("mix", "mode", std::string("multiply")));
    must(g.connect({"soft"}, "mix", "bg"));
    must(g.connect({"n2"}, "mix", "fg"));
    must(g.addNode("gamma", "grade"));
    must(g.connect({"mix"}, "grade", "in"));
    if (crop) {  // the centre 1/16 of the frame (a quarter of each side)
        must(g.addNode("crop", "view"));
        must(g.setParam("view", "x", std::int64_t(3 * n / 8)));
        must(g.setParam("view", "y", std::int64_t(3 * n / 8)));
        must(g.setParam("view", "width", std::int64_t(n / 4)));
        must(g.setParam("view", "height", std::int64_t(n / 4)));
        must(g.connect({"grade"}, "view", "in"));
        g.addOutput({"view"});
    } else {
        g.addOutput({"grade"});
    }
    return g;
}

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
    int n = 2048, reps = 5;
    std::string out = std::string(GOUACHE_SOURCE_DIR) + "/bench/results";
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--size") n = std::max(64, std::stoi(next()));
        else if (a == "--reps") reps = std::max(1, std::stoi(next()));
        else if (a == "--out") out = next();
        else {
            std::fprintf(stderr, "usage: roi_bench [--size 2048] [--reps 5] [--out DIR]\n");
            return 2;
        }
    }
    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) {
        std::fprintf(stderr, "roi_bench: %s\n", backend.error().message.c_str());
        return 1;
    }
    gpu::GlBackend& gl = **backend;
    const std::string device = gl.describe();
    std::printf("gpu: %s\n", device.c_str());

    struct Case {
        std::string name, output;
        Graph graph;
        std::vector<double> gpuMs, wallMs;
        std::uint64_t passes = 0;
        std::size_t peakBytes = 0;
    };
    std::vector<Case> cases;
    cases.push_back({"full frame", "grade", chain(n, false), {}, {}, 0, 0});
    cases.push_back({"crop 1/16 (roi)", "view", chain(n, true), {}, {}, 0, 0});
    cases.push_back({"full frame + dead branches", "zero", withDeadBranches(n), {}, {}, 0, 0});
    EvaluatorOptions o;
    o.gpuTiming = true;
    Evaluator ev(gl, o);
    for (int r = -1; r < reps; ++r)  // r = -1: warm-up (programs, pool)
        for (auto& c : cases) {
            auto t0 = std::chrono::steady_clock::now();
            must(ev.evaluate(c.graph));
            auto img = ev.read({c.output});  // waits for the GPU
            if (!img.ok()) must(img.error());
            double wall = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
            double gpuMs = 0;
            for (const auto& t : ev.lastStats().timings) gpuMs += t.gpuMilliseconds;
            if (r < 0) continue;
            c.gpuMs.push_back(gpuMs);
            c.wallMs.push_back(wall);
            c.passes = ev.lastStats().passes;
            c.peakBytes = ev.lastStats().peakLiveBytes;
        }
    const double fullGpu = median(cases[0].gpuMs), fullWall = median(cases[0].wallMs);
    const double gpuRatio = fullGpu > 0 ? median(cases[1].gpuMs) / fullGpu : 0;
    const double wallRatio = fullWall > 0 ? median(cases[1].wallMs) / fullWall : 0;
    for (const auto& c : cases)
        std::printf("%5d  %-16s %2llu pass(es)  GPU %9.3f ms  wall %9.3f ms  peak %.1f MiB\n", n, c.name.c_str(),
                    static_cast<unsigned long long>(c.passes), median(c.gpuMs), median(c.wallMs),
                    double(c.peakBytes) / (1024.0 * 1024.0));
    std::printf("crop / full: GPU %.3f, wall %.3f (target <= 0.125)\n", gpuRatio, wallRatio);
    const double deadGpu = fullGpu > 0 ? median(cases[2].gpuMs) / fullGpu : 0;
    std::printf("dead branches / full: GPU %.3f, passes %llu vs %llu\n", deadGpu,
                static_cast<unsigned long long>(cases[2].passes), static_cast<unsigned long long>(cases[0].passes));

    std::filesystem::create_directories(out);
    const bench::RunStamp stamp = bench::runStamp();
    std::ofstream csv(out + "/roi.csv");
    csv << "size,case,passes,gpu_ms,wall_ms,peak_bytes,gpu_ratio_to_full,wall_ratio_to_full,commit,date\n";
    for (const auto& c : cases)
        csv << n << ",\"" << c.name << "\"," << c.passes << "," << median(c.gpuMs) << "," << median(c.wallMs) << ","
            << c.peakBytes << "," << (fullGpu > 0 ? median(c.gpuMs) / fullGpu : 0) << ","
            << (fullWall > 0 ? median(c.wallMs) / fullWall : 0) << "," << stamp.commit << "," << stamp.date << "\n";
    std::ofstream md(out + "/roi.md");
    md << "# Region of interest: a 1/16 crop vs the full frame; dead branches\n\n" << stamp.line() << "\n\n";
    md << "Device: " << device << ". Graph: noise (fbm, 4 octaves) → blur (exact, σ 4) → blend (multiply, fg a "
       << "2-octave noise) → gamma, at " << n << "²; the crop is the centre " << n / 4 << "² (what "
       << "`gouache render --roi` builds). Median of " << reps << " repetitions, full and crop interleaved; "
       << "GPU = timer queries summed over the passes, wall = evaluate + read back. No result cache. "
       << "Target: crop ≤ 1/8 of the full frame. The third row is the full frame with two heavy "
       << "branches (noise, 8 octaves → exact blur σ 24) the output does not need: one read by nothing, "
       << "one the fg of an `over` at opacity 0 in front of the output (folded to its bg): they must "
       << "cost nothing, i.e. the same passes and the full frame's time within noise.\n\n";
    md << "| size | case | passes | GPU ms | wall ms | peak MiB | GPU × full | wall × full |\n"
       << "|---:|---|---:|---:|---:|---:|---:|---:|\n";
    char buf[256];
    for (const auto& c : cases) {
        std::snprintf(buf, sizeof buf, "| %d² | %s | %llu | %.3f | %.3f | %.1f | %.3f | %.3f |\n", n, c.name.c_str(),
                      static_cast<unsigned long long>(c.passes), median(c.gpuMs), median(c.wallMs),
                      double(c.peakBytes) / (1024.0 * 1024.0), fullGpu > 0 ? median(c.gpuMs) / fullGpu : 0,
                      fullWall > 0 ? median(c.wallMs) / fullWall : 0);
        md << buf;
    }
    std::printf("wrote %s/roi.csv and %s/roi.md\n", out.c_str(), out.c_str());
    return 0;
}
