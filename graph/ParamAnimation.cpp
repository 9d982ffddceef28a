#include "graph/ParamAnimation.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace gouache {

// ---- FrameExpression ----

enum class OpKind { Number, Frame, Neg, Add, Sub, Mul, Div, Call };

struct FrameExpression::Op {
    OpKind kind;
    double number = 0;     // Number
    std::string function;  // Call
    int arity = 0;         // Call
};

namespace {

struct Function {
    const char* name;
    int arity;
};
constexpr Function kFunctions[] = {{"sin", 1}, {"cos", 1}, {"floor", 1}, {"ceil", 1}, {"round", 1},
                                   {"abs", 1}, {"min", 2}, {"max", 2},   {"mod", 2}};
constexpr std::size_t kMaxLength = 1000;
constexpr int kMaxDepth = 64;             // parentheses, calls and unary signs nested deeper are refused
constexpr std::size_t kMaxKeys = 100000;  // keys of one animated param

// Recursive descent over the text, emitting postfix code:
//   sum     := product (('+' | '-') product)*
//   product := unary (('*' | '/') unary)*
//   unary   := ('-' | '+') unary | primary
//   primary := number | 'frame' | 'pi' | name '(' sum (',' sum)* ')' | '(' sum ')'
class Parser {
public:
    explicit Parser(const std::string& s) : s_(s) {}

    std::optional<std::string> run(std::vector<FrameExpression::Op>& out, bool& usesFrame) {
        code_ = &out;
        skipSpace();
        if (pos_ >= s_.size()) return std::string("empty expression");
        if (!sum()) return error_;
        skipSpace();
        if (pos_ < s_.size()) return at("expected an operator or the end, found '" + std::string(1, s_[pos_]) + "'");
        usesFrame = usesFrame_;
        return std::nullopt;
    }

private:
    void skipSpace() {
        while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    }
    std::string at(const std::string& what) const { return "at column " + std::to_string(pos_ + 1) + ": " + what; }
    bool fail(const std::string& what) {
        error_ = at(what);
        return false;
    }
    std::string found() const {
        return pos_ < s_.size() ? "'" + std::string(1, s_[pos_]) + "'" : std::string("the end");
    }
    void emit(OpKind k) { code_->push_back({k, 0, {}, 0}); }

    bool sum() {
        if (!product()) return false;
        for (;;) {
            skipSpace();
            if (pos_ >= s_.size() || (s_[pos_] != '+' && s_[pos_] != '-')) return true;
            OpKind k = s_[pos_++] == '+' ? OpKind::Add : OpKind::Sub;
            if (!product()) return false;
            emit(k);
        }
    }
    bool product() {
        if (!unary()) return false;
        for (;;) {
            skipSpace();
            if (pos_ >= s_.size() || (s_[pos_] != '*' && s_[pos_] != '/')) return true;
            OpKind k = s_[pos_++] == '*' ? OpKind::Mul : OpKind::Div;
            if (!unary()) return false;
            emit(k);
        }
    }
    bool unary() {
        skipSpace();
        if (pos_ < s_.size() && (s_[pos_] == '-' || s_[pos_] == '+')) {
            bool neg = s_[pos_++] == '-';
            if (++depth_ > kMaxDepth) return fail("nested too deeply");
            bool ok = unary();
            --depth_;
            if (ok && neg) emit(OpKind::Neg);
            return ok;
        }
        return primary();
    }
    bool primary() {
        skipSpace();
        if (pos_ >= s_.size()) return fail("expected a number, 'frame', a function or '(', found the end");
        char c = s_[pos_];
        if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') {
            const char* begin = s_.c_str() + pos_;
            char* end = nullptr;
            double v = std::strtod(begin, &end);
            if (end == begin || !std::isfinite(v)) return fail("bad number");
            pos_ += std::size_t(end - begin);
            code_->push_back({OpKind::Number, v, {}, 0});
            return true;
        }
        if (c == '(') {
            ++pos_;
            if (++depth_ > kMaxDepth) return fail("nested too deeply");
            if (!sum()) return false;
            --depth_;
            skipSpace();
            if (pos_ >= s_.size() || s_[pos_] != ')') return fail("expected ')', found " + found());
            ++pos_;
            return true;
        }
        if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') {
            std::size_t start = pos_;
            while (pos_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_')) ++pos_;
            std::string name = s_.substr(start, pos_ - start);
            if (name == "frame") {
                usesFrame_ = true;
                emit(OpKind::Frame);
                return true;
            }
            if (name == "pi") {
                code_->push_back({OpKind::Number, 3.14159265358979323846, {}, 0});
                return true;
            }
            const Function* fn = nullptr;
            for (const auto& f : kFunctions)
                if (name == f.name) fn = &f;
            if (!fn) {
                pos_ = start;
                return fail("unknown name '" + name +
                            "'; known: frame, pi, sin, cos, floor, ceil, round, abs, min, max, mod");
            }
            skipSpace();
            if (pos_ >= s_.size() || s_[pos_] != '(') return fail("expected '(' after " + name + ", found " + found());
            ++pos_;
            if (++depth_ > kMaxDepth) return fail("nested too deeply");
            for (int a = 0; a < fn->arity; ++a) {
                if (a > 0) {
                    skipSpace();
                    if (pos_ >= s_.size() || s_[pos_] != ',')
                        return fail(name + " takes " + std::to_string(fn->arity) + " arguments; expected ',', found " +
                                    found());
                    ++pos_;
                }
                if (!sum()) return false;
            }
            --depth_;
            skipSpace();
            if (pos_ >= s_.size() || s_[pos_] != ')')
                return fail(name + " takes " + std::to_string(fn->arity) + " argument(s); expected ')', found " +
                            found());
            ++pos_;
            code_->push_back({OpKind::Call, 0, fn->name, fn->arity});
            return true;
        }
        return fail("expected a number, 'frame', a function or '(', found " + found());
    }

