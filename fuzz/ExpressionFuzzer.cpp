// libFuzzer target: the small languages a graph or a command line holds — frame expressions
// (graph/ParamAnimation.h, parsed and evaluated at a few frames), frame lists in Nuke's syntax
// (core/FrameRange.h) and frame patterns in paths (core/FramePattern.h). Parsing never throws and
// an evaluated expression is finite or an error.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/FramePattern.h"
#include "core/FrameRange.h"
#include "graph/ParamAnimation.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace gouache;
    const std::string text(reinterpret_cast<const char*>(data), size);
    if (auto e = FrameExpression::parse(text); e.ok()) {
        for (double frame : {1.0, 0.0, -7.5, 1e9}) {
            auto v = e->evaluate(frame);
            if (v.ok() && !std::isfinite(*v)) __builtin_trap();  // promised: finite or an error
        }
    }
    if (auto f = parseFrameRanges(text); f.ok()) (void)describeFrames(*f);
    if (hasFramePattern(text)) (void)expandFramePattern(text, -42);
    return 0;
}
