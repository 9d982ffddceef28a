// Kubelka–Munk maths of the `glaze` node (nodes/glaze/Glaze.cpp) in double precision: its fp64
// reference and the helpers its tests and its host code share. Header-only (CMake globs
// nodes/*.cpp, not sub-folders).
//
// Curtis et al. 1997, "Computer-Generated Watercolor", section 5 (optical compositing of layers),
// per RGB channel, for absorption K ≥ 0 and scattering S ≥ 0 per unit thickness and thickness x:
//     a = 1 + K/S,  b = √(a² − 1),  c = a·sinh(bSx) + b·cosh(bSx),  R = sinh(bSx)/c,  T = b/c
// and two layers (1 on top of 2) compose as
//     R = R1 + T1²·R2/(1 − R1·R2),  T = T1·T2/(1 − R1·R2).
//
// The reference evaluates the textbook formula multiplied through by S and divided by cosh(bSx)
// (the same function, written so that nothing divides by S or overflows):
//     β = bS = √(K·(K + 2S)),  u = βx,
//     R = S·tanh u / ((K + S)·tanh u + β),   T = β·sech u / ((K + S)·tanh u + β).
// Every term is non-negative, so there is no cancellation, and tanh/sech stay finite for any u
// (sech u = 1/cosh u → 0 when cosh overflows). The limit cases are taken explicitly:
//     x = 0:  R = 0, T = 1             S = 0:  R = 0, T = exp(−K·x)
//     K = 0 (a = 1, b = 0):  R = S·x/(1 + S·x),  T = 1/(1 + S·x)
// The GPU uses a different rewrite of the same function (exponential form with a series for
// small arguments, derived in nodes/glaze/Glaze.cpp), so reference and shader are independent.
#pragma once

#include <cmath>
#include <cstdio>
#include <string>

#include "core/Result.h"

namespace gouache::km {

// Thicknesses are clamped to [0, kMaxThickness] (NaN and negative → 0): far past saturation
// (1/(2β) for any β ≥ 1e-30 is below it), and it keeps every product finite in fp32
// (β·x ≤ 1.8e36 for K, S ≤ kMaxCoefficient).
constexpr double kMaxThickness = 1e30;
// The compositing denominator 1 − R1·R2 is kept ≥ this. It only engages when both reflectances
// are within 1e-6 of 1, where the term it guards, T1²·R2/(1 − R1·R2), is itself ≤ T1 ≤ 1e-6.
constexpr double kDenomEps = 1e-6;
// The largest K or S accepted (params, and the Curtis inverse's results).
constexpr double kMaxCoefficient = 1e6;

struct Layer {
    double R = 0;  // reflectance
    double T = 1;  // transmittance
};

inline double clampThickness(double x) {
    if (!(x > 0)) return 0;  // negative, zero, NaN
    return x < kMaxThickness ? x : kMaxThickness;
}

// One homogeneous layer, per channel (see the header comment).
inline Layer layer(double K, double S, double x) {
    x = clampThickness(x);
    if (x == 0) return {0, 1};
    if (S == 0) return {0, std::exp(-K * x)};
    if (K == 0) return {S * x / (1 + S * x), 1 / (1 + S * x)};
    const double beta = std::sqrt(K * (K + 2 * S));
    const double u = beta * x;
    const double th = std::tanh(u);
    const double sech = 1 / std::cosh(u);  // cosh overflows to inf for u > 710: sech → 0
    const double den = (K + S) * th + beta;
    return {S * th / den, beta * sech / den};
}

// `top` laid over `below` (a layer, a stack, or paper as {R_paper, 0}).
inline Layer compose(const Layer& top, const Layer& below) {
    double den = 1 - top.R * below.R;
    if (den < kDenomEps) den = kDenomEps;
    return {top.R + top.T * top.T * below.R / den, top.T * below.T / den};
}

struct Coefficients {
    double K = 0;
    double S = 0;
};

// Curtis' inverse: K and S of a pigment whose unit-thickness layer shows `overWhite` over a
// white background (reflectance 1) and `overBlack` over a black one (reflectance 0), per channel:
//     a = ½·(R_w + (R_b − R_w + 1)/R_b),  b = √(a² − 1),
//     S = (1/b)·coth⁻¹((b² − (a − R_w)(a − 1)) / (b·(1 − R_w))),  K = S·(a − 1).
// Curtis ask for 0 < R_b < R_w < 1; the edges are their limits here:
//     R_b = 0, R_w = 1: a clear layer, K = S = 0;
//     R_b = 0 (no scattering): over white only T² shows, R_w = e^{−2K}: K = −½·ln R_w, S = 0;
//     R_w = 1 (no absorption): R_b = S/(1 + S): S = R_b/(1 − R_b), K = 0.
// Written for accuracy with the identities a − 1 = (1 − R_w)(1 − R_b)/(2R_b) (so a near 1 keeps
// its digits), b = √((a − 1)(a + 1)) (no overflow for tiny R_b), b² − (a − R_w)(a − 1) =
// (a − 1)(1 + R_w), and coth⁻¹ y = ½·log1p(2/(y − 1)). Errors (InvalidGraph) name `what`.
inline Result<Coefficients> fromColors(double overWhite, double overBlack, const std::string& what) {
    const double rw = overWhite, rb = overBlack;
    auto fail = [&](const std::string& why) {
        char buf[96];
        std::snprintf(buf, sizeof buf, " (over white %.9g, over black %.9g)", rw, rb);
        return Error(ErrorKind::InvalidGraph, what + ": " + why + buf);
    };
    if (!(rw >= 0 && rw <= 1 && rb >= 0 && rb <= 1)) return fail("colours must be reflectances in [0, 1]");
    if (rb == 0 && rw == 1) return Coefficients{0, 0};
    if (!(rb < rw))
        return fail(
            "the colour over black must be darker than the colour over white (an opaque layer "
            "looks the same on both, and its K and S are not determined)");
    Coefficients c;
    if (rb == 0) {
        if (rw == 0) return fail("a layer black over white absorbs everything: K would be infinite");
        c = {-0.5 * std::log(rw), 0};
    } else if (rw == 1) {
        c = {0, rb / (1 - rb)};
    } else {
        const double am1 = (1 - rw) * (1 - rb) / (2 * rb);  // a − 1
        const double a = 1 + am1;
        const double b = std::sqrt(am1) * std::sqrt(a + 1);
        const double y = am1 * (1 + rw) / (b * (1 - rw));  // > 1 whenever 0 < R_b < R_w < 1
        if (!(y > 1)) return fail("the colours are too close to an opaque layer to invert");
        c.S = 0.5 * std::log1p(2 / (y - 1)) / b;
        c.K = c.S * am1;
    }
    if (!(std::isfinite(c.K) && std::isfinite(c.S) && c.K <= kMaxCoefficient && c.S <= kMaxCoefficient))
        return fail("K or S would exceed 1e6");
    return c;
}

}  // namespace gouache::km
