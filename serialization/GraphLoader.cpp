// Reading a graph file: parse (duplicate keys reported), check its shape, load nodes, params,
// links and outputs, every problem at its JSON pointer (serialization/GraphJson.h).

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
#include "serialization/DuplicateKeys.h"
#include "serialization/GraphJson.h"
#include "serialization/JsonValues.h"

namespace gouache::json {

class Loader {
public:
    Loader(const NodeRegistry& registry, std::string baseDir) : registry_(registry), graph_(registry) {
        graph_.setBaseDir(std::move(baseDir));
    }

    void add(std::string where, std::string message) {
        // Graph's own errors already start with the pointer; do not say it twice.
        if (!where.empty() && message.rfind(where + ": ", 0) == 0) message.erase(0, where.size() + 2);
        reported_.insert(where);
        problems_.push_back({std::move(where), std::move(message)});
    }

    void load(const Json& root) {
        if (!root.is_object()) {
            add("", "expected a JSON object at the top level, found " + describe(root));
            return;
        }
        checkKeys(root, "", {"format", "version", "settings", "nodes", "outputs", "comment"});
        if (!checkHeader(root)) return;
        if (auto it = root.find("settings"); it != root.end()) loadSettings(*it);
        if (auto it = root.find("nodes"); it != root.end()) loadNodes(*it);
        else add("/nodes", "missing \"nodes\" (an object keyed by node id)");
        if (auto it = root.find("outputs"); it != root.end()) loadOutputs(*it);
        if (auto it = root.find("comment"); it != root.end()) checkComment(*it, "/comment");

        // Links to nodes that could not be added (unknown type, bad id) are not dangling: the
        // node is there, its problem is already reported.
        for (const auto& [where, node] : linksTo_)
            if (skipped_.count(node)) reported_.insert(where);
        // A skipped node may be the write node, so "nothing to render" would mislead.
        if (!skipped_.empty()) reported_.insert("/outputs");
        // One problem per location: validate() does not repeat a place the schema pass already named.
        for (Problem& p : graph_.validate()) {
            remapOutputPointer(p.where);
            if (!reported_.count(p.where)) problems_.push_back(std::move(p));
        }
    }

    GraphLoad finish() {
        GraphLoad out;
        out.problems = std::move(problems_);
        if (out.problems.empty()) out.graph.emplace(std::move(graph_));
        return out;
    }

private:
    void checkKeys(const Json& object, const std::string& pointer, const std::vector<std::string>& allowed) {
        for (const auto& [key, value] : object.items()) {
            if (std::find(allowed.begin(), allowed.end(), key) == allowed.end())
                add(child(pointer, key), "unknown key '" + key + "'; expected one of: " + joined(allowed));
        }
    }

    void checkComment(const Json& j, const std::string& pointer) {
        if (!j.is_string()) add(pointer, "expected string, found " + describe(j));
    }

    // Returns false when the rest cannot be read as this version (another format, a newer version).
    bool checkHeader(const Json& root) {
        auto f = root.find("format");
        if (f == root.end()) {
            add("/format", std::string("missing \"format\": expected \"") + kGraphFormatName + "\"");
        } else if (!f->is_string() || f->get<std::string>() != kGraphFormatName) {
            add("/format", std::string("expected \"") + kGraphFormatName + "\", found " + describe(*f));
            return false;
        }
        auto v = root.find("version");
        std::int64_t version = 0;
        if (v == root.end()) {
            add("/version", "missing \"version\": expected " + std::to_string(kGraphFormatVersion));
        } else if (!v->is_number_integer()) {
            add("/version", "expected integer " + std::to_string(kGraphFormatVersion) + ", found " + describe(*v));
        } else if (!integralNumber(*v, version) || version > kGraphFormatVersion) {
            add("/version", "this Gouache reads version " + std::to_string(kGraphFormatVersion) + "; found version " +
                                dumpJson(*v));
            return false;
        } else if (version < 1) {
            add("/version", "expected version " + std::to_string(kGraphFormatVersion) + ", found version " +
                                std::to_string(version));
            return false;
        }
        return true;
    }

    void loadSettings(const Json& s) {
        if (!s.is_object()) {
            add("/settings", "expected object, found " + describe(s));
            return;
        }
        checkKeys(s, "/settings", {"width", "height", "working_format", "ocio_config"});
        GraphSettings& settings = graph_.settings();
        auto dimension = [&](const char* key, int& out) {
            auto it = s.find(key);
            if (it == s.end()) return;
            std::int64_t v = 0;
            if (integralNumber(*it, v) && v >= 1 && v <= kMaxGraphSize) out = static_cast<int>(v);
            else
                add(child("/settings", key), "expected integer in [1, " + std::to_string(kMaxGraphSize) + "], found " +
                                                 (it->is_number() ? dumpJson(*it) : describe(*it)));
        };
        dimension("width", settings.size.width);
        dimension("height", settings.size.height);
        if (auto it = s.find("working_format"); it != s.end()) {
            std::optional<gpu::Format> format;
            if (it->is_string()) {
                auto parsed = parseFormat(it->get<std::string>());
                if (parsed) format = *parsed;
            }
            if (format) settings.format = *format;
            else add("/settings/working_format", "expected \"half\" or \"float\", found " + describe(*it));
        }
        if (auto it = s.find("ocio_config"); it != s.end()) {
            if (it->is_string()) settings.ocioConfig = it->get<std::string>();
            else add("/settings/ocio_config", "expected a path (string), found " + describe(*it));
        }
    }

