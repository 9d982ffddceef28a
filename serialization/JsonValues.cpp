// The graph file's shared pieces: quoting, pointers, param value codecs (serialization/JsonValues.h).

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

// Dumps never throw: strings set from code may hold bytes that are not UTF-8.
std::string dumpJson(const Json& j) { return j.dump(-1, ' ', false, Json::error_handler_t::replace); }

std::string jsonQuoted(const std::string& s) { return dumpJson(Json(s)); }
// A string quoted for a message: cut after 60 characters, saying how long it was, so that a line
// stays one readable line whatever a hostile file holds.
std::string quotedForMessage(const std::string& s) {
    if (s.size() <= 60) return jsonQuoted(s);
    return jsonQuoted(s.substr(0, 57)) + "... (" + std::to_string(s.size()) + " characters)";
}

std::string joined(const std::vector<std::string>& items, const char* separator) {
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
        case ParamType::Vec2:
        case ParamType::Vec3: {
            // "2 or 3 numbers" where trailing components may be left out (ParamSpec::trailingDefaults).
            std::string count = std::to_string(spec.components());
            for (std::size_t n = spec.components(); n-- > spec.minComponents();)
                count = std::to_string(n) + (n + 1 == spec.components() ? " or " : ", ") + count;
            return std::string(paramTypeName(spec.type)) + " (array of " + count + " numbers" + rangeText(spec) + ")";
        }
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
            bool sizeOk = j.is_array() && ((j.size() >= spec.minComponents() && j.size() <= n) ||
                                           (spec.type == ParamType::Color && j.size() == 3));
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

Json paramToJson(const ParamValue& v, std::size_t group) {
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

}  // namespace gouache::json