    const std::string& s_;
    std::size_t pos_ = 0;
    int depth_ = 0;
    bool usesFrame_ = false;
    std::string error_;
    std::vector<FrameExpression::Op>* code_ = nullptr;
};

}  // namespace

Result<FrameExpression> FrameExpression::parse(const std::string& text) {
    if (text.size() > kMaxLength)
        return Error(ErrorKind::InvalidGraph, "expression longer than " + std::to_string(kMaxLength) + " characters");
    auto code = std::make_shared<std::vector<Op>>();
    bool usesFrame = false;
    Parser p(text);
    if (auto problem = p.run(*code, usesFrame)) return Error(ErrorKind::InvalidGraph, *problem);
    FrameExpression e;
    e.text_ = text;
    e.code_ = std::move(code);
    e.usesFrame_ = usesFrame;
    return e;
}

Result<double> FrameExpression::evaluate(double frame) const {
    auto bad = [&](const std::string& what) {
        return Error(ErrorKind::InvalidGraph,
                     "expression \"" + text_ + "\" at frame " + paramValueToString(ParamValue(frame)) + ": " + what);
    };
    if (!code_) return bad("not parsed");
    std::vector<double> st;
    st.reserve(code_->size());
    for (const Op& op : *code_) {
        switch (op.kind) {
            case OpKind::Number: st.push_back(op.number); continue;
            case OpKind::Frame: st.push_back(frame); continue;
            case OpKind::Neg: st.back() = -st.back(); continue;
            case OpKind::Call:
                if (op.arity == 1) {
                    double& x = st.back();
                    if (op.function == "sin") x = std::sin(x);
                    else if (op.function == "cos") x = std::cos(x);
                    else if (op.function == "floor") x = std::floor(x);
                    else if (op.function == "ceil") x = std::ceil(x);
                    else if (op.function == "round") x = std::round(x);
                    else if (op.function == "abs") x = std::fabs(x);
                    continue;
                } else {
                    double b = st.back();
                    st.pop_back();
                    double& a = st.back();
                    if (op.function == "min") a = std::min(a, b);
                    else if (op.function == "max") a = std::max(a, b);
                    else if (op.function == "mod") {
                        if (b == 0) return bad("mod by zero");
                        a = a - b * std::floor(a / b);
                    }
                    if (!std::isfinite(a)) return bad("result is not finite");
                    continue;
                }
            default: break;
        }
        double b = st.back();
        st.pop_back();
        double& a = st.back();
        switch (op.kind) {
            case OpKind::Add: a += b; break;
            case OpKind::Sub: a -= b; break;
            case OpKind::Mul: a *= b; break;
            case OpKind::Div:
                if (b == 0) return bad("division by zero");
                a /= b;
                break;
            default: break;
        }
        if (!std::isfinite(a)) return bad("result is not finite");
    }
    if (st.size() != 1 || !std::isfinite(st.back())) return bad("result is not finite");
    return st.back();
}

