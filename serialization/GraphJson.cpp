#include "serialization/GraphJson.h"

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

namespace gouache {

namespace {

// ordered_json keeps keys in file order, so nodes keep their order and load → save → load is stable.
using Json = nlohmann::ordered_json;

constexpr int kMaxGraphSize = 65536;

// Dumps never throw: strings set from code may hold bytes that are not UTF-8.
std::string dumpJson(const Json& j) { return j.dump(-1, ' ', false, Json::error_handler_t::replace); }

std::string jsonQuoted(const std::string& s) { return dumpJson(Json(s)); }
// A string quoted for a message: cut after 60 characters, saying how long it was, so that a line
// stays one readable line whatever a hostile file holds.
std::string quotedForMessage(const std::string& s) {
    if (s.size() <= 60) return jsonQuoted(s);
    return jsonQuoted(s.substr(0, 57)) + "... (" + std::to_string(s.size()) + " characters)";
}

std::string joined(const std::vector<std::string>& items, const char* separator = ", ") {
    std::string out;
    for (const std::string& item : items) {
        if (!out.empty()) out += separator;
        out += item;
    }
    return out;
}

bool isIdChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'; }

// Node ids (and port names) exclude '.', which separates node from port in links.
bool isValidId(const std::string& s) { return !s.empty() && std::all_of(s.begin(), s.end(), isIdChar); }

std::string child(const std::string& pointer, const std::string& key) { return pointer + "/" + jsonPointerToken(key); }

std::string child(const std::string& pointer, std::size_t index) { return pointer + "/" + std::to_string(index); }

// "string \"red\"", "number 2.5", "array [1,2]": what a message says it found.
std::string describe(const Json& j) {
    std::string text = dumpJson(j);
    if (text.size() > 60) text = text.substr(0, 57) + "...";
    switch (j.type()) {
        case Json::value_t::null: return "null";
        case Json::value_t::boolean: return "boolean " + text;
        case Json::value_t::number_integer:
        case Json::value_t::number_unsigned:
        case Json::value_t::number_float: return "number " + text;
        case Json::value_t::string: return "string " + text;
        case Json::value_t::array: return "array " + text;
        case Json::value_t::object: return "object " + text;
        default: return text;
    }
}

// The same words as checkParamValue ("int in [0, 65536]"), so both kinds of message read alike.
std::string rangeText(const ParamSpec& spec) {
    auto num = [](double v) { return paramValueToString(ParamValue(v)); };
    if (spec.min && spec.max) return " in [" + num(*spec.min) + ", " + num(*spec.max) + "]";
    if (spec.min) return " >= " + num(*spec.min);
    if (spec.max) return " <= " + num(*spec.max);
    return "";
}

std::string expectedFor(const ParamSpec& spec) {
    switch (spec.type) {
        case ParamType::Bool: return "bool (true or false)";
        case ParamType::Int: return "int" + rangeText(spec);
        case ParamType::Float: return "float" + rangeText(spec);
        case ParamType::Vec2: return "vec2 (array of 2 numbers" + rangeText(spec) + ")";
        case ParamType::Vec3: return "vec3 (array of 3 numbers" + rangeText(spec) + ")";
        case ParamType::Color: return "color (array of 3 or 4 numbers" + rangeText(spec) + ")";
        case ParamType::String: return "string";
        case ParamType::Enum: return "one of " + joined(spec.enumValues, "|");
        case ParamType::Path: return "path (string)";
        case ParamType::FloatList:
            return spec.group > 1
                       ? "a list of numbers, or of [" + std::to_string(spec.group) + " numbers] items" + rangeText(spec)
                       : "a list of numbers" + rangeText(spec);
        case ParamType::Json: return "JSON data";
    }
    return "a value";
}

bool finiteNumber(const Json& j, double& out) {
    if (!j.is_number()) return false;
    out = j.get<double>();
    return std::isfinite(out);
}

// Accepts JSON integers and floats with an integral value (3.0), as int64.
bool integralNumber(const Json& j, std::int64_t& out) {
    if (j.is_number_unsigned()) {
        auto u = j.get<std::uint64_t>();
        if (u > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())) return false;
        out = static_cast<std::int64_t>(u);
        return true;
    }
    if (j.is_number_integer()) {
        out = j.get<std::int64_t>();
        return true;
    }
    if (j.is_number_float()) {
        double d = j.get<double>();
        // 2^63 is exactly representable; anything at or beyond it does not fit.
        if (!std::isfinite(d) || d != std::trunc(d) || d < -9223372036854775808.0 || d >= 9223372036854775808.0)
            return false;
        out = static_cast<std::int64_t>(d);
        return true;
    }
    return false;
}

// JSON → the storage type of the spec; the message says what was expected and found.
Result<ParamValue> convertParam(const ParamSpec& spec, const Json& j) {
    auto mismatch = [&] {
        return Error(ErrorKind::InvalidGraph, "expected " + expectedFor(spec) + ", found " + describe(j));
    };
    switch (spec.type) {
        case ParamType::Bool:
            if (!j.is_boolean()) return mismatch();
            return ParamValue(j.get<bool>());
        case ParamType::Int: {
            std::int64_t i = 0;
            if (!integralNumber(j, i)) return mismatch();
            return ParamValue(i);
        }
        case ParamType::Float: {
            double d = 0;
            if (!finiteNumber(j, d)) return mismatch();
            return ParamValue(d);
        }
        case ParamType::Vec2:
        case ParamType::Vec3:
        case ParamType::Color: {
            std::size_t n = spec.type == ParamType::Vec2 ? 2 : spec.type == ParamType::Vec3 ? 3 : 4;
            bool sizeOk = j.is_array() && (j.size() == n || (spec.type == ParamType::Color && j.size() == 3));
            if (!sizeOk) return mismatch();
            std::vector<double> v;
            for (const Json& e : j) {
                double d = 0;
                if (!finiteNumber(e, d)) return mismatch();
                v.push_back(d);
            }
            if (v.size() == 3 && spec.type == ParamType::Color) v.push_back(1.0);  // RGB: opaque
            return ParamValue(std::move(v));
        }
        case ParamType::String:
        case ParamType::Enum:
        case ParamType::Path:
            if (!j.is_string()) return mismatch();
            return ParamValue(j.get<std::string>());
        case ParamType::FloatList: {
            // Flat [x0, y0, x1, y1] or grouped [[x0, y0], [x1, y1]].
            if (!j.is_array()) return mismatch();
            std::vector<double> v;
            for (const Json& e : j) {
                double d = 0;
                if (e.is_array() && spec.group > 1) {
                    if (e.size() != spec.group) return mismatch();
                    for (const Json& x : e) {
                        if (!finiteNumber(x, d)) return mismatch();
                        v.push_back(d);
                    }
                } else {
                    if (!finiteNumber(e, d)) return mismatch();
                    v.push_back(d);
                }
            }
            return ParamValue(std::move(v));
        }
        case ParamType::Json: return ParamValue(JsonText{dumpJson(j)});
    }
    return mismatch();
}

// Conversion, then the schema's range/enum check, then the canonical storage.
Result<ParamValue> paramFromJson(const ParamSpec& spec, const Json& j) {
    auto converted = convertParam(spec, j);
    if (!converted) return converted.error();
    if (auto problem = checkParamValue(spec, *converted)) return Error(ErrorKind::InvalidGraph, *problem);
    return normaliseParamValue(spec, *converted);
}

Json paramToJson(const ParamValue& v, std::size_t group = 1) {
    return std::visit(
        [group](const auto& x) -> Json {
            using T = std::decay_t<decltype(x)>;
            if constexpr (std::is_same_v<T, std::vector<double>>) {
                Json a = Json::array();
                if (group > 1) {  // points read better as [[x, y], ...]
                    for (std::size_t i = 0; i + group <= x.size(); i += group) {
                        Json item = Json::array();
                        for (std::size_t k = 0; k < group; ++k) item.push_back(x[i + k]);
                        a.push_back(item);
                    }
                } else {
                    for (double d : x) a.push_back(d);
                }
                return a;
            } else if constexpr (std::is_same_v<T, JsonText>) {
                return Json::parse(x.text);
            } else {
                return Json(x);
            }
        },
        v);
}

// {"keys": [[frame, value], ...], "interp": "linear"|"smooth"|"step"} or {"expr": "..."} (an
// array of expressions, one per component, for vec2/vec3/color). `where` is the param's pointer;
// the problem names the exact place inside the object.
Result<ParamAnimation> animationFromJson(const ParamSpec& spec, const Json& j, const std::string& where,
                                         Problem& problem) {
    auto fail = [&](std::string at, std::string message) {
        problem = {std::move(at), std::move(message)};
        return Error(ErrorKind::InvalidGraph, problem.line());
    };
    if (!animatable(spec.type))
        return fail(where, "expected " + expectedFor(spec) + " (" + paramTypeName(spec.type) +
                               " params cannot be animated), found " + describe(j));
    for (const auto& [key, value] : j.items())
        if (key != "keys" && key != "interp" && key != "expr" && key != "comment")
            return fail(child(where, key), "unknown key '" + key + "'; expected one of: keys, interp, expr, comment");
    bool hasKeys = j.contains("keys"), hasExpr = j.contains("expr");
    if (hasKeys == hasExpr)
        return fail(where, std::string(hasKeys ? "give either \"keys\" or \"expr\", not both"
                                               : "expected a value, {\"keys\": [[frame, value], ...]} or "
                                                 "{\"expr\": \"...\"}") +
                               ", found " + describe(j));
    if (auto c = j.find("comment"); c != j.end() && !c->is_string())
        return fail(child(where, "comment"), "expected string, found " + describe(*c));
    ParamAnimation anim;
    if (hasExpr) {
        if (j.contains("interp")) return fail(child(where, "interp"), "\"interp\" applies to \"keys\" only");
        const Json& e = j["expr"];
        std::string at = child(where, "expr");
        auto one = [&](const Json& text, const std::string& ptr) -> bool {
            if (!text.is_string()) {
                fail(ptr, "expected an expression (string), found " + describe(text));
                return false;
            }
            auto parsed = FrameExpression::parse(text.get<std::string>());
            if (!parsed) {
                fail(ptr, "expression " + quotedForMessage(text.get<std::string>()) + ": " + parsed.error().message);
                return false;
            }
            anim.exprs.push_back(std::move(*parsed));
            return true;
        };
        if (e.is_array()) {
            for (std::size_t i = 0; i < e.size(); ++i)
                if (!one(e[i], child(at, i))) return Error(ErrorKind::InvalidGraph, problem.line());
        } else if (!one(e, at)) {
            return Error(ErrorKind::InvalidGraph, problem.line());
        }
    } else {
        const Json& keys = j["keys"];
        std::string at = child(where, "keys");
        if (!keys.is_array() || keys.empty())
            return fail(at, "expected a non-empty array of [frame, value] keys, found " + describe(keys));
        for (std::size_t i = 0; i < keys.size(); ++i) {
            const Json& k = keys[i];
            if (!k.is_array() || k.size() != 2)
                return fail(child(at, i), "expected a key [frame, value], found " + describe(k));
            double frame = 0;
            if (!finiteNumber(k[0], frame))
                return fail(child(child(at, i), 0), "expected a frame number, found " + describe(k[0]));
            auto v = paramFromJson(spec, k[1]);
            if (!v) return fail(child(child(at, i), 1), v.error().message);
            anim.keys.push_back({frame, std::move(*v)});
        }
        if (auto it = j.find("interp"); it != j.end()) {
            auto interp = it->is_string() ? parseInterpolation(it->get<std::string>()) : std::nullopt;
            if (!interp)
                return fail(child(where, "interp"),
                            "expected \"linear\", \"smooth\" or \"step\", found " + describe(*it));
            anim.interp = *interp;
        } else {
            anim.interp = interpolable(spec.type) ? Interpolation::Linear : Interpolation::Step;
        }
    }
    if (auto p = checkAnimation(spec, anim)) return fail(where + p->where, p->message);
    return anim;
}

Json animationToJson(const ParamSpec* spec, const ParamAnimation& a) {
    const std::size_t group = spec && spec->type == ParamType::FloatList ? spec->group : 1;
    Json o = Json::object();
    if (a.isExpression()) {
        if (a.exprs.size() == 1) {
            o["expr"] = a.exprs[0].text();
        } else {
            Json e = Json::array();
            for (const auto& x : a.exprs) e.push_back(x.text());
            o["expr"] = std::move(e);
        }
        return o;
    }
    Json keys = Json::array();
    for (const ParamKey& k : a.keys) {
        Json item = Json::array();
        // Whole frames read as integers; others keep every digit.
        if (k.frame == std::trunc(k.frame) && std::fabs(k.frame) < 9.0e15) item.push_back(std::int64_t(k.frame));
        else item.push_back(k.frame);
        item.push_back(paramToJson(spec ? normaliseParamValue(*spec, k.value) : k.value, group));
        keys.push_back(std::move(item));
    }
    o["keys"] = std::move(keys);
    o["interp"] = interpolationName(a.interp);
    return o;
}

std::string paramNames(const NodeType& type) {
    std::vector<std::string> names;
    for (const ParamSpec& p : type.params) names.push_back(p.name);
    return joined(names);
}

std::string unknownParamMessage(const NodeType& type, const std::string& param) {
    if (type.params.empty()) return "node type '" + type.name + "' has no params";
    return "unknown param '" + param + "' for node type '" + type.name + "'; params: " + paramNames(type);
}

std::string knownTypes(const NodeRegistry& registry) {
    std::vector<std::string> names;
    for (const NodeType* t : registry.all()) names.push_back(t->name);
    std::sort(names.begin(), names.end());
    return joined(names);
}

// "node" or "node.port"; the node part must be a valid id and the port, when present, too.
std::optional<PortRef> parseLink(const std::string& s) {
    auto dot = s.find('.');
    PortRef ref;
    ref.node = s.substr(0, dot);
    if (dot != std::string::npos) ref.port = s.substr(dot + 1);
    if (!isValidId(ref.node)) return std::nullopt;
    if (dot != std::string::npos && !isValidId(ref.port)) return std::nullopt;
    return ref;
}

// Line and column (both from 1) of a 0-based byte offset.
std::pair<std::size_t, std::size_t> lineColumn(const std::string& text, std::size_t offset) {
    offset = std::min(offset, text.size());
    std::size_t line = 1, lineStart = 0;
    for (std::size_t i = 0; i < offset; ++i) {
        if (text[i] == '\n') {
            ++line;
            lineStart = i + 1;
        }
    }
    return {line, offset - lineStart + 1};
}

// Builds the document from nlohmann's SAX events, as its own DOM parser would, and reports
// repeated keys with their JSON pointer (nlohmann silently keeps the last of duplicate keys; a
// duplicated node id would lose a node). Its own parser is no use here: ordered_json finds each
// key by a linear search of the object, and a parser callback rescans the parent at every
// object's end, so a graph of n nodes loads in O(n²) (4 s at 50,000 nodes). Here a key is
// checked against a hashed set and appended, so loading is linear.
class GraphJsonSax final : public nlohmann::json_sax<Json> {
public:
    GraphJsonSax(Json& root, std::vector<Problem>& problems) : root_(root), problems_(problems) {}

