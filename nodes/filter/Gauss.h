// Gaussian blur algorithms beyond the exact taps (blur's `algorithm`): the maths that sets them
// up, computed on the CPU in double (box widths, Young–van Vliet coefficients and the
// Triggs–Sdika boundary matrix, pyramid levels with the variance correction), and their GLSL.
// The GPU drivers are in nodes/filter/GaussPasses.h; the fp64 reference is always the exact
// sampled Gaussian (Kernels.h), and each algorithm's measured error against it is written in
// nodes/filter/Filter.cpp beside the blur registration and enforced by tests/BlurAlgorithmsTest.cpp.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "nodes/filter/BlurChoice.h"
#include "nodes/filter/Kernels.h"

namespace gouache::filter {

// ---------------------------------------------------------------------------------------------
// box3: three box filters per axis (the central limit theorem makes their convolution close to a
// Gaussian). Widths by Kovesi's rule ("Fast almost-Gaussian filtering", 2010): odd widths wl and
// wl + 2 around the ideal sqrt(12σ²/n + 1), m of the first kind, chosen so the summed variance
// Σ (w² − 1)/12 is nearest σ². All boxes are centred (odd), so nothing shifts. Small σ is the
// weak spot: σ < ~0.8 gives three width-1 boxes (no blur at all), and up to σ ≈ 2 the variance
// can only be matched to within a width step. Each box is a running sum (O(1) per pixel in σ).
struct Box3 {
    std::array<int, 3> radius{0, 0, 0};  // box i has width 2·radius[i] + 1
    double variance() const {
        double v = 0;
        for (int r : radius) v += ((2.0 * r + 1) * (2.0 * r + 1) - 1) / 12.0;
        return v;
    }
    // Samples beyond the edge that the first two boxes must produce so the last box has its
    // full window: r2 + r3 (the scratch padding on each side).
    int padding() const { return radius[1] + radius[2]; }
};

inline Box3 box3Widths(double sigma) {
    Box3 b;
    if (sigma <= 0) return b;
    const int n = 3;
    const double s2 = sigma * sigma;
    int wl = int(std::floor(std::sqrt(12.0 * s2 / n + 1.0)));
    if (wl % 2 == 0) --wl;
    const int wu = wl + 2;
    const double mIdeal = (12.0 * s2 - n * wl * wl - 4.0 * n * wl - 3.0 * n) / (-4.0 * wl - 4.0);
    const int m = std::clamp(int(std::lround(mIdeal)), 0, n);
    for (int i = 0; i < n; ++i) b.radius[i] = ((i < m ? wl : wu) - 1) / 2;
    return b;
}

// The 1-D kernel the three boxes make (for tests and the benchmark's error bound).
inline Kernel1D box3Kernel(const Box3& b) {
    Kernel1D k;
    for (int r : b.radius) {
        if (r == 0) continue;
        Kernel1D n;
        n.radius = k.radius + r;
        n.w.assign(2 * n.radius + 1, 0.0);
        for (int i = -k.radius; i <= k.radius; ++i)
            for (int j = -r; j <= r; ++j) n.w[i + j + n.radius] += k.w[i + k.radius] / (2 * r + 1);
        k = std::move(n);
    }
    return k;
}

// ---------------------------------------------------------------------------------------------
// recursive: Young & van Vliet, "Recursive implementation of the Gaussian filter" (Signal
// Processing 44, 1995): a causal then an anticausal 3rd-order IIR per row, then per column,
//   w[n] = B·x[n] + a1·w[n−1] + a2·w[n−2] + a3·w[n−3]      (forward)
//   y[n] = B·w[n] + a1·y[n+1] + a2·y[n+2] + a3·y[n+3]      (backward)
// with a_i = b_i / b0, B = 1 − a1 − a2 − a3 (unit DC gain), b_i from q(σ) (their eqs. 11b, 8c).
// Valid for σ ≥ 0.5; the node runs exact below that. Cost per pixel is O(1) in σ.
//
// Boundaries (Triggs & Sdika, "Boundary conditions for Young–van Vliet recursive filtering",
// IEEE TSP 2006): for an input that is constant (u) beyond an edge, the filters' states there
// are known exactly. Forward, a constant u− before the row is steady: w[−1..−3] = u−. Backward,
// the input after the row is u+, so the forward filter would have continued from its last
// state towards u+; the backward filter's start state y[N..N+2] is then u+ + M·(w[N−1..N−3] − u+)
// for a 3×3 matrix M of the coefficients. Triggs–Sdika give M in closed form; here it is built
// by running exactly that continuation in double (forward homogeneous recursion from each unit
// state until it has died out, then the backward recursion back from there), which is the same
// matrix without transcribing the formula. clamp: u± = the edge pixels; black: u± = 0 — both
// are exact. wrap has no such closed form: the filters warm up over `warmup` wrapped samples
// before the row (and after it, from the periodic forward result), long enough for the start
// state to decay below 1e-9.
struct Recursive {
    double B = 1, a1 = 0, a2 = 0, a3 = 0;
    std::array<double, 9> M{};  // row-major: y[N + r] − u+ = Σ_c M[r][c]·(w[N − 1 − c] − u+)
    int warmup = 0;             // samples for the wrap warm-up
};

constexpr double kRecursiveMinSigma = 0.5;

inline Recursive recursiveCoefficients(double sigma) {
    Recursive r;
    const double s = std::max(sigma, kRecursiveMinSigma);
    const double q = s >= 2.5 ? 0.98711 * s - 0.96330 : 3.97156 - 4.14554 * std::sqrt(1.0 - 0.26891 * s);
    const double q2 = q * q, q3 = q2 * q;
    const double b0 = 1.57825 + 2.44413 * q + 1.4281 * q2 + 0.422205 * q3;
    const double b1 = 2.44413 * q + 2.85619 * q2 + 1.26661 * q3;
    const double b2 = -(1.4281 * q2 + 1.26661 * q3);
    const double b3 = 0.422205 * q3;
    // The GPU runs these in fp32: round the feedback coefficients to float and take B from the
    // rounded ones, so the filter it runs has unit DC gain exactly (with B from the unrounded
    // values the gain is off by δ/B, and B is ~1e-3 at σ 10: a constant would drift by ~1e-4),
    // and M below matches the rounded filter.
    r.a1 = double(float(b1 / b0));
    r.a2 = double(float(b2 / b0));
    r.a3 = double(float(b3 / b0));
    r.B = 1.0 - (r.a1 + r.a2 + r.a3);

    // Length of the forward filter's memory: steps until a unit state has decayed below 1e-17.
    int len = 0;
    {
        double d1 = 1, d2 = 1, d3 = 1;  // the slowest-decaying start (all ones) bounds the rest
        while (len < 1000000) {
            double d = r.a1 * d1 + r.a2 * d2 + r.a3 * d3;
            d3 = d2, d2 = d1, d1 = d;
            ++len;
            if (std::abs(d1) + std::abs(d2) + std::abs(d3) < 1e-17) break;
        }
        // The same for 1e-9: the wrap warm-up (the state error left is below fp32's resolution).
        double e1 = 1, e2 = 1, e3 = 1;
        while (r.warmup < len) {
            double d = r.a1 * e1 + r.a2 * e2 + r.a3 * e3;
            e3 = e2, e2 = e1, e1 = d;
            ++r.warmup;
            if (std::abs(e1) + std::abs(e2) + std::abs(e3) < 1e-9) break;
        }
    }
    // M column c: forward deviation d from the unit state e_c (d[N−1−k] = δ_kc), continued with
    // zero input deviation for `len` samples, then the backward filter from zero far out.
    for (int c = 0; c < 3; ++c) {
        std::vector<double> d(std::size_t(len) + 3, 0.0);  // d[j] = deviation at N − 3 + j
        d[2 - c] = 1.0;
        for (int j = 3; j < len + 3; ++j) d[j] = r.a1 * d[j - 1] + r.a2 * d[j - 2] + r.a3 * d[j - 3];
        double y1 = 0, y2 = 0, y3 = 0;  // y[j + 1], y[j + 2], y[j + 3]
        std::array<double, 3> out{};
        for (int j = len + 2; j >= 3; --j) {
            double y = r.B * d[j] + r.a1 * y1 + r.a2 * y2 + r.a3 * y3;
            y3 = y2, y2 = y1, y1 = y;
            if (j <= 5) out[j - 3] = y;  // j = 3, 4, 5 are N, N + 1, N + 2
        }
        for (int row = 0; row < 3; ++row) r.M[row * 3 + c] = out[row];
    }
    return r;
}

// The recursive filter's response on a 1-D signal with clamp-style constant extension u± (for
// tests: what the GPU computes, in double).
inline std::vector<double> recursiveFilter1D(const std::vector<double>& x, const Recursive& r, Boundary b) {
    const int n = int(x.size());
    std::vector<double> w(x.size()), y(x.size());
    const double um = b == Boundary::Black ? 0.0 : x.front();
    const double up = b == Boundary::Black ? 0.0 : x.back();
    double w1 = um, w2 = um, w3 = um;
    for (int i = 0; i < n; ++i) {
        double v = r.B * x[std::size_t(i)] + r.a1 * w1 + r.a2 * w2 + r.a3 * w3;
        w3 = w2, w2 = w1, w1 = v;
        w[std::size_t(i)] = v;
    }
    double dev[3] = {w[std::size_t(n - 1)] - up, (n > 1 ? w[std::size_t(n - 2)] : um) - up,
                     (n > 2 ? w[std::size_t(n - 3)] : um) - up};
    double ys[3];
    for (int row = 0; row < 3; ++row)
        ys[row] = up + r.M[row * 3] * dev[0] + r.M[row * 3 + 1] * dev[1] + r.M[row * 3 + 2] * dev[2];
    double y1 = ys[0], y2 = ys[1], y3 = ys[2];
    for (int i = n - 1; i >= 0; --i) {
        double v = r.B * w[std::size_t(i)] + r.a1 * y1 + r.a2 * y2 + r.a3 * y3;
        y3 = y2, y2 = y1, y1 = v;
        y[std::size_t(i)] = v;
    }
    return y;
}

// ---------------------------------------------------------------------------------------------
// pyramid: for large σ, blur a smaller image. k times: downsample ×2 with the separable
// [1 3 3 1]/8 pre-filter (4 bilinear fetches); blur level k exactly with σ_k per axis; upsample
// straight to full size with the cubic B-spline (4 bilinear fetches, the GPU Gems 2 ch. 20
// trick). Variance bookkeeping per axis, in full-resolution px²:
//   one [1 3 3 1]/8 at level j (texel 2^j px): taps at ±0.5, ±1.5 texels → 0.75 texel² = 0.75·4^j;
//     levels 0..k−1 together: 0.75·(4^k − 1)/3 = (4^k − 1)/4;
//   the blur at level k: 4^k·σ_k²;
//   the cubic B-spline upsample: variance 1/3 texel² = 4^k/3 — and, unlike bilinear's t(1 − t),
//     the same at every sub-texel phase (its discrete second moment is exact), so no
//     position-dependent blur.
// Variances of convolved kernels add, so σ² = (4^k − 1)/4 + 4^k·σ_k² + 4^k/3, i.e. the variance
// correction σ_k² = (σ² − σ_lost²)/4^k with σ_lost² = (4^k − 1)/4 + 4^k/3. k is the most levels
// that leave σ_k ≥ kPyramidMinLevelSigma on both axes (a level-k blur of at least that many
// texels keeps the B-spline's and the pre-filter's non-Gaussian shape small); none → exact.
// The boundary rule acts once, on the input, through the level-0 sampler (clamp / repeat /
// transparent border); coarser levels carry margins with the downsampled extension
// (pyramidMargins), so every rule is honoured up to the approximation itself.
constexpr double kPyramidMinLevelSigma = 2.0;
constexpr int kPyramidMaxLevels = 8;

struct Pyramid {
    int levels = 0;                 // k; 0 = not applicable (run exact)
    double sigmaX = 0, sigmaY = 0;  // σ_k per axis, in level-k texels
};

inline double pyramidLostVariance(int k) {
    const double s = std::ldexp(1.0, 2 * k);  // 4^k
    return (s - 1.0) / 4.0 + s / 3.0;
}

inline double pyramidLevelSigma(double sigma, int k) {
    const double v = (sigma * sigma - pyramidLostVariance(k)) / std::ldexp(1.0, 2 * k);
    return v > 0 ? std::sqrt(v) : 0.0;
}

inline Pyramid pyramidPlan(double sigmaX, double sigmaY, Size size) {
    Pyramid p;
    for (int k = 1; k <= kPyramidMaxLevels; ++k) {
        // Every level keeps at least 2 texels on each axis.
        if ((size.width >> k) < 2 || (size.height >> k) < 2) break;
        double sx = pyramidLevelSigma(sigmaX, k), sy = pyramidLevelSigma(sigmaY, k);
        if (sx < kPyramidMinLevelSigma || sy < kPyramidMinLevelSigma) break;
        p = {k, sx, sy};
    }
    return p;
}

inline Size halfSize(Size s) { return {(s.width + 1) / 2, (s.height + 1) / 2}; }

// Level margins. The boundary rule must act once, on the full-size input (through the level-0
// sampler), not again on every level: a coarse level clamped at its own edge is not the coarse
// version of the clamped input (that cost 0.23 max abs at the edges of the test picture). So
// levels 1..k carry margins of m_j texels on each side holding the downsampled extension:
// level k needs r_k + 2 (its blur's reach, plus the B-spline's 2 texels), and level j must
// cover what level j + 1's margin reads: m_j = 2·m_{j+1} + 2. Level 0 (the input) has none.
inline std::vector<int> pyramidMargins(const Pyramid& p) {
    std::vector<int> m(std::size_t(p.levels) + 1, 0);
    if (p.levels == 0) return m;
    m[std::size_t(p.levels)] = std::max(gaussianRadius(p.sigmaX), gaussianRadius(p.sigmaY)) + 2;
    for (int j = p.levels - 1; j >= 1; --j) m[std::size_t(j)] = 2 * m[std::size_t(j) + 1] + 2;
    return m;
}

// ---------------------------------------------------------------------------------------------
// GLSL.

// Index mapping of the boundary rule inside compute shaders (BOUNDARY 0 clamp, 1 wrap, 2 black;
// −1 = transparent black), as filter::mapIndex.
inline const char* kMapIndexGlsl = R"(
int mapIndex(int i, int n) {
    if (i >= 0 && i < n) return i;
#if BOUNDARY == 0
    return i < 0 ? 0 : n - 1;
#elif BOUNDARY == 1
    int m = i - n * int(floor(float(i) / float(n)));
    if (m < 0) m += n;
    if (m >= n) m -= n;
    return m;
#else
    return -1;
#endif
}
)";

