// The transform family: geometric resampling of one image through a projective map.
//
//   transform   scale, skew, rotate about a pivot, translate, then an optional 3×3 perspective matrix
//   cornerpin   the projective map that puts the input's four corners on four given points
//
// Coordinates
// -----------
// Pixel coordinates everywhere: (0,0) is the top-left corner of the picture, y points down, pixel
// (i,j) covers [i,i+1)×[j,j+1) and its centre is (i+0.5, j+0.5). A node builds the forward map F
// (input pixel coordinates → output pixel coordinates, a homogeneous 3×3 matrix), inverts it in
// double, and every output pixel centre p is sent back through F⁻¹ to the input position u it
// samples. Because the identity maps pixel centres to pixel centres exactly, identity transforms
// and integer translations reproduce the input bit for bit (every filter weights one texel by
// exactly 1 there).
//
// transform's composition (applied to a point right to left):
//   F = M · T(translate) · T(pivot) · R(rotate) · K(skew) · S(scale) · T(−pivot)
//   S = diag(scale.x, scale.y)
//   K = [1, tan(skew.x); tan(skew.y), 1]   (skew in degrees: x' = x + tan(skew.x)·y, so skew.x leans
//                                           vertical lines; skew.y leans horizontal ones)
//   R = [cos θ, −sin θ; sin θ, cos θ]      (θ = rotate in degrees; with y down, positive turns clockwise
//                                           on screen; multiples of 90° use exact 0/±1)
//   M = the rows matrix_row0..2             (applied last, in output pixel coordinates; identity default)
// The pivot is an input point, measured from the input's centre (pivot_from = center, the default)
// or from its top-left corner; scale/skew/rotate leave it in place and translate then moves it.
//
// Horizon: with w = F's third row · (u, 1), points are drawn only where w has the sign it has at the
// input's centre (F is negated when that sign is negative, since ±F is the same projective map).
// Output pixels whose preimage lies behind the horizon, and every pixel of a singular map (scale 0,
// a degenerate corner pin), are transparent black whatever `outside` says.
//
// Size rule: the output canvas is the input's size unless `width`/`height` (0 = input's) say
// otherwise; the input is not re-centred on a differently sized canvas (use translate).
//
// Filters (`filter`)
//   nearest      the texel that contains u
//   bilinear     the tent kernel on the 2×2 texels around u (texel centres at +0.5)
//   bicubic      Catmull-Rom (Keys a = −0.5) on the 4×4 texels around u, 16 texelFetch taps; it
//                interpolates (exact on texel centres) and, like every cubic with negative lobes,
//                can overshoot, so results may leave [0,1] or have colour > alpha near hard edges;
//                nothing is clamped
//   mipmap       trilinear from a box pyramid (below), LOD from the Jacobian of F⁻¹
//   anisotropic  N trilinear probes along the major axis of the pixel footprint
// All texels are read with texelFetch and weighted in the shader (the backend's textures have one
// mip level and no hardware anisotropy, and hardware bilinear weights are only ~8-bit exact), so
// the fp64 reference below can follow the same arithmetic.
//
// The pyramid (mipmap, anisotropic), built with passes into scratch textures: level 0 is the
// input; level k has size ceil(size_{k−1}/2) and texel j of level k is the mean of texels 2j, 2j+1
// (in x and y) of level k−1, where texels beyond level k−1's edge follow the `outside` rule at that
// level (transparent, edge copy, or wrapped index). Level k texel j thus covers level-0 area
// [j·2^k, (j+1)·2^k), and level-k position is u/2^k. Levels stop at 1×1 or at 12 levels. (These are
// exact area means for power-of-two sizes; for others the last texel of a level borrows from `outside`,
// and `wrap` is then only approximately periodic at coarse levels.)
//
// LOD, as GL defines λ: with the Jacobian columns ∂u/∂x and ∂u/∂y of F⁻¹ at the pixel centre,
//   mipmap:      ρ = max(|∂u/∂x|, |∂u/∂y|), λ = log2 ρ, clamped to [0, levels−1]; trilinear blends
//                bilinear samples of levels ⌊λ⌋ and ⌊λ⌋+1 by the fraction of λ
//   anisotropic: Pmax ≥ Pmin = the semi-axes of the footprint ellipse J·(unit disc), i.e. the
//                singular values of J = [∂u/∂x ∂u/∂y] (the column lengths when the columns are
//                orthogonal; for sheared footprints, as at the sides of a perspective floor, the
//                ellipse's true axes — GL's column lengths gave a 12% larger error against the
//                supersampled oracle in TransformTest), N = min(⌈Pmax/Pmin − 1/1024⌉,
//                max_anisotropy) (the 1/1024 slack keeps isotropic maps at one probe despite
//                rounding), λ = log2(Pmax/N), and the result is the mean of N trilinear probes at
//                u + d·((i+0.5)/N − 0.5), i = 0..N−1, d = the major axis with length Pmax
// This is this node's own algorithm, followed exactly by the fp64 reference; hardware GL
// mipmapping and anisotropic filtering differ (implementation-defined footprints, probe counts,
// 8-bit weights, GL's floor-halved level sizes), so results are not meant to match a GPU's sampler.
//
// Outside the input (`outside`): black = transparent black (premultiplied zero), clamp = edge texels
// repeat, wrap = the input tiles. Applied per texel, so black gives soft anti-aliased edges.
// Positions are clamped to ±2^22 pixels before sampling (far beyond any meaningful texel).
#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "nodes/Nodes.h"

