// `render --tile WxH|auto`, and `render` of a frame too large for the device untiled: a frame
// evaluated tile by tile with textures sized to their regions (EvaluatorOptions::regionSizedValues),
// each tile's pixels read back in bands and written into a tiled EXR or TIFF as they arrive (a PNG
// or JPEG through a staged TIFF), so neither the frame nor the file is ever whole in memory.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "cli/Commands.h"
#include "cli/Sequence.h"
#include "gpu/Backend.h"
#include "graph/Tiling.h"

namespace gouache::cli {

// --tile WxH or auto (the largest tile whose region-sized peak fits `budget` and whose textures
// fit `device`'s, when known), planned with `base`: Usage for a bad option or auto with nothing
// to size to, InvalidGraph for an explicit tile beyond a budget given by --memory-limit.
// `plan --tile` and `render --tile` both take it.
Result<Tiling> tilingFromOption(const Graph& graph, const PlanOptions& base, const std::string& tile,
                                const MemoryBudget& budget, const gpu::DeviceLimits* device = nullptr);

// The tiles renderTiled cuts `graph` into at its current frame (its writes' inputs planned as
// it plans them): `plan`, the farm's --mem estimate.
Result<Tiling> planTiledRender(const Graph& graph, const std::string& tile, const MemoryBudget& budget,
                               const gpu::DeviceLimits* device);

// Whether renderTiled can render `graph` at its current frame: every output is a `write` of an
// EXR or TIFF (straight alpha, the sRGB curve and a colour space converted band by band), of a
// PNG or JPEG (the same, into a staged tiled TIFF of the file's samples, streamed into the codec
// at the end), or a `write_layers` without a colour space, of the frame's size (under --roi: the rect's, applyRoi's
// crops in front of them). Usage naming the node that is not.
Status canRenderTiled(const Graph& graph, const GraphOptions& go);

// What render does with a frame before the GPU starts, given its untiled plan (the first frame's)
// and no --tile: Fits: untiled. Tiles: render tiles it (--tile auto's tiles), `reason` saying
// why ("untiled, the plan needs …: rendering it in tiles"). Refused: `error`, also saying why
// tiles would not do. Beyond --memory-limit or any GPU's largest texture a frame that cannot be
// tiled is refused; beyond the host's share alone (textureBudget) it is rendered untiled as
// before, held to the device's own limits once it starts. `plan` and `validate` ask the same.
struct UntiledVerdict {
    enum Kind { Fits, Tiles, Refused } kind = Fits;
    std::string reason;
    Error error;
    std::optional<Tiling> tiling;  // Tiles: --tile auto's tiles for any GPU (render re-plans them for its device)
};
// regionSized: the untiled render stores region-sized textures (--roi).
UntiledVerdict judgeUntiled(const Graph& graph, const Plan& plan, const GraphOptions& go, bool softwareLikely,
                            std::size_t frames, bool regionSized = false);

// What a render process needs in host memory besides textures (textureBudget's hostExtras):
// untiled, its baseline, up to three queued writes and the readback of each write's image, and
// each read's decoded image and prefetch (as cli/RangePlan.h estimates them); tiled, the
// baseline and its bands of rows.
std::size_t untiledHostExtras(const Graph& graph, const Plan& plan, std::size_t frames);
inline constexpr std::size_t kTiledHostExtras = std::size_t(192) << 20;

struct TiledRenderOptions {
    std::string tile = "auto";  // WxH or auto
    std::string gpuOption;
    bool stats = false, quiet = false;
    bool skipExisting = false;  // frames whose files all exist and decode are skipped (outputFilesComplete)
    ProgressMode progress = ProgressMode::None;  // --progress (json: also quiet)
    // The device, when render started it already and found the frame too large for it untiled;
    // null: renderTiled starts one.
    std::unique_ptr<gpu::Backend> backend;
    std::string reason;  // why a render without --tile is tiled (printed unless quiet)
    // --cache-size (MiB) for the whole values tiles share; < 0: what the budget leaves beside a tile's peak.
    double cacheMb = -1;
    // --report and --dot (cli/Report.h) of the last frame: each value's thumbnail assembled from
    // the tiles, the passes summed over them.
    std::string reportPath, dotPath, commandLine;
};

// How render --tile plans tiles for `outputs` (empty: the graph's): fused, folded, region-sized,
// whole values not overwritten in place (its result cache keeps them). `plan --tile` plans with it.
PlanOptions tiledPlanBase(const std::vector<PortRef>& outputs);

// The render (canRenderTiled says what it takes). Returns the exit code.
int renderTiled(const GraphOptions& go, Graph& graph, const FrameList& frames, TiledRenderOptions options);

}  // namespace gouache::cli
