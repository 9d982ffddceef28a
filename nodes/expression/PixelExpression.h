// The expression node's language: one number per pixel and channel from the pixel's inputs, its
// place and the frame. Parsed and checked when the param is set (an error names the column),
// compiled to GLSL from the checked tree only (no text of the graph file reaches the driver: every
// token is re-emitted by the compiler, numbers re-formatted), and interpreted in fp64 for the
// reference.
//
//   numbers      1, 0.5, 2e-3
//   inputs       in0.r in0.g in0.b in0.a … in3.a (the stored, premultiplied values); r g b a = in0's
//   place        x, y (the pixel's column and row from the top, integers), u, v ((x + 0.5)/width,
//                (y + 0.5)/height), width, height (the output's), frame
//   constants    pi, e
//   operators    ?: || && == != < <= > >= + - * / and unary - + ! (comparisons and logic give 1 or 0;
//                any non-zero value is true), parentheses
//   functions    sin cos tan asin acos atan sinh cosh tanh asinh acosh atanh exp exp2 log log2 sqrt
//                inversesqrt abs sign floor ceil fract round trunc radians degrees (one argument);
//                atan2(y, x) pow mod min max step(edge, x) (two); clamp mix smoothstep (three)
//
// Definitions where GLSL leaves a choice: round(x) = floor(x + 0.5); mod(x, y) = x − y·floor(x/y);
// fract(x) = x − floor(x); clamp = min(max(x, lo), hi); mix(a, b, t) = a·(1 − t) + b·t;
// smoothstep as GLSL's (t = clamp((x − e0)/(e1 − e0), 0, 1); t²(3 − 2t)); step(e, x) = x < e ? 0 : 1.
// Outside a function's domain (the log of a negative number, the square root of one, pow of a
// negative base) the reference gives NaN and the GPU what its driver does.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/Result.h"

namespace gouache::expr {

constexpr int kInputs = 4;
constexpr std::size_t kMaxLength = 4096;  // characters
constexpr int kMaxDepth = 64;             // nesting of parentheses, calls, prefix operators and ?:

// What one pixel's expression reads, for the fp64 interpreter.
struct Pixel {
    std::array<std::array<double, 4>, kInputs> in{};
    double x = 0, y = 0, width = 1, height = 1, frame = 0;
};

class Program {
public:
    // "at column 7: expected ')', found '+'"; never throws.
    static Result<Program> parse(const std::string& text);

    // A GLSL expression of type float over `vec4 in0 … in3`, `float fx_x, fx_y, fx_w, fx_h` and
    // `float fx_frame` (the caller declares them).
    std::string glsl() const;
    double evaluate(const Pixel& p) const;

    bool readsInput(int i) const { return (inputs_ >> i) & 1; }
    bool readsFrame() const { return frame_; }
    int operations() const { return operations_; }            // arithmetic and calls
    int transcendentals() const { return transcendentals_; }  // sin, exp, pow, …
    // Whether the value can jump (comparisons, logic, ?:, floor, ceil, fract, round, trunc, mod,
    // sign, step): rounding an input may cross the jump, so no error bound below its size holds.
    bool discontinuous() const { return discontinuous_; }
    // The absolute error GPU approximations of its functions may add beyond their rounding.
    double approximationError() const { return approximation_; }
    const std::string& text() const { return text_; }

    struct Node;

private:
    std::string text_;
    std::shared_ptr<const std::vector<Node>> nodes_;  // the tree, root last
    unsigned inputs_ = 0;
    int operations_ = 0, transcendentals_ = 0;
    bool discontinuous_ = false;
    bool frame_ = false;
    double approximation_ = 0;
};

}  // namespace gouache::expr