namespace gouache {

namespace {

constexpr int kMaxLevels = 12;
constexpr double kPositionLimit = 4194304.0;  // 2^22

enum class FilterMode { Nearest = 0, Bilinear = 1, Bicubic = 2, Mipmap = 3, Anisotropic = 4 };
enum class Outside { Black = 0, Clamp = 1, Wrap = 2 };

const std::vector<std::string> kFilterNames{"nearest", "bilinear", "bicubic", "mipmap", "anisotropic"};
const std::vector<std::string> kOutsideNames{"black", "clamp", "wrap"};

int indexOf(const std::vector<std::string>& names, const std::string& s) {
    for (std::size_t i = 0; i < names.size(); ++i)
        if (names[i] == s) return int(i);
    return 0;  // the schema has validated the value already
}

// ---------------------------------------------------------------------------------------------
// 3×3 homogeneous matrices, row-major, in double.

struct Mat3 {
    std::array<double, 9> m{1, 0, 0, 0, 1, 0, 0, 0, 1};
    double& operator()(int r, int c) { return m[std::size_t(r * 3 + c)]; }
    double operator()(int r, int c) const { return m[std::size_t(r * 3 + c)]; }
};

Mat3 operator*(const Mat3& a, const Mat3& b) {
    Mat3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) r(i, j) = a(i, 0) * b(0, j) + a(i, 1) * b(1, j) + a(i, 2) * b(2, j);
    return r;
}

Mat3 translation(double x, double y) {
    Mat3 t;
    t(0, 2) = x;
    t(1, 2) = y;
    return t;
}

Mat3 linear(double a, double b, double c, double d) {
    Mat3 t;
    t(0, 0) = a;
    t(0, 1) = b;
    t(1, 0) = c;
    t(1, 1) = d;
    return t;
}

// The inverse, or all zeros for a singular map (|det| ≤ 1e-12·max|F_ij|³: scale 0, collinear corner
// pins, or shrinking so far that nothing would cover a pixel), which the sampler turns into
// a transparent output (its w is 0 everywhere). F is first negated if the input's centre lies at
// w < 0, so that w > 0 marks the visible side of the horizon.
Mat3 inverseForSampling(Mat3 f, Size in) {
    double wc = f(2, 0) * in.width * 0.5 + f(2, 1) * in.height * 0.5 + f(2, 2);
    if (wc < 0)
        for (double& v : f.m) v = -v;
    Mat3 adj;
    adj(0, 0) = f(1, 1) * f(2, 2) - f(1, 2) * f(2, 1);
    adj(0, 1) = f(0, 2) * f(2, 1) - f(0, 1) * f(2, 2);
    adj(0, 2) = f(0, 1) * f(1, 2) - f(0, 2) * f(1, 1);
    adj(1, 0) = f(1, 2) * f(2, 0) - f(1, 0) * f(2, 2);
    adj(1, 1) = f(0, 0) * f(2, 2) - f(0, 2) * f(2, 0);
    adj(1, 2) = f(0, 2) * f(1, 0) - f(0, 0) * f(1, 2);
    adj(2, 0) = f(1, 0) * f(2, 1) - f(1, 1) * f(2, 0);
    adj(2, 1) = f(0, 1) * f(2, 0) - f(0, 0) * f(2, 1);
    adj(2, 2) = f(0, 0) * f(1, 1) - f(0, 1) * f(1, 0);
    double det = f(0, 0) * adj(0, 0) + f(0, 1) * adj(1, 0) + f(0, 2) * adj(2, 0);
    double norm = 0;
    for (double v : f.m) norm = std::max(norm, std::abs(v));
    Mat3 inv;
    if (!(std::abs(det) > 1e-12 * norm * norm * norm) || !std::isfinite(det)) {
        inv.m.fill(0.0);
        return inv;
    }
    for (int k = 0; k < 9; ++k) inv.m[std::size_t(k)] = adj.m[std::size_t(k)] / det;
    return inv;
}

// cos/sin of an angle in degrees, exact at multiples of 90° so that quarter turns stay exact.
void cosSinDegrees(double deg, double& c, double& s) {
    double r = std::fmod(deg, 360.0);
    if (r < 0) r += 360.0;
    if (r == 0.0) {
        c = 1;
        s = 0;
    } else if (r == 90.0) {
        c = 0;
        s = 1;
    } else if (r == 180.0) {
        c = -1;
        s = 0;
    } else if (r == 270.0) {
        c = 0;
        s = -1;
    } else {
        double a = r * std::numbers::pi / 180.0;
        c = std::cos(a);
        s = std::sin(a);
    }
}

Size canvasSize(const ParamSet& p, Size in) {
    Size s = in;
    if (auto w = p.getInt("width")) s.width = int(w);
    if (auto h = p.getInt("height")) s.height = int(h);
    return s;
}

// transform's forward map, F = M · T(t) · T(pivot) · R · K · S · T(−pivot).
Mat3 transformForward(const ParamSet& p, Size in) {
    const auto& t = p.getVector("translate");
    const auto& sc = p.getVector("scale");
    const auto& sk = p.getVector("skew");
    auto piv = p.getVector("pivot");
    if (p.getString("pivot_from") == "center") {
        piv[0] += in.width * 0.5;
        piv[1] += in.height * 0.5;
    }
    double c, s;
    cosSinDegrees(p.getFloat("rotate"), c, s);
    Mat3 S = linear(sc[0], 0, 0, sc[1]);
    Mat3 K = linear(1, std::tan(sk[0] * std::numbers::pi / 180.0), std::tan(sk[1] * std::numbers::pi / 180.0), 1);
    Mat3 R = linear(c, -s, s, c);
    Mat3 M;
    for (int r = 0; r < 3; ++r) {
        const auto& row = p.getVector("matrix_row" + std::to_string(r));
        for (int k = 0; k < 3; ++k) M(r, k) = row[std::size_t(k)];
    }
    return M * translation(t[0], t[1]) * translation(piv[0], piv[1]) * R * K * S * translation(-piv[0], -piv[1]);
}

// cornerpin's forward map: the input rectangle to the unit square, then the unit square onto the
// quad (Heckbert, "Fundamentals of Texture Mapping and Image Warping", 1989, §2.2.3).
Mat3 cornerpinForward(const ParamSet& p, Size in, Size out) {
    const char* names[4] = {"top_left", "top_right", "bottom_right", "bottom_left"};
    double x[4], y[4];
    bool fraction = p.getString("units") == "fraction";
    for (int i = 0; i < 4; ++i) {
        const auto& v = p.getVector(names[i]);
        x[i] = fraction ? v[0] * out.width : v[0];
        y[i] = fraction ? v[1] * out.height : v[1];
    }
    double sx = x[0] - x[1] + x[2] - x[3], sy = y[0] - y[1] + y[2] - y[3];
    double g = 0, h = 0;
    if (sx != 0.0 || sy != 0.0) {
        double dx1 = x[1] - x[2], dx2 = x[3] - x[2], dy1 = y[1] - y[2], dy2 = y[3] - y[2];
        double den = dx1 * dy2 - dx2 * dy1;
        if (den == 0.0) {
            Mat3 z;
            z.m.fill(0.0);
            return z;  // three corners on a line: singular, drawn as transparent
        }
        g = (sx * dy2 - dx2 * sy) / den;
        h = (dx1 * sy - sx * dy1) / den;
    }
    Mat3 q;
    q(0, 0) = x[1] - x[0] + g * x[1];
    q(0, 1) = x[3] - x[0] + h * x[3];
    q(0, 2) = x[0];
    q(1, 0) = y[1] - y[0] + g * y[1];
    q(1, 1) = y[3] - y[0] + h * y[3];
    q(1, 2) = y[0];
    q(2, 0) = g;
    q(2, 1) = h;
    q(2, 2) = 1;
    return q * linear(1.0 / in.width, 0, 0, 1.0 / in.height);
}

struct Sampling {
    FilterMode filter = FilterMode::Bilinear;
    Outside outside = Outside::Black;
    int maxAnisotropy = 8;
    bool usesPyramid() const { return filter == FilterMode::Mipmap || filter == FilterMode::Anisotropic; }
};

Sampling samplingOf(const ParamSet& p) {
    Sampling s;
    s.filter = FilterMode(indexOf(kFilterNames, p.getString("filter")));
    s.outside = Outside(indexOf(kOutsideNames, p.getString("outside")));
    s.maxAnisotropy = int(p.getInt("max_anisotropy"));
    return s;
}

// Level sizes of the pyramid: ceil-halving down to 1×1, at most kMaxLevels levels.
std::vector<Size> pyramidSizes(Size in, bool full) {
    std::vector<Size> sizes{in};
    while (full && int(sizes.size()) < kMaxLevels && (sizes.back().width > 1 || sizes.back().height > 1))
        sizes.push_back({(sizes.back().width + 1) / 2, (sizes.back().height + 1) / 2});
    return sizes;
}

// How many pyramid levels the sample pass can reach. A perspective map's footprint varies per pixel,
// so it may reach any level. An affine map's (inverse third row 0 0 w) is the same at every pixel:
// its LOD is known here, and levels past ⌊λ⌋+1 would never be read (⌊λ⌋+1 itself only when the
// trilinear fraction is non-zero; it is kept so that float rounding of λ near an integer in the
// shader never clamps to a level the double λ below would not). The fp64 reference always builds
// the whole pyramid, so this plan decision is checked against it rather than shared with it.
int reachableLevels(const Mat3& inv, const Sampling& s, Size in) {
    const int full = int(pyramidSizes(in, s.usesPyramid()).size());
    if (full == 1 || inv(2, 0) != 0 || inv(2, 1) != 0 || !(inv(2, 2) > 0)) return full;
    const double w = inv(2, 2);
    const double dxx = inv(0, 0) / w, dxy = inv(1, 0) / w, dyx = inv(0, 1) / w, dyy = inv(1, 1) / w;
    double lod = 0;
    if (s.filter == FilterMode::Mipmap) {
        const double rho = std::max(std::hypot(dxx, dxy), std::hypot(dyx, dyy));
        lod = rho > 0 ? std::log2(rho) : 0.0;
    } else {
        const double e = dxx * dxx + dyx * dyx, g = dxy * dxy + dyy * dyy, f = dxx * dxy + dyx * dyy;
        const double pmax = std::sqrt(0.5 * (e + g) + std::sqrt(0.25 * (e - g) * (e - g) + f * f));
        const double pmin = pmax > 0 ? std::abs(dxx * dyy - dyx * dxy) / pmax : 0.0;
        const double n = pmin > 0 ? std::clamp(std::ceil(pmax / pmin - 1.0 / 1024.0), 1.0, double(s.maxAnisotropy))
                                  : double(s.maxAnisotropy);
        lod = pmax > 0 ? std::log2(pmax / n) : 0.0;
    }
    if (!std::isfinite(lod)) return full;
    lod = std::clamp(lod, 0.0, double(full - 1));
    return std::min(full, int(std::floor(lod)) + 2);
}

// An exact power-of-two box reduction: mipmap through an affine map that scales by exactly 2^-k
// (k ≥ 1) in both axes with no turn, skew or offset, onto an output no larger than level k. Its
// LOD is exactly k and every sample lands on a level-k texel centre, where the bilinear weights
// are 1 and 0: the output is level k's top-left part, texel for texel (so says the reference,
// which samples its whole pyramid). Then level k is built straight into the output and there is
// no sample pass. Returns k, or 0 where this does not apply.
int exactReductionLevel(const Mat3& inv, const Sampling& s, Size in, Size out) {
    if (s.filter != FilterMode::Mipmap) return 0;
    if (inv(2, 0) != 0 || inv(2, 1) != 0 || inv(2, 2) != 1 || inv(0, 1) != 0 || inv(1, 0) != 0) return 0;
    if (inv(0, 2) != 0 || inv(1, 2) != 0 || inv(0, 0) != inv(1, 1)) return 0;
    int k = 0;
    const double f = std::frexp(inv(0, 0), &k);  // inv(0,0) = f · 2^k, f in [0.5, 1)
    if (f != 0.5 || k - 1 < 1) return 0;
    k -= 1;
    const std::vector<Size> sizes = pyramidSizes(in, true);
    if (k >= int(sizes.size())) return 0;
    const Size level = sizes[std::size_t(k)];
    if (out.width > level.width || out.height > level.height) return 0;
    return k;
}

// ---------------------------------------------------------------------------------------------
// GLSL

std::string defines(const Sampling& s, int levels) {
    return "#define FILTER " + std::to_string(int(s.filter)) + "\n#define OUTSIDE " + std::to_string(int(s.outside)) +
           "\n#define LEVELS " + std::to_string(levels) + "\n";
}

// The outside rule on integer texel indices; `raw` reads a texel known to be inside. GLSL leaves %
// undefined for negative operands, so wrap adds a multiple of the size first (indices stay within
// ±(2^22 + 3), so the sum is positive and below 2^25).
const char* kTexelRule = R"(
vec4 texel(int k, ivec2 p) {
    ivec2 s = levelSize(k);
#if OUTSIDE == 0
    if (p.x < 0 || p.y < 0 || p.x >= s.x || p.y >= s.y) return vec4(0.0);
#elif OUTSIDE == 1
    p = clamp(p, ivec2(0), s - 1);
#else
    p = (p + s * ((1 << 24) / s)) % s;
#endif
    return rawTexel(k, p);
}
)";