// box3, one dispatch per axis, one thread per row (AXIS 0) or column (AXIS 1). Three running
// sums: X = box1(source) over [−(r2+r3), N+r2+r3), Y = box2(X) over [−r3, N+r3), Z = box3(Y)
// over [0, N), so the last box sees exactly what boxes of the boundary-extended input give
// (every boundary rule honoured exactly). Scratch a, b: RGBA32F, padded by (u_padX, u_padY) on each side.
//   AXIS 0: source = u_src (sampler, the input), X = a, Y = b, Z = a (the padded interior).
//   AXIS 1: source = a (the horizontal result), X = b, Y = a, Z = u_dst (the output).
inline const char* kBox3Glsl = R"(
layout(local_size_x = 64) in;
layout(rgba32f) uniform image2D u_a;
layout(rgba32f) uniform image2D u_b;
#if AXIS == 0
uniform sampler2D u_src;
#else
layout(OUT_FORMAT) uniform writeonly image2D u_dst;
#endif
uniform int u_n;      // pixels along the axis
uniform int u_lines;  // rows (axis 0) or columns (axis 1)
uniform int u_padX;   // scratch padding in x
uniform int u_padY;   // and in y
uniform int u_r0;
uniform int u_r1;
uniform int u_r2;

ivec2 at(int line, int i) {
#if AXIS == 0
    return ivec2(i + u_padX, line + u_padY);
#else
    return ivec2(line + u_padX, i + u_padY);
#endif
}
vec4 source(int line, int i) {
    int j = mapIndex(i, u_n);
    if (j < 0) return vec4(0.0);
#if AXIS == 0
    return texelFetch(u_src, ivec2(j, line), 0);
#else
    return imageLoad(u_a, at(line, j));
#endif
}
vec4 loadX(int line, int i) {
#if AXIS == 0
    return imageLoad(u_a, at(line, i));
#else
    return imageLoad(u_b, at(line, i));
#endif
}
void storeX(int line, int i, vec4 v) {
#if AXIS == 0
    imageStore(u_a, at(line, i), v);
#else
    imageStore(u_b, at(line, i), v);
#endif
}
vec4 loadY(int line, int i) {
#if AXIS == 0
    return imageLoad(u_b, at(line, i));
#else
    return imageLoad(u_a, at(line, i));
#endif
}
void storeY(int line, int i, vec4 v) {
#if AXIS == 0
    imageStore(u_b, at(line, i), v);
#else
    imageStore(u_a, at(line, i), v);
#endif
}
void storeZ(int line, int i, vec4 v) {
#if AXIS == 0
    imageStore(u_a, at(line, i), v);
#else
    imageStore(u_dst, ivec2(line, i), v);
#endif
}

