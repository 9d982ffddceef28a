// How close a pass comes to the device's memory bandwidth: a fragment pass that copies one
// RGBA texture into another (what every pixel-wise pass pays before its arithmetic) against the
// device's own copy of the same texture (glCopyImageSubData, no shader). Bytes moved: read +
// write, width × height × bytes per texel × 2. GPU time: GL_TIME_ELAPSED timer queries, median of
// the repetitions after a warm-up, the two interleaved per repetition.
// Writes <out>/bandwidth.csv and <out>/bandwidth.md.
//
//   bandwidth_bench [--sizes 2048,4096] [--reps 15] [--out bench/results]
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "gpu/GlBackend.h"

using namespace gouache;

namespace {

void must(const Status& s) {
    if (!s.ok()) {
        std::fprintf(stderr, "bandwidth_bench: %s\n", s.geterror().c_str());
        std::exit(1);
    }
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
}

std::vector<int> parseSizes(const char* s) {
    std::vector<int> out;
    std::stringstream ss(s);
    std::string item;
    while (std::getline(ss, item, ',')) out.push_back(std::stoi(item));
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<int> sizes{2048, 4096};
    int reps = 15;
    std::string out = "bench/results";
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--sizes") && i + 1 < argc) sizes = parseSizes(argv[++i]);
        else if (!std::strcmp(argv[i], "--reps") && i + 1 < argc) reps = std::max(3, std::atoi(argv[++i]));
        else if (!std::strcmp(argv[i], "--out") && i + 1 < argc) out = argv[++i];
        else {
            std::fprintf(stderr, "usage: bandwidth_bench [--sizes 2048,4096] [--reps 15] [--out DIR]\n");
            return 2;
        }
    }
    auto backend = gpu::GlBackend::create({});
    must(backend.ok() ? Status{} : Status(backend.error()));
    gpu::GlBackend& gl = **backend;
    gl.setTimingEnabled(true);
    const std::string device = gl.describe();
    std::filesystem::create_directories(out);
    std::ofstream csv(out + "/bandwidth.csv"), md(out + "/bandwidth.md");
    csv << "size,format,pass_ms,device_copy_ms,pass_gb_s,device_copy_gb_s,pass_over_device\n";
    md << "# Bandwidth: a copy pass against the device's own copy\n\nDevice: " << device
       << ". GPU time by timer queries, median of " << reps
       << " repetitions after a warm-up. GB/s counts the bytes read and written (2 × width × height × bytes "
          "per texel). pass/device = the pass's bandwidth over the device copy's: 1 means a pass moves pixels "
          "as fast as the device can.\n\n| size | format | pass ms | device copy ms | pass GB/s | device copy GB/s | "
          "pass/device |\n|---|---|---:|---:|---:|---:|---:|\n";
    for (int size : sizes) {
        for (gpu::Format f : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
            auto a = gl.acquireTexture({size, size}, f);
            auto b = gl.acquireTexture({size, size}, f);
            must(a.ok() ? Status{} : Status(a.error()));
            must(b.ok() ? Status{} : Status(b.error()));
            gpu::PassDesc fill;
            fill.label = "fill";
            fill.fragmentSource = "void main() { o_color = vec4(gl_FragCoord.xy * 1e-3, 0.5, 1.0); }";
            fill.target = *a;
            must(gl.runPass(fill));
            gpu::PassDesc copy;
            copy.label = "pass";
            copy.fragmentSource =
                "uniform sampler2D u_src;\nvoid main() { o_color = texelFetch(u_src, ivec2(gl_FragCoord.xy), 0); }";
            copy.samplers = {{"u_src", *a}};
            copy.target = *b;
            std::vector<double> passMs, copyMs;
            for (int r = 0; r <= reps; ++r) {
                must(gl.runPass(copy));
                must(gl.copyTexture(*a, *b, "device"));
                for (const auto& t : gl.takeTimings()) {
                    if (r == 0) continue;  // warm-up
                    if (t.label == "pass") passMs.push_back(t.gpuMilliseconds);
                    if (t.label == "device") copyMs.push_back(t.gpuMilliseconds);
                }
            }
            const double bytes = 2.0 * double(size) * size * (f == gpu::Format::RGBA32F ? 16 : 8);
            const double p = median(passMs), d = median(copyMs);
            const double pg = p > 0 ? bytes / (p * 1e-3) / 1e9 : 0, dg = d > 0 ? bytes / (d * 1e-3) / 1e9 : 0;
            const char* fmt = gpu::formatName(f);
            char line[256];
            std::snprintf(line, sizeof line, "%d,%s,%.3f,%.3f,%.2f,%.2f,%.3f\n", size, fmt, p, d, pg, dg,
                          dg > 0 ? pg / dg : 0);
            csv << line;
            std::snprintf(line, sizeof line, "| %d² | %s | %.3f | %.3f | %.2f | %.2f | %.2f |\n", size, fmt, p, d, pg,
                          dg, dg > 0 ? pg / dg : 0);
            md << line;
            std::printf("bandwidth %d² %s: pass %.3f ms (%.2f GB/s), device copy %.3f ms (%.2f GB/s), ratio %.2f\n",
                        size, fmt, p, pg, d, dg, dg > 0 ? pg / dg : 0);
            gl.releaseTexture(*a);
            gl.releaseTexture(*b);
        }
    }
    std::printf("wrote %s/bandwidth.csv and %s/bandwidth.md\n", out.c_str(), out.c_str());
    return 0;
}
