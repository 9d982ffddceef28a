// Shared by the numerical stress suite (tests/StressTest*.cpp, suites Stress*): a registry with
// the built-ins plus two test-only nodes, and small render / compare helpers.
//   pattern       the deterministic premultiplied noise of tests/TestNodes.h (params seed, width, height)
//   stress_image  hands out a stored ImageF (param slot): any float values, NaN and ±Inf included
#pragma once

#include <gtest/gtest.h>

#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "nodes/Nodes.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache::stress {

inline void must(const Status& s) { ASSERT_TRUE(s.ok()) << s.geterror(); }

inline std::map<std::int64_t, ImageF>& slots() {
    static std::map<std::int64_t, ImageF> s;
    return s;
}

inline const NodeRegistry& registry() {
    static const NodeRegistry r = [] {
        NodeRegistry reg;
        registerBuiltinNodes(reg);
        NodeType t;
        t.name = "stress_image";
        t.family = "test";
        t.description = "the stored test image of `slot` (tests only)";
        t.params = {intParam("slot", 0, 0, 1e9, "which stored image")};
        t.toleranceFloat = 0;
        t.toleranceHalf = 5e-4;  // the upload rounds to half
        t.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            return std::vector<Size>{slots().at(c.params.getInt("slot")).size()};
        };
        t.gpu = [](NodeGpuContext& c) -> Status { return c.upload(c.output(), slots().at(c.params().getInt("slot"))); };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{slots().at(c.params.getInt("slot")).cast<double>()};
        };
        reg.add(std::move(t));
        NodeType p;
        p.name = "pattern";
        p.family = "test";
        p.description = "deterministic premultiplied RGBA noise (tests only)";
        p.params = {intParam("seed", 1, 0, 1e9, "random seed"), intParam("width", 0, 0, 4096, "0: graph width"),
                    intParam("height", 0, 0, 4096, "0: graph height")};
        p.toleranceFloat = 0;
        p.toleranceHalf = 5e-4;
        p.outputSizes = [](const SizeContext& c) -> Result<std::vector<Size>> {
            Size s = c.settings.size;
            if (auto w = c.params.getInt("width")) s.width = int(w);
            if (auto h = c.params.getInt("height")) s.height = int(h);
            return std::vector<Size>{s};
        };
        p.gpu = [](NodeGpuContext& c) -> Status {
            return c.upload(c.output(), test::patternImage(c.output().size, c.params().getInt("seed")));
        };
        p.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            return std::vector<ImageD>{test::patternImage(c.outputSizes[0], c.params.getInt("seed")).cast<double>()};
        };
        reg.add(std::move(p));
        return reg;
    }();
    return r;
}

// Stores `img` under a fresh slot and adds a stress_image node `id` handing it out.
inline void addImage(Graph& g, const std::string& id, ImageF img) {
    static std::int64_t next = 1;
    const std::int64_t slot = next++;
    slots()[slot] = std::move(img);
    must(g.addNode("stress_image", id));
    must(g.setParam(id, "slot", slot));
}

inline void addPattern(Graph& g, const std::string& id, std::int64_t seed) {
    must(g.addNode("pattern", id));
    must(g.setParam(id, "seed", seed));
}

// GPU render of several outputs in one evaluation, in `format` (g's format is restored).
inline std::vector<ImageF> gpuRender(Graph& g, const std::vector<std::string>& outs, gpu::Format format,
                                     Status* status = nullptr) {
    const gpu::Format original = g.settings().format;
    g.settings().format = format;
    Evaluator ev(test::testBackend());
    std::vector<PortRef> refs;
    for (const auto& o : outs) refs.push_back(PortRef::parse(o));
    Status st = ev.evaluate(g, refs);
    g.settings().format = original;
    if (status) *status = st;
    else EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.geterror());
    std::vector<ImageF> imgs;
    for (const auto& r : refs) {
        if (!st.ok()) {
            imgs.emplace_back();
            continue;
        }
        auto img = ev.read(r);
        EXPECT_TRUE(img.ok());
        imgs.push_back(img.ok() ? *img : ImageF());
    }
    return imgs;
}

inline ImageF gpuRender1(Graph& g, const std::string& out, gpu::Format format = gpu::Format::RGBA32F) {
    return gpuRender(g, {out}, format)[0];
}

inline std::vector<ImageD> refRender(const Graph& g, const std::vector<std::string>& outs) {
    std::vector<PortRef> refs;
    for (const auto& o : outs) refs.push_back(PortRef::parse(o));
    auto r = evaluateReference(g, refs);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.geterror());
    return r.ok() ? *r : std::vector<ImageD>(outs.size());
}

inline ImageD refRender1(const Graph& g, const std::string& out) { return refRender(g, {out})[0]; }

template <class T>
double mean(const Image<T>& img, int channel) {
    double s = 0;
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) s += double(img.at(x, y)[channel]);
    return s / (double(img.width) * img.height);
}

template <class T>
double maxAbs(const Image<T>& img) {
    double m = 0;
    for (T v : img.pixels) m = std::max(m, std::abs(double(v)));
    return m;
}

template <class T>
int countNonFinite(const Image<T>& img) {
    int n = 0;
    for (T v : img.pixels) n += !std::isfinite(double(v));
    return n;
}

// The value a float becomes when stored in a half texture (round to nearest even; overflow to
// ±Inf; subnormals kept) — what the GPU sees of an uploaded value in the RGBA16F format.
inline float roundToHalf(float v) { return float(Imath::half(v)); }  // round to nearest even

}  // namespace gouache::stress