    void loadNodes(const Json& nodes) {
        if (!nodes.is_object()) {
            add("/nodes", "expected object keyed by node id, found " + describe(nodes));
            return;
        }
        for (const auto& [id, node] : nodes.items()) loadNode(id, node);
    }

    void loadNode(const std::string& id, const Json& node) {
        const std::string pointer = nodePointer(id);
        bool idOk = isValidId(id);
        if (!idOk)
            add(pointer, "invalid node id " + quotedForMessage(id) +
                             ": ids are non-empty and use only letters, digits, '_' and '-'");
        if (!node.is_object()) {
            add(pointer, "expected object with a \"type\", found " + describe(node));
            skipped_.insert(id);
            return;
        }
        checkKeys(node, pointer, {"type", "params", "inputs", "comment"});

        const NodeType* type = nullptr;
        auto t = node.find("type");
        if (t == node.end()) {
            add(child(pointer, "type"), "missing \"type\"; known types: " + knownTypes(registry_));
        } else if (!t->is_string()) {
            add(child(pointer, "type"), "expected string, found " + describe(*t));
        } else {
            type = registry_.find(t->get<std::string>());
            if (!type)
                add(child(pointer, "type"),
                    "unknown node type '" + t->get<std::string>() + "'; known types: " + knownTypes(registry_));
        }

        bool added = false;
        if (type && idOk) {
            auto st = graph_.addNode(type->name, id);
            if (st) added = true;
            else add(pointer, st.error().message);
        }
        if (!added) skipped_.insert(id);

        if (auto it = node.find("params"); it != node.end()) loadParams(id, pointer, type, added, *it);
        if (auto it = node.find("inputs"); it != node.end()) loadInputs(id, pointer, type, added, *it);
        if (auto it = node.find("comment"); it != node.end()) checkComment(*it, child(pointer, "comment"));
    }

    void loadParams(const std::string& id, const std::string& nodePtr, const NodeType* type, bool added,
                    const Json& params) {
        const std::string pointer = child(nodePtr, "params");
        if (!params.is_object()) {
            add(pointer, "expected object of param values, found " + describe(params));
            return;
        }
        if (!type) return;  // nothing to check against; the type problem is already reported
        for (const auto& [name, value] : params.items()) {
            const std::string where = child(pointer, name);
            const ParamSpec* spec = type->findParam(name);
            if (!spec) {
                add(where, unknownParamMessage(*type, name));
                continue;
            }
            // An object is never a static value (except for json params): keyframes or an expression.
            if (value.is_object() && spec->type != ParamType::Json) {
                Problem problem;
                auto anim = animationFromJson(*spec, value, where, problem);
                if (!anim) {
                    add(problem.where, problem.message);
                    continue;
                }
                if (added) {
                    auto st = graph_.setAnimation(id, name, std::move(*anim));
                    if (!st) add(where, st.error().message);
                }
                continue;
            }
            auto v = paramFromJson(*spec, value);
            if (!v) {
                add(where, v.error().message);
                continue;
            }
            if (added) {
                auto st = graph_.setParam(id, name, std::move(*v));
                if (!st) add(where, st.error().message);
            }
        }
    }

    void loadInputs(const std::string& id, const std::string& nodePtr, const NodeType* type, bool added,
                    const Json& inputs) {
        const std::string pointer = child(nodePtr, "inputs");
        if (!inputs.is_object()) {
            add(pointer, "expected object mapping input port to \"node\" or \"node.port\", found " + describe(inputs));
            return;
        }
        for (const auto& [port, value] : inputs.items()) {
            const std::string where = child(pointer, port);
            if (type && type->findInput(port) < 0) {
                std::vector<std::string> ports;
                for (const PortSpec& p : type->inputs) ports.push_back(p.name);
                add(where, ports.empty() ? "node type '" + type->name + "' has no input ports"
                                         : "unknown input port '" + port + "' for node type '" + type->name +
                                               "'; ports: " + joined(ports));
                continue;
            }
            std::optional<PortRef> source = value.is_string() ? parseLink(value.get<std::string>()) : std::nullopt;
            if (!source) {
                add(where, "expected link \"node\" or \"node.port\", found " + describe(value));
                continue;
            }
            linksTo_.emplace_back(where, source->node);
            if (added) {
                auto st = graph_.connect(*source, id, port);
                if (!st) add(where, st.error().message);
            }
        }
    }