// One sampler per pyramid level; the level is chosen per pixel, so the lookups go through a
// branch chain (sampler arrays may only be indexed by dynamically uniform expressions).
std::string levelAccess(int levels) {
    std::string s;
    for (int k = 0; k < levels; ++k) s += "uniform sampler2D u_lev" + std::to_string(k) + ";\n";
    s += "ivec2 levelSize(int k) {\n";
    for (int k = levels - 1; k >= 1; --k)
        s += "    if (k == " + std::to_string(k) + ") return textureSize(u_lev" + std::to_string(k) + ", 0);\n";
    s += "    return textureSize(u_lev0, 0);\n}\n";
    s += "vec4 rawTexel(int k, ivec2 p) {\n";
    for (int k = levels - 1; k >= 1; --k)
        s += "    if (k == " + std::to_string(k) + ") return texelFetch(u_lev" + std::to_string(k) + ", p, 0);\n";
    s += "    return texelFetch(u_lev0, p, 0);\n}\n";
    return s;
}

// Level k from level k−1 (bound as level 0 of this pass): the mean of each 2×2 block.
const char* kDownsample = R"(
void main() {
    ivec2 j = 2 * ivec2(gl_FragCoord.xy);
    o_color = (texel(0, j) + texel(0, j + ivec2(1, 0)) + texel(0, j + ivec2(0, 1)) + texel(0, j + ivec2(1, 1))) * 0.25;
}
)";

