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

Status setParamFromJsonText(Graph& graph, const std::string& nodeId, const std::string& param,
                            const std::string& text) {
    const std::string where = "/nodes/" + nodeId + "/params/" + param + ": ";
    auto invalid = [&](const std::string& message) { return Error(ErrorKind::InvalidGraph, where + message); };
    const Node* node = graph.findNode(nodeId);
    if (!node) {
        std::vector<std::string> ids;
        for (const Node& n : graph.nodes()) ids.push_back(n.id);
        return Error(ErrorKind::InvalidGraph, "/nodes/" + nodeId + ": no node '" + nodeId + "'" +
                                                  (ids.empty() ? std::string() : "; nodes: " + joined(ids)));
    }
    const ParamSpec* spec = node->type->findParam(param);
    if (!spec)
        return invalid("node '" + nodeId + "' (" + node->type->name + ") has no param '" + param + "'" +
                       (node->type->params.empty() ? std::string() : "; params: " + paramNames(*node->type)));
    if (const JsonShapeProblem shape = jsonShapeProblem(text); shape.at != std::string::npos)
        return invalid("the value is refused: " + shape.what);
    Json value = Json::parse(text, nullptr, /*allow_exceptions=*/false);
    if (value.is_discarded()) return invalid("not JSON: " + text.substr(0, 80));
    if (value.is_object() && spec->type != ParamType::Json) {  // keyframes or an expression, as in the file
        Problem problem;
        auto anim = animationFromJson(*spec, value, "", problem);
        if (!anim) return invalid(problem.line());
        auto st = graph.setAnimation(nodeId, param, std::move(*anim));
        if (!st) return Error(ErrorKind::InvalidGraph, st.error().message);
        return {};
    }
    auto v = paramFromJson(*spec, value);
    if (!v) return invalid(v.error().message);
    auto st = graph.setParam(nodeId, param, std::move(*v));
    if (!st) {
        Error e = st.error();
        if (e.message.rfind("/nodes/", 0) != 0) e.message = where + e.message;
        return e;
    }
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

    const Node* node = graph.findNode(nodeId);
    if (!node) {
        std::vector<std::string> ids;
        for (const Node& n : graph.nodes()) ids.push_back(n.id);
        return usage("no node '" + nodeId + "'" + (ids.empty() ? std::string() : "; nodes: " + joined(ids)));
    }
    const ParamSpec* spec = node->type->findParam(param);
    if (!spec) {
        return usage("node '" + nodeId + "' (" + node->type->name + ") has no param '" + param + "'" +
                     (node->type->params.empty() ? std::string() : "; params: " + paramNames(*node->type)));
    }

    if (const JsonShapeProblem shape = jsonShapeProblem(text); shape.at != std::string::npos)
        return usage("the value of " + nodeId + "." + param + " is refused: " + shape.what);
    Json value = Json::parse(text, nullptr, /*allow_exceptions=*/false);
    // Keyframes or an expression, as in the file: {"keys": [[1, 0], [10, 2]]}, {"expr": "frame*0.1"}.
    if (!value.is_discarded() && value.is_object() && spec->type != ParamType::Json) {
        Problem problem;
        auto anim = animationFromJson(*spec, value, "", problem);
        if (!anim) return usage(problem.line());
        auto st = graph.setAnimation(nodeId, param, std::move(*anim));
        if (!st) return usage(st.error().message);
        return {};
    }
    // Not JSON, or JSON of another kind for a string param (path=123, name=true): the text itself.
    bool stringParam =
        spec->type == ParamType::String || spec->type == ParamType::Enum || spec->type == ParamType::Path;
    if (value.is_discarded() || (stringParam && !value.is_string())) value = text;

    auto v = paramFromJson(*spec, value);
    if (!v) return usage(v.error().message);
    auto st = graph.setParam(nodeId, param, std::move(*v));
    if (!st) return usage(st.error().message);
    return {};
}

}  // namespace gouache
