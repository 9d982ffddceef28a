// A graph of typed nodes, built in code or loaded from JSON (serialization/GraphJson.h).
//
//   gouache::Graph g(gouache::builtinNodes());
//   g.addNode("constant", "bg");
//   g.setParam("bg", "color", std::vector<double>{0.2, 0.3, 0.4, 1.0});
//   g.addNode("over", "comp");
//   g.connect({"fg"}, "comp", "fg");
//   g.connect({"bg"}, "comp", "bg");
//   g.addOutput({"comp"});
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"
#include "graph/NodeType.h"
#include "graph/ParamAnimation.h"

namespace gouache {

// A node's output port; an empty port means the node's first output.
struct PortRef {
    std::string node;
    std::string port;
    bool operator==(const PortRef&) const = default;
    std::string str() const { return port.empty() ? node : node + "." + port; }
    static PortRef parse(const std::string& s);  // "node" or "node.port"
};

struct Node {
    std::string id;
    const NodeType* type = nullptr;
    ParamSet::Explicit params;                            // explicitly set, in the order they were set
    std::vector<std::pair<std::string, PortRef>> inputs;  // input port → source, in connection order
    // Animated params (keyframes or expressions). Each also has an entry in `params`, which keeps
    // the order they were set in and holds a stand-in value (the first key's value; for an
    // expression, its value at frame 1) for code that has no frame.
    std::vector<std::pair<std::string, ParamAnimation>> animations;

    // The values at `frame` (GraphSettings::frame): what planning, hashing and execution use.
    ParamSet paramSet(int frame) const;
    // Static values only: animated params read their stand-in. Prefer paramSet(frame).
    ParamSet paramSet() const { return ParamSet(*type, params); }
    const PortRef* inputFor(const std::string& port) const;
    const ParamAnimation* animation(const std::string& param) const;  // nullptr when not animated
    // True when some param's value can differ between frames.
    bool isAnimated() const;
};

// Escapes a node id or key for use inside a JSON pointer (RFC 6901: ~ → ~0, / → ~1).
std::string jsonPointerToken(const std::string& s);
std::string nodePointer(const std::string& id);  // "/nodes/<id>"

class Graph {
public:
    explicit Graph(const NodeRegistry& registry) : registry_(&registry) {}

    const NodeRegistry& registry() const { return *registry_; }

    // Each fails with a message naming the node (and param or port) when the call makes no sense.
    Status addNode(const std::string& type, const std::string& id);
    Status removeNode(const std::string& id);
    Status setParam(const std::string& id, const std::string& param, ParamValue value);  // drops any animation
    // Keyframes or expressions; checked against the schema (every key value in range, ...).
    Status setAnimation(const std::string& id, const std::string& param, ParamAnimation animation);
    Status clearParam(const std::string& id, const std::string& param);
    // The source node may be added later; validate() reports links to nodes that never appear.
    Status connect(const PortRef& source, const std::string& id, const std::string& inputPort);
    Status disconnect(const std::string& id, const std::string& inputPort);
    void addOutput(const PortRef& output);
    void clearOutputs() { outputs_.clear(); }

    const std::vector<Node>& nodes() const { return nodes_; }
    const Node* findNode(const std::string& id) const;
    int indexOf(const std::string& id) const;  // -1 when absent
    // Requested outputs; when none are marked, every sink (write node) is an output.
    const std::vector<PortRef>& markedOutputs() const { return outputs_; }
    std::vector<PortRef> effectiveOutputs() const;

    GraphSettings& settings() { return settings_; }
    const GraphSettings& settings() const { return settings_; }
    // Folder that relative paths in params resolve against (the graph file's folder when loaded).
    const std::string& baseDir() const { return baseDir_; }
    void setBaseDir(std::string dir) { baseDir_ = std::move(dir); }

    // Structural checks: dangling links, missing required inputs, unknown output refs, cycles
    // (naming every node of each cycle), outputs that do not exist. Every problem, not the first.
    std::vector<Problem> validate() const;

    bool operator==(const Graph& other) const;

private:
    std::vector<Problem> validateUnbounded() const;  // validate() on a stack deep enough
    Node* findMutable(const std::string& id);

    const NodeRegistry* registry_;
    std::vector<Node> nodes_;
    std::map<std::string, int> index_;
    std::vector<PortRef> outputs_;
    GraphSettings settings_;
    std::string baseDir_ = ".";
};

// Problems of the node's animated params at `frame`: an expression that cannot be evaluated there
// (x/0), or a resolved value that fails the param's own check. Pointers name the param.
std::vector<Problem> animationProblemsAt(const Node& node, int frame);

// Resolves `path` against `baseDir` unless it is absolute.
std::string resolvePath(const std::string& baseDir, const std::string& path);

}  // namespace gouache