const char* kSample = R"(
uniform mat3 u_inv;      // output pixel → input pixel, homogeneous
uniform int u_maxAniso;

vec4 bilinear(int k, vec2 u) {
    vec2 t = u - 0.5;
    vec2 b = floor(t);
    vec2 f = t - b;
    ivec2 i = ivec2(b);
    vec4 top = texel(k, i) * (1.0 - f.x) + texel(k, i + ivec2(1, 0)) * f.x;
    vec4 bot = texel(k, i + ivec2(0, 1)) * (1.0 - f.x) + texel(k, i + ivec2(1, 1)) * f.x;
    return top * (1.0 - f.y) + bot * f.y;
}

// Catmull-Rom weights of the taps at offsets −1, 0, 1, 2 from floor(u − 0.5), for fraction f.
vec4 catmullRom(float f) {
    return vec4(f * (-0.5 + f * (1.0 - 0.5 * f)),
                1.0 + f * f * (-2.5 + 1.5 * f),
                f * (0.5 + f * (2.0 - 1.5 * f)),
                f * f * (-0.5 + 0.5 * f));
}

vec4 bicubic(vec2 u) {
    vec2 t = u - 0.5;
    vec2 b = floor(t);
    vec2 f = t - b;
    ivec2 i = ivec2(b);
    vec4 wx = catmullRom(f.x), wy = catmullRom(f.y);
    vec4 sum = vec4(0.0);
    for (int r = 0; r < 4; ++r) {
        ivec2 q = i + ivec2(-1, r - 1);
        vec4 row = texel(0, q) * wx.x + texel(0, q + ivec2(1, 0)) * wx.y + texel(0, q + ivec2(2, 0)) * wx.z +
                   texel(0, q + ivec2(3, 0)) * wx.w;
        sum += row * wy[r];
    }
    return sum;
}

vec4 levelSample(int k, vec2 u) { return bilinear(k, ldexp(u, ivec2(-k))); }

vec4 trilinear(vec2 u, float lod) {
    lod = clamp(lod, 0.0, float(LEVELS - 1));
    float b = floor(lod);
    int k = int(b);
    float f = lod - b;
    vec4 c = levelSample(k, u);
    if (f > 0.0) c = c * (1.0 - f) + levelSample(k + 1, u) * f;
    return c;
}

void main() {
    vec3 q = u_inv * vec3(gl_FragCoord.xy, 1.0);
    if (!(q.z > 0.0)) {
        o_color = vec4(0.0);
        return;
    }
    vec2 u = clamp(q.xy / q.z, vec2(-4194304.0), vec2(4194304.0));
#if FILTER == 0
    o_color = texel(0, ivec2(floor(u)));
#elif FILTER == 1
    o_color = bilinear(0, u);
#elif FILTER == 2
    o_color = bicubic(u);
#else
    // Jacobian columns of u(x, y) = (M p).xy / (M p).z.
    vec2 dx = (u_inv[0].xy - u * u_inv[0].z) / q.z;
    vec2 dy = (u_inv[1].xy - u * u_inv[1].z) / q.z;
    float lx = length(dx), ly = length(dy);
#if FILTER == 3
    float rho = max(lx, ly);
    o_color = trilinear(u, rho > 0.0 ? log2(rho) : 0.0);
#else
    // Semi-axes of the footprint ellipse J·(unit disc): the singular values of J = [dx dy], from
    // the eigenvalues of J·Jᵀ = [e f; f g]; the minor one as |det J| / major (no cancellation).
    float e = dx.x * dx.x + dy.x * dy.x, g = dx.y * dx.y + dy.y * dy.y, f = dx.x * dx.y + dy.x * dy.y;
    float pmax = sqrt(0.5 * (e + g) + sqrt(0.25 * (e - g) * (e - g) + f * f));
    float pmin = pmax > 0.0 ? abs(dx.x * dy.y - dy.x * dx.y) / pmax : 0.0;
    float n = pmin > 0.0 ? clamp(ceil(pmax / pmin - 1.0 / 1024.0), 1.0, float(u_maxAniso)) : float(u_maxAniso);
    vec2 major = vec2(0.0);  // one probe needs no axis (and atan(0, 0) is undefined)
    if (n > 1.0) {
        float theta = 0.5 * atan(2.0 * f, e - g);
        major = pmax * vec2(cos(theta), sin(theta));
    }
    float lod = pmax > 0.0 ? log2(pmax / n) : 0.0;
    int count = int(n);
    vec4 sum = vec4(0.0);
    for (int i = 0; i < count; ++i) sum += trilinear(u + major * ((float(i) + 0.5) / n - 0.5), lod);
    o_color = sum / n;
#endif
#endif
}
)";