void main() {
    int line = int(gl_GlobalInvocationID.x);
    if (line >= u_lines) return;
    int e2 = u_r1 + u_r2, e3 = u_r2;
    {   // box 1: source → X over [−e2, n + e2)
        int r = u_r0;
        float inv = 1.0 / float(2 * r + 1);
        vec4 s = vec4(0.0);
        for (int j = -e2 - r; j <= -e2 + r; ++j) s += source(line, j);
        for (int i = -e2; i < u_n + e2; ++i) {
            storeX(line, i, s * inv);
            s += source(line, i + r + 1) - source(line, i - r);
        }
    }
    {   // box 2: X → Y over [−e3, n + e3)
        int r = u_r1;
        float inv = 1.0 / float(2 * r + 1);
        vec4 s = vec4(0.0);
        for (int j = -e3 - r; j <= -e3 + r; ++j) s += loadX(line, j);
        for (int i = -e3; i < u_n + e3; ++i) {
            storeY(line, i, s * inv);
            if (i + 1 < u_n + e3) s += loadX(line, i + r + 1) - loadX(line, i - r);
        }
    }
    {   // box 3: Y → Z over [0, n)
        int r = u_r2;
        float inv = 1.0 / float(2 * r + 1);
        vec4 s = vec4(0.0);
        for (int j = -r; j <= r; ++j) s += loadY(line, j);
        for (int i = 0; i < u_n; ++i) {
            storeZ(line, i, s * inv);
            if (i + 1 < u_n) s += loadY(line, i + r + 1) - loadY(line, i - r);
        }
    }
}
)";

