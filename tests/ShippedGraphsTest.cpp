// Every shipped graph (graphs/*.json) on the GPU, as `gouache render` evaluates it (fused, constants
// folded), against the graph's fp64 reference evaluation (graph/Evaluator.h evaluateReference:
// every node in full, no plan decision shared): each image a write node stores, in the float
// working format, within the sum of its nodes' float tolerances.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "serialization/GraphJson.h"
#include "tests/TestNodes.h"
#include "tests/TestSupport.h"

namespace gouache {
namespace {

namespace fs = std::filesystem;

// The images the graph's write nodes store: each connected input of each sink it outputs.
std::vector<PortRef> storedImages(const Graph& g) {
    std::vector<PortRef> out;
    for (const PortRef& o : g.effectiveOutputs()) {
        const Node* n = g.findNode(o.node);
        if (!n || !n->type->isSink()) continue;
        for (const auto& [port, src] : n->inputs)
            if (std::find(out.begin(), out.end(), src) == out.end()) out.push_back(src);
    }
    return out;
}

GPU_TEST(ShippedGraphs, EveryStoredImageMatchesTheGraphsFp64Reference) {
    // Max |gpu − ref| / max(1, |ref|) allowed per graph, float working format: the sum of the
    // float tolerances of the graph's nodes (for their params), the bound of a chain whose nodes
    // each add their own error and pass their input's on with a gain of at most 1.
    const std::string dir = std::string(GOUACHE_SOURCE_DIR) + "/graphs";
    int checked = 0;
    for (const auto& e : fs::directory_iterator(dir)) {
        if (e.path().extension() != ".json") continue;
        const std::string name = e.path().filename().string();
        SCOPED_TRACE(name);
        GraphLoad loaded = loadGraphFile(e.path().string(), test::testNodes());
        ASSERT_TRUE(loaded.ok()) << loaded.message();
        Graph& g = *loaded.graph;
        g.settings().format = gpu::Format::RGBA32F;
        const std::vector<PortRef> images = storedImages(g);
        ASSERT_FALSE(images.empty());

        double bound = 0;
        for (const Node& n : g.nodes())
            if (!n.type->isSink()) bound += n.type->tolerance(n.paramSet(g.settings().frame)).fp32;

        EvaluatorOptions o;
        o.fuse = true;
        o.foldConstants = true;
        Evaluator ev(test::testBackend(), o);
        ASSERT_TRUE(ev.evaluate(g, images).ok());
        auto ref = evaluateReference(g, images);
        ASSERT_TRUE(ref.ok()) << ref.geterror();
        ASSERT_EQ(ref->size(), images.size());
        for (std::size_t i = 0; i < images.size(); ++i) {
            auto gpu = ev.read(images[i]);
            ASSERT_TRUE(gpu.ok()) << gpu.geterror();
            const test::ImageError err = test::compare(*gpu, (*ref)[i]);
            std::printf("[shipped] %-20s %-16s max rel %.3g  rms %.3g  (bound %.3g)\n", name.c_str(),
                        images[i].str().c_str(), err.maxRel, err.rms, bound);
            EXPECT_TRUE(err.finite) << images[i].str();
            EXPECT_LE(err.maxRel, bound) << images[i].str();
            ++checked;
        }
    }
    EXPECT_GE(checked, 13);
}

}  // namespace
}  // namespace gouache