std::array<double, 9> columnMajor(const Mat3& m) {
    return {m(0, 0), m(1, 0), m(2, 0), m(0, 1), m(1, 1), m(2, 1), m(0, 2), m(1, 2), m(2, 2)};
}

Status gpuResample(NodeGpuContext& c, const Mat3& inv, const Sampling& s) {
    const gpu::TextureRef in = c.input(0);
    if (const int k = exactReductionLevel(inv, s, in.size, c.output().size)) {
        // Levels 1..k-1 as scratch, level k straight into the output (its top-left part).
        const std::vector<Size> sizes = pyramidSizes(in.size, true);
        const std::string down = defines(s, 1) + levelAccess(1) + kTexelRule + kDownsample;
        gpu::TextureRef level = in;
        for (int j = 1; j <= k; ++j) {
            gpu::TextureRef target = c.output();
            if (j < k) {
                auto t = c.scratch(sizes[std::size_t(j)]);
                if (!t.ok()) return t.error();
                target = *t;
            }
            gpu::PassDesc pass;
            pass.label = "pyramid" + std::to_string(j) + (j == k ? " (the output: an exact 2^-k box reduction)" : "");
            pass.fragmentSource = down;
            pass.samplers = {{"u_lev0", level}};
            pass.target = target;
            GOUACHE_TRY(c.runPass(std::move(pass)));
            level = target;
        }
        return {};
    }
    std::vector<Size> sizes = pyramidSizes(in.size, s.usesPyramid());
    sizes.resize(std::size_t(reachableLevels(inv, s, in.size)));
    std::vector<gpu::TextureRef> levels{in};
    const std::string down = defines(s, 1) + levelAccess(1) + kTexelRule + kDownsample;
    for (std::size_t k = 1; k < sizes.size(); ++k) {
        auto t = c.scratch(sizes[k]);
        if (!t.ok()) return t.error();
        gpu::PassDesc pass;
        pass.label = "pyramid" + std::to_string(k);
        pass.fragmentSource = down;
        pass.samplers = {{"u_lev0", levels.back()}};
        pass.target = *t;
        GOUACHE_TRY(c.runPass(std::move(pass)));
        levels.push_back(*t);
    }
    const int n = int(levels.size());
    gpu::PassDesc pass;
    pass.label = "sample";
    pass.fragmentSource = defines(s, n) + levelAccess(n) + kTexelRule + kSample;
    for (int k = 0; k < n; ++k) pass.samplers.push_back({"u_lev" + std::to_string(k), levels[std::size_t(k)]});
    pass.uniforms = {gpu::Uniform::mat3("u_inv", columnMajor(inv)),
                     gpu::Uniform::integer("u_maxAniso", s.maxAnisotropy)};
    pass.target = c.output();
    return c.runPass(std::move(pass));
}

// ---------------------------------------------------------------------------------------------
// fp64 reference: the same inverse map, pyramid, LOD selection and kernels, in double.

using Rgba = std::array<double, 4>;

Rgba& operator+=(Rgba& a, const Rgba& b) {
    for (int k = 0; k < 4; ++k) a[std::size_t(k)] += b[std::size_t(k)];
    return a;
}
Rgba operator*(const Rgba& a, double w) { return {a[0] * w, a[1] * w, a[2] * w, a[3] * w}; }

class Reference {
public:
    Reference(const ImageD& in, const Sampling& s) : s_(s) {
        std::vector<Size> sizes = pyramidSizes(in.size(), s.usesPyramid());
        owned_.reserve(sizes.size());  // levels_ points into owned_: no reallocation
        levels_.push_back(&in);
        for (std::size_t k = 1; k < sizes.size(); ++k) {
            const int prev = int(k) - 1;
            ImageD next(sizes[k].width, sizes[k].height);
            for (int y = 0; y < next.height; ++y)
                for (int x = 0; x < next.width; ++x) {
                    Rgba sum{0, 0, 0, 0};
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx) sum += texel(prev, 2 * x + dx, 2 * y + dy);
                    for (int ch = 0; ch < 4; ++ch) next.at(x, y)[ch] = sum[std::size_t(ch)] / 4.0;
                }
            owned_.push_back(std::move(next));
            levels_.push_back(&owned_.back());
        }
    }
    Reference(const Reference&) = delete;  // levels_ points into this object
    Reference& operator=(const Reference&) = delete;

    // Output pixel (x, y) through the inverse map `inv`.
    Rgba pixel(const Mat3& inv, int x, int y) const {
        const double px = x + 0.5, py = y + 0.5;
        const double qx = inv(0, 0) * px + inv(0, 1) * py + inv(0, 2);
        const double qy = inv(1, 0) * px + inv(1, 1) * py + inv(1, 2);
        const double qz = inv(2, 0) * px + inv(2, 1) * py + inv(2, 2);
        if (!(qz > 0)) return {0, 0, 0, 0};
        const double ux = std::clamp(qx / qz, -kPositionLimit, kPositionLimit);
        const double uy = std::clamp(qy / qz, -kPositionLimit, kPositionLimit);
        switch (s_.filter) {
            case FilterMode::Nearest: return texel(0, int(std::floor(ux)), int(std::floor(uy)));
            case FilterMode::Bilinear: return bilinear(0, ux, uy);
            case FilterMode::Bicubic: return bicubic(ux, uy);
            default: break;
        }
        // ∂u/∂x and ∂u/∂y of u = (inv·p).xy / (inv·p).z (quotient rule).
        const double dxx = (inv(0, 0) - ux * inv(2, 0)) / qz, dxy = (inv(1, 0) - uy * inv(2, 0)) / qz;
        const double dyx = (inv(0, 1) - ux * inv(2, 1)) / qz, dyy = (inv(1, 1) - uy * inv(2, 1)) / qz;
        const double lx = std::hypot(dxx, dxy), ly = std::hypot(dyx, dyy);
        if (s_.filter == FilterMode::Mipmap) {
            const double rho = std::max(lx, ly);
            return trilinear(ux, uy, rho > 0 ? std::log2(rho) : 0.0);
        }
        // The footprint ellipse J·(unit disc), J = [∂u/∂x ∂u/∂y]: its semi-axes are J's singular
        // values, its major axis the leading eigenvector of J·Jᵀ = [e f; f g].
        const double e = dxx * dxx + dyx * dyx, g = dxy * dxy + dyy * dyy, f = dxx * dxy + dyx * dyy;
        const double pmax = std::sqrt(0.5 * (e + g) + std::sqrt(0.25 * (e - g) * (e - g) + f * f));
        const double pmin = pmax > 0 ? std::abs(dxx * dyy - dyx * dxy) / pmax : 0.0;
        const double n = pmin > 0 ? std::clamp(std::ceil(pmax / pmin - 1.0 / 1024.0), 1.0, double(s_.maxAnisotropy))
                                  : double(s_.maxAnisotropy);
        double mx = 0, my = 0;
        if (n > 1) {
            const double theta = 0.5 * std::atan2(2.0 * f, e - g);
            mx = pmax * std::cos(theta);
            my = pmax * std::sin(theta);
        }
        const double lod = pmax > 0 ? std::log2(pmax / n) : 0.0;
        Rgba sum{0, 0, 0, 0};
        for (int i = 0; i < int(n); ++i) {
            const double t = (i + 0.5) / n - 0.5;
            sum += trilinear(ux + mx * t, uy + my * t, lod);
        }
        return sum * (1.0 / n);
    }