// recursive, one dispatch per axis, one thread per row (AXIS 0) or column (AXIS 1), fp32 state
// and an RGBA32F scratch `a` (W×H) whatever the working format:
//   AXIS 0: forward u_src → a, backward a → a (in place: each thread owns its row).
//   AXIS 1: forward a → a (in place), backward a → u_dst.
// Within one invocation, image stores are visible to its own later loads (GLSL 4.30 §4.10).
inline const char* kRecursiveGlsl = R"(
layout(local_size_x = 64) in;
layout(rgba32f) uniform image2D u_a;
#if AXIS == 0
uniform sampler2D u_src;
#else
layout(OUT_FORMAT) uniform writeonly image2D u_dst;
#endif
uniform int u_n;
uniform int u_lines;
uniform float u_B;
uniform vec3 u_coef;  // a1, a2, a3
uniform mat3 u_M;     // column-major: column c multiplies w[N − 1 − c] − u+
uniform int u_warmup;

ivec2 at(int line, int i) {
#if AXIS == 0
    return ivec2(i, line);
#else
    return ivec2(line, i);
#endif
}
vec4 source(int line, int i) {
    int j = mapIndex(i, u_n);
    if (j < 0) return vec4(0.0);
#if AXIS == 0
    return texelFetch(u_src, ivec2(j, line), 0);
#else
    return imageLoad(u_a, at(line, j));
#endif
}

