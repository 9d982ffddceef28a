// Frame lists for sequence renders, in Nuke's frame-range syntax (what artists and farm
// templates already write):
//
//   5            one frame            -3           a negative frame
//   1-10         1, 2, …, 10          -8--5        -8, -7, -6, -5        -3-4   -3, …, 4
//   1-10x3       1, 4, 7, 10          10-1         10, 9, …, 1 (descending, as Nuke's FrameRange
//                                                  with its signed increment)
//   1,5,10-20    ranges separated by commas and/or spaces ("1-4 8-10x2" as in Nuke's dialogs)
//
// The list keeps the order written; a frame named twice is rendered once, at its first place
// (rendering it twice would only rewrite the same file). A step is a positive integer; in a
// descending range it counts down. Errors name the offending token.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"

namespace gouache {

struct FrameList {
    std::vector<int> frames;  // in render order, no duplicates
    std::size_t size() const { return frames.size(); }
    bool empty() const { return frames.empty(); }
};

// A list longer than this is refused: a typo such as 1-10000000 should not allocate gigabytes.
inline constexpr std::size_t kMaxFrames = 1'000'000;

// "1-100", "1-100x2", "1,5,10-20", "-10--5"; Usage errors name the bad token.
Result<FrameList> parseFrameRanges(const std::string& text);
// --start/--end[/--step]: first..last inclusive (last < first counts down), step >= 1.
Result<FrameList> frameRangeFromStartEnd(std::int64_t start, std::int64_t end, std::int64_t step = 1);
// "1-10x3"-style compact text for messages ("1-10x3" stays "1,4,7,10" if short, else "first..last (N frames)").
std::string describeFrames(const FrameList& list);

}  // namespace gouache
