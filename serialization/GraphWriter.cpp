// Writing a graph file: the document in the reader's order, pretty printed, saved atomically.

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

namespace gouache::json {

// Pretty printer: two-space indent like dump(2), but arrays of scalars stay on one line so a
// colour reads as [0.1, 0.2, 0.3, 1.0] instead of six lines.
void writePretty(const Json& j, std::string& out, int indent) {
    auto pad = [&](int n) { out.append(static_cast<std::size_t>(n), ' '); };
    if (j.is_object()) {
        if (j.empty()) {
            out += "{}";
            return;
        }
        out += "{\n";
        bool first = true;
        for (const auto& [key, value] : j.items()) {
            if (!first) out += ",\n";
            first = false;
            pad(indent + 2);
            out += jsonQuoted(key);
            out += ": ";
            writePretty(value, out, indent + 2);
        }
        out += "\n";
        pad(indent);
        out += "}";
    } else if (j.is_array()) {
        bool flat = std::none_of(j.begin(), j.end(), [](const Json& e) { return e.is_structured(); });
        // Short lists of points ([[x, y], ...]) also stay on one line.
        bool points = !flat && std::all_of(j.begin(), j.end(), [](const Json& e) {
            return e.is_array() && std::none_of(e.begin(), e.end(), [](const Json& x) { return x.is_structured(); });
        });
        if (points) {
            std::string line = "[";
            for (std::size_t i = 0; i < j.size(); ++i) {
                if (i) line += ", ";
                writePretty(j[i], line, 0);
            }
            line += "]";
            if (line.size() <= 100) {
                out += line;
                return;
            }
        }
        if (flat) {
            out += "[";
            for (std::size_t i = 0; i < j.size(); ++i) {
                if (i) out += ", ";
                out += dumpJson(j[i]);
            }
            out += "]";
            return;
        }
        out += "[\n";
        for (std::size_t i = 0; i < j.size(); ++i) {
            if (i) out += ",\n";
            pad(indent + 2);
            writePretty(j[i], out, indent + 2);
        }
        out += "\n";
        pad(indent);
        out += "]";
    } else {
        out += dumpJson(j);  // doubles print with enough digits to read back bit-identically
    }
}

}  // namespace gouache::json

namespace gouache {

using namespace json;

std::string saveGraphString(const Graph& graph) {
    Json root = Json::object();
    root["format"] = kGraphFormatName;
    root["version"] = kGraphFormatVersion;

    Json settings = Json::object();
    settings["width"] = graph.settings().size.width;
    settings["height"] = graph.settings().size.height;
    settings["working_format"] = formatName(graph.settings().format);
    if (!graph.settings().ocioConfig.empty()) settings["ocio_config"] = graph.settings().ocioConfig;
    root["settings"] = std::move(settings);

    Json nodes = Json::object();
    for (const Node& node : graph.nodes()) {
        Json n = Json::object();
        n["type"] = node.type->name;
        if (!node.params.empty()) {
            Json params = Json::object();
            for (const auto& [name, value] : node.params) {
                // Canonical storage, so an int set on a float param is written as a float.
                const ParamSpec* spec = node.type->findParam(name);
                if (const ParamAnimation* anim = node.animation(name)) {
                    params[name] = animationToJson(spec, *anim);
                    continue;
                }
                params[name] = paramToJson(spec ? normaliseParamValue(*spec, value) : value,
                                           spec && spec->type == ParamType::FloatList ? spec->group : 1);
            }
            n["params"] = std::move(params);
        }
        if (!node.inputs.empty()) {
            Json inputs = Json::object();
            for (const auto& [port, source] : node.inputs) inputs[port] = source.str();
            n["inputs"] = std::move(inputs);
        }
        nodes[node.id] = std::move(n);
    }
    root["nodes"] = std::move(nodes);

    if (!graph.markedOutputs().empty()) {
        Json outputs = Json::array();
        for (const PortRef& o : graph.markedOutputs()) outputs.push_back(o.str());
        root["outputs"] = std::move(outputs);
    }

    std::string out;
    writePretty(root, out, 0);
    out += '\n';
    return out;
}

Status saveGraphFile(const Graph& graph, const std::string& path) {
    const std::string text = saveGraphString(graph);
    const std::string tmp = temporaryPathFor(path);
    auto fail = [&](int err) {
        discardTemporary(tmp);
        return Error(ErrorKind::Write, path + ": cannot write graph file: " + std::strerror(err));
    };
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) return fail(errno);
    bool ok =
        std::fwrite(text.data(), 1, text.size(), f) == text.size() && std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
    int err = errno;
    if (std::fclose(f) != 0 && ok) {
        ok = false;
        err = errno;
    }
    if (!ok) return fail(err);
    return commitTemporary(tmp, path);
}

}  // namespace gouache
