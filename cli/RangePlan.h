// What a range render does frame after frame, planned without a GPU: `plan --frames` explains it
// and `farm slurm` sizes each task's memory from it.
#pragma once

#include <cstddef>
#include <map>
#include <optional>

#include "core/FrameRange.h"
#include "core/Result.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache::cli {

// What frames 2..N of a range do, as `render --frames` runs them: each frame planned with the
// result cache the frames before it left, so values that do not change with the frame come from
// the cache once computed, within the budget.
struct LaterFrames {
    std::size_t frames = 0;                // the whole list's length
    std::optional<Plan> second;            // the second frame's plan
    std::map<int, std::size_t> runs;       // graph node → on how many of frames 2..N it runs
    std::map<int, std::size_t> fromCache;  // graph node → on how many it is a cache skip
    std::size_t cachedBytes = 0;           // what the cache holds after the first frame
    std::size_t budget = 0;
    int peakLiveTextures = 0;  // the largest over frames 2..N
    std::size_t peakLiveBytes = 0;
    // The largest over every frame, the first included, of the frame's peak live texture bytes
    // plus what the result cache holds meanwhile: the texture memory the process holds at most.
    std::size_t peakTexturesAndCache = 0;
    std::size_t peakLiveAnyFrame = 0;  // the largest live-texture peak, the first frame included
    std::size_t peakCache = 0;         // the most the result cache holds while a frame runs
};

Result<LaterFrames> planLaterFrames(const Graph& g, const Plan& first, const FrameList& frames,
                                    const PlanOptions& options, std::size_t budget);

// The host memory one `gouache render --frames` process needs, from its plans (LaterFrames):
//   baseline (the process, the driver, the libraries: kProcessBaselineBytes)
//   + textures and the result cache at their peak, where textures live in host memory (a software
//     rasteriser: Mesa's llvmpipe; on the EGL device platform they are GPU memory and count 0)
//   + write staging: up to AsyncIO's 3 queued writes (fewer for fewer frames) of each write
//     node's float RGBA image, and its readback
//   + read staging: each read's decoded image and the next frame's prefetch.
//
// A frame render tiles without being asked (beyond textureLimit or any GPU's largest texture,
// every output an EXR or TIFF: cli/TiledRender.h) needs one tile's textures, and bands of rows
// for its writes; its reads are counted as one tile's region of each.
struct HostMemory {
    std::size_t baseline = 0, textures = 0, writes = 0, reads = 0;
    int tiles = 0;  // > 0: the frame is rendered in this many tiles of `tile`
    Size tile;
    std::size_t total() const { return baseline + textures + writes + reads; }
};
inline constexpr std::size_t kProcessBaselineBytes = std::size_t(128) << 20;
Result<HostMemory> estimateHostMemory(const Graph& g, const FrameList& frames, bool texturesInHostMemory,
                                      std::size_t cacheBudget, std::size_t textureLimit = 0);

}  // namespace gouache::cli