// ---- Keyframes ----

const char* interpolationName(Interpolation i) {
    switch (i) {
        case Interpolation::Linear: return "linear";
        case Interpolation::Smooth: return "smooth";
        case Interpolation::Step: return "step";
    }
    return "?";
}

std::optional<Interpolation> parseInterpolation(const std::string& s) {
    if (s == "linear") return Interpolation::Linear;
    if (s == "smooth") return Interpolation::Smooth;
    if (s == "step") return Interpolation::Step;
    return std::nullopt;
}

bool interpolable(ParamType t) {
    switch (t) {
        case ParamType::Int:
        case ParamType::Float:
        case ParamType::Vec2:
        case ParamType::Vec3:
        case ParamType::Color:
        case ParamType::FloatList: return true;
        default: return false;
    }
}

bool animatable(ParamType t) {
    return interpolable(t) || t == ParamType::Bool || t == ParamType::String || t == ParamType::Enum ||
           t == ParamType::Path;
}

bool ParamAnimation::varies() const {
    if (isExpression())
        return std::any_of(exprs.begin(), exprs.end(), [](const FrameExpression& e) { return e.usesFrame(); });
    for (std::size_t i = 1; i < keys.size(); ++i)
        if (!(keys[i].value == keys[0].value)) return true;
    return false;
}

namespace {

// The numbers of a numeric value (int and float as one number).
std::vector<double> numbers(const ParamValue& v) {
    if (auto* i = std::get_if<std::int64_t>(&v)) return {double(*i)};
    if (auto* d = std::get_if<double>(&v)) return {*d};
    if (auto* a = std::get_if<std::vector<double>>(&v)) return *a;
    return {};
}

std::size_t expressionCount(const ParamSpec& spec) {
    switch (spec.type) {
        case ParamType::Int:
        case ParamType::Float: return 1;
        case ParamType::Vec2:
        case ParamType::Vec3:
        case ParamType::Color: return spec.components();
        default: return 0;  // floats lists have no fixed length; the rest is not numeric
    }
}

// Numbers → the spec's storage, rounded (ints) and clamped to the range.
ParamValue fromNumbers(const ParamSpec& spec, std::vector<double> v) {
    for (double& x : v) {
        if (spec.type == ParamType::Int) x = std::round(x);
        if (spec.min) x = std::max(x, *spec.min);
        if (spec.max) x = std::min(x, *spec.max);
    }
    if (spec.type == ParamType::Int) return std::int64_t(v.at(0));
    if (spec.type == ParamType::Float) return v.at(0);
    return normaliseParamValue(spec, v);  // omitted trailing components from their defaults
}

}  // namespace