void main() {
    int line = int(gl_GlobalInvocationID.x);
    if (line >= u_lines) return;
    int n = u_n;
    float a1 = u_coef.x, a2 = u_coef.y, a3 = u_coef.z;
    // The input's last sample before the in-place forward pass overwrites it (axis 1).
    vec4 xLast = source(line, n - 1);
    vec4 w1, w2, w3;
#if BOUNDARY == 1
    w1 = w2 = w3 = vec4(0.0);
    for (int i = -u_warmup; i < 0; ++i) {
        vec4 w = u_B * source(line, i) + a1 * w1 + a2 * w2 + a3 * w3;
        w3 = w2; w2 = w1; w1 = w;
    }
#elif BOUNDARY == 2
    w1 = w2 = w3 = vec4(0.0);
#else
    w1 = w2 = w3 = source(line, 0);
#endif
    for (int i = 0; i < n; ++i) {
        vec4 w = u_B * source(line, i) + a1 * w1 + a2 * w2 + a3 * w3;
        w3 = w2; w2 = w1; w1 = w;
        imageStore(u_a, at(line, i), w);
    }
    vec4 y1, y2, y3;
#if BOUNDARY == 1
    // The forward result is (after its warm-up) periodic: continue it past the end from the
    // start of the row, backwards, to warm the backward filter up.
    y1 = y2 = y3 = vec4(0.0);
    for (int i = n - 1 + u_warmup; i >= n; --i) {
        vec4 y = u_B * imageLoad(u_a, at(line, mapIndex(i, n))) + a1 * y1 + a2 * y2 + a3 * y3;
        y3 = y2; y2 = y1; y1 = y;
    }
#else
#if BOUNDARY == 2
    vec4 up = vec4(0.0);
#else
    vec4 up = xLast;
#endif
    // Triggs–Sdika: start state from the last three forward values (w1 = w[N−1], w2, w3).
    vec4 d0 = w1 - up, d1 = w2 - up, d2 = w3 - up;
    y1 = up + u_M[0][0] * d0 + u_M[1][0] * d1 + u_M[2][0] * d2;
    y2 = up + u_M[0][1] * d0 + u_M[1][1] * d1 + u_M[2][1] * d2;
    y3 = up + u_M[0][2] * d0 + u_M[1][2] * d1 + u_M[2][2] * d2;
#endif
    for (int i = n - 1; i >= 0; --i) {
        vec4 y = u_B * imageLoad(u_a, at(line, i)) + a1 * y1 + a2 * y2 + a3 * y3;
        y3 = y2; y2 = y1; y1 = y;
#if AXIS == 0
        imageStore(u_a, at(line, i), y);
#else
        imageStore(u_dst, at(line, i), y);
#endif
    }
}
)";

