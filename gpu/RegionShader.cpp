#include "gpu/RegionShader.h"

#include <cctype>
#include <regex>
#include <vector>

namespace gouache::gpu {

namespace {

bool identStart(char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_'; }
bool identChar(char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; }

std::string trimmed(const std::string& s) {
    std::size_t a = 0, b = s.size();
    while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
    return s.substr(a, b - a);
}

const std::set<std::string>& lookups() {
    static const std::set<std::string> names = {"texelFetch",          "texelFetchOffset", "texture",
                                                "textureLod",          "textureOffset",    "textureSize",
                                                "textureGather",       "textureProj",      "textureGrad",
                                                "textureLodOffset",    "textureQueryLod",  "textureQueryLevels",
                                                "textureGatherOffset", "textureProjLod",   "textureGradOffset"};
    return names;
}

class Rewriter {
public:
    Rewriter(const RegionPlacement& p, const std::string& label, const std::set<std::string>& declared)
        : p_(p), label_(label), declared_(declared) {}

    // Rewrites s; stops at the first error.
    std::string run(const std::string& s) {
        std::string out;
        out.reserve(s.size() + s.size() / 8);
        std::size_t i = 0;
        while (i < s.size() && error_.empty()) {
            const char c = s[i];
            if (c == '/' && i + 1 < s.size() && s[i + 1] == '/') {  // line comment
                const std::size_t e = s.find('\n', i);
                const std::size_t end = e == std::string::npos ? s.size() : e;
                out.append(s, i, end - i);
                i = end;
            } else if (c == '/' && i + 1 < s.size() && s[i + 1] == '*') {  // block comment
                const std::size_t e = s.find("*/", i + 2);
                const std::size_t end = e == std::string::npos ? s.size() : e + 2;
                out.append(s, i, end - i);
                i = end;
            } else if (identStart(c) && (i == 0 || !identChar(s[i - 1]))) {
                std::size_t e = i;
                while (e < s.size() && identChar(s[e])) ++e;
                const std::string word = s.substr(i, e - i);
                i = e;
                if (word == "gl_FragCoord" && p_.target) {
                    out += "(gl_FragCoord + vec4(gx_origin, 0.0, 0.0))";
                    continue;
                }
                if (!lookups().count(word)) {
                    out += word;
                    continue;
                }
                std::size_t k = i;
                while (k < s.size() && std::isspace(static_cast<unsigned char>(s[k]))) ++k;
                if (k >= s.size() || s[k] != '(') {
                    out += word;
                    continue;
                }
                std::vector<std::string> args;
                std::size_t close = 0;
                if (!splitArgs(s, k, args, close)) {
                    error_ = "unbalanced parentheses after " + word;
                    break;
                }
                i = close + 1;
                out += call(word, args);
            } else {
                out += c;
                ++i;
            }
        }
        return out;
    }

    const std::string& error() const { return error_; }

private:
    // The top-level arguments of the call whose '(' is at s[open]; `close` gets its ')'.
    static bool splitArgs(const std::string& s, std::size_t open, std::vector<std::string>& args, std::size_t& close) {
        int depth = 0;
        std::string cur;
        for (std::size_t j = open; j < s.size(); ++j) {
            const char c = s[j];
            if (c == '(' || c == '[') {
                if (depth++ > 0) cur += c;
                continue;
            }
            if (c == ')' || c == ']') {
                if (--depth == 0) {
                    args.push_back(cur);
                    close = j;
                    return true;
                }
                cur += c;
                continue;
            }
            if (c == ',' && depth == 1) {
                args.push_back(cur);
                cur.clear();
                continue;
            }
            cur += c;
        }
        return false;
    }

    std::string call(const std::string& fn, std::vector<std::string> args) {
        for (auto& a : args) a = Rewriter(p_, label_, declared_).runInto(a, error_);
        const std::string name = args.empty() ? std::string() : trimmed(args[0]);
        auto joined = [&](std::size_t from) {
            std::string r;
            for (std::size_t a = from; a < args.size(); ++a) r += ", " + args[a];
            return r;
        };
        const std::string plain = fn + "(" + (args.empty() ? std::string() : args[0]) + joined(1) + ")";
        if (!error_.empty()) return plain;
        if (!p_.bound.count(name) && !declared_.count(name)) {
            if (!p_.partial.empty())
                error_ = fn + " through '" + name +
                         "', which is not a bound sampler, in a pass with region-sized inputs: its place is unknown";
            return plain;
        }
        if (!p_.partial.count(name)) return plain;
        const std::string o = regionOriginUniform(name), f = regionWholeUniform(name), st = regionStoredUniform(name);
        if (fn == "texelFetch" && args.size() == 3)
            return "texelFetch(" + args[0] + ", (" + args[1] + ") - " + o + ", " + args[2] + ")";
        if (fn == "textureSize" && args.size() == 2) return f;
        if ((fn == "texture" && (args.size() == 2 || args.size() == 3)) || (fn == "textureLod" && args.size() == 3))
            return fn + "(" + args[0] + ", ((" + args[1] + ") * vec2(" + f + ") - vec2(" + o + ")) / vec2(" + st + ")" +
                   joined(2) + ")";
        error_ = fn + " of the region-sized sampler '" + name + "' is not supported";
        return plain;
    }

    std::string runInto(const std::string& s, std::string& error) {
        std::string r = run(s);
        if (error.empty()) error = error_;
        return r;
    }

    const RegionPlacement& p_;
    const std::string& label_;
    const std::set<std::string>& declared_;  // uniform samplers the source declares (bound or not)
    std::string error_;
};

}  // namespace

Result<std::string> placeRegions(const std::string& body, const RegionPlacement& placement, const std::string& label) {
    if (!placement.any()) return body;
    // Samplers declared as uniforms but not bound (an optional input left out) are whole: they
    // read unit 0's nothing. Any other name is a sampler passed as a parameter.
    std::set<std::string> declared;
    static const std::regex uniformSampler(R"(\buniform\s+(?:lowp\s+|mediump\s+|highp\s+)?[iu]?sampler\w*\s+(\w+))");
    for (auto it = std::sregex_iterator(body.begin(), body.end(), uniformSampler); it != std::sregex_iterator(); ++it)
        declared.insert((*it)[1].str());
    Rewriter r(placement, label, declared);
    std::string rewritten = r.run(body);
    if (!r.error().empty()) return Error(ErrorKind::Internal, "pass '" + label + "': " + r.error());
    std::string decls;
    if (placement.target) decls += "uniform vec2 gx_origin;\n";
    for (const auto& n : placement.partial)
        decls += "uniform ivec2 " + regionOriginUniform(n) + ", " + regionWholeUniform(n) + ", " +
                 regionStoredUniform(n) + ";\n";
    return decls + "#line 1\n" + rewritten;
}

}  // namespace gouache::gpu
