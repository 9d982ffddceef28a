// A program built against an installed Gouache (find_package(Gouache), see CMakeLists.txt here):
// builds noise → blur → write in code, with the noise's z animated by an expression of the frame
// and the write path holding a frame pattern, renders frames 1-4 in one evaluator, and checks
// that every file exists, reads back as the image that was rendered, and that frames differ.
//
//   gouache_consumer OUTPUT_DIR
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/FramePattern.h"
#include "core/FrameRange.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Graph.h"
#include "graph/ParamAnimation.h"
#include "nodes/Nodes.h"

using namespace gouache;

static int fail(const std::string& what, const std::string& why) {
    std::fprintf(stderr, "gouache_consumer: %s: %s\n", what.c_str(), why.c_str());
    return 1;
}

int main(int argc, char** argv) {
    if (argc != 2) return fail("usage", "gouache_consumer OUTPUT_DIR");
    const std::filesystem::path dir = argv[1];
    std::filesystem::create_directories(dir);
    const std::string pattern = (dir / "noise.####.exr").string();

    Graph g(builtinNodes());
    g.settings().size = {48, 32};
    Status st;
    auto check = [&](const char* what) {
        if (!st.ok()) std::fprintf(stderr, "gouache_consumer: %s: %s\n", what, st.geterror().c_str());
        return st.ok();
    };
    st = g.addNode("noise", "n");
    if (!check("addNode noise")) return 1;
    auto expr = FrameExpression::parse("frame * 0.37");
    if (!expr.ok()) return fail("FrameExpression::parse", expr.geterror());
    ParamAnimation anim;
    anim.exprs.push_back(*expr);
    st = g.setAnimation("n", "z", anim);
    if (!check("setAnimation n.z")) return 1;
    st = g.addNode("blur", "b");
    if (st.ok()) st = g.setParam("b", "sigma", 1.5);
    if (st.ok()) st = g.connect({"n"}, "b", "in");
    if (st.ok()) st = g.addNode("write", "w");
    if (st.ok()) st = g.setParam("w", "path", pattern);
    if (st.ok()) st = g.connect({"b"}, "w", "in");
    if (!check("build graph")) return 1;
    g.addOutput({"b"});
    g.addOutput({"w"});

    auto frames = parseFrameRanges("1-4");
    if (!frames.ok()) return fail("parseFrameRanges", frames.geterror());

    auto backend = gpu::GlBackend::create();
    if (!backend.ok()) return fail("GlBackend::create", backend.geterror());
    Evaluator ev(**backend);
    std::vector<ImageF> rendered;
    for (int frame : frames->frames) {
        g.settings().frame = frame;
        if (!(st = ev.evaluate(g)).ok()) return fail("evaluate frame " + std::to_string(frame), st.geterror());
        auto img = ev.read({"b"});
        if (!img.ok()) return fail("read", img.geterror());
        rendered.push_back(std::move(*img));
    }

    // Read every file back through a read node: the same pixels as rendered (EXR float/half).
    Graph r(builtinNodes());
    if (!(st = r.addNode("read", "in")).ok() || !(st = r.setParam("in", "path", pattern)).ok())
        return fail("read graph", st.geterror());
    r.addOutput({"in"});
    for (std::size_t i = 0; i < frames->size(); ++i) {
        const int frame = frames->frames[i];
        const std::string path = expandFramePattern(pattern, frame);
        if (!std::filesystem::exists(path)) return fail(path, "not written");
        r.settings().frame = frame;
        if (!(st = ev.evaluate(r)).ok()) return fail("evaluate read " + path, st.geterror());
        auto back = ev.read({"in"});
        if (!back.ok()) return fail("read " + path, back.geterror());
        const ImageF& a = rendered[i];
        if (back->width != a.width || back->height != a.height) return fail(path, "wrong size");
        double maxDiff = 0;
        for (int y = 0; y < a.height; ++y)
            for (int x = 0; x < a.width; ++x)
                for (int c = 0; c < 4; ++c)
                    maxDiff = std::max(maxDiff, double(std::abs(a.at(x, y)[c] - back->at(x, y)[c])));
        if (maxDiff > 2e-3) return fail(path, "differs from the rendered image by " + std::to_string(maxDiff));
        std::printf("frame %d: %s ok (max |file - render| = %.2g)\n", frame, path.c_str(), maxDiff);
    }
    // The animation reached the pixels: consecutive frames differ.
    for (std::size_t i = 1; i < rendered.size(); ++i) {
        double diff = 0;
        for (int y = 0; y < rendered[i].height; ++y)
            for (int x = 0; x < rendered[i].width; ++x)
                diff += std::abs(rendered[i].at(x, y)[0] - rendered[i - 1].at(x, y)[0]);
        if (diff == 0)
            return fail("animation",
                        "frames " + std::to_string(i) + " and " + std::to_string(i + 1) + " are identical");
    }
    std::printf("ok: %zu frames rendered and verified with Gouache %s\n", frames->size(), GOUACHE_VERSION);
    return 0;
}
