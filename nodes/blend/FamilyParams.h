// The params every blend-family node has (blend, blend_equation, porter_duff in Blend.cpp; over in
// Over.cpp), decoded once by every hook.
#pragma once

#include "graph/Param.h"

namespace gouache::blend {

struct FamilyParams {
    bool fgStraight = false, bgStraight = false;  // the input holds straight (unpremultiplied) colour
    double opacity = 1;                           // of the composite over bg (times mask.a)

    static FamilyParams of(const ParamSet& p) {
        return {p.getBool("fg_straight"), p.getBool("bg_straight"), p.getFloat("opacity")};
    }
};

}  // namespace gouache::blend