private:
    Rgba texel(int k, long long x, long long y) const {
        const ImageD& img = *levels_[std::size_t(k)];
        const long long w = img.width, h = img.height;
        switch (s_.outside) {
            case Outside::Black:
                if (x < 0 || y < 0 || x >= w || y >= h) return {0, 0, 0, 0};
                break;
            case Outside::Clamp:
                x = std::clamp(x, 0LL, w - 1);
                y = std::clamp(y, 0LL, h - 1);
                break;
            case Outside::Wrap:
                x = ((x % w) + w) % w;
                y = ((y % h) + h) % h;
                break;
        }
        const double* p = img.at(int(x), int(y));
        return {p[0], p[1], p[2], p[3]};
    }

    // The tent kernel: texel centres j + 0.5 weighted by max(0, 1 − |u − centre|) per axis.
    Rgba bilinear(int k, double ux, double uy) const {
        const long long i0 = (long long)std::floor(ux - 0.5), j0 = (long long)std::floor(uy - 0.5);
        Rgba sum{0, 0, 0, 0};
        for (long long j = j0; j <= j0 + 1; ++j)
            for (long long i = i0; i <= i0 + 1; ++i) {
                const double wx = 1.0 - std::abs(ux - (double(i) + 0.5));
                const double wy = 1.0 - std::abs(uy - (double(j) + 0.5));
                sum += texel(k, i, j) * (wx * wy);
            }
        return sum;
    }

    // Keys' cubic convolution kernel with a = −0.5 (Catmull-Rom).
    static double catmullRom(double x) {
        x = std::abs(x);
        if (x <= 1) return 1.5 * x * x * x - 2.5 * x * x + 1.0;
        if (x < 2) return -0.5 * x * x * x + 2.5 * x * x - 4.0 * x + 2.0;
        return 0.0;
    }

    Rgba bicubic(double ux, double uy) const {
        const long long i0 = (long long)std::floor(ux - 0.5), j0 = (long long)std::floor(uy - 0.5);
        Rgba sum{0, 0, 0, 0};
        for (long long j = j0 - 1; j <= j0 + 2; ++j) {
            const double wy = catmullRom(uy - (double(j) + 0.5));
            for (long long i = i0 - 1; i <= i0 + 2; ++i)
                sum += texel(0, i, j) * (catmullRom(ux - (double(i) + 0.5)) * wy);
        }
        return sum;
    }

    Rgba trilinear(double ux, double uy, double lod) const {
        lod = std::clamp(lod, 0.0, double(levels_.size() - 1));
        const int k = int(std::floor(lod));
        const double f = lod - k;
        const double s0 = std::ldexp(1.0, -k);
        Rgba c = bilinear(k, ux * s0, uy * s0);
        if (f > 0) {
            const double s1 = std::ldexp(1.0, -(k + 1));
            c = c * (1.0 - f);
            c += bilinear(k + 1, ux * s1, uy * s1) * f;
        }
        return c;
    }

    Sampling s_;
    std::vector<ImageD> owned_;
    std::vector<const ImageD*> levels_;
};

Result<std::vector<ImageD>> cpuResample(const NodeCpuContext& c, const Mat3& inv, const Sampling& s) {
    const Reference ref(*c.inputs[0], s);
    const Size out = c.outputSizes[0];
    ImageD img(out.width, out.height);
    for (int y = 0; y < out.height; ++y)
        for (int x = 0; x < out.width; ++x) {
            const Rgba v = ref.pixel(inv, x, y);
            for (int k = 0; k < 4; ++k) img.at(x, y)[k] = v[std::size_t(k)];
        }
    return std::vector<ImageD>{std::move(img)};
}

// ---------------------------------------------------------------------------------------------
// Node types

std::vector<ParamSpec> samplingParams() {
    return {
        enumParam("filter", "bilinear", kFilterNames,
                  "nearest | bilinear | bicubic (Catmull-Rom, 16 taps) | mipmap (trilinear from a 2x2-box pyramid, "
                  "LOD = log2 of the larger Jacobian column of the inverse map) | anisotropic (up to "
                  "max_anisotropy trilinear probes along the major axis of the pixel's footprint ellipse)"),
        enumParam("outside", "black", kOutsideNames,
                  "what lies outside the input: black (transparent), clamp (edge texels repeat) or wrap (tiles)"),
        intParam("max_anisotropy", 8, 1, 16, "most probes per pixel of filter=anisotropic (ignored by the others)"),
        intParam("width", 0, 0, 65536, "output width in pixels; 0 = the input's width"),
        intParam("height", 0, 0, 65536, "output height in pixels; 0 = the input's height"),
    };
}

