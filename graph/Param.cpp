#include "graph/Param.h"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <sstream>

namespace gouache {

const char* paramTypeName(ParamType t) {
    switch (t) {
        case ParamType::Bool: return "bool";
        case ParamType::Int: return "int";
        case ParamType::Float: return "float";
        case ParamType::Vec2: return "vec2";
        case ParamType::Vec3: return "vec3";
        case ParamType::Color: return "color";
        case ParamType::String: return "string";
        case ParamType::Enum: return "enum";
        case ParamType::Path: return "path";
        case ParamType::FloatList: return "floats";
        case ParamType::Json: return "json";
    }
    return "?";
}

namespace {

std::string number(double v) {
    // Whole numbers below a million as integers: 10, not the shorter 1e+01.
    if (v == std::floor(v) && std::fabs(v) < 1e6) return std::to_string(static_cast<long long>(v));
    std::ostringstream os;
    os.precision(17);
    os << v;
    std::string s = os.str();
    // Shorter form when it reads back identically.
    for (int p = 1; p < 17; ++p) {
        std::ostringstream t;
        t.precision(p);
        t << v;
        // strtod, not stod: a subnormal (1e-310) is a number JSON allows, and stod throws on it.
        if (std::strtod(t.str().c_str(), nullptr) == v) return t.str();
    }
    return s;
}

std::string kindOfValue(const ParamValue& v) {
    switch (v.index()) {
        case 0: return "bool";
        case 1: return "int";
        case 2: return "float";
        case 3: return "array of " + std::to_string(std::get<3>(v).size()) + " numbers";
        case 4: return "string";
        case 5: return "JSON";
    }
    return "?";
}

std::string rangeText(const ParamSpec& s) {
    if (s.min && s.max) return " in [" + number(*s.min) + ", " + number(*s.max) + "]";
    if (s.min) return " >= " + number(*s.min);
    if (s.max) return " <= " + number(*s.max);
    return "";
}

}  // namespace

std::string paramValueToString(const ParamValue& v) {
    switch (v.index()) {
        case 0: return std::get<0>(v) ? "true" : "false";
        case 1: return std::to_string(std::get<1>(v));
        case 2: return number(std::get<2>(v));
        case 3: {
            std::string s = "[";
            const auto& a = std::get<3>(v);
            for (std::size_t i = 0; i < a.size(); ++i) s += (i ? ", " : "") + number(a[i]);
            return s + "]";
        }
        case 4: return "\"" + std::get<4>(v) + "\"";
        case 5: return std::get<5>(v).text;
    }
    return "?";
}

std::size_t ParamSpec::components() const {
    switch (type) {
        case ParamType::Vec2: return 2;
        case ParamType::Vec3: return 3;
        case ParamType::Color: return 4;
        default: return 1;
    }
}

std::size_t ParamSpec::minComponents() const {
    const std::size_t n = components();
    return trailingDefaults.size() < n ? n - trailingDefaults.size() : 1;
}

static std::optional<std::string> checkType(const ParamSpec& spec, const ParamValue& value);

std::optional<std::string> checkParamValue(const ParamSpec& spec, const ParamValue& value) {
    if (auto problem = checkType(spec, value)) return problem;
    if (spec.check) return spec.check(value);
    return std::nullopt;
}

static std::optional<std::string> checkType(const ParamSpec& spec, const ParamValue& value) {
    auto expected = [&](const std::string& what) {
        return "expected " + what + ", found " + kindOfValue(value) + " " + paramValueToString(value);
    };
    // Every float reaches the GPU as a 32-bit float: beyond its range it would become ±Inf there
    // (a shader constant `inf` does not even compile), so the schema stops at FLT_MAX.
    auto inRange = [&](double x) {
        return std::isfinite(x) && std::abs(x) <= double(std::numeric_limits<float>::max()) &&
               (!spec.min || x >= *spec.min) && (!spec.max || x <= *spec.max);
    };
    auto beyondFloat = [&](double x) -> std::optional<std::string> {
        if (std::isfinite(x) && std::abs(x) > double(std::numeric_limits<float>::max()))
            return std::string(paramTypeName(spec.type)) + ": " + paramValueToString(ParamValue(x)) +
                   " is beyond the 32-bit float range (±3.4e+38) the GPU computes in";
        return std::nullopt;
    };
    switch (spec.type) {
        case ParamType::Bool:
            if (value.index() != 0) return expected("bool");
            return std::nullopt;
        case ParamType::Int: {
            if (value.index() != 1) return expected(std::string("int") + rangeText(spec));
            if (!inRange(double(std::get<1>(value)))) return expected(std::string("int") + rangeText(spec));
            return std::nullopt;
        }
        case ParamType::Float: {
            double x;
            if (value.index() == 1) x = double(std::get<1>(value));
            else if (value.index() == 2) x = std::get<2>(value);
            else return expected(std::string("float") + rangeText(spec));
            if (auto b = beyondFloat(x)) return b;
            if (!inRange(x)) return expected(std::string("finite float") + rangeText(spec));
            return std::nullopt;
        }
        case ParamType::Vec2:
        case ParamType::Vec3:
        case ParamType::Color: {
            const std::size_t lo = spec.minComponents(), hi = spec.components();
            std::string count = std::to_string(hi);
            for (std::size_t n = hi; n-- > lo;) count = std::to_string(n) + (n + 1 == hi ? " or " : ", ") + count;
            std::string what =
                std::string(paramTypeName(spec.type)) + " (array of " + count + " numbers" + rangeText(spec) + ")";
            if (value.index() != 3 || std::get<3>(value).size() < lo || std::get<3>(value).size() > hi)
                return expected(what);
            for (double x : std::get<3>(value))
                if (auto b = beyondFloat(x)) return b;
            for (double x : std::get<3>(value))
                if (!inRange(x)) return expected(what);
            return std::nullopt;
        }
        case ParamType::String:
        case ParamType::Path:
            if (value.index() != 4) return expected(paramTypeName(spec.type));
            // A NUL would cut a path short where the system reads it (o\0x.png writes `o`) and a
            // message where it is printed.
            if (std::get<4>(value).find('\0') != std::string::npos)
                return std::string(paramTypeName(spec.type)) + " contains a NUL character";
            return std::nullopt;
        case ParamType::FloatList: {
            std::string what = "a list of numbers" +
                               (spec.group > 1 ? " in groups of " + std::to_string(spec.group) : std::string()) +
                               rangeText(spec);
            if (value.index() != 3 || std::get<3>(value).size() % spec.group != 0) return expected(what);
            for (double x : std::get<3>(value))
                if (auto b = beyondFloat(x)) return b;
            for (double x : std::get<3>(value))
                if (!inRange(x)) return expected(what);
            return std::nullopt;
        }
        case ParamType::Json:
            if (value.index() != 5) return expected("JSON data");
            return std::nullopt;
        case ParamType::Enum: {
            std::string list;
            for (const auto& e : spec.enumValues) list += (list.empty() ? "" : "|") + e;
            if (value.index() != 4) return expected("one of " + list);
            for (const auto& e : spec.enumValues)
                if (e == std::get<4>(value)) return std::nullopt;
            return expected("one of " + list);
        }
    }
    return std::string("unknown param type");
}

ParamValue normaliseParamValue(const ParamSpec& spec, const ParamValue& value) {
    if (spec.type == ParamType::Float && value.index() == 1) return double(std::get<1>(value));
    if (const auto* v = std::get_if<std::vector<double>>(&value);
        v && !spec.trailingDefaults.empty() && v->size() >= spec.minComponents() && v->size() < spec.components()) {
        std::vector<double> full = *v;
        const std::size_t first = spec.components() - spec.trailingDefaults.size();
        for (std::size_t i = full.size(); i < spec.components(); ++i) full.push_back(spec.trailingDefaults[i - first]);
        return full;
    }
    return value;
}

static ParamSpec make(std::string name, ParamType type, ParamValue def, std::optional<double> min,
                      std::optional<double> max, std::string description) {
    ParamSpec s;
    s.name = std::move(name);
    s.type = type;
    s.defaultValue = std::move(def);
    s.min = min;
    s.max = max;
    s.description = std::move(description);
    return s;
}

ParamSpec floatParam(std::string name, double def, std::optional<double> min, std::optional<double> max,
                     std::string description) {
    return make(std::move(name), ParamType::Float, def, min, max, std::move(description));
}
ParamSpec intParam(std::string name, std::int64_t def, std::optional<double> min, std::optional<double> max,
                   std::string description) {
    return make(std::move(name), ParamType::Int, def, min, max, std::move(description));
}
ParamSpec boolParam(std::string name, bool def, std::string description) {
    return make(std::move(name), ParamType::Bool, def, std::nullopt, std::nullopt, std::move(description));
}
ParamSpec colorParam(std::string name, std::array<double, 4> def, std::string description) {
    return make(std::move(name), ParamType::Color, std::vector<double>(def.begin(), def.end()), std::nullopt,
                std::nullopt, std::move(description));
}
ParamSpec vec2Param(std::string name, std::array<double, 2> def, std::optional<double> min, std::optional<double> max,
                    std::string description) {
    return make(std::move(name), ParamType::Vec2, std::vector<double>(def.begin(), def.end()), min, max,
                std::move(description));
}
ParamSpec vec3Param(std::string name, std::array<double, 3> def, std::optional<double> min, std::optional<double> max,
                    std::string description) {
    return make(std::move(name), ParamType::Vec3, std::vector<double>(def.begin(), def.end()), min, max,
                std::move(description));
}
ParamSpec stringParam(std::string name, std::string def, std::string description) {
    return make(std::move(name), ParamType::String, std::move(def), std::nullopt, std::nullopt, std::move(description));
}
ParamSpec pathParam(std::string name, std::string def, std::string description) {
    return make(std::move(name), ParamType::Path, std::move(def), std::nullopt, std::nullopt, std::move(description));
}
ParamSpec floatListParam(std::string name, std::vector<double> def, std::size_t group, std::optional<double> min,
                         std::optional<double> max, std::string description) {
    ParamSpec s = make(std::move(name), ParamType::FloatList, std::move(def), min, max, std::move(description));
    s.group = group < 1 ? 1 : group;
    return s;
}
ParamSpec jsonParam(std::string name, std::string defaultJson, std::string description,
                    std::function<std::optional<std::string>(const ParamValue&)> check) {
    ParamSpec s = make(std::move(name), ParamType::Json, JsonText{std::move(defaultJson)}, std::nullopt, std::nullopt,
                       std::move(description));
    s.check = std::move(check);
    return s;
}
ParamSpec enumParam(std::string name, std::string def, std::vector<std::string> values, std::string description) {
    ParamSpec s =
        make(std::move(name), ParamType::Enum, std::move(def), std::nullopt, std::nullopt, std::move(description));
    s.enumValues = std::move(values);
    return s;
}

}  // namespace gouache
