// The sRGB transfer curve (IEC 61966-2-1, the exact piecewise form, not a 2.2 gamma), in double,
// shared by file I/O (nodes/imageio/) and the srgb colour node's reference (nodes/color/Color.cpp).
#pragma once

#include <cmath>

namespace gouache {

inline double srgbDecode(double v) { return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4); }

inline double srgbEncode(double v) { return v <= 0.0031308 ? v * 12.92 : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055; }

}  // namespace gouache
