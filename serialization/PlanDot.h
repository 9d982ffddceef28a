// A picture of a graph and its plan as Graphviz DOT (`gouache plan GRAPH --dot`): every node with
// its type, the params set on it and its output's size and format; links with their port names;
// fused units as clusters; skipped nodes greyed with the reason; values taken from a cache
// marked. `dot -Tsvg` (Debian's graphviz) draws it.
#pragma once

#include <map>
#include <string>

#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache {

struct DotOptions {
    std::string title;  // the graph's name, shown in the picture's label
    // GPU milliseconds per node id (a render's timings; a fused unit's pass under its last node):
    // shown on the node, which is coloured by its share of the most expensive one. Empty: no costs.
    std::map<std::string, double> gpuMs;
};

std::string planToDot(const Graph& graph, const Plan& plan, const DotOptions& options = {});

// Text for HTML, and for DOT's HTML-like labels: & < > " ' escaped, other control characters as
// spaces (newlines kept with keepNewlines). Shared with the render report (cli/Report.cpp).
std::string htmlEscaped(const std::string& text, bool keepNewlines = false);

}  // namespace gouache