    void loadOutputs(const Json& outputs) {
        if (!outputs.is_array()) {
            add("/outputs", "expected array of \"node\" or \"node.port\", found " + describe(outputs));
            return;
        }
        for (std::size_t i = 0; i < outputs.size(); ++i) {
            const Json& o = outputs[i];
            std::optional<PortRef> ref = o.is_string() ? parseLink(o.get<std::string>()) : std::nullopt;
            if (!ref) {
                add(child("/outputs", i), "expected \"node\" or \"node.port\", found " + describe(o));
                continue;
            }
            linksTo_.emplace_back(child("/outputs", i), ref->node);
            std::size_t before = graph_.markedOutputs().size();
            graph_.addOutput(*ref);
            if (graph_.markedOutputs().size() > before) outputFileIndex_.push_back(i);  // repeats are merged
        }
    }

    // Graph::validate() counts its own outputs; skipped or repeated entries shift the file's
    // indices, so "/outputs/<graph index>" is rewritten to the index in the file.
    void remapOutputPointer(std::string& where) const {
        const std::string prefix = "/outputs/";
        if (where.rfind(prefix, 0) != 0) return;
        std::size_t end = where.find('/', prefix.size());
        std::string digits =
            where.substr(prefix.size(), end == std::string::npos ? std::string::npos : end - prefix.size());
        if (digits.empty() || !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; }))
            return;
        std::size_t index = std::stoul(digits);
        if (index >= outputFileIndex_.size()) return;
        where = prefix + std::to_string(outputFileIndex_[index]) +
                (end == std::string::npos ? std::string() : where.substr(end));
    }

    const NodeRegistry& registry_;
    Graph graph_;
    std::vector<Problem> problems_;
    std::set<std::string> reported_;  // pointers that already have a problem
    std::set<std::string> skipped_;   // node ids present in the file but not added to the graph
    std::vector<std::pair<std::string, std::string>> linksTo_;  // (pointer, source node id)
    std::vector<std::size_t> outputFileIndex_;                  // graph output index → index in "outputs"
};

}  // namespace gouache::json

namespace gouache {

using namespace json;

std::string GraphLoad::message() const {
    std::string out;
    for (const Problem& p : problems) {
        if (!out.empty()) out += '\n';
        out += p.line();
    }
    return out;
}

GraphLoad loadGraphString(const std::string& text, const NodeRegistry& registry, const std::string& baseDir,
                          const std::string& sourceName) {
    if (text.size() > kMaxGraphFileBytes) {
        GraphLoad out;
        out.kind = ErrorKind::InvalidGraph;
        out.problems.push_back({"", sourceName + ": the graph is " + std::to_string(text.size() >> 20) +
                                        " MiB; graph files are at most " + std::to_string(kMaxGraphFileBytes >> 20) +
                                        " MiB"});
        return out;
    }
    if (const JsonShapeProblem shape = jsonShapeProblem(text); shape.at != std::string::npos) {
        auto [line, column] = lineColumn(text, shape.at);
        GraphLoad out;
        out.problems.push_back(
            {"", sourceName + ":" + std::to_string(line) + ":" + std::to_string(column) + ": refused: " + shape.what});
        return out;
    }
    std::vector<Problem> duplicates;
    Json root;
    try {
        GraphJsonSax sax(root, duplicates);
        Json::sax_parse(text, &sax);
    } catch (const Json::parse_error& e) {
        GraphLoad out;
        out.problems.push_back({"", syntaxErrorMessage(text, e, sourceName)});
        return out;
    } catch (const std::exception& e) {
        GraphLoad out;
        out.problems.push_back({"", sourceName + ": invalid JSON: " + e.what()});
        return out;
    }

    Loader loader(registry, baseDir);
    for (Problem& p : duplicates) loader.add(std::move(p.where), std::move(p.message));
    loader.load(root);
    return loader.finish();
}

GraphLoad loadGraphFile(const std::string& path, const NodeRegistry& registry) {
    auto cannotRead = [&](int err) {
        GraphLoad out;
        out.kind = ErrorKind::Input;
        out.problems.push_back({"", path + ": cannot read graph file: " + std::strerror(err)});
        return out;
    };
    if (std::string why = notARegularFile(path); !why.empty()) {
        GraphLoad out;
        out.kind = ErrorKind::Input;
        out.problems.push_back({"", path + ": cannot read graph file: " + why});
        return out;
    }
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return cannotRead(errno);
    std::string text;
    char buffer[65536];
    std::size_t n = 0;
    // One byte past the limit is enough to refuse it (loadGraphString says how large it may be).
    while (text.size() <= kMaxGraphFileBytes && (n = std::fread(buffer, 1, sizeof buffer, f)) > 0)
        text.append(buffer, n);
    if (std::ferror(f)) {  // e.g. EISDIR: fopen succeeds on a folder, reading fails
        int err = errno;
        std::fclose(f);
        return cannotRead(err);
    }
    std::fclose(f);

    std::string baseDir = std::filesystem::path(path).parent_path().string();
    if (baseDir.empty()) baseDir = ".";
    return loadGraphString(text, registry, baseDir, path);
}

}  // namespace gouache