std::function<Result<std::vector<Size>>(const SizeContext&)> canvasRule() {
    return [](const SizeContext& c) -> Result<std::vector<Size>> {
        return std::vector<Size>{canvasSize(c.params, c.inputs[0].value())};
    };
}

// Tolerances, measured by tests/TransformTest.cpp (TransformReference: |gpu − ref| / max(1, |ref|)
// on 96×80 and 64² noise through affine, perspective, strongly minifying and magnifying maps, with
// every filter and outside rule; llvmpipe):
//   float: worst 5.5e-5 (bicubic, minifying perspective with wrap, where sample positions reach a
//          few hundred pixels); elsewhere bicubic ≤ 2.2e-5, bilinear ≤ 4.3e-5, mipmap ≤ 1.0e-5,
//          anisotropic ≤ 1.2e-5, nearest 0. The cause is float position arithmetic in the shader
//          (≈ 6e-8·|u| px) times the picture's gradient, so it grows with the distance of the
//          sample positions from the origin (tiling far out with `wrap`).
//   half:  worst 1.4e-3 (bicubic; the others ≤ 1.2e-3), from rounding the input, every pyramid
//          level and the output to half.
// At 512² on white noise the bench measures more (bilinear cornerpin 2.0e-4, anisotropic 1.3e-4:
// sample positions up to ~700 px): the float bound is stated for positions up to 1000 px from the
// origin and grows in proportion beyond (~4e-7 × the distance in pixels × the picture's gradient).
void setTolerances(NodeType& t) {
    t.toleranceFloat = 4e-4;
    t.toleranceHalf = 3e-3;
    t.toleranceNote =
        "float: for sample positions up to 1000 px from the origin; beyond, in proportion to the distance "
        "(fp32 position arithmetic times the picture's gradient)";
}

// Regions: the input pixels that output rect `r` samples. Affine maps with nearest, bilinear or
// bicubic and black or clamp outside: the bounding box of r's inverse-mapped corners, grown by
// 3 px (bicubic reaches 2 texels past the one below the sample, plus float slack); with clamp,
// pulled onto the edge texels it would repeat. Perspective maps, wrap and the pyramid filters
// (whose coarse levels mix the whole input): the whole input.
Rect transformInputRegion(const Mat3& inv, const Sampling& s, Size in, const Rect& r) {
    const Rect full = Rect::of(in);
    if (r.empty()) return Rect{};
    if (s.usesPyramid() || s.outside == Outside::Wrap) return full;
    if (inv(2, 0) != 0 || inv(2, 1) != 0 || !(inv(2, 2) > 0)) return full;
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (int k = 0; k < 4; ++k) {
        const double px = k & 1 ? r.x1() : r.x, py = k & 2 ? r.y1() : r.y;
        const double ux = (inv(0, 0) * px + inv(0, 1) * py + inv(0, 2)) / inv(2, 2);
        const double uy = (inv(1, 0) * px + inv(1, 1) * py + inv(1, 2)) / inv(2, 2);
        if (!std::isfinite(ux) || !std::isfinite(uy)) return full;
        x0 = std::min(x0, ux), y0 = std::min(y0, uy), x1 = std::max(x1, ux), y1 = std::max(y1, uy);
    }
    auto toInt = [](double v) { return int(std::clamp(v, -1e9, 1e9)); };
    int ix0 = toInt(std::floor(x0) - 3), iy0 = toInt(std::floor(y0) - 3);
    int ix1 = toInt(std::ceil(x1) + 3), iy1 = toInt(std::ceil(y1) + 3);
    if (s.outside == Outside::Clamp) {
        ix0 = std::clamp(ix0, 0, in.width - 1), iy0 = std::clamp(iy0, 0, in.height - 1);
        ix1 = std::clamp(ix1, ix0 + 1, in.width), iy1 = std::clamp(iy1, iy0 + 1, in.height);
    }
    return Rect::corners(ix0, iy0, ix1, iy1).intersect(full);
}

// Domain: where an affine map with black outside can put non-transparent pixels: the input
// domain grown by the filter's reach (3 px), mapped forward, grown by 1 px. Otherwise (clamp and
// wrap repeat edges everywhere; perspective; the pyramid's coarse levels) the whole output.
Rect transformDomain(const Mat3& f, const Sampling& s, const Rect& in, Size out) {
    if (s.usesPyramid() || s.outside != Outside::Black) return Rect::of(out);
    if (in.empty()) return Rect{};
    if (f(2, 0) != 0 || f(2, 1) != 0 || !(f(2, 2) > 0)) return Rect::of(out);
    const Rect g = in.grow(3);
    double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
    for (int k = 0; k < 4; ++k) {
        const double px = k & 1 ? g.x1() : g.x, py = k & 2 ? g.y1() : g.y;
        const double ox = (f(0, 0) * px + f(0, 1) * py + f(0, 2)) / f(2, 2);
        const double oy = (f(1, 0) * px + f(1, 1) * py + f(1, 2)) / f(2, 2);
        if (!std::isfinite(ox) || !std::isfinite(oy)) return Rect::of(out);
        x0 = std::min(x0, ox), y0 = std::min(y0, oy), x1 = std::max(x1, ox), y1 = std::max(y1, oy);
    }
    auto toInt = [](double v) { return int(std::clamp(v, -1e9, 1e9)); };
    return Rect::corners(toInt(std::floor(x0) - 1), toInt(std::floor(y0) - 1), toInt(std::ceil(x1) + 1),
                         toInt(std::ceil(y1) + 1))
        .intersect(Rect::of(out));
}

// The pyramid levels below the input are scratch textures (gpuResample).
std::vector<ScratchTexture> pyramidScratch(const Mat3& inv, const Sampling& s, Size in, Size out) {
    std::vector<ScratchTexture> v;
    const auto sizes = pyramidSizes(in, s.usesPyramid());
    const int exact = exactReductionLevel(inv, s, in, out);
    const std::size_t reach = exact ? std::size_t(exact) : std::size_t(reachableLevels(inv, s, in));
    for (std::size_t k = 1; k < reach; ++k) v.push_back({sizes[k], {}});
    return v;
}

}  // namespace