    bool null() override { return put(nullptr); }
    bool boolean(bool v) override { return put(v); }
    bool number_integer(number_integer_t v) override { return put(v); }
    bool number_unsigned(number_unsigned_t v) override { return put(v); }
    bool number_float(number_float_t v, const string_t&) override { return put(v); }
    bool string(string_t& v) override { return put(std::move(v)); }
    bool binary(binary_t& v) override { return put(Json::binary(std::move(v))); }
    bool start_object(std::size_t) override { return open(Json::object()); }
    bool start_array(std::size_t) override { return open(Json::array()); }
    bool end_object() override { return close(); }
    bool end_array() override { return close(); }

    bool key(string_t& k) override {
        Frame& f = stack_.back();
        f.key = k;
        auto& members = static_cast<Json::object_t::Container&>(*f.value->get_ptr<Json::object_t*>());
        if (f.keys.insert(k).second) {
            members.emplace_back(k, Json());
            slot_ = &members.back().second;
        } else {
            problems_.push_back({childPointer(), "duplicate key " + quotedForMessage(k) + " (keys must be unique)"});
            for (auto& m : members)  // rare: the last value wins, in the first one's place
                if (m.first == k) slot_ = &m.second;
        }
        return true;
    }

    bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception& ex) override {
        if (ex.id / 100 == 1) throw *static_cast<const Json::parse_error*>(&ex);
        if (ex.id / 100 == 4) throw *static_cast<const Json::out_of_range*>(&ex);
        throw std::runtime_error(ex.what());
    }

private:
    struct Frame {
        Json* value;
        std::string pointer;
        std::unordered_set<std::string> keys;
        std::string key;
    };