// pyramid downsample ×2: [1 3 3 1]/8 per axis as 4 bilinear fetches, each the 2×2 pair
// (1, 3) or (3, 1) merged at ¼ texel from the heavier one. Output texel i covers source texels
// 2i − 1 .. 2i + 2 (centre between 2i and 2i + 1).
// Margins (pyramidMargins): output texel t is unpadded texel i = t − u_outMargin; source
// unpadded texel j sits at padded j + u_inMargin.
inline const char* kPyramidDownGlsl = R"(
uniform sampler2D u_src;
uniform float u_inMargin;
uniform float u_outMargin;
void main() {
    vec2 size = vec2(textureSize(u_src, 0));
    vec2 base = 2.0 * (floor(gl_FragCoord.xy) - u_outMargin) + u_inMargin;  // left/top edge of texel 2i
    vec2 lo = (base + vec2(0.25)) / size;        // between 2i − 1 (×1) and 2i (×3)
    vec2 hi = (base + vec2(1.75)) / size;        // between 2i + 1 (×3) and 2i + 2 (×1)
    o_color = 0.25 * (texture(u_src, vec2(lo.x, lo.y)) + texture(u_src, vec2(hi.x, lo.y)) +
                      texture(u_src, vec2(lo.x, hi.y)) + texture(u_src, vec2(hi.x, hi.y)));
}
)";

