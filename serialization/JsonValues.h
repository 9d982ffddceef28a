// What the graph file's reader, writer and --set overrides share (serialization/JsonValues.cpp):
// the JSON type, quoting for messages, JSON pointers, and the codecs between JSON and param values
// (a value checked against its ParamSpec, with the message naming what was expected and found).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/Result.h"
#include "graph/Graph.h"
#include "graph/NodeType.h"
#include "graph/Param.h"
#include "graph/ParamAnimation.h"

namespace gouache::json {

// ordered_json keeps keys in file order, so nodes keep their order and load → save → load is stable.
using Json = nlohmann::ordered_json;

constexpr int kMaxGraphSize = 65536;

// Dumps never throw: strings set from code may hold bytes that are not UTF-8.
std::string dumpJson(const Json& j);
std::string jsonQuoted(const std::string& s);
// A string quoted for a message: cut after 60 characters, saying how long it was, so that a line
// stays one readable line whatever a hostile file holds.
std::string quotedForMessage(const std::string& s);
std::string joined(const std::vector<std::string>& items, const char* separator = ", ");
bool isIdChar(char c);
// Node ids (and port names) exclude '.', which separates node from port in links.
bool isValidId(const std::string& s);
std::string child(const std::string& pointer, const std::string& key);
std::string child(const std::string& pointer, std::size_t index);
// "string \"red\"", "number 2.5", "array [1,2]": what a message says it found.
std::string describe(const Json& j);
// The same words as checkParamValue ("int in [0, 65536]"), so both kinds of message read alike.
std::string rangeText(const ParamSpec& spec);
std::string expectedFor(const ParamSpec& spec);
bool finiteNumber(const Json& j, double& out);
// Accepts JSON integers and floats with an integral value (3.0), as int64.
bool integralNumber(const Json& j, std::int64_t& out);
// JSON → the storage type of the spec; the message says what was expected and found.
Result<ParamValue> convertParam(const ParamSpec& spec, const Json& j);
// Conversion, then the schema's range/enum check, then the canonical storage.
Result<ParamValue> paramFromJson(const ParamSpec& spec, const Json& j);
Json paramToJson(const ParamValue& v, std::size_t group = 1);
// {"keys": [[frame, value], ...], "interp": "linear"|"smooth"|"step"} or {"expr": "..."} (an
// array of expressions, one per component, for vec2/vec3/color). `where` is the param's pointer;
// the problem names the exact place inside the object.
Result<ParamAnimation> animationFromJson(const ParamSpec& spec, const Json& j, const std::string& where,
                                         Problem& problem);
Json animationToJson(const ParamSpec* spec, const ParamAnimation& a);
std::string paramNames(const NodeType& type);
std::string unknownParamMessage(const NodeType& type, const std::string& param);
std::string knownTypes(const NodeRegistry& registry);
// "node" or "node.port"; the node part must be a valid id and the port, when present, too.
std::optional<PortRef> parseLink(const std::string& s);
// Line and column (both from 1) of a 0-based byte offset.
std::pair<std::size_t, std::size_t> lineColumn(const std::string& text, std::size_t offset);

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
JsonShapeProblem jsonShapeProblem(const std::string& text);
// "line L, column C: ..." for a parse error of `text` (the file named `sourceName`).
std::string syntaxErrorMessage(const std::string& text, const Json::parse_error& e, const std::string& sourceName);

}  // namespace gouache::json
