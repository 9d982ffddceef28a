// An integer pixel rectangle in image coordinates: (0,0) = the top-left pixel, y down, covering
// the pixels [x, x + w) × [y, y + h). Regions of interest, node domains and pass scissors use it.
#pragma once

#include <algorithm>
#include <string>

#include "core/Image.h"

namespace gouache {

struct Rect {
    int x = 0, y = 0, w = 0, h = 0;

    static Rect of(Size s) { return {0, 0, s.width, s.height}; }
    // From corners [x0, x1) × [y0, y1); empty when x1 <= x0 or y1 <= y0.
    static Rect corners(int x0, int y0, int x1, int y1) {
        return x1 > x0 && y1 > y0 ? Rect{x0, y0, x1 - x0, y1 - y0} : Rect{};
    }

    bool empty() const { return w <= 0 || h <= 0; }
    int x1() const { return x + w; }
    int y1() const { return y + h; }
    std::size_t area() const { return empty() ? 0 : std::size_t(w) * std::size_t(h); }

    Rect intersect(const Rect& o) const {
        return corners(std::max(x, o.x), std::max(y, o.y), std::min(x1(), o.x1()), std::min(y1(), o.y1()));
    }
    // The bounding box of both (an empty rect adds nothing).
    Rect unite(const Rect& o) const {
        if (empty()) return o.empty() ? Rect{} : o;
        if (o.empty()) return *this;
        return corners(std::min(x, o.x), std::min(y, o.y), std::max(x1(), o.x1()), std::max(y1(), o.y1()));
    }
    Rect grow(int dx, int dy) const { return empty() ? Rect{} : corners(x - dx, y - dy, x1() + dx, y1() + dy); }
    Rect grow(int d) const { return grow(d, d); }
    Rect translate(int dx, int dy) const { return empty() ? Rect{} : Rect{x + dx, y + dy, w, h}; }
    bool contains(const Rect& o) const {
        return o.empty() || (o.x >= x && o.y >= y && o.x1() <= x1() && o.y1() <= y1() && !empty());
    }
    bool intersects(const Rect& o) const { return !intersect(o).empty(); }
    // True when it covers the whole of an image of this size.
    bool covers(Size s) const { return contains(of(s)); }

    // Empty rects compare equal whatever their position.
    bool operator==(const Rect& o) const {
        return (empty() && o.empty()) || (x == o.x && y == o.y && w == o.w && h == o.h);
    }
    std::string str() const {
        return std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(w) + "x" + std::to_string(h);
    }
};

}  // namespace gouache
