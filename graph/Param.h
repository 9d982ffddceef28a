// Parameter schema: the single source for validation, defaults, `gouache nodes` and the docs.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace gouache {

enum class ParamType {
    Bool,
    Int,
    Float,
    Vec2,   // two floats
    Vec3,   // three floats
    Color,  // four floats, RGBA
    String,
    Enum,       // one of ParamSpec::enumValues
    Path,       // a file path; relative paths resolve against the graph file's folder
    FloatList,  // any number of floats, in groups of ParamSpec::group (2 for 2-D points, ...)
    Json,       // structured data (a list of brush strokes, ...): any JSON value, checked by the node
};

const char* paramTypeName(ParamType t);

// Structured data kept as canonical compact JSON text, so the graph layer needs no JSON library
// and equality and hashing are exact.
struct JsonText {
    std::string text;
    bool operator==(const JsonText&) const = default;
};

// Value storage: Bool → bool, Int → int64, Float → double, Vec*/Color/FloatList → vector<double>,
// String/Enum/Path → string, Json → JsonText.
using ParamValue = std::variant<bool, std::int64_t, double, std::vector<double>, std::string, JsonText>;

std::string paramValueToString(const ParamValue& v);  // JSON-like text for messages and docs

struct ParamSpec {
    std::string name;
    ParamType type = ParamType::Float;
    ParamValue defaultValue;
    std::optional<double> min;  // inclusive, applies to every component
    std::optional<double> max;
    std::vector<std::string> enumValues;
    std::string description;
    std::size_t group = 1;  // FloatList: numbers per item; the count must be a multiple of it
    // Extra check after the type and range checks (e.g. the structure of a Json param); returns
    // the problem, or nothing when the value is acceptable.
    std::function<std::optional<std::string>(const ParamValue&)> check;
    // Vec2 / Vec3: the values of trailing components that a value may leave out, so that a param
    // that grew a component still reads what was written before it (noise's `scale` was a vec2:
    // with {1.0} a vec3 accepts [x, y] and stores [x, y, 1]). Accepted by checkParamValue and the
    // graph file's parser; normaliseParamValue fills them in, so a node always sees components()
    // numbers. Empty: exactly components() numbers.
    std::vector<double> trailingDefaults;

    std::size_t components() const;     // 1, 2, 3 or 4 for numeric types
    std::size_t minComponents() const;  // components() less the trailing defaults a value may omit
};

// Returns the problem with `value` against `spec` ("expected float in [0, 100], found 250"),
// or nothing when the value is acceptable. Ints are accepted where floats are expected.
std::optional<std::string> checkParamValue(const ParamSpec& spec, const ParamValue& value);

// Converts an accepted value to the canonical storage of the spec's type (int → double for Float;
// omitted trailing components filled from ParamSpec::trailingDefaults).
ParamValue normaliseParamValue(const ParamSpec& spec, const ParamValue& value);

// Builders keep node tables short.
ParamSpec floatParam(std::string name, double def, std::optional<double> min, std::optional<double> max,
                     std::string description);
ParamSpec intParam(std::string name, std::int64_t def, std::optional<double> min, std::optional<double> max,
                   std::string description);
ParamSpec boolParam(std::string name, bool def, std::string description);
ParamSpec colorParam(std::string name, std::array<double, 4> def, std::string description);
ParamSpec vec2Param(std::string name, std::array<double, 2> def, std::optional<double> min, std::optional<double> max,
                    std::string description);
ParamSpec vec3Param(std::string name, std::array<double, 3> def, std::optional<double> min, std::optional<double> max,
                    std::string description);
ParamSpec stringParam(std::string name, std::string def, std::string description);
ParamSpec pathParam(std::string name, std::string def, std::string description);
ParamSpec floatListParam(std::string name, std::vector<double> def, std::size_t group, std::optional<double> min,
                         std::optional<double> max, std::string description);
ParamSpec jsonParam(std::string name, std::string defaultJson, std::string description,
                    std::function<std::optional<std::string>(const ParamValue&)> check = {});
ParamSpec enumParam(std::string name, std::string def, std::vector<std::string> values, std::string description);

}  // namespace gouache
