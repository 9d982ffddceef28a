// Kernel maths shared by the filter family (nodes/filter/Filter.cpp) and its tests: boundary rules,
// Gaussian / box / linear-sampling taps, parsing and rank-1 (separability) test of general
// kernels, and the fp64 reference convolutions. Header-only: CMake globs nodes/*.cpp (not
// sub-folders), so helpers of the family live in headers here.
#pragma once

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/Image.h"
#include "core/Result.h"
#include "gpu/Backend.h"

namespace gouache::filter {

// What a filter sees beyond the picture's edges.
//   clamp: the edge pixel repeats;  wrap: the picture tiles;  black: transparent black (0,0,0,0).
enum class Boundary { Clamp, Wrap, Black };

// GLSL for src(p): texel p of u_src under the boundary rule BOUNDARY (0 clamp, 1 wrap, 2 black). GLSL's
// % is undefined for negative operands, hence the floor-based wrap with its two fix-ups.
inline std::string boundaryFetchGlsl(Boundary b) {
    return "#define BOUNDARY " + std::to_string(int(b)) +
           "\n"
           R"(
uniform sampler2D u_src;
int wrapIndex(int i, int n) {
    int m = i - n * int(floor(float(i) / float(n)));
    if (m < 0) m += n;
    if (m >= n) m -= n;
    return m;
}
vec4 src(ivec2 p) {
    ivec2 n = textureSize(u_src, 0);
#if BOUNDARY == 1
    return texelFetch(u_src, ivec2(wrapIndex(p.x, n.x), wrapIndex(p.y, n.y)), 0);
#else
    vec4 v = texelFetch(u_src, clamp(p, ivec2(0), n - 1), 0);
#if BOUNDARY == 2
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, n))) v = vec4(0.0);
#endif
    return v;
#endif
}
)";
}

inline const std::vector<std::string>& boundaryNames() {
    static const std::vector<std::string> names{"clamp", "wrap", "black"};
    return names;
}

inline Boundary parseBoundary(const std::string& s) {
    if (s == "wrap") return Boundary::Wrap;
    if (s == "black") return Boundary::Black;
    return Boundary::Clamp;  // the schema admits only the three names
}

// The sampler wrap that gives the same rule to hardware (bilinear) fetches.
inline gpu::Wrap samplerWrap(Boundary b) {
    switch (b) {
        case Boundary::Wrap: return gpu::Wrap::Repeat;
        case Boundary::Black: return gpu::Wrap::Border;
        default: return gpu::Wrap::Clamp;
    }
}

// Index of the source pixel for coordinate i on an axis of n pixels; -1 = transparent black.
inline int mapIndex(int i, int n, Boundary b) {
    if (i >= 0 && i < n) return i;
    switch (b) {
        case Boundary::Clamp: return i < 0 ? 0 : n - 1;
        case Boundary::Wrap: {
            int m = i % n;
            return m < 0 ? m + n : m;
        }
        default: return -1;
    }
}

// ---------------------------------------------------------------------------------------------
// 1-D kernels: taps at offsets −radius..radius, w[i + radius].

struct Kernel1D {
    int radius = 0;
    std::vector<double> w{1.0};
    bool identity() const { return radius == 0 && w.size() == 1 && w[0] == 1.0; }
};

// Largest sigma and radius the schema admits; the shaders' uniform arrays are sized from these.
constexpr double kMaxSigma = 100.0;
constexpr int kMaxRadius = 300;  // ceil(3 · kMaxSigma)

// The sampled, truncated, normalised Gaussian: w_i ∝ exp(−i²/2σ²) for |i| ≤ r = ceil(3σ),
// divided by their sum so a constant image stays constant. The cut-off drops 0.27 % of the
// continuous Gaussian's mass (before renormalisation). sigma 0 is the identity.
inline int gaussianRadius(double sigma) { return sigma <= 0 ? 0 : int(std::ceil(3.0 * sigma)); }

inline Kernel1D gaussianKernel(double sigma) {
    Kernel1D k;
    if (sigma <= 0) return k;
    k.radius = gaussianRadius(sigma);
    k.w.assign(2 * k.radius + 1, 0.0);
    double sum = 0;
    for (int i = -k.radius; i <= k.radius; ++i) sum += k.w[i + k.radius] = std::exp(-0.5 * i * i / (sigma * sigma));
    for (double& v : k.w) v /= sum;
    return k;
}

