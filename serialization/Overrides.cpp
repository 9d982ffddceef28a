// `--set NODE.PARAM=VALUE`: a param override with the reader's checks and messages.

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <set>
#include <stdexcept>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include "core/AtomicFile.h"
#include "core/WorkingFormat.h"
#include "graph/ParamAnimation.h"
#include "serialization/GraphJson.h"
#include "serialization/JsonValues.h"

namespace gouache {

using namespace json;

namespace {

// The node's param spec, or what is wrong (no such node, no such param), unprefixed.
struct SpecLookup {
    const ParamSpec* spec = nullptr;
    std::string problem;
    bool noNode = false;
};

SpecLookup findSpec(const Graph& graph, const std::string& nodeId, const std::string& param) {
    const Node* node = graph.findNode(nodeId);
    if (!node) {
        std::vector<std::string> ids;
        for (const Node& n : graph.nodes()) ids.push_back(n.id);
        return {nullptr, "no node '" + nodeId + "'" + (ids.empty() ? std::string() : "; nodes: " + joined(ids)), true};
    }
    const ParamSpec* spec = node->type->findParam(param);
    if (!spec)
        return {nullptr,
                "node '" + nodeId + "' (" + node->type->name + ") has no param '" + param + "'" +
                    (node->type->params.empty() ? std::string() : "; params: " + paramNames(*node->type)),
                false};
    return {spec, {}, false};
}

// What both paths share once the value is JSON: keyframes or an expression, as in the file
// ({"keys": [[1, 0], [10, 2]]}, {"expr": "frame*0.1"}), else the value itself. The problem, unprefixed.
std::optional<std::string> setFromJson(Graph& graph, const std::string& nodeId, const std::string& param,
                                       const ParamSpec& spec, const Json& value) {
    if (value.is_object() && spec.type != ParamType::Json) {
        Problem problem;
        auto anim = animationFromJson(spec, value, "", problem);
        if (!anim) return problem.line();
        auto st = graph.setAnimation(nodeId, param, std::move(*anim));
        if (!st) return st.error().message;
        return std::nullopt;
    }
    auto v = paramFromJson(spec, value);
    if (!v) return v.error().message;
    auto st = graph.setParam(nodeId, param, std::move(*v));
    if (!st) return st.error().message;
    return std::nullopt;
}

}  // namespace

Status setParamFromJsonText(Graph& graph, const std::string& nodeId, const std::string& param,
                            const std::string& text) {
    const std::string where = "/nodes/" + nodeId + "/params/" + param + ": ";
    auto invalid = [&](const std::string& message) {
        // A message that already names its pointer keeps it.
        return Error(ErrorKind::InvalidGraph, message.rfind("/nodes/", 0) == 0 ? message : where + message);
    };
    const SpecLookup found = findSpec(graph, nodeId, param);
    if (found.noNode) return Error(ErrorKind::InvalidGraph, "/nodes/" + nodeId + ": " + found.problem);
    if (!found.spec) return invalid(found.problem);
    if (const JsonShapeProblem shape = jsonShapeProblem(text); shape.at != std::string::npos)
        return invalid("the value is refused: " + shape.what);
    Json value = Json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (value.is_discarded()) return invalid("not JSON: " + text.substr(0, 80));
    if (auto problem = setFromJson(graph, nodeId, param, *found.spec, value)) return invalid(*problem);
    return {};
}

Status applyParamOverride(Graph& graph, const std::string& assignment) {
    const std::string prefix = "--set " + assignment + ": ";
    auto usage = [&](const std::string& message) { return Error(ErrorKind::Usage, prefix + message); };

    auto eq = assignment.find('=');
    auto dot = assignment.find('.');
    if (eq == std::string::npos || dot == std::string::npos || dot > eq) return usage("expected NODE.PARAM=VALUE");
    const std::string nodeId = assignment.substr(0, dot);
    const std::string param = assignment.substr(dot + 1, eq - dot - 1);
    const std::string text = assignment.substr(eq + 1);

    const SpecLookup found = findSpec(graph, nodeId, param);
    if (!found.spec) return usage(found.problem);
    const ParamSpec* spec = found.spec;

    if (const JsonShapeProblem shape = jsonShapeProblem(text); shape.at != std::string::npos)
        return usage("the value of " + nodeId + "." + param + " is refused: " + shape.what);
    Json value = Json::parse(text, nullptr, /*allow_exceptions=*/false);
    // Not JSON, or JSON of another kind for a string param (path=123, name=true): the text itself.
    bool stringParam =
        spec->type == ParamType::String || spec->type == ParamType::Enum || spec->type == ParamType::Path;
    if (value.is_discarded() || (stringParam && !value.is_string() && !value.is_object())) value = text;
    if (auto problem = setFromJson(graph, nodeId, param, *spec, value)) return usage(*problem);
    return {};
}

}  // namespace gouache
