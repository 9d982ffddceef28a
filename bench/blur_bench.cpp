// blur's algorithms (exact, linear, box3, recursive, pyramid) × working format × size × σ: GPU time
// of the node's own passes and dispatches (GL_TIME_ELAPSED timer queries, summed per run, median of
// the timed runs after a warm-up run), wall time of the same run (from the first call to the
// timings' arrival, so it waits for the GPU), and the error against the fp64 exact Gaussian on the
// tests' blur picture (tests/BlurTestImage.h: hard edges + noise in [0, 1]): max abs, RMS, PSNR.
// Writes <out>/blur.csv and <out>/blur.md; with --write-choice-table also regenerates
// nodes/filter/BlurChoice.h, the table blur's `auto` + `tolerance` picks from.
//
//   blur_bench [--sizes 512,2048] [--sigmas 1,2,4,8,16,32,64] [--reps 5] [--ref-max 512]
//              [--algorithms exact,linear,box3,recursive,pyramid] [--out bench/results]
//              [--big-sigmas 2,16] [--write-choice-table [--table PATH]]
//
// --big-sigmas: the σ run at sizes above the smallest (default: all of --sigmas); the exact taps
// at large σ and 2048² take minutes per run on llvmpipe.
// --ref-max: the largest size whose error is measured (the fp64 reference is the slow part, and
// the error of these linear filters does not depend on the picture's size beyond its content);
// bigger sizes report the error of the largest measured size with `error_from` saying which.
// The choice table takes each (format, σ, algorithm)'s worst error over the measured sizes and its
// time per megapixel at the largest size run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "gpu/GlBackend.h"
#include "nodes/filter/Gauss.h"
#include "tests/BlurTestImage.h"
#include "tests/TestNodes.h"

#ifndef GOUACHE_SOURCE_DIR
#define GOUACHE_SOURCE_DIR "."
#endif

using namespace gouache;

