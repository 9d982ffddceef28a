#include "nodes/expression/PixelExpression.h"

#include <cfloat>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

namespace gouache::expr {

namespace {

enum class Kind {
    Number,
    Variable,
    Negate,
    Not,
    Add,
    Sub,
    Mul,
    Div,
    Less,
    LessEq,
    Greater,
    GreaterEq,
    Equal,
    NotEqual,
    And,
    Or,
    Cond,
    Call
};

// Variables: 0..15 the inputs' channels (input·4 + channel), then the place and the frame.
enum Var { kX = 16, kY, kU, kV, kWidth, kHeight, kFrame };

struct Function {
    const char* name;
    int arity;
    bool transcendental;  // approximated by GPUs: its own rounding beyond one ulp
};

// The order is the switch below's.
const Function kFunctions[] = {
    {"sin", 1, true},        {"cos", 1, true},      {"tan", 1, true},         {"asin", 1, true},   {"acos", 1, true},
    {"atan", 1, true},       {"sinh", 1, true},     {"cosh", 1, true},        {"tanh", 1, true},   {"asinh", 1, true},
    {"acosh", 1, true},      {"atanh", 1, true},    {"exp", 1, true},         {"exp2", 1, true},   {"log", 1, true},
    {"log2", 1, true},       {"sqrt", 1, true},     {"inversesqrt", 1, true}, {"abs", 1, false},   {"sign", 1, false},
    {"floor", 1, false},     {"ceil", 1, false},    {"fract", 1, false},      {"round", 1, false}, {"trunc", 1, false},
    {"radians", 1, false},   {"degrees", 1, false}, {"atan2", 2, true},       {"pow", 2, true},    {"mod", 2, false},
    {"min", 2, false},       {"max", 2, false},     {"step", 2, false},       {"clamp", 3, false}, {"mix", 3, false},
    {"smoothstep", 3, false}};
constexpr int kFunctionCount = int(sizeof kFunctions / sizeof kFunctions[0]);

}  // namespace

struct Program::Node {
    Kind kind = Kind::Number;
    double value = 0;  // Number
    int var = 0;       // Variable
    int fn = 0;        // Call: index into kFunctions
    int arg[3] = {-1, -1, -1};
};

namespace {

using Node = Program::Node;

struct Token {
    enum Type { End, Number, Name, Op } type = End;
    std::string text;
    double value = 0;
    std::size_t column = 1;  // 1-based
};

std::string describe(const Token& t) {
    if (t.type == Token::End) return "the end";
    return "'" + t.text + "'";
}

class Parser {
public:
    explicit Parser(const std::string& s) : s_(s) {}

    Result<int> run() {
        GOUACHE_TRY(next());
        auto root = conditional(0);
        if (!root.ok()) return root;
        if (tok_.type != Token::End) return fail("expected an operator or the end, found " + describe(tok_));
        return root;
    }
    std::vector<Node> nodes;
    unsigned inputs = 0;
    int operations = 0, transcendentals = 0;
    double approximation = 0;
    bool discontinuous = false;
    bool frame = false;

private:
    Error fail(const std::string& what) const {
        return Error(ErrorKind::InvalidGraph, "at column " + std::to_string(tok_.column) + ": " + what);
    }