void registerTransformNodes(NodeRegistry& registry) {
    {
        NodeType t;
        t.name = "transform";
        t.family = "transform";
        t.description =
            "Scale, skew, rotate about a pivot, translate, then an optional 3x3 perspective matrix "
            "(F = M·T·R·K·S about the pivot), resampled with the chosen filter; output has the input's size "
            "unless width/height are set.";
        t.inputs = {{"in", false, "the image to transform (premultiplied RGBA)"}};
        t.params = {
            vec2Param("translate", {0, 0}, -1e6, 1e6, "offset in output pixels, applied after scale/skew/rotate"),
            vec2Param("scale", {1, 1}, -1e4, 1e4, "scale factors about the pivot (negative mirrors)"),
            floatParam("rotate", 0, -36000, 36000,
                       "rotation about the pivot in degrees; positive turns clockwise on screen (y down)"),
            vec2Param("skew", {0, 0}, -89, 89,
                      "shear angles in degrees: x' = x + tan(skew.x)·y, y' = y + tan(skew.y)·x (about the pivot)"),
            vec2Param("pivot", {0, 0}, -1e6, 1e6,
                      "the input point that scale/skew/rotate leave in place, in pixels from pivot_from"),
            enumParam("pivot_from", "center", {"center", "top-left"},
                      "pivot is measured from the input's centre or from its top-left corner"),
            vec3Param("matrix_row0", {1, 0, 0}, -1e6, 1e6,
                      "first row of the 3x3 perspective matrix M applied last (output pixels)"),
            vec3Param("matrix_row1", {0, 1, 0}, -1e6, 1e6, "second row of M"),
            vec3Param("matrix_row2", {0, 0, 1}, -1e6, 1e6, "third row of M: (0,0,1) keeps the map affine"),
        };
        for (auto& p : samplingParams()) t.params.push_back(std::move(p));
        setTolerances(t);
        t.outputSizes = canvasRule();
        t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
            const Size in = *c.inputs[0];
            return transformInputRegion(inverseForSampling(transformForward(c.params, in), in), samplingOf(c.params),
                                        in, r);
        };
        t.scratchSizes = [](const SizeContext& c) {
            const Size in = *c.inputs[0];
            return pyramidScratch(inverseForSampling(transformForward(c.params, in), in), samplingOf(c.params), in,
                                  canvasSize(c.params, in));
        };
        t.domain = [](const SizeContext& c, const std::vector<Rect>& ins) {
            const Size in = *c.inputs[0];
            return transformDomain(transformForward(c.params, in), samplingOf(c.params), ins.at(0),
                                   canvasSize(c.params, in));
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            const Size in = c.input(0).size;
            return gpuResample(c, inverseForSampling(transformForward(c.params(), in), in), samplingOf(c.params()));
        };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            const Size in = c.inputs[0]->size();
            return cpuResample(c, inverseForSampling(transformForward(c.params, in), in), samplingOf(c.params));
        };
        t.exercise.params = {
            {"rotate", 12.0}, {"scale", std::vector<double>{0.9, 1.1}}, {"translate", std::vector<double>{1.5, -2.25}}};
        t.exercise.localParams = NodeType::Exercise::Params{};
        t.exercise.reach = [](const std::string&) { return 1; };  // the identity map: the bilinear footprint
        registry.add(std::move(t));
    }
    {
        NodeType t;
        t.name = "cornerpin";
        t.family = "transform";
        t.description =
            "Perspective map putting the input's corners on four points (same filters as transform); output has "
            "the input's size unless width/height are set.";
        t.inputs = {{"in", false, "the image to pin (premultiplied RGBA)"}};
        t.params = {
            vec2Param("top_left", {0, 0}, -1e6, 1e6, "where the input's top-left corner (0,0) goes"),
            vec2Param("top_right", {1, 0}, -1e6, 1e6, "where the top-right corner (w,0) goes"),
            vec2Param("bottom_right", {1, 1}, -1e6, 1e6, "where the bottom-right corner (w,h) goes"),
            vec2Param("bottom_left", {0, 1}, -1e6, 1e6, "where the bottom-left corner (0,h) goes"),
            enumParam("units", "fraction", {"fraction", "pixels"},
                      "corner positions as fractions of the output size (defaults: identity) or in output pixels"),
        };
        for (auto& p : samplingParams()) t.params.push_back(std::move(p));
        setTolerances(t);
        t.outputSizes = canvasRule();
        t.inputRegion = [](const SizeContext& c, const Rect& r, int) {
            const Size in = *c.inputs[0];
            const Mat3 f = cornerpinForward(c.params, in, canvasSize(c.params, in));
            return transformInputRegion(inverseForSampling(f, in), samplingOf(c.params), in, r);
        };
        t.scratchSizes = [](const SizeContext& c) {
            const Size in = *c.inputs[0];
            const Mat3 f = cornerpinForward(c.params, in, canvasSize(c.params, in));
            return pyramidScratch(inverseForSampling(f, in), samplingOf(c.params), in, canvasSize(c.params, in));
        };
        t.gpu = [](NodeGpuContext& c) -> Status {
            const Size in = c.input(0).size;
            const Mat3 f = cornerpinForward(c.params(), in, c.output().size);
            return gpuResample(c, inverseForSampling(f, in), samplingOf(c.params()));
        };
        t.cpu = [](const NodeCpuContext& c) -> Result<std::vector<ImageD>> {
            const Size in = c.inputs[0]->size();
            const Mat3 f = cornerpinForward(c.params, in, c.outputSizes[0]);
            return cpuResample(c, inverseForSampling(f, in), samplingOf(c.params));
        };
        t.exercise.params = {{"top_left", std::vector<double>{0.05, 0.02}},
                             {"top_right", std::vector<double>{0.97, 0.1}}};
        t.exercise.localParams = NodeType::Exercise::Params{};
        t.exercise.reach = [](const std::string&) { return 1; };  // the identity map: the bilinear footprint
        registry.add(std::move(t));
    }
}

}  // namespace gouache
