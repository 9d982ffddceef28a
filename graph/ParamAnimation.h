// Animated params: keyframes (linear, smooth = Catmull-Rom, step) and expressions of the frame.
// An animated param resolves to an ordinary ParamValue at a frame (Node::paramSet(frame)), so
// node code keeps calling getFloat()/getVector() and never sees the animation.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"
#include "graph/Param.h"

namespace gouache {

// A tiny arithmetic language over the frame number: numbers, `frame`, `pi`, + - * /, parentheses,
// unary minus, and the functions sin cos floor ceil round abs min max mod (mod(a, b) = a − b·floor(a/b)).
// Parsing never throws; evaluation fails (rather than yielding inf/NaN) on x/0, mod(x, 0) and
// overflow, so a resolved param is always finite.
class FrameExpression {
public:
    // The error says where: "at column 7: expected ')', found '+'".
    static Result<FrameExpression> parse(const std::string& text);

    Result<double> evaluate(double frame) const;
    const std::string& text() const { return text_; }
    bool usesFrame() const { return usesFrame_; }
    bool operator==(const FrameExpression& o) const { return text_ == o.text_; }

    struct Op;  // one postfix instruction (defined in the .cpp)

private:
    std::string text_;
    std::shared_ptr<const std::vector<Op>> code_;  // postfix program, shared between copies
    bool usesFrame_ = false;
};

enum class Interpolation { Linear, Smooth, Step };
const char* interpolationName(Interpolation i);  // "linear", "smooth", "step"
std::optional<Interpolation> parseInterpolation(const std::string& s);

struct ParamKey {
    double frame = 0;
    ParamValue value;  // canonical storage of the param's type
    bool operator==(const ParamKey&) const = default;
};

// Either keyframes or expressions (one per component: 1 for float/int, 2/3/4 for vec2/vec3/color).
struct ParamAnimation {
    std::vector<ParamKey> keys;  // strictly increasing frames
    Interpolation interp = Interpolation::Linear;
    std::vector<FrameExpression> exprs;

    bool isExpression() const { return !exprs.empty(); }
    // True when the value can differ between two frames (keys with different values, or an
    // expression that reads `frame`).
    bool varies() const;
    bool operator==(const ParamAnimation&) const = default;
};

// Whether params of this type may be keyframed with `interp` / driven by an expression.
bool interpolable(ParamType type);  // int, float, vec2, vec3, color, floats
bool animatable(ParamType type);    // the above with any interp; bool, string, enum, path with step only

// Checks an animation against the spec: every key value (type, range, custom check), increasing
// frames, interpolation allowed for the type, expression count. Returns the problem and the
// JSON-pointer suffix it belongs to ("/keys/2/0", "/interp", "/expr"), or nothing.
struct AnimationProblem {
    std::string where;  // relative to the param's pointer
    std::string message;
};
std::optional<AnimationProblem> checkAnimation(const ParamSpec& spec, const ParamAnimation& anim);

// The value at `frame`. Keys: held before the first and after the last key; linear and smooth
// interpolate each component, smooth through a Catmull-Rom spline (Hermite segments with
// tangents m_i = (v_{i+1} − v_{i−1}) / (f_{i+1} − f_{i−1}), one-sided at the end keys), step
// holds the value of the last key at or before the frame. Ints round to nearest (halves away
// from zero). The result is clamped to the schema range (smooth curves overshoot; expressions can
// go anywhere). Fails only when an expression cannot be evaluated at this frame.
Result<ParamValue> resolveAnimation(const ParamSpec& spec, const ParamAnimation& anim, double frame);

}  // namespace gouache
