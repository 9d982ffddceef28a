// Shared test helpers: one GL backend per test process, a recording no-op backend for
// graph logic, and image comparison against the fp64 reference.
#pragma once

#include <string>

#include <gtest/gtest.h>

#include "core/Image.h"
#include "gpu/Backend.h"
#include "gpu/NullBackend.h"
#include "graph/Graph.h"

#include "graph/Evaluator.h"

namespace gouache::test {

// The process-wide EGL/OpenGL backend (surfaceless llvmpipe here, a device on GPU machines).
// Only a GPU_TEST may ask for it: anywhere else it fails the test (the test's CTest label would
// be wrong), and without a GL context it aborts (a GPU_TEST skips before it gets here).
gpu::Backend& testBackend();

// Whether an OpenGL context can be made in this process (tried once), and why not.
bool gpuAvailable();
const std::string& gpuUnavailableReason();

// While a GPU_TEST's body runs (testBackend's check).
struct GpuTestScope {
    GpuTestScope();
    ~GpuTestScope();
    GpuTestScope(const GpuTestScope&) = delete;
    GpuTestScope& operator=(const GpuTestScope&) = delete;
};

// The recording no-op backend is a product backend now: gpu/NullBackend.h.
using gpu::NullBackend;

struct ImageError {
    double maxAbs = 0;  // max |a − b|
    double maxRel = 0;  // max |a − b| / max(1, |b|): what node tolerances bound
    double rms = 0;
    bool finite = true;  // every value of `a` finite
    bool sameSize = true;
};
ImageError compare(const ImageF& gpu, const ImageD& reference);

struct FormatError {
    gpu::Format format;
    ImageError error;
    double tolerance;
};
// Renders `output` of `g` on the GPU (testBackend) and with the fp64 reference, in RGBA32F and
// RGBA16F, prints the measured errors, and EXPECTs |gpu − ref| ≤ tol · max(1, |ref|) with the
// tolerance of node type `toleranceOf` (scaled by `toleranceScale`). Restores g's format.
std::vector<FormatError> checkAgainstReference(Graph& g, const std::string& output, const std::string& toleranceOf,
                                               double toleranceScale = 1.0);

// Writes a small file under a fresh temporary folder and returns the folder.
std::string makeTempDir(const std::string& tag);

// A shell command's exit code (-1 when it did not exit normally) and its stdout and stderr
// together; the command is run by /bin/sh, so it may hold pipes, `cd` and `ulimit`.
struct ShellRun {
    int code = -1;
    std::string out;
};
ShellRun runShell(const std::string& command);
// "timeout N" for a command the test runs, N = seconds × $GOUACHE_TEST_TIME_SCALE (default 1;
// scripts/sanitize.sh sets it, since sanitized builds run several times slower).
std::string timeoutFor(int seconds);

// Node ids of each of the plan's fused units, in execution order.
inline std::vector<std::vector<std::string>> fusedUnitIds(const Graph& g, const Plan& p) {
    std::vector<std::vector<std::string>> out;
    for (const auto& u : p.fused) {
        std::vector<std::string> ids;
        for (int s : u.steps) ids.push_back(g.nodes()[p.steps[s].node].id);
        out.push_back(ids);
    }
    return out;
}

// Evaluator options with fusion off: one pass per node, every intermediate value cacheable (the
// tests that count passes, live textures or cache entries per node).
inline EvaluatorOptions unfused(std::size_t cacheBytes = 0, bool gpuTiming = false) {
    EvaluatorOptions o;
    o.cacheBytes = cacheBytes;
    o.gpuTiming = gpuTiming;
    o.fuse = false;
    return o;
}

}  // namespace gouache::test

// A test that needs OpenGL, directly or through the gouache command: GPU_TEST(Suite, Name) { … }
// in place of TEST. Without a GL context it is skipped (GTEST_SKIP, with the reason), not failed
// or aborted. tests/CMakeLists.txt reads these lines to give such tests the CTest label `gpu`
// (every other test is `nogpu`), and the test NoGpu.EveryTestOutsideGpuTestsPassesWithoutGL runs
// the whole binary with no GL driver to show the labels hold. The body is a function of its own so
// that the skip comes first; ASSERT_*, GTEST_SKIP and return work in it as in a TEST.
#define GPU_TEST(suite, name)                                                                 \
    static void gouacheGpuTestBody_##suite##_##name();                                        \
    TEST(suite, name) {                                                                       \
        if (!::gouache::test::gpuAvailable())                                                 \
            GTEST_SKIP() << "no OpenGL context: " << ::gouache::test::gpuUnavailableReason(); \
        ::gouache::test::GpuTestScope gouacheGpuTestScope;                                    \
        gouacheGpuTestBody_##suite##_##name();                                                \
    }                                                                                         \
    static void gouacheGpuTestBody_##suite##_##name()