    Status next() {
        while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
            ++pos_;
        tok_ = Token{};
        tok_.column = pos_ + 1;
        if (pos_ >= s_.size()) return {};
        const char c = s_[pos_];
        auto isDigit = [](char ch) { return ch >= '0' && ch <= '9'; };
        auto isAlpha = [](char ch) { return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || ch == '_'; };
        if (isDigit(c) || (c == '.' && pos_ + 1 < s_.size() && isDigit(s_[pos_ + 1]))) {
            std::size_t end = pos_;
            while (end < s_.size() && (isDigit(s_[end]) || s_[end] == '.')) ++end;
            if (end < s_.size() && (s_[end] == 'e' || s_[end] == 'E')) {
                std::size_t e = end + 1;
                if (e < s_.size() && (s_[e] == '+' || s_[e] == '-')) ++e;
                if (e < s_.size() && isDigit(s_[e])) {
                    end = e;
                    while (end < s_.size() && isDigit(s_[end])) ++end;
                }
            }
            tok_.type = Token::Number;
            tok_.text = s_.substr(pos_, end - pos_);
            const auto r = std::from_chars(s_.data() + pos_, s_.data() + end, tok_.value);
            if (r.ec == std::errc::result_out_of_range && r.ptr == s_.data() + end)
                return fail("'" + tok_.text + "' is beyond the range of a 32-bit float");
            if (r.ec != std::errc() || r.ptr != s_.data() + end) return fail("'" + tok_.text + "' is not a number");
            if (!(std::abs(tok_.value) <= double(FLT_MAX)))
                return fail("'" + tok_.text + "' is beyond the range of a 32-bit float");
            pos_ = end;
            return {};
        }
        if (isAlpha(c)) {
            std::size_t end = pos_;
            while (end < s_.size() && (isAlpha(s_[end]) || isDigit(s_[end]) || s_[end] == '.')) ++end;
            tok_.type = Token::Name;
            tok_.text = s_.substr(pos_, end - pos_);
            pos_ = end;
            return {};
        }
        static const char* const two[] = {"<=", ">=", "==", "!=", "&&", "||"};
        for (const char* t : two)
            if (s_.compare(pos_, 2, t) == 0) {
                tok_.type = Token::Op;
                tok_.text = t;
                pos_ += 2;
                return {};
            }
        if (std::strchr("+-*/<>!?:(),", c)) {
            tok_.type = Token::Op;
            tok_.text = std::string(1, c);
            ++pos_;
            return {};
        }
        const unsigned char u = static_cast<unsigned char>(c);
        char shown[16];
        if (u >= 32 && u < 127) std::snprintf(shown, sizeof shown, "'%c'", c);
        else std::snprintf(shown, sizeof shown, "byte 0x%02x", u);
        return fail(std::string(shown) + " is not part of the language");
    }

    bool is(const char* op) const { return tok_.type == Token::Op && tok_.text == op; }

    int add(Node n) {
        if (n.kind != Kind::Number && n.kind != Kind::Variable) ++operations;
        if (n.kind >= Kind::Not && n.kind != Kind::Add && n.kind != Kind::Sub && n.kind != Kind::Mul &&
            n.kind != Kind::Div && n.kind != Kind::Call)
            discontinuous = true;  // comparisons, logic, ?:
        if (n.kind == Kind::Call)
            for (const char* jump : {"sign", "floor", "ceil", "fract", "round", "trunc", "mod", "step"})
                if (std::strcmp(kFunctions[n.fn].name, jump) == 0) discontinuous = true;
        nodes.push_back(n);
        return int(nodes.size() - 1);
    }
    int binary(Kind k, int a, int b) {
        Node n;
        n.kind = k;
        n.arg[0] = a, n.arg[1] = b;
        return add(n);
    }

    Status deeper(int depth) const {
        if (depth > kMaxDepth) return fail("the expression nests deeper than " + std::to_string(kMaxDepth) + " levels");
        return {};
    }

    // conditional := or ('?' conditional ':' conditional)?   (the levels below: C's precedence)
    Result<int> conditional(int depth) {
        GOUACHE_TRY(deeper(depth));
        auto c = logicalOr(depth);
        if (!c.ok() || !is("?")) return c;
        GOUACHE_TRY(next());
        auto a = conditional(depth + 1);
        if (!a.ok()) return a;
        if (!is(":")) return fail("expected ':' of '?', found " + describe(tok_));
        GOUACHE_TRY(next());
        auto b = conditional(depth + 1);
        if (!b.ok()) return b;
        Node n;
        n.kind = Kind::Cond;
        n.arg[0] = *c, n.arg[1] = *a, n.arg[2] = *b;
        return add(n);
    }

    // One left-associative level: operand (op operand)*, ops listed with their kinds.
    template <class Next>
    Result<int> level(int depth, std::initializer_list<std::pair<const char*, Kind>> ops, Next operand) {
        auto left = operand(depth);
        if (!left.ok()) return left;
        int l = *left;
        for (;;) {
            const std::pair<const char*, Kind>* hit = nullptr;
            for (const auto& o : ops)
                if (is(o.first)) hit = &o;
            if (!hit) return l;
            GOUACHE_TRY(next());
            auto right = operand(depth);
            if (!right.ok()) return right;
            l = binary(hit->second, l, *right);
        }
    }

