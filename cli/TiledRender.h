// `render --tile WxH|auto`: a frame evaluated tile by tile with textures sized to their regions
// (EvaluatorOptions::regionSizedValues), each tile's pixels read back in bands and written into a
// tiled EXR as they arrive, so neither the frame nor the file is ever whole in memory.
#pragma once

#include <string>

#include "cli/Commands.h"
#include "cli/Sequence.h"
#include "graph/Tiling.h"

namespace gouache::cli {

// --tile WxH or auto (the largest tile whose region-sized peak fits --memory-limit), planned with
// `base`: Usage for a bad option or auto without a limit, InvalidGraph for an explicit tile
// beyond the limit. `plan --tile` and `render --tile` both take it.
Result<Tiling> tilingFromOption(const Graph& graph, const PlanOptions& base, const GraphOptions& go,
                                const std::string& tile);

// The render: every output is a `write` of an EXR in linear light (no colour conversion, no
// sRGB curve) at the frame's size. skipExisting: frames whose files all exist and decode are
// skipped (outputFilesComplete). Returns the exit code.
int renderTiled(const GraphOptions& go, Graph& graph, const FrameList& frames, const std::string& tile,
                const std::string& gpuOption, bool stats, bool quiet, bool skipExisting = false);

}  // namespace gouache::cli
