// Pixel-op fusion (graph/Fusion.h): GPU time of chains of 8 pixel-wise nodes run as one generated
// pass (fused) and as 8 passes (unfused), against one pass of the chain's first node alone, on a
// pattern plate that comes from the result cache (so only the chain's own passes run). Two chains:
// "curves" (gamma, sRGB and de-gamma curves between blends: four vec3 pow curves) and "compositing"
// (blend modes and Porter-Duff operators only). A raw pass that only fetches and writes (no
// arithmetic) gives the part of a pass that fusion can save. GPU time:
// GL_TIME_ELAPSED timer queries summed over the evaluation's passes, median of the repetitions after
// a warm-up; the cases are interleaved per repetition, so machine load hits them alike. Each
// repetition changes the first node's param (and back), so everything downstream of it reruns.
// Writes <out>/fusion.csv and <out>/fusion.md.
//
//   fusion_bench [--sizes 512,2048] [--reps 9] [--out bench/results]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bench/RunStamp.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "tests/TestNodes.h"

using namespace gouache;

namespace {

void must(const Status& s) {
    if (!s.ok()) {
        std::fprintf(stderr, "fusion_bench: %s\n", s.geterror().c_str());
        std::exit(1);
    }
}

struct Step {
    const char* type;
    const char* prevPort;
    const char* sidePort;  // the port that reads the plate `a`, or nullptr
    std::vector<std::pair<std::string, ParamValue>> params;
};

struct Chain {
    const char* name;
    std::vector<Step> steps;  // 8
    const char* varied;       // s0's float param that changes every repetition
    std::function<ParamValue(double)> value;
};

// pattern a → gamma → blend(multiply, fg a) → srgb → over(fg a, opacity) → degamma →
// porter_duff(xor, bg a) → blend_equation(subtract, bg a) → gamma.
Chain curves() {
    return {"curves",
            {{"gamma", "in", nullptr, {}},
             {"blend", "bg", "fg", {{"mode", std::string("multiply")}}},
             {"srgb", "in", nullptr, {}},
             {"over", "bg", "fg", {{"opacity", 0.6}}},
             {"degamma", "in", nullptr, {}},
             {"porter_duff", "fg", "bg", {{"operator", std::string("xor")}}},
             {"blend_equation", "fg", "bg", {{"equation", std::string("subtract")}}},
             {"gamma", "in", nullptr, {}}},
            "gamma",
            [](double e) {
                return ParamValue(std::vector<double>{2.0 + e, 2.0 + e, 2.0 + e});
            }};
}

// pattern a → blend(multiply) → over → porter_duff(src_atop) → blend(screen) → blend_equation(add)
// → over → blend(difference) → porter_duff(xor), each with the plate as its other input.
Chain compositing() {
    return {"compositing",
            {{"blend", "bg", "fg", {{"mode", std::string("multiply")}}},
             {"over", "bg", "fg", {{"opacity", 0.6}}},
             {"porter_duff", "fg", "bg", {{"operator", std::string("src_atop")}}},
             {"blend", "bg", "fg", {{"mode", std::string("screen")}, {"opacity", 0.5}}},
             {"blend_equation", "fg", "bg", {{"equation", std::string("add")}}},
             {"over", "fg", "bg", {{"opacity", 0.4}}},
             {"blend", "bg", "fg", {{"mode", std::string("difference")}}},
             {"porter_duff", "fg", "bg", {{"operator", std::string("xor")}}}},
            "opacity",
            [](double e) { return ParamValue(0.5 + e); }};
}

// The chain's nodes "s0".."s<count-1>" after the pattern plate `a`.
Graph chainGraph(int n, const Chain& chain, std::size_t count) {
    Graph g(test::testNodes());
    g.settings().size = {n, n};
    must(g.addNode("pattern", "a"));
    std::string prev = "a";
    for (std::size_t i = 0; i < count; ++i) {
        const Step& st = chain.steps[i];
        std::string id = "s" + std::to_string(i);
        must(g.addNode(st.type, id));
        must(g.connect({prev}, id, st.prevPort));
        if (st.sidePort) must(g.connect({"a"}, id, st.sidePort));
        for (const auto& [name, value] : st.params) must(g.setParam(id, name, value));
        prev = id;
    }
    g.addOutput({prev});
    return g;
}

struct Case {
    std::string chainName;
    std::string name;
    std::string output;
    Graph graph;
    bool fuse;
    std::unique_ptr<Evaluator> ev;
    std::vector<double> gpuMs, wallMs;
    std::uint64_t passes = 0;
    std::map<std::string, std::vector<double>> perPass;  // pass label → GPU ms per repetition
    const Chain* chain = nullptr;
};

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<int> sizes{512, 2048};
    int reps = 9;
    std::string out = "bench/results";
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
        if (a == "--sizes") {
            sizes.clear();
            std::stringstream ss(next());
            for (std::string s; std::getline(ss, s, ',');) sizes.push_back(std::stoi(s));
        } else if (a == "--reps") reps = std::max(1, std::stoi(next()));
        else if (a == "--out") out = next();
        else {
            std::fprintf(stderr, "usage: fusion_bench [--sizes 512,2048] [--reps 9] [--out DIR]\n");
            return 2;
        }
    }
    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) {
        std::fprintf(stderr, "fusion_bench: %s\n", backend.error().message.c_str());
        return 1;
    }
    gpu::GlBackend& gl = **backend;
    const std::string device = gl.describe();
    std::printf("gpu: %s\n", device.c_str());

    struct Row {
        int size;
        std::string chain, name;
        std::uint64_t passes;
        double gpuMs, wallMs, ratio;
    };
    std::vector<Row> rows;
    struct Members {
        int size;
        std::string chain;
        double cheapest, mean, dearest, fused;
    };
    std::vector<Members> members;  // the unfused chains' own passes, one per node
    std::map<int, double> rawMs;   // fetch + write only, per size
    const std::vector<Chain> chains{curves(), compositing()};
    const char* kRawPass =
        "uniform sampler2D u_in;\n"
        "void main() { o_color = texelFetch(u_in, ivec2(gl_FragCoord.xy), 0); }\n";
    for (int n : sizes) {
        std::vector<Case> cases;
        for (const Chain& ch : chains) {
            cases.push_back({ch.name,
                             std::string("one pass (") + ch.steps[0].type + ")",
                             "s0",
                             chainGraph(n, ch, 1),
                             false,
                             nullptr,
                             {},
                             {},
                             0,
                             {},
                             &ch});
            cases.push_back({ch.name, "8 nodes fused", "s7", chainGraph(n, ch, 8), true, nullptr, {}, {}, 0, {}, &ch});
            cases.push_back(
                {ch.name, "8 nodes unfused", "s7", chainGraph(n, ch, 8), false, nullptr, {}, {}, 0, {}, &ch});
        }
        for (auto& c : cases) {
            EvaluatorOptions o;
            // Room for the plate and a few values: the plate is used every time, so it stays.
            o.cacheBytes = 4 * std::size_t(n) * n * 16;
            o.gpuTiming = true;
            o.fuse = c.fuse;
            c.ev = std::make_unique<Evaluator>(gl, o);
        }
        // The raw pass: the plate's size and format, into a texture of its own.
        const gpu::Format format = cases[0].graph.settings().format;
        auto rawIn = gl.acquireTexture({n, n}, format);
        auto rawOut = gl.acquireTexture({n, n}, format);
        if (!rawIn.ok() || !rawOut.ok()) must(rawIn.ok() ? rawOut.error() : rawIn.error());
        must(gl.upload(*rawIn, ImageF(n, n, 0.5f)));
        gpu::PassDesc raw;
        raw.label = "fetch+write";
        raw.fragmentSource = kRawPass;
        raw.samplers = {{"u_in", *rawIn}};
        raw.target = *rawOut;
        std::vector<double> rawTimes;
        // Warm-up rounds (r < 0): the plate, the programs, and the shared texture pool. The
        // evaluators' caches take textures from one pool, which grows for the first rounds; a
        // texture the pool creates is fresh memory, and its first use costs ~3 ms per MiB of page
        // faults in this VM (a 2048² float texture: ~200 ms), which would land on whichever
        // pass first renders into it.
        for (int r = -4; r < reps; ++r) {
            for (auto& c : cases) {
                const double e = 0.01 * (r + 5);  // new every time: nothing downstream is cached
                must(c.graph.setParam("s0", c.chain->varied, c.chain->value(e)));
                auto t0 = std::chrono::steady_clock::now();
                must(c.ev->evaluate(c.graph));
                auto img = c.ev->read({c.output});  // waits for the GPU
                if (!img.ok()) must(img.error());
                double wall = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
                double gpuMs = 0;
                for (const auto& t : c.ev->lastStats().timings) gpuMs += t.gpuMilliseconds;
                if (r >= 0) {
                    c.gpuMs.push_back(gpuMs);
                    c.wallMs.push_back(wall);
                    c.passes = c.ev->lastStats().passes;
                    for (const auto& t : c.ev->lastStats().timings) c.perPass[t.label].push_back(t.gpuMilliseconds);
                }
            }
            gl.setTimingEnabled(true);
            must(gl.runPass(raw));
            double ms = 0;
            for (const auto& t : gl.takeTimings()) ms += t.gpuMilliseconds;
            if (r >= 0) rawTimes.push_back(ms);
        }
        gl.releaseTexture(*rawIn);
        gl.releaseTexture(*rawOut);
        rawMs[n] = median(rawTimes);
        std::printf("%5d  fetch + write only (raw pass)      GPU %9.3f ms\n", n, rawMs[n]);
        for (std::size_t k = 0; k + 2 < cases.size(); k += 3) {
            const double base = median(cases[k].gpuMs);
            for (std::size_t j = k; j < k + 3; ++j) {
                Case& c = cases[j];
                Row row{n,
                        c.chainName,
                        c.name,
                        c.passes,
                        median(c.gpuMs),
                        median(c.wallMs),
                        base > 0 ? median(c.gpuMs) / base : 0};
                std::printf("%5d  %-12s %-18s %2llu pass(es)  GPU %9.3f ms  (%.2fx one pass)\n", n, c.chainName.c_str(),
                            c.name.c_str(), static_cast<unsigned long long>(row.passes), row.gpuMs, row.ratio);
                rows.push_back(row);
            }
            // Each member's own pass, from the unfused evaluation's per-pass timer queries.
            Members m{n, cases[k].chainName, 0, 0, 0, median(cases[k + 1].gpuMs)};
            std::vector<double> own;
            for (const auto& [label, ms] : cases[k + 2].perPass) own.push_back(median(ms));
            if (!own.empty()) {
                m.cheapest = *std::min_element(own.begin(), own.end());
                m.dearest = *std::max_element(own.begin(), own.end());
                for (double x : own) m.mean += x / double(own.size());
                std::printf(
                    "%5d  %-12s members' own passes: cheapest %.3f, mean %.3f, dearest %.3f ms; fused = "
                    "%.2fx the mean\n",
                    n, m.chain.c_str(), m.cheapest, m.mean, m.dearest, m.mean > 0 ? m.fused / m.mean : 0.0);
            }
            members.push_back(m);
        }
    }

    std::filesystem::create_directories(out);
    const bench::RunStamp stamp = bench::runStamp();
    const std::string stampCols = "," + stamp.commit + "," + stamp.date;
    std::ofstream csv(out + "/fusion.csv");
    csv << "size,chain,case,passes,gpu_ms,wall_ms,ratio_to_one_pass,commit,date\n";
    for (const auto& [n, ms] : rawMs) csv << n << ",\"\",\"fetch + write only\",1," << ms << ",," << stampCols << "\n";
    for (const auto& r : rows)
        csv << r.size << ",\"" << r.chain << "\",\"" << r.name << "\"," << r.passes << "," << r.gpuMs << "," << r.wallMs
            << "," << r.ratio << stampCols << "\n";
    std::ofstream md(out + "/fusion.md");
    md << "# Pixel-op fusion: 8 pixel-wise nodes fused vs one pass vs unfused\n\n" << stamp.line() << "\n\n";
    md << "Device: " << device << ". Median of " << reps
       << " repetitions (interleaved), GPU time from timer queries summed over the evaluation's passes; the "
          "input plate comes from the result cache. Chains (the plate is the other input of every blend):\n\n"
          "- curves: gamma, blend (multiply), srgb, over, degamma, porter_duff (xor), blend_equation "
          "(subtract), gamma: four vec3 pow() curves with un-premultiplies around them.\n"
          "- compositing: blend (multiply), over, porter_duff (src_atop), blend (screen), blend_equation (add), "
          "over, blend (difference), porter_duff (xor).\n\n"
          "\"one pass\" is the chain's first node alone. \"fetch + write only\" is a raw pass that reads the plate "
          "and writes it: the part of every pass that fusion removes from the links (the compositing chain's one "
          "pass reads its two inputs, the plate twice, so its \"arithmetic\" below holds one more fetch). Target: "
          "fused ≤ 1.5× one pass.\n\n";
    {
        std::ifstream load("/proc/loadavg");
        std::string l1;
        if (load >> l1)
            md << "Load average (1 min) when the run ended: " << l1 << " on " << std::thread::hardware_concurrency()
               << " cores.\n\n";
    }
    md << "| size | chain | case | passes | GPU ms | wall ms | × one pass |\n|---:|---|---|---:|---:|---:|---:|\n";
    char buf[320];
    for (const auto& r : rows) {
        if (&r == &rows.front() || r.size != (&r - 1)->size) {
            std::snprintf(buf, sizeof buf, "| %d² | | fetch + write only | 1 | %.3f | | |\n", r.size, rawMs[r.size]);
            md << buf;
        }
        std::snprintf(buf, sizeof buf, "| %d² | %s | %s | %llu | %.3f | %.3f | %.2f |\n", r.size, r.chain.c_str(),
                      r.name.c_str(), static_cast<unsigned long long>(r.passes), r.gpuMs, r.wallMs, r.ratio);
        md << buf;
    }
    md << "\nWhere the time goes (GPU ms; arithmetic = the pass minus the fetch + write only pass):\n\n"
          "| size | chain | fused ÷ unfused | one pass's arithmetic | fused pass's arithmetic | fused arithmetic ÷ "
          "one pass's | target |\n|---:|---|---:|---:|---:|---:|---|\n";
    for (std::size_t i = 0; i + 2 < rows.size(); i += 3) {
        const double raw = rawMs[rows[i].size];
        const double a1 = rows[i].gpuMs - raw, a8 = rows[i + 1].gpuMs - raw;
        std::snprintf(buf, sizeof buf, "| %d² | %s | %.2f | %.3f | %.3f | %.2f | %s (%.2f×) |\n", rows[i].size,
                      rows[i].chain.c_str(), rows[i + 2].gpuMs > 0 ? rows[i + 1].gpuMs / rows[i + 2].gpuMs : 0.0, a1,
                      a8, a1 > 0 ? a8 / a1 : 0.0, rows[i + 1].ratio <= 1.5 ? "met" : "not met", rows[i + 1].ratio);
        md << buf;
    }
    md << "\nThe same fused passes against the members' own passes (per-pass timer queries of the unfused "
          "evaluation):\n\n| size | chain | cheapest member pass | mean member pass | dearest member pass | fused | "
          "fused × mean member |\n|---:|---|---:|---:|---:|---:|---:|\n";
    for (const auto& m : members) {
        std::snprintf(buf, sizeof buf, "| %d² | %s | %.3f | %.3f | %.3f | %.3f | %.2f |\n", m.size, m.chain.c_str(),
                      m.cheapest, m.mean, m.dearest, m.fused, m.mean > 0 ? m.fused / m.mean : 0.0);
        md << buf;
    }
    md << "\n";
    if (device.find("llvmpipe") != std::string::npos)
        md << "\nllvmpipe runs fragment shaders on the CPU, so a pass costs its fixed part (the fetch + write "
              "row: texel fetch, rasterisation, the write) plus its arithmetic, and a fused pass pays the "
              "fixed part once plus every member's arithmetic. Fusion removes the fixed part of 7 passes and "
              "the 7 links' traffic, which is all it can remove; whether 8 fused nodes fit in 1.5× one pass "
              "then depends on how their arithmetic compares with the fixed part. The compositing chain's "
              "members are a few multiply-adds each; the curves chain's four pow() curves (exp2 and log2 "
              "polynomials, per channel) together cost llvmpipe well over the fixed part of a pass. On a GPU the "
              "fixed part is memory traffic (a 2048² float pass moves 128 MiB) and the arithmetic is cheap, "
              "which is the case the target describes. Modes and flags are compiled into the generated source "
              "as constants (graph/Fusion.cpp): llvmpipe runs both sides of a branch on a uniform, and before "
              "that every blend node paid for all of its modes (measured 2026-12-17 with the same harness: the "
              "curves chain fused took 253.5 ms at 2048², 4.6× one pass, before; 63.0 ms, 2.6×, after). "
              "llvmpipe's timer queries are coarse: a 512² pass varies by a few ms between runs on a loaded "
              "machine.\n";
    std::printf("wrote %s/fusion.csv and %s/fusion.md\n", out.c_str(), out.c_str());
    return 0;
}
