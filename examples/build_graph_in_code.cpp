// Builds a small graph in C++ (no JSON), renders it on the GPU, reads the pixels back, checks
// them, and writes the result to the file named on the command line. With --json it prints the
// graph file of what it built instead (the Python tests compare it with the same graph built in
// Python).
//
//   build_graph_in_code out.exr
//   build_graph_in_code --json
#include <cmath>
#include <cstdio>

#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

using namespace gouache;

static int fail(const std::string& what, const std::string& why) {
    std::fprintf(stderr, "build_graph_in_code: %s: %s\n", what.c_str(), why.c_str());
    return 1;
}

int main(int argc, char** argv) {
    Graph g(builtinNodes());
    g.settings().size = {64, 48};

    // A half-transparent orange square over a slate background.
    Status st;
    if (!(st = g.addNode("constant", "bg")).ok()) return fail("addNode", st.geterror());
    if (!(st = g.setParam("bg", "color", std::vector<double>{0.2, 0.3, 0.4, 1.0})).ok())
        return fail("setParam", st.geterror());
    if (!(st = g.addNode("constant", "square")).ok()) return fail("addNode", st.geterror());
    if (!(st = g.setParam("square", "color", std::vector<double>{1.0, 0.5, 0.0, 0.5})).ok())
        return fail("setParam", st.geterror());
    if (!(st = g.setParam("square", "width", std::int64_t(32))).ok()) return fail("setParam", st.geterror());
    if (!(st = g.setParam("square", "height", std::int64_t(24))).ok()) return fail("setParam", st.geterror());
    if (!(st = g.addNode("over", "comp")).ok()) return fail("addNode", st.geterror());
    if (!(st = g.connect({"square"}, "comp", "fg")).ok()) return fail("connect", st.geterror());
    if (!(st = g.connect({"bg"}, "comp", "bg")).ok()) return fail("connect", st.geterror());
    g.addOutput({"comp"});
    if (argc > 1 && std::string(argv[1]) == "--json") {
        std::fputs(saveGraphString(g).c_str(), stdout);
        return 0;
    }
    if (argc > 1) {
        if (!(st = g.addNode("write", "save")).ok()) return fail("addNode", st.geterror());
        if (!(st = g.setParam("save", "path", std::string(argv[1]))).ok()) return fail("setParam", st.geterror());
        if (!(st = g.connect({"comp"}, "save", "in")).ok()) return fail("connect", st.geterror());
        g.addOutput({"save"});
    }

    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) return fail("GlBackend::create", backend.geterror());
    std::printf("GPU: %s\n", (*backend)->describe().c_str());

    Evaluator ev(**backend);
    if (!(st = ev.evaluate(g)).ok()) return fail("evaluate", st.geterror());
    auto img = ev.read({"comp"});
    if (!img.ok()) return fail("read", img.geterror());

    // Inside the square: (0.5, 0.25, 0, 0.5) + (0.2, 0.3, 0.4, 1)·0.5; outside: the background.
    const float* in = img->at(10, 10);
    const float* out = img->at(50, 40);
    const float expectIn[4] = {0.6f, 0.4f, 0.2f, 1.0f};
    const float expectOut[4] = {0.2f, 0.3f, 0.4f, 1.0f};
    for (int k = 0; k < 4; ++k)
        if (std::abs(in[k] - expectIn[k]) > 1e-6f || std::abs(out[k] - expectOut[k]) > 1e-6f)
            return fail("check", "unexpected pixel values");
    std::printf("ok: %zu nodes, %llu passes; pixel (10,10) = %.3f %.3f %.3f %.3f\n", g.nodes().size(),
                static_cast<unsigned long long>(ev.lastStats().passes), in[0], in[1], in[2], in[3]);
    if (argc > 1) std::printf("wrote %s\n", argv[1]);
    return 0;
}
