#include "tests/TestSupport.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include <gtest/gtest.h>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"

namespace gouache::test {

namespace {

struct TestGl {
    std::unique_ptr<gpu::GlBackend> backend;
    std::string whyNot;
};

TestGl& testGl() {
    static TestGl gl = [] {
        TestGl t;
        auto b = gpu::GlBackend::create();
        if (b.ok()) t.backend = std::move(b.value());
        else t.whyNot = b.error().message;
        return t;
    }();
    return gl;
}

int gpuTestDepth = 0;

}  // namespace

bool gpuAvailable() { return testGl().backend != nullptr; }
const std::string& gpuUnavailableReason() { return testGl().whyNot; }

GpuTestScope::GpuTestScope() { ++gpuTestDepth; }
GpuTestScope::~GpuTestScope() { --gpuTestDepth; }

gpu::Backend& testBackend() {
    if (gpuTestDepth == 0)
        ADD_FAILURE() << "testBackend() outside a GPU_TEST: declare this test with GPU_TEST (tests/TestSupport.h) "
                         "so that it is labelled `gpu` and skipped where there is no GL";
    TestGl& gl = testGl();
    if (!gl.backend) {
        std::fprintf(stderr, "testBackend: %s\n", gl.whyNot.c_str());
        std::abort();
    }
    return *gl.backend;
}

ImageError compare(const ImageF& a, const ImageD& b) {
    ImageError e;
    if (a.width != b.width || a.height != b.height) {
        e.sameSize = false;
        e.finite = false;
        e.maxAbs = e.maxRel = e.rms = INFINITY;
        return e;
    }
    double sum = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
        double x = a.pixels[i], r = b.pixels[i];
        if (!std::isfinite(x)) e.finite = false;
        double d = std::abs(x - r);
        if (std::isnan(d)) d = (std::isnan(x) && std::isnan(r)) ? 0 : INFINITY;
        e.maxAbs = std::max(e.maxAbs, d);
        e.maxRel = std::max(e.maxRel, d / std::max(1.0, std::abs(r)));
        sum += d * d;
    }
    e.rms = a.pixels.empty() ? 0 : std::sqrt(sum / double(a.pixels.size()));
    return e;
}

std::vector<FormatError> checkAgainstReference(Graph& g, const std::string& output, const std::string& toleranceOf,
                                               double toleranceScale) {
    std::vector<FormatError> results;
    const NodeType* t = g.registry().find(toleranceOf);
    EXPECT_NE(t, nullptr) << toleranceOf;
    if (!t) return results;
    const gpu::Format original = g.settings().format;
    auto ref = evaluateReference(g, {PortRef::parse(output)});
    EXPECT_TRUE(ref.ok()) << (ref.ok() ? "" : ref.geterror());
    if (!ref.ok()) return results;
    for (auto fmt : {gpu::Format::RGBA32F, gpu::Format::RGBA16F}) {
        g.settings().format = fmt;
        Evaluator ev(testBackend());
        Status st = ev.evaluate(g, {PortRef::parse(output)});
        EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
        if (!st.ok()) continue;
        auto img = ev.read(PortRef::parse(output));
        EXPECT_TRUE(img.ok());
        if (!img.ok()) continue;
        ImageError err = compare(*img, (*ref)[0]);
        // The bound for the node's own params where it is the node checked (NodeType::toleranceFor).
        NodeType::Tolerance bound{t->toleranceFloat, t->toleranceHalf};
        if (const Node* n = g.findNode(PortRef::parse(output).node); n && n->type == t)
            bound = t->tolerance(n->paramSet());
        double tol = toleranceScale * (fmt == gpu::Format::RGBA32F ? bound.fp32 : bound.fp16);
        std::printf("[error] %-12s %-5s max abs %.3g  max rel %.3g  rms %.3g  (tolerance %.3g)\n", toleranceOf.c_str(),
                    gpu::formatName(fmt), err.maxAbs, err.maxRel, err.rms, tol);
        EXPECT_TRUE(err.sameSize) << toleranceOf;
        EXPECT_TRUE(err.finite) << toleranceOf << " in " << gpu::formatName(fmt);
        EXPECT_LE(err.maxRel, tol) << toleranceOf << " in " << gpu::formatName(fmt);
        results.push_back({fmt, err, tol});
    }
    g.settings().format = original;
    return results;
}

std::string timeoutFor(int seconds) {
    double scale = 1;
    if (const char* env = std::getenv("GOUACHE_TEST_TIME_SCALE"); env && *env) scale = std::max(1.0, std::atof(env));
    return "timeout " + std::to_string(int(seconds * scale)) + " ";
}

ShellRun runShell(const std::string& command) {
    ShellRun r;
    FILE* p = popen(("(" + command + ") 2>&1").c_str(), "r");
    if (!p) return r;
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
    const int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::string makeTempDir(const std::string& tag) {
    static int counter = 0;
    auto dir = std::filesystem::temp_directory_path() /
               ("gouache-test-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir.string();
}

}  // namespace gouache::test