    // Where the next value goes: the root, the member whose key came last, or the array's end.
    Json* place(Json&& v) {
        if (stack_.empty()) {
            root_ = std::move(v);
            return &root_;
        }
        Frame& f = stack_.back();
        if (f.value->is_object()) {
            *slot_ = std::move(v);
            return slot_;
        }
        auto& items = *f.value->get_ptr<Json::array_t*>();
        items.push_back(std::move(v));
        return &items.back();
    }
    bool put(Json&& v) {
        place(std::move(v));
        return true;
    }
    bool open(Json&& container) {
        std::string pointer = childPointer();
        Json* at = place(std::move(container));
        stack_.push_back({at, std::move(pointer), {}, {}});
        return true;
    }
    bool close() {
        stack_.pop_back();
        return true;
    }
    std::string childPointer() const {
        if (stack_.empty()) return "";
        const Frame& f = stack_.back();
        return f.value->is_object() ? child(f.pointer, f.key) : child(f.pointer, f.value->size());
    }

    Json& root_;
    std::vector<Problem>& problems_;
    std::vector<Frame> stack_;
    Json* slot_ = nullptr;
};

// The schema pass and the graph build in one walk, so every problem is found in one load.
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

// The shape of `text` before it is parsed: where it nests arrays and objects deeper than
// kMaxJsonDepth, or gives an object more than kMaxJsonObjectMembers members (the byte offset of
// the bracket or key that goes too far), strings skipped. A graph file nests about six levels; a
// hostile one nested 10^6 deep would otherwise end the parse and its destruction in an
// allocation failure or a stack overflow, and the parser's key-ordered objects insert in linear
// time, so an object of 10^6 members would take hours.
struct JsonShapeProblem {
    std::size_t at = std::string::npos;
    std::string what;
};

