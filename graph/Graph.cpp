#include "graph/Graph.h"

#include <algorithm>
#include <filesystem>
#include <functional>
#include <set>

#include "core/DeepStack.h"

namespace gouache {

PortRef PortRef::parse(const std::string& s) {
    auto dot = s.find('.');
    if (dot == std::string::npos) return {s, ""};
    return {s.substr(0, dot), s.substr(dot + 1)};
}

const PortRef* Node::inputFor(const std::string& port) const {
    for (const auto& [p, src] : inputs)
        if (p == port) return &src;
    return nullptr;
}

const ParamAnimation* Node::animation(const std::string& param) const {
    for (const auto& [p, a] : animations)
        if (p == param) return &a;
    return nullptr;
}

bool Node::isAnimated() const {
    return std::any_of(animations.begin(), animations.end(), [](const auto& a) { return a.second.varies(); });
}

ParamSet Node::paramSet(int frame) const {
    if (animations.empty()) return ParamSet(*type, params);
    auto resolved = std::make_shared<ParamSet::Explicit>(params);
    for (auto& [name, v] : *resolved) {
        const ParamAnimation* a = animation(name);
        const ParamSpec* spec = a ? type->findParam(name) : nullptr;
        if (!spec) continue;
        // A failure keeps the stand-in; Plan::build reports it (animationProblemsAt) before anything runs.
        if (auto r = resolveAnimation(*spec, *a, double(frame)); r.ok()) v = std::move(*r);
    }
    return ParamSet(*type, std::shared_ptr<const ParamSet::Explicit>(std::move(resolved)));
}

std::vector<Problem> animationProblemsAt(const Node& node, int frame) {
    std::vector<Problem> out;
    for (const auto& [name, a] : node.animations) {
        const ParamSpec* spec = node.type->findParam(name);
        if (!spec) continue;
        std::string where = nodePointer(node.id) + "/params/" + jsonPointerToken(name);
        auto r = resolveAnimation(*spec, a, double(frame));
        if (!r.ok()) out.push_back({where + "/expr", r.error().message});
        else if (auto problem = checkParamValue(*spec, *r))
            out.push_back({where, "at frame " + std::to_string(frame) + ": " + *problem});
    }
    return out;
}

std::string jsonPointerToken(const std::string& s) {
    std::string out;
    for (char c : s) {
        if (c == '~') out += "~0";
        else if (c == '/') out += "~1";
        else out += c;
    }
    return out;
}

std::string nodePointer(const std::string& id) { return "/nodes/" + jsonPointerToken(id); }

std::string resolvePath(const std::string& baseDir, const std::string& path) {
    if (path.empty()) return path;
    std::filesystem::path p(path);
    if (p.is_absolute() || baseDir.empty() || baseDir == ".") return path;
    return (std::filesystem::path(baseDir) / p).string();
}

static bool validId(const std::string& id) {
    if (id.empty()) return false;
    return std::all_of(id.begin(), id.end(),
                       [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'; });
}

Status Graph::addNode(const std::string& type, const std::string& id) {
    const NodeType* t = registry_->find(type);
    if (!t) return Error(ErrorKind::InvalidGraph, nodePointer(id) + ": unknown node type '" + type + "'");
    if (!validId(id))
        return Error(ErrorKind::InvalidGraph,
                     nodePointer(id) + ": node id '" + id + "' must be non-empty letters, digits, '_' or '-'");
    if (index_.count(id))
        return Error(ErrorKind::InvalidGraph, nodePointer(id) + ": a node with this id already exists");
    Node n;
    n.id = id;
    n.type = t;
    index_[id] = int(nodes_.size());
    nodes_.push_back(std::move(n));
    return {};
}

Status Graph::removeNode(const std::string& id) {
    auto it = index_.find(id);
    if (it == index_.end()) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    nodes_.erase(nodes_.begin() + it->second);
    index_.clear();
    for (std::size_t i = 0; i < nodes_.size(); ++i) index_[nodes_[i].id] = int(i);
    return {};
}

Node* Graph::findMutable(const std::string& id) {
    auto it = index_.find(id);
    return it == index_.end() ? nullptr : &nodes_[it->second];
}

const Node* Graph::findNode(const std::string& id) const {
    auto it = index_.find(id);
    return it == index_.end() ? nullptr : &nodes_[it->second];
}

int Graph::indexOf(const std::string& id) const {
    auto it = index_.find(id);
    return it == index_.end() ? -1 : it->second;
}

static std::string paramNames(const NodeType& t) {
    std::string s;
    for (const auto& p : t.params) s += (s.empty() ? "" : ", ") + p.name;
    return s.empty() ? "(none)" : s;
}

static std::string portNames(const NodeType& t) {
    std::string s;
    for (const auto& p : t.inputs) s += (s.empty() ? "" : ", ") + p.name;
    return s.empty() ? "(none)" : s;
}

Status Graph::setParam(const std::string& id, const std::string& param, ParamValue value) {
    Node* n = findMutable(id);
    if (!n) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    const ParamSpec* spec = n->type->findParam(param);
    std::string where = nodePointer(id) + "/params/" + jsonPointerToken(param);
    if (!spec)
        return Error(ErrorKind::InvalidGraph, where + ": node type '" + n->type->name + "' has no param '" + param +
                                                  "'; params: " + paramNames(*n->type));
    if (auto problem = checkParamValue(*spec, value)) return Error(ErrorKind::InvalidGraph, where + ": " + *problem);
    value = normaliseParamValue(*spec, value);
    std::erase_if(n->animations, [&](const auto& a) { return a.first == param; });
    for (auto& [name, v] : n->params)
        if (name == param) {
            v = std::move(value);
            return {};
        }
    n->params.emplace_back(param, std::move(value));
    return {};
}

Status Graph::setAnimation(const std::string& id, const std::string& param, ParamAnimation animation) {
    Node* n = findMutable(id);
    if (!n) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    const ParamSpec* spec = n->type->findParam(param);
    std::string where = nodePointer(id) + "/params/" + jsonPointerToken(param);
    if (!spec)
        return Error(ErrorKind::InvalidGraph, where + ": node type '" + n->type->name + "' has no param '" + param +
                                                  "'; params: " + paramNames(*n->type));
    if (auto problem = checkAnimation(*spec, animation))
        return Error(ErrorKind::InvalidGraph, where + problem->where + ": " + problem->message);
    for (auto& k : animation.keys) k.value = normaliseParamValue(*spec, k.value);
    // The stand-in value in `params` (see Node::animations).
    ParamValue standIn = spec->defaultValue;
    if (!animation.keys.empty()) standIn = animation.keys.front().value;
    else if (auto r = resolveAnimation(*spec, animation, 1.0); r.ok() && !checkParamValue(*spec, *r)) standIn = *r;
    bool found = false;
    for (auto& [name, v] : n->params)
        if (name == param) {
            v = standIn;
            found = true;
        }
    if (!found) n->params.emplace_back(param, standIn);
    for (auto& [name, a] : n->animations)
        if (name == param) {
            a = std::move(animation);
            return {};
        }
    n->animations.emplace_back(param, std::move(animation));
    return {};
}

Status Graph::clearParam(const std::string& id, const std::string& param) {
    Node* n = findMutable(id);
    if (!n) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    std::erase_if(n->params, [&](const auto& p) { return p.first == param; });
    std::erase_if(n->animations, [&](const auto& a) { return a.first == param; });
    return {};
}

Status Graph::connect(const PortRef& source, const std::string& id, const std::string& inputPort) {
    Node* n = findMutable(id);
    if (!n) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    if (n->type->findInput(inputPort) < 0)
        return Error(ErrorKind::InvalidGraph, nodePointer(id) + "/inputs/" + jsonPointerToken(inputPort) +
                                                  ": node type '" + n->type->name + "' has no input '" + inputPort +
                                                  "'; inputs: " + portNames(*n->type));
    for (auto& [port, src] : n->inputs)
        if (port == inputPort) {
            src = source;
            return {};
        }
    n->inputs.emplace_back(inputPort, source);
    return {};
}

Status Graph::disconnect(const std::string& id, const std::string& inputPort) {
    Node* n = findMutable(id);
    if (!n) return Error(ErrorKind::Usage, nodePointer(id) + ": no such node");
    std::erase_if(n->inputs, [&](const auto& p) { return p.first == inputPort; });
    return {};
}

void Graph::addOutput(const PortRef& output) {
    if (std::find(outputs_.begin(), outputs_.end(), output) == outputs_.end()) outputs_.push_back(output);
}

std::vector<PortRef> Graph::effectiveOutputs() const {
    if (!outputs_.empty()) return outputs_;
    std::vector<PortRef> sinks;
    for (const auto& n : nodes_)
        if (n.type->isSink()) sinks.push_back({n.id, ""});
    return sinks;
}

std::vector<Problem> Graph::validate() const {
    if (nodes_.size() > kMaxGraphNodes)
        return {{"/nodes", "the graph has " + std::to_string(nodes_.size()) + " nodes; at most " +
                               std::to_string(kMaxGraphNodes)}};
    // The cycle search recurses once per node along a chain (core/DeepStack.h).
    return withStackForDepth(nodes_.size(), [this] { return validateUnbounded(); });
}

std::vector<Problem> Graph::validateUnbounded() const {
    std::vector<Problem> problems;
    // Links.
    for (const auto& n : nodes_) {
        for (const auto& [port, src] : n.inputs) {
            std::string where = nodePointer(n.id) + "/inputs/" + jsonPointerToken(port);
            const Node* s = findNode(src.node);
            if (!s) {
                problems.push_back({where, "links to node '" + src.node + "', which does not exist"});
                continue;
            }
            if (s->type->isSink()) {
                problems.push_back({where, "node '" + s->id + "' (" + s->type->name + ") has no outputs to link from"});
                continue;
            }
            if (!src.port.empty() && s->type->findOutput(src.port) < 0) {
                std::string outs;
                for (const auto& o : s->type->outputs) outs += (outs.empty() ? "" : ", ") + o;
                problems.push_back({where, "node '" + s->id + "' (" + s->type->name + ") has no output '" + src.port +
                                               "'; outputs: " + outs});
            }
        }
        for (const auto& spec : n.type->inputs)
            if (!spec.optional && !n.inputFor(spec.name))
                problems.push_back({nodePointer(n.id) + "/inputs",
                                    "required input '" + spec.name + "' of " + n.type->name + " is not connected"});
    }
    // Outputs.
    auto outs = effectiveOutputs();
    if (outs.empty())
        problems.push_back({"/outputs", "nothing to render: no outputs are marked and there is no write node"});
    for (std::size_t i = 0; i < outputs_.size(); ++i) {
        const Node* s = findNode(outputs_[i].node);
        std::string where = "/outputs/" + std::to_string(i);
        if (!s) problems.push_back({where, "names node '" + outputs_[i].node + "', which does not exist"});
        else if (!outputs_[i].port.empty() && s->type->findOutput(outputs_[i].port) < 0)
            problems.push_back({where, "node '" + s->id + "' has no output '" + outputs_[i].port + "'"});
    }
    // Cycles: depth-first search; a link back to a node on the stack closes a cycle.
    std::vector<int> state(nodes_.size(), 0);  // 0 new, 1 on stack, 2 done
    std::vector<int> stack;
    std::set<std::set<int>> reported;
    std::function<void(int)> visit = [&](int i) {
        state[i] = 1;
        stack.push_back(i);
        for (const auto& [port, src] : nodes_[i].inputs) {
            int j = indexOf(src.node);
            if (j < 0) continue;
            if (state[j] == 1) {
                auto from = std::find(stack.begin(), stack.end(), j);
                std::set<int> members(from, stack.end());
                if (reported.insert(members).second) {
                    // Report in data-flow order: j feeds ... feeds i feeds j.
                    std::string text;
                    std::vector<int> seq(from, stack.end());
                    std::reverse(seq.begin(), seq.end());
                    std::rotate(seq.begin(), seq.end() - 1, seq.end());  // start at j, the node named
                    for (int k : seq) text += nodes_[k].id + " -> ";
                    text += nodes_[seq.front()].id;
                    problems.push_back({nodePointer(nodes_[j].id),
                                        "cycle through " + std::to_string(members.size()) + " node(s): " + text});
                }
            } else if (state[j] == 0) {
                visit(j);
            }
        }
        stack.pop_back();
        state[i] = 2;
    };
    for (std::size_t i = 0; i < nodes_.size(); ++i)
        if (state[i] == 0) visit(int(i));
    return problems;
}

bool Graph::operator==(const Graph& o) const {
    if (registry_ != o.registry_ || outputs_ != o.outputs_ || !(settings_ == o.settings_) ||
        nodes_.size() != o.nodes_.size())
        return false;
    for (std::size_t i = 0; i < nodes_.size(); ++i) {
        const Node &a = nodes_[i], &b = o.nodes_[i];
        if (a.id != b.id || a.type != b.type || a.params != b.params || a.inputs != b.inputs ||
            a.animations != b.animations)
            return false;
    }
    return true;
}

}  // namespace gouache