// Float weights for a kernel whose weights sum to 1 (in double): each weight rounded to float,
// then some moved so that the exact sum of the float weights — each counted `count[i]` times (a
// symmetric kernel's pairs twice) — is as close to 1 as floats allow. Rounding each weight on its
// own leaves the sum off 1 by up to a few 1e-8, the same at every pixel: a blur repeated 2000
// times then scales the image by 1e-4. No weight moves further from its exact value than one ulp
// of the largest weight (what plain rounding already allows the largest one), so the kernel is as
// accurate as before. Kernels that do not sum to 1 (a convolve's factors) are rounded plainly.
inline std::vector<float> floatWeightsSummingToOne(const std::vector<double>& w, const std::vector<int>& count) {
    std::vector<float> f(w.begin(), w.end());
    long double target = 0;
    for (std::size_t i = 0; i < w.size(); ++i) target += (long double)w[i] * count[i];
    if (w.empty() || std::fabs(double(target - 1.0L)) > 1e-12) return f;
    double largest = 0;
    for (double v : w) largest = std::max(largest, std::fabs(v));
    const double reach = double(std::nextafter(float(largest), HUGE_VALF)) - double(float(largest));  // one ulp of it
    auto residual = [&] {  // 1 − Σ count·f; long double holds these sums to well below 1e-15
        long double s = 0;
        for (std::size_t i = 0; i < f.size(); ++i) s += (long double)f[i] * count[i];
        return 1.0L - s;
    };
    // Greedy: give the residual to the weight that absorbs it best, largest corrections first.
    for (std::size_t round = 0; round < f.size() + 4; ++round) {
        const long double r = residual();
        if (r == 0) break;
        std::size_t best = f.size();
        float bestValue = 0;
        long double bestAbs = std::fabs(r);
        for (std::size_t i = 0; i < f.size(); ++i) {
            if (w[i] <= 0) continue;
            const double lo = w[i] - reach, hi = w[i] + reach;
            const float wanted = float(std::clamp(double(f[i]) + double(r) / count[i], lo, hi));
            for (float c : {wanted, std::nextafter(wanted, 0.0f), std::nextafter(wanted, HUGE_VALF)}) {
                if (c <= 0 || double(c) < lo || double(c) > hi) continue;
                const long double after = std::fabs(r - ((long double)c - f[i]) * count[i]);
                if (after < bestAbs) bestAbs = after, best = i, bestValue = c;
            }
        }
        if (best == f.size()) break;
        f[best] = bestValue;
    }
    return f;
}

// The same for a symmetric kernel of taps −r..r (w[i + r]): the pairs move together.
inline std::vector<float> symmetricFloatWeights(const std::vector<double>& w) {
    const int r = int(w.size()) / 2;
    std::vector<double> half(w.begin() + r, w.end());  // centre, then offsets 1..r
    std::vector<int> count(half.size(), 2);
    count[0] = 1;
    for (int i = 1; i <= r; ++i)
        if (w[std::size_t(r - i)] != w[std::size_t(r + i)])
            return std::vector<float>(w.begin(), w.end());  // not symmetric
    const std::vector<float> h = floatWeightsSummingToOne(half, count);
    std::vector<float> f(w.size());
    for (int i = 0; i <= r; ++i) f[std::size_t(r + i)] = f[std::size_t(r - i)] = h[std::size_t(i)];
    return f;
}

// A box of 2r + 1 equal weights.
inline Kernel1D boxKernel(int radius) {
    Kernel1D k;
    k.radius = std::max(0, radius);
    k.w.assign(2 * k.radius + 1, 1.0 / (2 * k.radius + 1));
    return k;
}

// Jargstorff's "linear sampling" trick for a symmetric kernel: the centre tap alone, then each
// pair (i, i+1), i = 1, 3, 5, …, merged into one bilinear fetch at
//   o = (i·w_i + (i+1)·w_{i+1}) / (w_i + w_{i+1})   with weight  w_i + w_{i+1},
// taken at +o and −o (w_{r+1} = 0 closes an odd radius: that fetch lands on a texel centre).
// 2r + 1 texel reads become 1 + 2·ceil(r/2) fetches.
struct LinearTaps {
    std::vector<double> offset{0.0};  // offset[0] = 0: the centre
    std::vector<double> weight{1.0};
};

inline LinearTaps linearTaps(const Kernel1D& k) {
    LinearTaps t;
    const int r = k.radius;
    auto w = [&](int i) { return i <= r ? k.w[i + r] : 0.0; };
    t.weight[0] = w(0);
    for (int i = 1; i <= r; i += 2) {
        double a = w(i), b = w(i + 1), s = a + b;
        t.offset.push_back(s > 0 ? (i * a + (i + 1) * b) / s : double(i));
        t.weight.push_back(s);
    }
    return t;
}

