// The params every filter shares (the boundary rule) and the region rule of a filter with a
// window: nodes/filter/Filter.cpp and nodes/filter/Morphology.cpp.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "graph/NodeType.h"
#include "nodes/filter/Kernels.h"

namespace gouache::filter {

inline ParamSpec boundaryParam() {
    return enumParam("boundary", "clamp", boundaryNames(),
                     "beyond the edges: clamp = the edge pixel repeats, wrap = the image tiles, "
                     "black = transparent black (darkens edges)");
}

inline Boundary boundaryOf(const ParamSet& p) { return parseBoundary(p.getString("boundary")); }

// An auxiliary input's channel (vector_blur's vectors, z_defocus's depth): its names, and the
// index of one of them.
inline const std::vector<std::string>& channelNames() {
    static const std::vector<std::string> names{"red", "green", "blue", "alpha"};
    return names;
}
inline int channelIndex(const std::string& name) {
    const auto& n = channelNames();
    return int(std::find(n.begin(), n.end(), name) - n.begin());
}

// Regions (NodeType::inputRegion): what a filter of radii (rx, ry) reads of its input for `r` of
// its output: `r` grown by the radii. With wrap, an axis on which the growth crosses an edge reads
// the far side too: the whole axis.
inline Rect grownRegion(const SizeContext& c, const Rect& r, int rx, int ry) {
    const Size in = c.inputs.empty() || !c.inputs[0] ? Size{} : *c.inputs[0];
    Rect g = r.grow(rx, ry);
    if (boundaryOf(c.params) == Boundary::Wrap && !g.empty()) {
        if (g.x < 0 || g.x1() > in.width) g = Rect{0, g.y, in.width, g.h};
        if (g.y < 0 || g.y1() > in.height) g = Rect{g.x, 0, g.w, in.height};
    }
    return g;
}

}  // namespace gouache::filter
