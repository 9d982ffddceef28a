// The ocio node's fp64 reference, independent of OpenColorIO's own evaluation: OCIO parses the
// config and the LUT files and says which operations a processor chains (its unoptimised
// GroupTransform: the values as the files give them), and this file evaluates them itself in
// double — matrices with offsets, the exponent-with-linear (sRGB-style) curve, plain exponents,
// ranges, 1-D LUTs (linear) and 3-D LUTs (trilinear and tetrahedral). So neither OCIO's CPU
// renderers nor its shader generator, optimiser or LUT baking stand behind the numbers the GPU
// is checked against. Formulas: the OpenColorIO v2 documentation of each transform (MonCurve for
// ExponentWithLinearTransform; Kasson et al.'s tetrahedral interpolation as OCIO implements it).
//
// A processor with any other operation (inverse LUTs, which OCIO inverts approximately by
// baking; log, fixed-function and CDL transforms; half-domain 1-D LUTs) is not covered: such a
// node's reference falls back to OCIO's F32 CPU processor, and ocioReferenceCovers() says so.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "nodes/color/Ocio.h"

namespace gouache::color {

namespace {

using Rgb = std::array<double, 3>;
using Op = std::function<Rgb(const Rgb&)>;

double clamp01(double v) { return v < 0.0 ? 0.0 : v > 1.0 ? 1.0 : v; }

// MatrixTransform: out = M·(r, g, b, a) + offset, with a = 1 only where the 4th column is zero
// (it is, for every colour matrix; anything else is not covered).
bool matrixOp(const OCIO::MatrixTransform& t, Op& op) {
    std::array<double, 16> m{};
    std::array<double, 4> off{};
    t.getMatrix(m.data());
    t.getOffset(off.data());
    for (int r = 0; r < 3; ++r)
        if (m[std::size_t(r * 4 + 3)] != 0.0) return false;
    if (t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE) {
        // Invert the 3x3 part (the alpha row does not reach RGB) and the offset: in = M⁻¹(out − off).
        const double a = m[0], b = m[1], c = m[2], d = m[4], e = m[5], f = m[6], g = m[8], h = m[9], i = m[10];
        const double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
        if (det == 0.0 || !std::isfinite(det)) return false;
        const std::array<double, 9> inv = {(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det,
                                           (f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det,
                                           (d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det};
        op = [inv, off](const Rgb& v) {
            const Rgb u = {v[0] - off[0], v[1] - off[1], v[2] - off[2]};
            Rgb o{};
            for (int r = 0; r < 3; ++r)
                o[std::size_t(r)] = inv[std::size_t(r * 3)] * u[0] + inv[std::size_t(r * 3 + 1)] * u[1] +
                                    inv[std::size_t(r * 3 + 2)] * u[2];
            return o;
        };
        return true;
    }
    op = [m, off](const Rgb& v) {
        Rgb o{};
        for (int r = 0; r < 3; ++r)
            o[std::size_t(r)] = m[std::size_t(r * 4)] * v[0] + m[std::size_t(r * 4 + 1)] * v[1] +
                                m[std::size_t(r * 4 + 2)] * v[2] + off[std::size_t(r)];
        return o;
    };
    return true;
}

// ExponentWithLinearTransform (OCIO's MonCurve), forward = decode: y = ((x + o)/(1 + o))^g above
// the break x_b = o/(g − 1), y = x·s below (negatives included: the "linear" negative style), with
// s chosen so the two pieces meet with the same slope. Inverse = encode.
bool exponentWithLinearOp(const OCIO::ExponentWithLinearTransform& t, Op& op) {
    if (t.getNegativeStyle() != OCIO::NEGATIVE_LINEAR) return false;
    double gammaArg[4] = {}, offsetArg[4] = {};
    t.getGamma(gammaArg);
    t.getOffset(offsetArg);
    const std::array<double, 4> gamma = {gammaArg[0], gammaArg[1], gammaArg[2], gammaArg[3]};
    const std::array<double, 4> offset = {offsetArg[0], offsetArg[1], offsetArg[2], offsetArg[3]};
    std::array<double, 3> xb{}, s{}, yb{};
    for (int k = 0; k < 3; ++k) {
        const double g = gamma[std::size_t(k)], o = offset[std::size_t(k)];
        if (!(g > 1.0) || !(o > 0.0)) return false;
        xb[std::size_t(k)] = o / (g - 1.0);
        s[std::size_t(k)] = std::pow((xb[std::size_t(k)] + o) / (1.0 + o), g) / xb[std::size_t(k)];
        yb[std::size_t(k)] = xb[std::size_t(k)] * s[std::size_t(k)];
    }
    const bool inverse = t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE;
    op = [gamma, offset, xb, s, yb, inverse](const Rgb& v) {
        Rgb o{};
        for (std::size_t k = 0; k < 3; ++k) {
            const double x = v[k], g = gamma[k], off = offset[k];
            if (!inverse) o[k] = x > xb[k] ? std::pow((x + off) / (1.0 + off), g) : x * s[k];
            else o[k] = x > yb[k] ? (1.0 + off) * std::pow(x, 1.0 / g) - off : x / s[k];
        }
        return o;
    };
    return true;
}

// ExponentTransform: max(x, 0)^g forward, max(x, 0)^(1/g) inverse (the "clamp" negative style).
bool exponentOp(const OCIO::ExponentTransform& t, Op& op) {
    if (t.getNegativeStyle() != OCIO::NEGATIVE_CLAMP) return false;
    double gammaArg[4] = {};
    t.getValue(gammaArg);
    const std::array<double, 4> gamma = {gammaArg[0], gammaArg[1], gammaArg[2], gammaArg[3]};
    for (int k = 0; k < 3; ++k)
        if (!(gamma[std::size_t(k)] > 0.0)) return false;
    const bool inverse = t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE;
    op = [gamma, inverse](const Rgb& v) {
        Rgb o{};
        for (std::size_t k = 0; k < 3; ++k) o[k] = std::pow(std::max(v[k], 0.0), inverse ? 1.0 / gamma[k] : gamma[k]);
        return o;
    };
    return true;
}

// RangeTransform: (x − minIn)·(maxOut − minOut)/(maxIn − minIn) + minOut, clamped to the output
// bounds under the clamp style; a missing bound on a side makes that side unclamped (OCIO's rule).
bool rangeOp(const OCIO::RangeTransform& t, Op& op) {
    if (t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE) return false;
    const bool hasIn = t.hasMinInValue() && t.hasMaxInValue(), hasOut = t.hasMinOutValue() && t.hasMaxOutValue();
    if (hasIn != hasOut) return false;
    const double minIn = hasIn ? t.getMinInValue() : 0.0, maxIn = hasIn ? t.getMaxInValue() : 1.0;
    const double minOut = hasOut ? t.getMinOutValue() : 0.0, maxOut = hasOut ? t.getMaxOutValue() : 1.0;
    if (hasIn && maxIn == minIn) return false;
    const double scale = hasIn ? (maxOut - minOut) / (maxIn - minIn) : 1.0;
    const bool clamp = t.getStyle() == OCIO::RANGE_CLAMP;
    const bool lo = clamp && (t.hasMinOutValue() || !hasOut), hi = clamp && (t.hasMaxOutValue() || !hasOut);
    const double lowOut = t.hasMinOutValue() ? t.getMinOutValue() : -HUGE_VAL;
    const double highOut = t.hasMaxOutValue() ? t.getMaxOutValue() : HUGE_VAL;
    op = [=](const Rgb& v) {
        Rgb o{};
        for (std::size_t k = 0; k < 3; ++k) {
            double x = hasIn ? (v[k] - minIn) * scale + minOut : v[k];
            if (lo) x = std::max(x, lowOut);
            if (hi) x = std::min(x, highOut);
            o[k] = x;
        }
        return o;
    };
    return true;
}

// Lut1DTransform, forward, linear: the input clamped to [0, 1], index x·(N − 1), linear between
// the two entries around it, per channel.
bool lut1dOp(const OCIO::Lut1DTransform& t, Op& op) {
    if (t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE || t.getInputHalfDomain() || t.getOutputRawHalfs() ||
        t.getHueAdjust() != OCIO::HUE_NONE)
        return false;
    const OCIO::Interpolation in = t.getInterpolation();
    if (in != OCIO::INTERP_LINEAR && in != OCIO::INTERP_DEFAULT && in != OCIO::INTERP_BEST) return false;
    const unsigned long n = t.getLength();
    if (n < 2) return false;
    std::vector<Rgb> table(n);
    for (unsigned long i = 0; i < n; ++i) {
        float r, g, b;
        t.getValue(i, r, g, b);
        table[i] = {r, g, b};
    }
    op = [table = std::move(table)](const Rgb& v) {
        const double last = double(table.size() - 1);
        Rgb o{};
        for (std::size_t k = 0; k < 3; ++k) {
            const double x = clamp01(std::isnan(v[k]) ? 0.0 : v[k]) * last;
            const std::size_t i0 = std::min(std::size_t(x), table.size() - 2);
            const double f = x - double(i0);
            o[k] = table[i0][k] * (1.0 - f) + table[i0 + 1][k] * f;
        }
        return o;
    };
    return true;
}

// Lut3DTransform, forward: the input clamped to [0, 1], lattice position x·(N − 1) per axis;
// trilinear, or tetrahedral (the cell cut into six tetrahedra by the order of the fractions).
// OCIO's concrete choice: best and tetrahedral → tetrahedral; default, linear and nearest → trilinear.
bool lut3dOp(const OCIO::Lut3DTransform& t, Op& op) {
    if (t.getDirection() == OCIO::TRANSFORM_DIR_INVERSE) return false;
    const OCIO::Interpolation in = t.getInterpolation();
    bool tetra;
    if (in == OCIO::INTERP_BEST || in == OCIO::INTERP_TETRAHEDRAL) tetra = true;
    else if (in == OCIO::INTERP_DEFAULT || in == OCIO::INTERP_LINEAR || in == OCIO::INTERP_NEAREST) tetra = false;
    else return false;
    const unsigned long n = t.getGridSize();
    if (n < 2) return false;
    std::vector<Rgb> grid(n * n * n);  // [r][g][b]
    for (unsigned long r = 0; r < n; ++r)
        for (unsigned long g = 0; g < n; ++g)
            for (unsigned long b = 0; b < n; ++b) {
                float x, y, z;
                t.getValue(r, g, b, x, y, z);
                grid[(r * n + g) * n + b] = {x, y, z};
            }
    op = [grid = std::move(grid), n, tetra](const Rgb& v) {
        const double last = double(n - 1);
        std::array<std::size_t, 3> i0{};
        std::array<double, 3> f{};
        for (std::size_t k = 0; k < 3; ++k) {
            const double x = clamp01(std::isnan(v[k]) ? 0.0 : v[k]) * last;
            i0[k] = std::min(std::size_t(x), std::size_t(n - 2));
            f[k] = x - double(i0[k]);
        }
        auto c = [&](int dr, int dg, int db) -> const Rgb& {
            return grid[((i0[0] + std::size_t(dr)) * n + i0[1] + std::size_t(dg)) * n + i0[2] + std::size_t(db)];
        };
        Rgb o{};
        const double fr = f[0], fg = f[1], fb = f[2];
        for (std::size_t k = 0; k < 3; ++k) {
            if (!tetra) {
                const double c00 = c(0, 0, 0)[k] * (1 - fr) + c(1, 0, 0)[k] * fr;
                const double c01 = c(0, 0, 1)[k] * (1 - fr) + c(1, 0, 1)[k] * fr;
                const double c10 = c(0, 1, 0)[k] * (1 - fr) + c(1, 1, 0)[k] * fr;
                const double c11 = c(0, 1, 1)[k] * (1 - fr) + c(1, 1, 1)[k] * fr;
                const double c0 = c00 * (1 - fg) + c10 * fg, c1 = c01 * (1 - fg) + c11 * fg;
                o[k] = c0 * (1 - fb) + c1 * fb;
            } else if (fr > fg) {
                if (fg > fb)
                    o[k] = (1 - fr) * c(0, 0, 0)[k] + (fr - fg) * c(1, 0, 0)[k] + (fg - fb) * c(1, 1, 0)[k] +
                           fb * c(1, 1, 1)[k];
                else if (fr > fb)
                    o[k] = (1 - fr) * c(0, 0, 0)[k] + (fr - fb) * c(1, 0, 0)[k] + (fb - fg) * c(1, 0, 1)[k] +
                           fg * c(1, 1, 1)[k];
                else
                    o[k] = (1 - fb) * c(0, 0, 0)[k] + (fb - fr) * c(0, 0, 1)[k] + (fr - fg) * c(1, 0, 1)[k] +
                           fg * c(1, 1, 1)[k];
            } else {
                if (fb > fg)
                    o[k] = (1 - fb) * c(0, 0, 0)[k] + (fb - fg) * c(0, 0, 1)[k] + (fg - fr) * c(0, 1, 1)[k] +
                           fr * c(1, 1, 1)[k];
                else if (fb > fr)
                    o[k] = (1 - fg) * c(0, 0, 0)[k] + (fg - fb) * c(0, 1, 0)[k] + (fb - fr) * c(0, 1, 1)[k] +
                           fr * c(1, 1, 1)[k];
                else
                    o[k] = (1 - fg) * c(0, 0, 0)[k] + (fg - fr) * c(0, 1, 0)[k] + (fr - fb) * c(1, 1, 0)[k] +
                           fb * c(1, 1, 1)[k];
            }
        }
        return o;
    };
    return true;
}

// The processor's operations as fp64 functions; false when one is not covered (see the top).
bool referenceOps(const OCIO::ConstProcessorRcPtr& processor, std::vector<Op>& ops) {
    OCIO::GroupTransformRcPtr group = processor->createGroupTransform();
    for (int i = 0; i < group->getNumTransforms(); ++i) {
        OCIO::ConstTransformRcPtr t = group->getTransform(i);
        Op op;
        bool ok = false;
        if (auto m = OCIO::DynamicPtrCast<const OCIO::MatrixTransform>(t)) ok = matrixOp(*m, op);
        else if (auto e = OCIO::DynamicPtrCast<const OCIO::ExponentWithLinearTransform>(t))
            ok = exponentWithLinearOp(*e, op);
        else if (auto x = OCIO::DynamicPtrCast<const OCIO::ExponentTransform>(t)) ok = exponentOp(*x, op);
        else if (auto r = OCIO::DynamicPtrCast<const OCIO::RangeTransform>(t)) ok = rangeOp(*r, op);
        else if (auto l1 = OCIO::DynamicPtrCast<const OCIO::Lut1DTransform>(t)) ok = lut1dOp(*l1, op);
        else if (auto l3 = OCIO::DynamicPtrCast<const OCIO::Lut3DTransform>(t)) ok = lut3dOp(*l3, op);
        if (!ok) return false;
        ops.push_back(std::move(op));
    }
    return true;
}

}  // namespace

bool ocioReferenceCovers(const OCIO::ConstProcessorRcPtr& processor) {
    try {
        std::vector<Op> ops;
        return referenceOps(processor, ops);
    } catch (const std::exception&) {
        return false;
    }
}

Status ocioApplyReference(const OCIO::ConstProcessorRcPtr& processor, ImageD& image, bool premultiplied) {
    std::vector<Op> ops;
    try {
        if (!referenceOps(processor, ops)) return ocioApplyCpu(processor, image, premultiplied);
    } catch (const std::exception& e) {
        return Error(ErrorKind::Execution, std::string("OpenColorIO: ") + e.what());
    }
    const std::size_t n = std::size_t(image.width) * std::size_t(image.height);
    for (std::size_t i = 0; i < n; ++i) {
        double* p = &image.pixels[i * 4];
        if (premultiplied && p[3] <= 0.0) continue;  // passes unchanged, as on the GPU
        const double a = premultiplied ? p[3] : 1.0;
        Rgb v = {p[0] / a, p[1] / a, p[2] / a};
        for (const Op& op : ops) v = op(v);
        for (std::size_t k = 0; k < 3; ++k) p[k] = v[k] * a;
    }
    return {};
}

}  // namespace gouache::color
