// libFuzzer target: a graph file's text through load → validate → plan (fused, folded, in place,
// as `gouache render` plans it) and, when it loads, save → load again. No GL: the plan is pure
// graph logic. Any crash, hang, sanitizer report or escaping exception is a finding; a graph
// refused with problems is the expected outcome for most inputs.
#include <cstddef>
#include <cstdint>
#include <string>

#include "graph/Evaluator.h"
#include "graph/Plan.h"
#include "nodes/Nodes.h"
#include "serialization/GraphJson.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using namespace gouache;
    const std::string text(reinterpret_cast<const char*>(data), size);
    // A base folder that does not exist: read nodes fail to open their files, as they should.
    GraphLoad load = loadGraphString(text, builtinNodes(), "/nonexistent-gouache-fuzz", "fuzz.json");
    if (!load.ok()) return 0;
    Graph& g = *load.graph;
    (void)g.validate();
    PlanOptions options;
    options.fuse = true;
    options.foldConstants = true;
    EvaluatorOptions eo;
    options.inPlace = inPlaceRule(eo);
    (void)Plan::build(g, options);
    // What was accepted saves, and what was saved loads again.
    const std::string saved = saveGraphString(g);
    GraphLoad again = loadGraphString(saved, builtinNodes(), "/nonexistent-gouache-fuzz", "saved.json");
    if (!again.ok()) __builtin_trap();
    return 0;
}
