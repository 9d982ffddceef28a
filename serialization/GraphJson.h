// JSON <-> Graph. The format ("format": "gouache-graph", "version": 1) is documented in
// docs/graph-format.md. Every problem names its JSON pointer and says what was expected and found.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"
#include "graph/Graph.h"

namespace gouache {

inline constexpr const char* kGraphFormatName = "gouache-graph";
inline constexpr int kGraphFormatVersion = 1;
// Limits of what a graph file may be, refused with their own message before parsing.
inline constexpr std::size_t kMaxGraphFileBytes = std::size_t(64) << 20;
inline constexpr int kMaxJsonDepth = 256;                    // nested arrays/objects (a graph file nests about six)
inline constexpr std::size_t kMaxJsonObjectMembers = 50000;  // as many nodes as a graph may have

struct GraphLoad {
    std::optional<Graph> graph;                // set when there are no problems
    std::vector<Problem> problems;             // one per problem, each with its JSON pointer
    ErrorKind kind = ErrorKind::InvalidGraph;  // Input when the file cannot be read at all

    bool ok() const { return graph.has_value() && problems.empty(); }
    std::string message() const;  // the problems, one line each
};

// Parses and checks the schema (types, params, ranges, enums, links) and then Graph::validate().
GraphLoad loadGraphString(const std::string& text, const NodeRegistry& registry, const std::string& baseDir = ".",
                          const std::string& sourceName = "<string>");
// Relative paths in the graph resolve against the file's folder.
GraphLoad loadGraphFile(const std::string& path, const NodeRegistry& registry);

// Canonical text: explicitly set params only, nodes in graph order, two-space indent.
std::string saveGraphString(const Graph& graph);
Status saveGraphFile(const Graph& graph, const std::string& path);  // atomic: temp file + rename

// "--set NODE.PARAM=VALUE": VALUE is read as JSON when it parses (numbers, [r,g,b,a], true),
// otherwise as a plain string. The error names the node and param.
Status applyParamOverride(Graph& graph, const std::string& assignment);

// Sets param `param` of node `nodeId` from JSON text, as the graph file would give it (numbers,
// arrays, strings, {"keys": ...} and {"expr": ...} animations): the reader's checks, errors of kind
// InvalidGraph that start with the param's JSON pointer (/nodes/ID/params/PARAM). The Python
// module's Graph.set.
Status setParamFromJsonText(Graph& graph, const std::string& nodeId, const std::string& param, const std::string& text);

}  // namespace gouache
