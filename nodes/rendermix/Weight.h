// The weight of one rendering at distance d from the key points (Boyer & Sobczyk, "Enhancing
// Information on Large Scenes by Mixing Renderings", section 2.2), in double precision: the fp64
// reference of `render_mix` and the tests use it; the GLSL in nodes/rendermix/RenderMix.cpp is the same
// piecewise rule in float.
//
//   d outside [dr0, dr3]  → 0
//   d <  dr1              → (d − dr0) / (dr1 − dr0)   (a ramp up from 0 at dr0)
//   d <= dr2              → 1
//   otherwise             → (dr3 − d) / (dr3 − dr2)   (a ramp down to 0 at dr3)
//
// The divisions are never by zero: with dr1 = dr0 the first ramp needs dr0 <= d < dr0 and with
// dr3 = dr2 the second needs dr2 < d <= dr2, both empty; the guards only document that (v = 1).
#pragma once

#include <array>

namespace gouache::rendermix {

// dr = {dr0, dr1, dr2, dr3}, dr0 <= dr1 <= dr2 <= dr3 (the node's params are checked for it).
inline double weight(double d, const std::array<double, 4>& dr) {
    if (!(d >= dr[0] && d <= dr[3])) return 0.0;  // NaN distances weigh 0 too
    if (d < dr[1]) return dr[1] > dr[0] ? (d - dr[0]) / (dr[1] - dr[0]) : 1.0;
    if (d <= dr[2]) return 1.0;
    return dr[3] > dr[2] ? (dr[3] - d) / (dr[3] - dr[2]) : 1.0;
}

}  // namespace gouache::rendermix
