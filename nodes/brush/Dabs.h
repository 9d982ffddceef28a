// The paint family's shared geometry: stroke data parsed from a node's `strokes` JSON, the dabs a
// stroke places, the brush profile, and the pixel rectangle a dab touches. Used by the GPU nodes
// and by the fp64 references alike (nodes/brush/Brush.cpp), and by the tests.
//
// Coordinates are pixels of the node's input: (0,0) is the top-left corner of the picture, y points
// down, pixel (i,j) has its centre at (i + 0.5, j + 0.5).
//
// Dab placement (placeDabs), deterministic and in double:
//   step = spacing · radius (the stroke's nominal radius, before pressure).
//   The first dab sits on the first point. Walking the polyline segment by segment, the next dab
//   lies `step` further along the path, measured across segment joins (the remainder carries over
//   to the next segment). A dab that falls exactly on a segment's end is placed. A single-point
//   stroke (or one whose points all coincide) is one dab. Pressure is interpolated linearly along
//   each segment.
//   A dab's radius is radius·pressure and its alpha opacity·pressure where the stroke's
//   `pressure` mode says so ("radius", "opacity", "both"; "none" ignores pressure).
//   Its motion (liquefy) is the unit direction of its segment × step: the path length that dab stands
//   for, so a stroke's total drag does not depend on its spacing. A single-point stroke has none.
//
// Profile (dabProfile, dabAlpha), over the distance ρ in pixels from the dab's centre, for radius
// r and hardness h: a core of full alpha out to `inner`, Jargstorff's smoothstep fall-off to 0 at
// `outer`, all scaled by `gain`:
//   α(ρ) = gain · (1 for ρ ≤ inner, 0 for ρ ≥ outer, else t²(3 − 2t) with t = (outer − ρ)/(outer − inner))
//   antialiased (the default):  inner = min(h·r, r − ½), outer = max(r, inner + 1), gain = min(1, 2r)
//       The fall-off is at least one pixel wide. Where r·(1 − h) ≥ 1 (a soft dab) this is
//       Jargstorff's profile exactly (inner = h·r, outer = r); a hard dab (h = 1) spreads its outline
//       over the pixel it crosses, [r − ½, r + ½] (about that pixel's coverage), instead of an aliased
//       disc; a dab under ½ px across fades with its diameter rather than vanishing or popping.
//   "antialias": false:  inner = h·r, outer = r, gain 1 (Jargstorff's profile as it is; h = 1 is an
//       aliased disc: α = 1 for ρ < r, 0 from ρ = r on).
//   r = 0 draws nothing.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/Image.h"
#include "core/Result.h"

namespace gouache::brush {

enum class StrokeKind { Paint, Clone, Liquefy };  // which keys a stroke may carry
enum class PressureMode { None, Radius, Opacity, Both };

struct StrokePoint {
    double x = 0, y = 0;
    double pressure = 1;
};

struct Stroke {
    std::vector<StrokePoint> points;
    double radius = 8;      // pixels
    double spacing = 0.25;  // distance between dabs as a fraction of radius
    double opacity = 1;
    double hardness = 0.5;
    PressureMode pressure = PressureMode::Both;
    std::array<double, 4> color{1, 1, 1, 1};      // Paint: straight (un-premultiplied) RGBA
    std::optional<std::array<double, 2>> offset;  // Clone: source − destination, pixels
    double strength = 1;                          // Liquefy: drag per unit of path length
    bool antialias = true;                        // the profile's fall-off at least a pixel wide
};

struct Dab {
    double x = 0, y = 0;
    double radius = 0;  // after pressure
    double alpha = 0;   // opacity after pressure
    double hardness = 0;
    bool antialias = true;
    double motionX = 0, motionY = 0;  // unit segment direction × step (0 for a lone dab)
    int stroke = 0;                   // index of its stroke
};

// Limits that keep a node's work bounded; the `check` reports strokes beyond them.
constexpr std::size_t kMaxDabsPerNode = 20000;

// Parses a `strokes` value (a JSON array of stroke objects). Errors say where, as a JSON pointer
// relative to the param: "/1/points/0: expected [x, y] or [x, y, pressure] ...".
Result<std::vector<Stroke>> parseStrokes(const std::string& json, StrokeKind kind);

// The `check` of a strokes param: parse problems, and more than kMaxDabsPerNode dabs in total.
std::optional<std::string> checkStrokes(const std::string& json, StrokeKind kind);

struct DabProfile {
    double inner = 0, outer = 0;  // pixels from the centre: full alpha within inner, 0 from outer on
    double gain = 0;              // scales the whole profile
};
DabProfile dabProfile(const Dab& d);
// α at distance rho (pixels) from the centre.
double dabAlpha(const DabProfile& p, double rho);

// The dabs of one stroke, in painting order.
std::vector<Dab> placeDabs(const Stroke& stroke, int strokeIndex = 0);
// Every stroke's dabs, strokes in order.
std::vector<Dab> placeDabs(const std::vector<Stroke>& strokes);

// Half-open pixel rectangle [x0, x1) × [y0, y1).
struct PixelRect {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
    bool empty() const { return x1 <= x0 || y1 <= y0; }
    bool intersects(const PixelRect& o) const {
        return !empty() && !o.empty() && x0 < o.x1 && o.x0 < x1 && y0 < o.y1 && o.y0 < y1;
    }
};

// The pixels whose centres can lie inside the dab (distance < its profile's outer radius R),
// clipped to the image: [floor(x − R), ceil(x + R)) × [floor(y − R), ceil(y + R)).
PixelRect dabRect(const Dab& d, Size image);
// Whether some pixel centre of the image lies strictly inside the dab's outer circle (radius > 0).
bool dabTouchesImage(const Dab& d, Size image);

}  // namespace gouache::brush