// Bilinear filtering hardware may not interpolate with the exact fraction α: NVIDIA documents 8
// fractional bits (CUDA programming guide, "Texture Fetching": α is "stored in 9-bit fixed point
// format with 8 bits of fractional value"). A merged pair then weighs its texels by α_q instead of
// α, an error of W·(α_q − α)·(v_{i+1} − v_i), |α_q − α| ≤ 2^-9 when rounding (2^-8 truncating).
// Summed over the pairs of both sides (Σ W = 1 − w_0), one pass is off by at most
// 2^-8·(1 − w_0)·(largest difference of neighbouring texels): 3.9e-3 on [0, 1] data with
// pixel-scale contrast, far less on smooth images; two passes, at most twice that.
// llvmpipe (Mesa 22.3, float and half textures) measured exact: FilterBlur.BilinearSubTexelPrecision
// finds lerp(0, 1, α) = α exactly at 65536 fractions, and linear blur differs from exact by
// < 6e-7 (FilterBlur.LinearVersusExact) — the summation order, not the weights.
constexpr double kLinearFractionStep = 1.0 / 256.0;
inline double linearErrorBoundPerPass(const Kernel1D& k, double neighbourContrast) {
    return kLinearFractionStep * (1.0 - k.w[k.radius]) * neighbourContrast;
}

// blur's `auto`: linear only in the half working format, and only for radius ≥ 4 (σ > 1), where
// it saves at least 4 of 9 fetches per pass. The linear error is set by the device's filter
// precision, which a node cannot see, so the rule takes the documented 8-bit worst case: in fp32
// that is over 1000× the 1e-6 tolerance, so fp32 always runs exact (even though llvmpipe would
// be exact either way). In half every pass already rounds to 2^-11 relative, and the bilinear
// error on typical content is of that order (on pixel noise, estimated ≲ 1e-3 at 8 bits; the
// worst-case bound above is larger) — the price of half the fetches. The benchmark issue is to
// refine this with per-device timings and a measured NVIDIA error.
inline bool autoUsesLinear(gpu::Format format, int radius) { return format == gpu::Format::RGBA16F && radius >= 4; }

// ---------------------------------------------------------------------------------------------
// General 2-D kernels (convolve): size × size numbers, row-major, row 0 = the top row.

constexpr int kMaxKernelSize = 15;

struct Kernel2D {
    int size = 1;
    std::vector<double> k{1.0};  // k[row * size + column]
    double at(int row, int col) const { return k[std::size_t(row) * size + col]; }
};

// Parses numbers separated by spaces, tabs, newlines, commas or semicolons. `size` 0 infers the
// size from the count (which must then be an odd square). Errors name the problem.
inline Result<Kernel2D> parseKernel(const std::string& text, int size, bool normalize) {
    std::vector<double> v;
    std::size_t i = 0;
    while (i < text.size()) {
        char c = text[i];
        if (std::isspace(static_cast<unsigned char>(c)) || c == ',' || c == ';') {
            ++i;
            continue;
        }
        const char* begin = text.c_str() + i;
        char* end = nullptr;
        double x = std::strtod(begin, &end);
        if (end == begin) {
            std::size_t stop = text.find_first_of(" \t\r\n,;", i);
            std::string word = text.substr(i, stop == std::string::npos ? std::string::npos : stop - i);
            return Error(ErrorKind::InvalidGraph,
                         "kernel: '" + word + "' (number " + std::to_string(v.size() + 1) + ") is not a number");
        }
        if (!std::isfinite(x))
            return Error(ErrorKind::InvalidGraph, "kernel: number " + std::to_string(v.size() + 1) + " is not finite");
        v.push_back(x);
        i = std::size_t(end - text.c_str());
    }
    if (size == 0) {
        int n = int(std::lround(std::sqrt(double(v.size()))));
        if (v.empty() || std::size_t(n) * n != v.size() || n % 2 == 0 || n > kMaxKernelSize)
            return Error(ErrorKind::InvalidGraph,
                         "kernel: " + std::to_string(v.size()) +
                             " numbers is not an odd square (9, 25, …, 225); give `size` or fix the list");
        size = n;
    }
    if (size % 2 == 0 || size < 1 || size > kMaxKernelSize)
        return Error(ErrorKind::InvalidGraph,
                     "size: a kernel must be odd-sized (1, 3, …, 15), found " + std::to_string(size));
    if (v.size() != std::size_t(size) * size)
        return Error(ErrorKind::InvalidGraph, "kernel: a " + std::to_string(size) + "x" + std::to_string(size) +
                                                  " kernel needs " + std::to_string(size * size) + " numbers, found " +
                                                  std::to_string(v.size()));
    if (normalize) {
        double sum = 0, mag = 0;
        for (double x : v) sum += x, mag += std::abs(x);
        if (std::abs(sum) <= 1e-12 * std::max(1.0, mag))
            return Error(ErrorKind::InvalidGraph,
                         "normalize: the kernel's numbers sum to 0, so it cannot be normalised "
                         "(turn `normalize` off for edge and difference kernels)");
        for (double& x : v) x /= sum;
    }
    return Kernel2D{size, std::move(v)};
}

