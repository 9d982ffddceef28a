// Frame numbers in file paths, the way Nuke, Natron, Blender and oiiotool write them:
//
//   render.####.exr   → render.0042.exr   one digit per '#', zero-padded (a run of N '#': N digits)
//   render.%04d.exr   → render.0042.exr   printf-style %0Nd; %d is unpadded
//   render.#.exr      → render.42.exr     (a frame wider than the padding is written in full)
//
// Every '#' run and every %d / %0Nd in the path is replaced (folders may be per frame too).
// Negative frames put the sign in front of the padded digits: frame -5 in #### or %04d is
// "-0005" (the padding counts digits, not the sign, so -5 and 5 have file names of the same
// shape; note this differs from printf's "-005"). Other '%' sequences are left alone.
// There is no escape for a literal '#': a path containing '#' is a pattern.
#pragma once

#include <string>

namespace gouache {

// True when the path has at least one '#' run or %d / %0Nd.
bool hasFramePattern(const std::string& path);
// The path with every pattern replaced by `frame`; a path without patterns is returned as is.
std::string expandFramePattern(const std::string& path, int frame);

}  // namespace gouache
