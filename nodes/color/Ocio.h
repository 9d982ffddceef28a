// The `ocio` node and the pieces of it that tests reach directly: turning an OpenColorIO
// processor into one Gouache fragment pass (OCIO's GLSL 4.0 function + its LUT textures + its
// uniforms), and applying the same processor on the CPU as the reference.
#pragma once

#include <OpenColorIO/OpenColorIO.h>

#include <string>
#include <vector>

#include "core/Image.h"
#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/NodeType.h"

namespace gouache::color {

namespace OCIO = OCIO_NAMESPACE;

// The optimisation both paths use: OCIO's default (VERY_GOOD) without FAST_LOG_EXP_POW, so the CPU
// reference evaluates log/exp/pow exactly instead of with its SSE approximations (the GPU shader
// never uses those). LUT_INV_FAST stays on: the GPU can only invert a LUT that way.
OCIO::OptimizationFlags ocioOptimization();

// The node's pixel function code (graph/NodeType.h PixelCode) for a processor: OCIO's GLSL 4.0
// function with every name `$`-prefixed, the pixel rule below as $apply, OCIO's dynamic-property
// uniforms at their current values and its 1-D (as 1-D or 2-D textures) and 3-D LUTs.
Result<PixelCode> ocioPixelCode(const OCIO::ConstProcessorRcPtr& processor, bool premultiplied);

// The OpenColorIO config at `path`, loaded once and reloaded (with every OCIO cache cleared) when
// the file changes on disk; `where` names it in errors. The ocio node and read/write's colour
// conversions share these configs.
Result<OCIO::ConstConfigRcPtr> loadConfigFile(const std::string& path, const std::string& where);

// How many LUT textures ocioPixelCode binds for the processor (-1 if OCIO cannot make its shader);
// remembered per processor cache ID.
int ocioLutCount(const OCIO::ConstProcessorRcPtr& processor);

// The same as one stand-alone fragment body (the node's own pass): reads `input`, applies the
// processor and writes o_color.
struct OcioGpuProgram {
    std::string fragmentSource;
    std::string input;  // the sampler to bind the input texture to
    std::vector<gpu::Uniform> uniforms;
    std::vector<gpu::LutTexture> luts;
};

// premultiplied: un-premultiply where alpha > 0, transform, re-premultiply; pixels with alpha ≤ 0
// pass unchanged (OCIO transforms need not map 0 to 0, and transparent pixels must not start to
// glow). Otherwise the stored RGB is transformed as it is. Alpha always passes through.
// Errors: Execution (OCIO failed to make a shader, or needs an int-array uniform).
Result<OcioGpuProgram> ocioGpuProgram(const OCIO::ConstProcessorRcPtr& processor, bool premultiplied);

// The same pixel rule around OCIO's CPU processor (F32 in and out): what read and write use to
// convert colour spaces on the CPU.
Status ocioApplyCpu(const OCIO::ConstProcessorRcPtr& processor, ImageD& image, bool premultiplied);

// The node's fp64 reference (OcioReference.cpp): the same pixel rule, with the processor's
// operations (matrices, exponent curves, ranges, 1-D and 3-D LUTs as OCIO parsed them from the
// config and files) evaluated in double by code of our own, not OCIO's. Where the processor holds
// an operation it does not cover (ocioReferenceCovers false: inverse LUTs, log, CDL, ...), falls
// back to ocioApplyCpu.
Status ocioApplyReference(const OCIO::ConstProcessorRcPtr& processor, ImageD& image, bool premultiplied);
bool ocioReferenceCovers(const OCIO::ConstProcessorRcPtr& processor);

void registerOcioNode(NodeRegistry& registry);

}  // namespace gouache::color