    Result<int> logicalOr(int d) {
        return level(d, {{"||", Kind::Or}}, [this](int e) { return logicalAnd(e); });
    }
    Result<int> logicalAnd(int d) {
        return level(d, {{"&&", Kind::And}}, [this](int e) { return equality(e); });
    }
    Result<int> equality(int d) {
        return level(d, {{"==", Kind::Equal}, {"!=", Kind::NotEqual}}, [this](int e) { return relation(e); });
    }
    Result<int> relation(int d) {
        return level(d, {{"<", Kind::Less}, {"<=", Kind::LessEq}, {">", Kind::Greater}, {">=", Kind::GreaterEq}},
                     [this](int e) { return sum(e); });
    }
    Result<int> sum(int d) {
        return level(d, {{"+", Kind::Add}, {"-", Kind::Sub}}, [this](int e) { return product(e); });
    }
    Result<int> product(int d) {
        return level(d, {{"*", Kind::Mul}, {"/", Kind::Div}}, [this](int e) { return unary(e); });
    }

    Result<int> unary(int depth) {
        GOUACHE_TRY(deeper(depth));
        if (is("-") || is("!") || is("+")) {
            const std::string op = tok_.text;
            GOUACHE_TRY(next());
            auto a = unary(depth + 1);
            if (!a.ok() || op == "+") return a;
            Node n;
            n.kind = op == "-" ? Kind::Negate : Kind::Not;
            n.arg[0] = *a;
            return add(n);
        }
        return primary(depth);
    }

    // Nesting (parentheses, calls, prefix operators, conditionals) is counted by `depth`.
    Result<int> primary(int depth) {
        if (tok_.type == Token::Number) {
            Node n;
            n.value = tok_.value;
            GOUACHE_TRY(next());
            return add(n);
        }
        if (is("(")) {
            GOUACHE_TRY(next());
            auto e = conditional(depth + 1);
            if (!e.ok()) return e;
            if (!is(")")) return fail("expected ')', found " + describe(tok_));
            GOUACHE_TRY(next());
            return e;
        }
        if (tok_.type != Token::Name) return fail("expected a number, a name or '(', found " + describe(tok_));
        const Token name = tok_;
        GOUACHE_TRY(next());
        if (is("(")) return call(name, depth);
        Node n;
        n.kind = Kind::Variable;
        const std::string& t = name.text;
        auto channel = [](char ch) { return ch == 'r' ? 0 : ch == 'g' ? 1 : ch == 'b' ? 2 : ch == 'a' ? 3 : -1; };
        if (t.size() == 1 && channel(t[0]) >= 0) {
            n.var = channel(t[0]);
        } else if (t.size() == 5 && t.compare(0, 2, "in") == 0 && t[2] >= '0' && t[2] < char('0' + kInputs) &&
                   t[3] == '.' && channel(t[4]) >= 0) {
            n.var = (t[2] - '0') * 4 + channel(t[4]);
        } else if (t == "x") n.var = kX;
        else if (t == "y") n.var = kY;
        else if (t == "u") n.var = kU;
        else if (t == "v") n.var = kV;
        else if (t == "width") n.var = kWidth;
        else if (t == "height") n.var = kHeight;
        else if (t == "frame") n.var = kFrame;
        else if (t == "pi" || t == "e") {
            n.kind = Kind::Number;
            n.value = t == "pi" ? 3.14159265358979323846 : 2.71828182845904523536;
        } else {
            Token at = tok_;
            tok_ = name;  // the error points at the name
            Error e = fail("unknown name '" + t +
                           "' (inputs are in0.r ... in3.a, or r g b a for in0; x y u v width height frame pi e)");
            tok_ = at;
            return e;
        }
        if (n.kind == Kind::Variable && n.var < 16) inputs |= 1u << (n.var / 4);
        if (n.kind == Kind::Variable && n.var == kFrame) frame = true;
        return add(n);
    }

    Result<int> call(const Token& name, int depth) {
        int fn = -1;
        for (int i = 0; i < kFunctionCount; ++i)
            if (name.text == kFunctions[i].name) fn = i;
        if (fn < 0) {
            tok_ = name;
            return fail("unknown function '" + name.text + "'");
        }
        GOUACHE_TRY(next());  // past '('
        Node n;
        n.kind = Kind::Call;
        n.fn = fn;
        int count = 0;
        if (!is(")"))
            for (;;) {
                auto a = conditional(depth + 1);
                if (!a.ok()) return a;
                if (count < 3) n.arg[count] = *a;
                ++count;
                if (is(",")) {
                    GOUACHE_TRY(next());
                    continue;
                }
                break;
            }
        if (!is(")")) return fail("expected ',' or ')' in the call of " + name.text + ", found " + describe(tok_));
        if (count != kFunctions[fn].arity) {
            tok_ = name;
            return fail(name.text + " takes " + std::to_string(kFunctions[fn].arity) + " argument" +
                        (kFunctions[fn].arity == 1 ? "" : "s") + ", found " + std::to_string(count));
        }
        GOUACHE_TRY(next());
        if (kFunctions[fn].transcendental) ++transcendentals;
        // Mesa lowers asin and acos to a polynomial approximation (measured 3.9e-4 absolute on
        // llvmpipe), far beyond the other functions' few ulps.
        if (name.text == "asin" || name.text == "acos") approximation += 1e-3;
        return add(n);
    }