namespace {

std::vector<std::string> splitList(const std::string& s) {
    std::vector<std::string> out;
    std::stringstream ss(s);
    for (std::string item; std::getline(ss, item, ',');)
        if (!item.empty()) out.push_back(item);
    return out;
}

struct Row {
    std::string algorithm, format, note, errorFrom;
    int size = 0;
    double sigma = 0, gpuMs = 0, wallMs = 0, maxAbs = NAN, rms = NAN, psnr = NAN;
};

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? NAN : v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<int> sizes{512};
    std::vector<double> sigmas{1, 2, 4, 8, 16, 32, 64};
    std::vector<double> bigSigmas;
    std::vector<std::string> algorithms = filter::blurAlgorithmNames();
    int reps = 5, refMax = 512;
    std::string out = std::string(GOUACHE_SOURCE_DIR) + "/bench/results";
    std::string table = std::string(GOUACHE_SOURCE_DIR) + "/nodes/filter/BlurChoice.h";
    bool writeTable = false;
    for (int i = 1; i < argc; ++i) {
        std::string a = argv[i];
        auto next = [&]() -> std::string {
            if (i + 1 >= argc) {
                std::fprintf(stderr, "%s needs a value\n", a.c_str());
                std::exit(2);
            }
            return argv[++i];
        };
        if (a == "--sizes") {
            sizes.clear();
            for (auto& s : splitList(next())) sizes.push_back(std::stoi(s));
        } else if (a == "--sigmas") {
            sigmas.clear();
            for (auto& s : splitList(next())) sigmas.push_back(std::stod(s));
        } else if (a == "--big-sigmas") {
            for (auto& s : splitList(next())) bigSigmas.push_back(std::stod(s));
        } else if (a == "--algorithms") {
            algorithms = splitList(next());
        } else if (a == "--reps") {
            reps = std::max(1, std::stoi(next()));
        } else if (a == "--ref-max") {
            refMax = std::stoi(next());
        } else if (a == "--out") {
            out = next();
        } else if (a == "--table") {
            table = next();
        } else if (a == "--write-choice-table") {
            writeTable = true;
        } else {
            std::fprintf(stderr,
                         "usage: blur_bench [--sizes 512,2048] [--sigmas 1,2,...] [--reps 5] [--ref-max 512] "
                         "[--algorithms exact,...] [--out DIR] [--write-choice-table [--table PATH]]\n");
            return 2;
        }
    }
    for (auto& a : algorithms)
        if (!filter::parseBlurAlgorithm(a)) {
            std::fprintf(stderr, "unknown algorithm '%s'\n", a.c_str());
            return 2;
        }

    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) {
        std::fprintf(stderr, "%s\n", backend.error().message.c_str());
        return 1;
    }
    gpu::GlBackend& be = **backend;
    const std::string device = be.describe();
    std::printf("gpu: %s\n", device.c_str());
    const NodeRegistry& registry = test::testNodes();
    const NodeType* blur = registry.find("blur");

    std::vector<Row> rows;
    // Errors measured so far per (algorithm, format, sigma): value and the size it came from.
    std::map<std::tuple<std::string, std::string, double>, Row> measured;
    std::sort(sizes.begin(), sizes.end());
    for (int n : sizes) {
        const Size size{n, n};
        const ImageF image = test::blurTestImage(size);
        for (double sigma : sigmas) {
            if (n != sizes.front() && !bigSigmas.empty() &&
                std::find(bigSigmas.begin(), bigSigmas.end(), sigma) == bigSigmas.end())
                continue;
            std::optional<ImageD> ref;
            if (n <= refMax) {
                ImageD d = image.cast<double>();
                d = filter::convolve1D(d, filter::gaussianKernel(sigma), 0, filter::Boundary::Clamp);
                ref = filter::convolve1D(d, filter::gaussianKernel(sigma), 1, filter::Boundary::Clamp);
            }
            for (auto format : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
                GraphSettings settings;
                settings.format = format;
                settings.size = size;
                auto src = be.acquireTexture(size, format);
                auto dst = be.acquireTexture(size, format);
                if (!src.ok() || !dst.ok() || !be.upload(*src, image).ok()) {
                    std::fprintf(stderr, "texture set-up failed at %d\n", n);
                    return 1;
                }
                for (const std::string& alg : algorithms) {
                    const auto a = *filter::parseBlurAlgorithm(alg);
                    if (!filter::blurInapplicable(a, sigma, sigma, size).empty()) continue;
                    ParamSet::Explicit ex{{"sigma", sigma}, {"algorithm", alg}, {"boundary", std::string("clamp")}};
                    ParamSet ps(*blur, ex);
                    SizeContext sc{ps, {size}, settings};
                    Row r;
                    r.algorithm = alg;
                    r.format = gpu::formatName(format);
                    r.size = n;
                    r.sigma = sigma;
                    r.note = blur->describe ? blur->describe(sc) : "";
                    std::vector<double> gpuMs, wallMs;
                    bool failed = false;
                    for (int rep = -1; rep < reps && !failed; ++rep) {  // rep −1: the warm-up (compiles)
                        be.setTimingEnabled(true);
                        auto t0 = std::chrono::steady_clock::now();
                        Status st;
                        {
                            NodeGpuContext ctx("blur", ps, {*src}, {*dst}, be, settings, "");
                            st = blur->gpu(ctx);
                        }
                        auto timings = be.takeTimings();
                        auto t1 = std::chrono::steady_clock::now();
                        be.setTimingEnabled(false);
                        if (!st.ok()) {
                            std::fprintf(stderr, "%s sigma %g: %s\n", alg.c_str(), sigma, st.geterror().c_str());
                            failed = true;
                            break;
                        }
                        if (rep < 0) continue;
                        double g = 0;
                        for (const auto& t : timings) g += t.gpuMilliseconds;
                        gpuMs.push_back(g);
                        wallMs.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
                    }
                    if (failed) continue;
                    r.gpuMs = median(gpuMs);
                    r.wallMs = median(wallMs);
                    const auto key = std::make_tuple(alg, r.format, sigma);
                    if (ref) {
                        auto img = be.download(*dst);
                        if (!img.ok()) return 1;
                        double m = 0, sum = 0;
                        for (std::size_t i = 0; i < img->pixels.size(); ++i) {
                            double d = std::abs(double(img->pixels[i]) - ref->pixels[i]);
                            m = std::max(m, d);
                            sum += d * d;
                        }
                        r.maxAbs = m;
                        r.rms = std::sqrt(sum / double(img->pixels.size()));
                        r.psnr = r.rms > 0 ? -20 * std::log10(r.rms) : INFINITY;
                        r.errorFrom = std::to_string(n);
                        auto it = measured.find(key);
                        if (it == measured.end() || it->second.maxAbs < r.maxAbs) measured[key] = r;
                    } else if (auto it = measured.find(key); it != measured.end()) {
                        r.maxAbs = it->second.maxAbs;
                        r.rms = it->second.rms;
                        r.psnr = it->second.psnr;
                        r.errorFrom = it->second.errorFrom;
                    }
                    std::printf(
                        "%-9s %-5s %4d² sigma %5.1f  gpu %9.3f ms  wall %9.3f ms  max abs %.3g  rms %.3g  "
                        "PSNR %.1f  [%s]\n",
                        alg.c_str(), r.format.c_str(), n, sigma, r.gpuMs, r.wallMs, r.maxAbs, r.rms, r.psnr,
                        r.note.c_str());
                    std::fflush(stdout);
                    rows.push_back(r);
                }
                be.releaseTexture(*src);
                be.releaseTexture(*dst);
            }
        }
    }

    std::filesystem::create_directories(out);
    {
        std::ofstream csv(out + "/blur.csv");
        csv << "algorithm,format,size,sigma,gpu_ms,wall_ms,max_abs,rms,psnr_db,error_from,note\n";
        for (const auto& r : rows)
            csv << r.algorithm << "," << r.format << "," << r.size << "," << r.sigma << "," << r.gpuMs << ","
                << r.wallMs << "," << r.maxAbs << "," << r.rms << "," << r.psnr << "," << r.errorFrom << ",\"" << r.note
                << "\"\n";
    }
    {
        std::ofstream md(out + "/blur.md");
        md << "# blur algorithms: time and error\n\n"
           << "Device: " << device << ". Picture: tests/BlurTestImage.h (hard edges + noise, [0, 1]); clamp "
           << "boundary; error vs the fp64 exact Gaussian. GPU time: sum of the node's timer queries, median of "
           << reps << " runs after a warm-up. Generated by bench/blur_bench.\n\n"
           << "| algorithm | format | size | sigma | GPU ms | wall ms | max abs | RMS | PSNR dB | note |\n"
           << "|---|---|---|---|---|---|---|---|---|---|\n";
        char buf[512];
        for (const auto& r : rows) {
            std::snprintf(buf, sizeof buf, "| %s | %s | %d | %g | %.3f | %.3f | %.3g | %.3g | %.1f | %s%s |\n",
                          r.algorithm.c_str(), r.format.c_str(), r.size, r.sigma, r.gpuMs, r.wallMs, r.maxAbs, r.rms,
                          r.psnr, r.note.c_str(),
                          r.errorFrom.empty() || r.errorFrom == std::to_string(r.size)
                              ? ""
                              : (" (error from " + r.errorFrom + "²)").c_str());
            md << buf;
        }
    }
    std::printf("wrote %s/blur.csv and blur.md\n", out.c_str());

    if (writeTable) {
        // One row per (format, σ, algorithm): worst measured error, time per Mpx at the largest size.
        std::map<std::tuple<std::string, double, std::string>, std::pair<double, std::pair<int, double>>> t;
        for (const auto& r : rows) {
            if (!std::isfinite(r.maxAbs)) continue;
            auto key = std::make_tuple(r.format, r.sigma, r.algorithm);
            auto& e = t[key];
            e.first = std::max(e.first, r.maxAbs);
            if (r.size >= e.second.first) e.second = {r.size, r.gpuMs / (double(r.size) * r.size / 1e6)};
        }
        std::ofstream h(table);
        h << "// GENERATED by bench/blur_bench --write-choice-table: do not edit by hand (rerun the benchmark).\n"
             "// blur's `algorithm: auto` with a `tolerance` picks from these rows (nodes/filter/Gauss.h,\n"
             "// autoBlurAlgorithm): per working format, σ and algorithm, the max abs error against the fp64\n"
             "// exact Gaussian on the benchmark picture (tests/BlurTestImage.h, clamp) and the GPU time per\n"
             "// megapixel at the largest size benchmarked.\n"
             "#pragma once\n\nnamespace gouache::filter {\n\n"
             "struct BlurChoiceRow {\n"
             "    const char* format;     // \"float\" | \"half\"\n"
             "    double sigma;\n"
             "    const char* algorithm;  // exact | linear | box3 | recursive | pyramid\n"
             "    double maxAbsError;\n"
             "    double gpuMsPerMegapixel;\n"
             "};\n\n";
        std::string sizeList;
        for (int n : sizes) sizeList += (sizeList.empty() ? "" : ", ") + std::to_string(n) + "²";
        h << "// Measured on: " << device << "; sizes " << sizeList << ", " << reps << " timed runs each.\n";
        h << "inline constexpr BlurChoiceRow kBlurChoiceRows[] = {\n";
        char buf[256];
        for (const auto& [key, v] : t) {
            std::snprintf(buf, sizeof buf, "    {\"%s\", %g, \"%s\", %.3g, %.4g},\n", std::get<0>(key).c_str(),
                          std::get<1>(key), std::get<2>(key).c_str(), v.first, v.second.second);
            h << buf;
        }
        h << "};\n\n}  // namespace gouache::filter\n";
        std::printf("wrote %s\n", table.c_str());
    }
    return 0;
}