// Rank-1 test: K = column ⊗ row within `relTol` · max|K| for every entry. Pivoting on the
// largest entry (p, q): column = K[:, q], row = K[p, :] / K[p, q], exact for a rank-1 matrix.
// Returns (horizontal kernel = row, vertical kernel = column), or nothing.
inline std::optional<std::pair<Kernel1D, Kernel1D>> separate(const Kernel2D& K, double relTol = 1e-6) {
    const int n = K.size, r = n / 2;
    int p = 0, q = 0;
    double big = 0;
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i)
            if (std::abs(K.at(j, i)) > big) big = std::abs(K.at(j, i)), p = j, q = i;
    Kernel1D row, col;
    row.radius = col.radius = r;
    row.w.assign(n, 0.0);
    col.w.assign(n, 0.0);
    if (big == 0) return std::pair{row, col};  // all zeros: rank 0
    for (int i = 0; i < n; ++i) row.w[i] = K.at(p, i) / K.at(p, q);
    for (int j = 0; j < n; ++j) col.w[j] = K.at(j, q);
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i)
            if (std::abs(K.at(j, i) - col.w[j] * row.w[i]) > relTol * big) return std::nullopt;
    return std::pair{row, col};
}

// ---------------------------------------------------------------------------------------------
// fp64 references.

// out(x, y) = Σ_i w_i · in(x + i, y) (axis 0) or in(x, y + i) (axis 1), i = −r..r.
inline ImageD convolve1D(const ImageD& in, const Kernel1D& k, int axis, Boundary b) {
    ImageD out(in.width, in.height);
    for (int y = 0; y < in.height; ++y)
        for (int x = 0; x < in.width; ++x) {
            double s[4] = {0, 0, 0, 0};
            for (int i = -k.radius; i <= k.radius; ++i) {
                int sx = axis == 0 ? mapIndex(x + i, in.width, b) : x;
                int sy = axis == 1 ? mapIndex(y + i, in.height, b) : y;
                if (sx < 0 || sy < 0) continue;
                const double* p = in.at(sx, sy);
                for (int c = 0; c < 4; ++c) s[c] += k.w[i + k.radius] * p[c];
            }
            for (int c = 0; c < 4; ++c) out.at(x, y)[c] = s[c];
        }
    return out;
}

// Applied as a correlation (the kernel is not flipped): entry (row j, column i) weighs the input
// pixel at (x + i − r, y + j − r), so row 0 of the list reaches up and column 0 reaches left.
inline ImageD convolve2D(const ImageD& in, const Kernel2D& K, Boundary b) {
    const int r = K.size / 2;
    ImageD out(in.width, in.height);
    for (int y = 0; y < in.height; ++y)
        for (int x = 0; x < in.width; ++x) {
            double s[4] = {0, 0, 0, 0};
            for (int j = -r; j <= r; ++j) {
                int sy = mapIndex(y + j, in.height, b);
                if (sy < 0) continue;
                for (int i = -r; i <= r; ++i) {
                    int sx = mapIndex(x + i, in.width, b);
                    if (sx < 0) continue;
                    const double* p = in.at(sx, sy);
                    double w = K.at(j + r, i + r);
                    for (int c = 0; c < 4; ++c) s[c] += w * p[c];
                }
            }
            for (int c = 0; c < 4; ++c) out.at(x, y)[c] = s[c];
        }
    return out;
}

// The pixel at (x, y) under boundary rule b (transparent black where the rule says so).
inline void sampleAt(const ImageD& in, int x, int y, Boundary b, double out[4]) {
    int sx = mapIndex(x, in.width, b), sy = mapIndex(y, in.height, b);
    for (int c = 0; c < 4; ++c) out[c] = (sx < 0 || sy < 0) ? 0.0 : in.at(sx, sy)[c];
}

}  // namespace gouache::filter