    const std::string& s_;
    std::size_t pos_ = 0;
    Token tok_;
};

std::string floatLiteral(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.9g", double(float(v)));
    std::string s = buf;
    if (s.find_first_of(".e") == std::string::npos) s += ".0";
    return s;
}

const char* const kVarGlsl[] = {"fx_x", "fx_y", "fx_u", "fx_v", "fx_w", "fx_h", "fx_frame"};

std::string emit(const std::vector<Node>& nodes, int i) {
    const Node& n = nodes[std::size_t(i)];
    auto a = [&](int k) { return emit(nodes, n.arg[k]); };
    switch (n.kind) {
        case Kind::Number: return floatLiteral(n.value);
        case Kind::Variable:
            if (n.var < 16) return "in" + std::to_string(n.var / 4) + "." + "rgba"[n.var % 4];
            return kVarGlsl[n.var - 16];
        case Kind::Negate: return "(-" + a(0) + ")";
        case Kind::Not: return "float(" + a(0) + " == 0.0)";
        case Kind::Add: return "(" + a(0) + " + " + a(1) + ")";
        case Kind::Sub: return "(" + a(0) + " - " + a(1) + ")";
        case Kind::Mul: return "(" + a(0) + " * " + a(1) + ")";
        case Kind::Div: return "(" + a(0) + " / " + a(1) + ")";
        case Kind::Less: return "float(" + a(0) + " < " + a(1) + ")";
        case Kind::LessEq: return "float(" + a(0) + " <= " + a(1) + ")";
        case Kind::Greater: return "float(" + a(0) + " > " + a(1) + ")";
        case Kind::GreaterEq: return "float(" + a(0) + " >= " + a(1) + ")";
        case Kind::Equal: return "float(" + a(0) + " == " + a(1) + ")";
        case Kind::NotEqual: return "float(" + a(0) + " != " + a(1) + ")";
        case Kind::And: return "float(" + a(0) + " != 0.0 && " + a(1) + " != 0.0)";
        case Kind::Or: return "float(" + a(0) + " != 0.0 || " + a(1) + " != 0.0)";
        case Kind::Cond: return "(" + a(0) + " != 0.0 ? " + a(1) + " : " + a(2) + ")";
        case Kind::Call: {
            const std::string name = kFunctions[n.fn].name;
            // The functions whose definition is the language's own are helpers of the node's
            // shader ($ is the member prefix); the rest are GLSL's built-ins of the same name.
            static const char* const own[] = {"fract", "round", "atan2", "pow",       "mod",
                                              "step",  "clamp", "mix",   "smoothstep"};
            bool helper = false;
            for (const char* o : own) helper = helper || name == o;
            std::string s = (helper ? "$" + name : name) + "(";
            for (int k = 0; k < kFunctions[n.fn].arity; ++k) s += (k ? ", " : "") + a(k);
            return s + ")";
        }
    }
    return "0.0";
}

double callFunction(int fn, const double* x) {
    const double pi = 3.14159265358979323846;
    switch (fn) {
        case 0: return std::sin(x[0]);
        case 1: return std::cos(x[0]);
        case 2: return std::tan(x[0]);
        case 3: return std::asin(x[0]);
        case 4: return std::acos(x[0]);
        case 5: return std::atan(x[0]);
        case 6: return std::sinh(x[0]);
        case 7: return std::cosh(x[0]);
        case 8: return std::tanh(x[0]);
        case 9: return std::asinh(x[0]);
        case 10: return std::acosh(x[0]);
        case 11: return std::atanh(x[0]);
        case 12: return std::exp(x[0]);
        case 13: return std::exp2(x[0]);
        case 14: return std::log(x[0]);
        case 15: return std::log2(x[0]);
        case 16: return std::sqrt(x[0]);
        case 17: return 1.0 / std::sqrt(x[0]);
        case 18: return std::abs(x[0]);
        case 19: return x[0] > 0 ? 1.0 : x[0] < 0 ? -1.0 : x[0];
        case 20: return std::floor(x[0]);
        case 21: return std::ceil(x[0]);
        case 22: return x[0] - std::floor(x[0]);
        case 23: return std::floor(x[0] + 0.5);
        case 24: return std::trunc(x[0]);
        case 25: return x[0] * pi / 180.0;
        case 26: return x[0] * 180.0 / pi;
        case 27: return std::atan2(x[0], x[1]);
        case 28: return x[0] < 0 ? std::numeric_limits<double>::quiet_NaN() : std::pow(x[0], x[1]);
        case 29: return x[0] - x[1] * std::floor(x[0] / x[1]);
        case 30: return std::min(x[0], x[1]);
        case 31: return std::max(x[0], x[1]);
        case 32: return x[1] < x[0] ? 0.0 : 1.0;
        case 33: return std::min(std::max(x[0], x[1]), x[2]);
        case 34: return x[0] * (1.0 - x[2]) + x[1] * x[2];
        default: {
            const double t = std::min(std::max((x[2] - x[0]) / (x[1] - x[0]), 0.0), 1.0);
            return t * t * (3.0 - 2.0 * t);
        }
    }
}

}  // namespace

Result<Program> Program::parse(const std::string& text) {
    if (text.size() > kMaxLength)
        return Error(ErrorKind::InvalidGraph, "the expression has " + std::to_string(text.size()) +
                                                  " characters; at most " + std::to_string(kMaxLength));
    Parser p(text);
    auto root = p.run();
    if (!root.ok()) return root.error();
    Program prog;
    prog.text_ = text;
    prog.inputs_ = p.inputs;
    prog.operations_ = p.operations;
    prog.transcendentals_ = p.transcendentals;
    prog.discontinuous_ = p.discontinuous;
    prog.approximation_ = p.approximation;
    prog.frame_ = p.frame;
    prog.nodes_ = std::make_shared<const std::vector<Node>>(std::move(p.nodes));
    return prog;
}

std::string Program::glsl() const { return emit(*nodes_, int(nodes_->size()) - 1); }

double Program::evaluate(const Pixel& px) const {
    // Children come before their parents (each node is added once its arguments are), so one
    // pass in order evaluates the tree without recursion.
    const auto& nodes = *nodes_;
    std::vector<double> v(nodes.size());
    for (std::size_t i = 0; i < nodes.size(); ++i) {
        const Node& n = nodes[i];
        auto a = [&](int k) { return v[std::size_t(n.arg[k])]; };
        double r = 0;
        switch (n.kind) {
            case Kind::Number: r = n.value; break;
            case Kind::Variable:
                if (n.var < 16) r = px.in[std::size_t(n.var / 4)][std::size_t(n.var % 4)];
                else if (n.var == kX) r = px.x;
                else if (n.var == kY) r = px.y;
                else if (n.var == kU) r = (px.x + 0.5) / px.width;
                else if (n.var == kV) r = (px.y + 0.5) / px.height;
                else if (n.var == kWidth) r = px.width;
                else if (n.var == kHeight) r = px.height;
                else r = px.frame;
                break;
            case Kind::Negate: r = -a(0); break;
            case Kind::Not: r = a(0) == 0.0; break;
            case Kind::Add: r = a(0) + a(1); break;
            case Kind::Sub: r = a(0) - a(1); break;
            case Kind::Mul: r = a(0) * a(1); break;
            case Kind::Div: r = a(0) / a(1); break;
            case Kind::Less: r = a(0) < a(1); break;
            case Kind::LessEq: r = a(0) <= a(1); break;
            case Kind::Greater: r = a(0) > a(1); break;
            case Kind::GreaterEq: r = a(0) >= a(1); break;
            case Kind::Equal: r = a(0) == a(1); break;
            case Kind::NotEqual: r = a(0) != a(1); break;
            case Kind::And: r = a(0) != 0.0 && a(1) != 0.0; break;
            case Kind::Or: r = a(0) != 0.0 || a(1) != 0.0; break;
            case Kind::Cond: r = a(0) != 0.0 ? a(1) : a(2); break;
            case Kind::Call: {
                double x[3] = {0, 0, 0};
                for (int k = 0; k < kFunctions[n.fn].arity; ++k) x[k] = a(k);
                r = callFunction(n.fn, x);
                break;
            }
        }
        v[i] = r;
    }
    return v.back();
}

}  // namespace gouache::expr