JsonShapeProblem jsonShapeProblem(const std::string& text) {
    std::vector<std::pair<bool, std::size_t>> open;  // (object, members so far) per level
    bool inString = false;
    for (std::size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (inString) {
            if (c == '\\') ++i;
            else if (c == '"') inString = false;
        } else if (c == '"') {
            inString = true;
        } else if (c == '[' || c == '{') {
            open.push_back({c == '{', 0});
            if (int(open.size()) > kMaxJsonDepth)
                return {i, "nested deeper than " + std::to_string(kMaxJsonDepth) + " arrays/objects"};
        } else if (c == ']' || c == '}') {
            if (!open.empty()) open.pop_back();
        } else if (c == ':' && !open.empty() && open.back().first && ++open.back().second > kMaxJsonObjectMembers) {
            return {i, "an object with more than " + std::to_string(kMaxJsonObjectMembers) + " members"};
        }
    }
    return {};
}

std::string syntaxErrorMessage(const std::string& text, const Json::parse_error& e, const std::string& sourceName) {
    // e.byte counts the offending character (1-based); 0 when unknown.
    auto [line, column] = lineColumn(text, e.byte > 0 ? e.byte - 1 : 0);
    std::string detail = e.what();
    // Drop nlohmann's "[json.exception.parse_error.101] parse error at line 1, column 2: " prefix.
    if (auto p = detail.find("parse error"); p != std::string::npos) {
        if (auto colon = detail.find(": ", p); colon != std::string::npos) detail = detail.substr(colon + 2);
    }
    return sourceName + ":" + std::to_string(line) + ":" + std::to_string(column) + ": invalid JSON: " + detail;
}

}  // namespace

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