std::optional<AnimationProblem> checkAnimation(const ParamSpec& spec, const ParamAnimation& anim) {
    if (!animatable(spec.type))
        return AnimationProblem{"", std::string(paramTypeName(spec.type)) + " params cannot be animated"};
    if (anim.isExpression()) {
        if (!anim.keys.empty()) return AnimationProblem{"", "give either \"keys\" or \"expr\", not both"};
        std::size_t n = expressionCount(spec);
        if (n == 0)
            return AnimationProblem{"/expr", std::string(paramTypeName(spec.type)) +
                                                 " params cannot be driven by an expression; use \"keys\""};
        // Trailing components with a default may be left out (ParamSpec::trailingDefaults).
        const std::size_t least = n > 1 ? spec.minComponents() : n;
        if (anim.exprs.size() < least || anim.exprs.size() > n)
            return AnimationProblem{
                "/expr", n == 1       ? std::string("expected one expression (a string)")
                         : least == n ? "expected an array of " + std::to_string(n) + " expressions, one per component"
                                      : "expected an array of " + std::to_string(least) + " to " + std::to_string(n) +
                                            " expressions, one per component"};
        return std::nullopt;
    }
    if (anim.keys.empty()) return AnimationProblem{"/keys", "expected at least one key [frame, value]"};
    if (anim.keys.size() > kMaxKeys)
        return AnimationProblem{"/keys", "more than " + std::to_string(kMaxKeys) + " keys (" +
                                             std::to_string(anim.keys.size()) + "); use an expression or fewer keys"};
    if (anim.interp != Interpolation::Step && !interpolable(spec.type))
        return AnimationProblem{
            "/interp", std::string(paramTypeName(spec.type)) + " params can only be keyed with \"interp\": \"step\""};
    for (std::size_t i = 0; i < anim.keys.size(); ++i) {
        const ParamKey& k = anim.keys[i];
        std::string at = "/keys/" + std::to_string(i);
        if (!std::isfinite(k.frame)) return AnimationProblem{at + "/0", "expected a finite frame number"};
        // Interpolation divides by the distance between keys: frames of ±1e308 overflow it to inf.
        if (std::fabs(k.frame) > 1e9) {
            char frame[32];
            std::snprintf(frame, sizeof frame, "%g", k.frame);
            return AnimationProblem{at + "/0", std::string("frame ") + frame + " is outside [-1e9, 1e9]"};
        }
        if (i > 0 && !(k.frame > anim.keys[i - 1].frame))
            return AnimationProblem{at + "/0", "key frames must increase: frame " + paramValueToString(k.frame) +
                                                   " follows frame " + paramValueToString(anim.keys[i - 1].frame)};
        if (auto problem = checkParamValue(spec, k.value)) return AnimationProblem{at + "/1", *problem};
        if (spec.type == ParamType::FloatList && anim.interp != Interpolation::Step && i > 0 &&
            numbers(k.value).size() != numbers(anim.keys[0].value).size())
            return AnimationProblem{at + "/1", "interpolated float lists need the same length at every key (" +
                                                   std::to_string(numbers(anim.keys[0].value).size()) +
                                                   " numbers at key 0); use \"interp\": \"step\""};
    }
    return std::nullopt;
}

Result<ParamValue> resolveAnimation(const ParamSpec& spec, const ParamAnimation& anim, double frame) {
    if (anim.isExpression()) {
        std::vector<double> v;
        for (const auto& e : anim.exprs) {
            auto x = e.evaluate(frame);
            if (!x.ok()) return x.error();
            v.push_back(*x);
        }
        return fromNumbers(spec, std::move(v));
    }
    const auto& keys = anim.keys;
    if (keys.empty()) return spec.defaultValue;
    // Held outside the keyed range.
    if (frame <= keys.front().frame) return keys.front().value;
    if (frame >= keys.back().frame) return keys.back().value;
    // Segment [i, i+1] with f_i <= frame < f_{i+1}.
    std::size_t i = std::size_t(std::upper_bound(keys.begin(), keys.end(), frame,
                                                 [](double f, const ParamKey& k) { return f < k.frame; }) -
                                keys.begin()) -
                    1;
    if (anim.interp == Interpolation::Step || !interpolable(spec.type) || frame == keys[i].frame) return keys[i].value;
    const double f0 = keys[i].frame, f1 = keys[i + 1].frame, h = f1 - f0;
    const double t = (frame - f0) / h;
    std::vector<double> a = numbers(keys[i].value), b = numbers(keys[i + 1].value);
    std::vector<double> out(a.size());
    if (anim.interp == Interpolation::Linear) {
        for (std::size_t c = 0; c < a.size(); ++c) out[c] = a[c] + (b[c] - a[c]) * t;
        return fromNumbers(spec, std::move(out));
    }
    // Catmull-Rom: cubic Hermite on the segment with finite-difference tangents (per frame).
    std::vector<double> m0(a.size()), m1(a.size());
    for (std::size_t c = 0; c < a.size(); ++c) {
        if (i == 0) m0[c] = (b[c] - a[c]) / h;
        else {
            std::vector<double> p = numbers(keys[i - 1].value);
            m0[c] = (b[c] - p[c]) / (f1 - keys[i - 1].frame);
        }
        if (i + 2 >= keys.size()) m1[c] = (b[c] - a[c]) / h;
        else {
            std::vector<double> n = numbers(keys[i + 2].value);
            m1[c] = (n[c] - a[c]) / (keys[i + 2].frame - f0);
        }
    }
    const double t2 = t * t, t3 = t2 * t;
    const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + t, h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
    for (std::size_t c = 0; c < a.size(); ++c) out[c] = h00 * a[c] + h10 * h * m0[c] + h01 * b[c] + h11 * h * m1[c];
    return fromNumbers(spec, std::move(out));
}

}  // namespace gouache