// pyramid upsample: cubic B-spline of level k at full-size pixel centres, 4 bilinear fetches.
// Level-k texel j has its centre at full-size (j + 0.5)·2^k, so pixel x's position in level-k
// texel-centre units is c = (x + 0.5)/2^k − 0.5.
inline const char* kPyramidUpGlsl = R"(
uniform sampler2D u_src;
uniform float u_scale;   // 2^k
uniform float u_margin;  // level k's margin
void main() {
    vec2 size = vec2(textureSize(u_src, 0));
    vec2 c = gl_FragCoord.xy / u_scale - 0.5 + u_margin;
    vec2 i = floor(c);
    vec2 t = c - i;
    vec2 t2 = t * t, t3 = t2 * t;
    vec2 w0 = (1.0 - 3.0 * t + 3.0 * t2 - t3) / 6.0;
    vec2 w1 = (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0;
    vec2 w2 = (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0;
    vec2 w3 = t3 / 6.0;
    vec2 g0 = w0 + w1, g1 = w2 + w3;
    // Texel-centre positions of the two merged fetches, then uv (centre j is at uv (j + 0.5)/size).
    vec2 p0 = (i - 1.0 + w1 / g0 + 0.5) / size;
    vec2 p1 = (i + 1.0 + w3 / g1 + 0.5) / size;
    o_color = g0.y * (g0.x * texture(u_src, vec2(p0.x, p0.y)) + g1.x * texture(u_src, vec2(p1.x, p0.y))) +
              g1.y * (g0.x * texture(u_src, vec2(p0.x, p1.y)) + g1.x * texture(u_src, vec2(p1.x, p1.y)));
}
)";

// ---------------------------------------------------------------------------------------------
// blur's algorithms and `auto`.

enum class BlurAlgorithm { Exact, Linear, Box3, Recursive, Pyramid };

inline const std::vector<std::string>& blurAlgorithmNames() {
    static const std::vector<std::string> names{"exact", "linear", "box3", "recursive", "pyramid"};
    return names;
}
inline const char* blurAlgorithmName(BlurAlgorithm a) { return blurAlgorithmNames()[std::size_t(a)].c_str(); }
inline std::optional<BlurAlgorithm> parseBlurAlgorithm(const std::string& s) {
    const auto& n = blurAlgorithmNames();
    for (std::size_t i = 0; i < n.size(); ++i)
        if (n[i] == s) return BlurAlgorithm(i);
    return std::nullopt;
}

// Whether an algorithm can run these σ on this size (else the node runs exact and says why).
inline std::string blurInapplicable(BlurAlgorithm a, double sigmaX, double sigmaY, Size size) {
    if (a == BlurAlgorithm::Recursive) {
        for (double s : {sigmaX, sigmaY})
            if (s > 0 && s < kRecursiveMinSigma) return "recursive needs sigma >= 0.5 (or 0) on each axis";
    }
    if (a == BlurAlgorithm::Pyramid && pyramidPlan(sigmaX, sigmaY, size).levels == 0)
        return "pyramid needs a level-1 sigma >= 2 on both axes (sigma >= 4.3) and an image of >= 4 px";
    return {};
}

// Measured max abs error against the exact Gaussian (fp64) on tests/BlurTestImage.h content
// ([0, 1], hard edges + noise, 96×80 / 128²), per algorithm, σ range and working format;
// tests/BlurAlgorithmsTest.cpp enforces them. The measured numbers are in the comments.
struct BlurErrorBound {
    BlurAlgorithm algorithm;
    double sigmaMin, sigmaMax;  // inclusive
    double maxAbsFloat, maxAbsHalf;
};
// Measured (BlurAlgorithms.*, llvmpipe; float / half agree to ~1e-3 of these for box3 and
// recursive, whose approximation error dwarfs half rounding):
//   box3 (clamp):  σ 0.5: 0.328 (three width-1 boxes: no blur at all); 1: 0.136; 1.5: 0.024;
//                  2: 0.050; 3: 0.021 (wrap 0.033, black 0.022); 5: 0.014; 8: 0.011; 16: 0.012.
//                  So ~1–2 % of the contrast of a hard edge from σ 3 up, 5 % at σ 2, 14 % at σ 1:
//                  the W3C's "within 3 %" holds from σ ≈ 2.5 only.
//   recursive:     σ 0.5: 0.066; 1: 0.085; 2: 0.059; 3: 0.026 (black 0.030, wrap 0.045);
//                  5: 0.024; 8: 0.017; 16: 0.010 (wrap 0.006). fp32 roundoff of the IIR itself:
//                  ≤ 2e-6 up to σ 3, 1.2e-4 at σ 12 (the GPU vs its double model).
//   pyramid:       float 1.6e-3 (σ 5), 6.8e-4 (σ 8), 9.3e-4 (σ 16), 9.9e-4 (σ 24); black 9.0e-4,
//                  wrap 7.2e-4; half 1.7e-3 – 2.2e-3.
inline constexpr BlurErrorBound kBlurBounds[] = {
    {BlurAlgorithm::Box3, 0.0, 0.8, 0.4, 0.4},
    {BlurAlgorithm::Box3, 0.8, 1.25, 0.17, 0.17},
    {BlurAlgorithm::Box3, 1.25, 2.5, 0.065, 0.065},
    {BlurAlgorithm::Box3, 2.5, 4.0, 0.04, 0.04},
    {BlurAlgorithm::Box3, 4.0, 100.0, 0.02, 0.02},
    {BlurAlgorithm::Recursive, 0.5, 2.5, 0.11, 0.11},
    {BlurAlgorithm::Recursive, 2.5, 4.0, 0.06, 0.06},
    {BlurAlgorithm::Recursive, 4.0, 100.0, 0.032, 0.032},
    {BlurAlgorithm::Pyramid, 4.3, 100.0, 2.5e-3, 3.5e-3},
};
inline std::optional<double> blurErrorBound(BlurAlgorithm a, double sigma, gpu::Format f) {
    for (const auto& b : kBlurBounds)
        if (b.algorithm == a && sigma >= b.sigmaMin && sigma <= b.sigmaMax)
            return f == gpu::Format::RGBA16F ? b.maxAbsHalf : b.maxAbsFloat;
    return std::nullopt;
}

// The table's verdict for one algorithm at σ: the worst error of the rows that bracket σ (the
// nearest row beyond either end of the table), and the time of the nearest row in log σ.
struct TableEntry {
    bool found = false;
    double error = 0, msPerMegapixel = 0;
};
inline TableEntry blurTableLookup(const char* format, BlurAlgorithm a, double sigma) {
    double lo = -1, hi = -1;
    for (const auto& r : kBlurChoiceRows) {
        if (std::string(r.format) != format || std::string(r.algorithm) != blurAlgorithmName(a)) continue;
        if (r.sigma <= sigma && (lo < 0 || r.sigma > lo)) lo = r.sigma;
        if (r.sigma >= sigma && (hi < 0 || r.sigma < hi)) hi = r.sigma;
    }
    if (lo < 0) lo = hi;
    if (hi < 0) hi = lo;
    TableEntry e;
    double bestDist = 1e300;
    for (const auto& r : kBlurChoiceRows) {
        if (std::string(r.format) != format || std::string(r.algorithm) != blurAlgorithmName(a)) continue;
        if (r.sigma == lo || r.sigma == hi) {
            e.found = true;
            e.error = std::max(e.error, r.maxAbsError);
            double dist = std::abs(std::log(r.sigma / std::max(sigma, 1e-3)));
            if (dist < bestDist) bestDist = dist, e.msPerMegapixel = r.gpuMsPerMegapixel;
        }
    }
    return e;
}

// `auto`. tolerance 0: the original rule (linear in half for radius >= 4, else exact; see
// autoUsesLinear). tolerance > 0: the fastest algorithm in the table whose measured error at σ
// (the larger axis) is <= tolerance and that can run here; none → the original rule.
// `why` tells the plan what was picked and on what grounds.
inline BlurAlgorithm autoBlurAlgorithm(double sigmaX, double sigmaY, gpu::Format format, Size size, double tolerance,
                                       std::string* why) {
    const int radius = std::max(gaussianRadius(sigmaX), gaussianRadius(sigmaY));
    const BlurAlgorithm fallback = autoUsesLinear(format, radius) ? BlurAlgorithm::Linear : BlurAlgorithm::Exact;
    if (tolerance <= 0) {
        if (why) *why = "auto, tolerance 0: " + std::string(blurAlgorithmName(fallback));
        return fallback;
    }
    const double sigma = std::max(sigmaX, sigmaY);
    const char* fmt = format == gpu::Format::RGBA16F ? "half" : "float";
    std::optional<BlurAlgorithm> best;
    TableEntry bestEntry;
    for (std::size_t i = 0; i < blurAlgorithmNames().size(); ++i) {
        const BlurAlgorithm a = BlurAlgorithm(i);
        if (!blurInapplicable(a, sigmaX, sigmaY, size).empty()) continue;
        TableEntry e = blurTableLookup(fmt, a, sigma);
        if (!e.found || e.error > tolerance) continue;
        if (!best || e.msPerMegapixel < bestEntry.msPerMegapixel) best = a, bestEntry = e;
    }
    if (!best) {
        if (why) *why = "auto: nothing in the table within tolerance, " + std::string(blurAlgorithmName(fallback));
        return fallback;
    }
    if (why) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "auto: %s (table: error %.2g <= tolerance %.2g, %.3g ms/Mpx)",
                      blurAlgorithmName(*best), bestEntry.error, tolerance, bestEntry.msPerMegapixel);
        *why = buf;
    }
    return *best;
}

}  // namespace gouache::filter
