// Colour spaces at the file boundary (nodes/imageio/Colourspace.cpp): the working space is the
// config's scene_linear role; read converts colorspace → scene_linear after decoding, the writers
// scene_linear → colorspace before encoding, on the CPU with OCIO's CPU processor.
#pragma once

#include <string>

#include "core/Hash.h"
#include "core/Image.h"
#include "core/Result.h"
#include "graph/NodeType.h"
#include "nodes/color/Ocio.h"

namespace gouache::imageio {

// The processor between `colorspace` and the working space (toWorking: file → working).
Result<color::OCIO::ConstProcessorRcPtr> ioProcessor(const std::string& colorspace, bool toWorking,
                                                     const GraphSettings& settings, const std::string& baseDir);

// Part of the hash of a node with a colorspace: which config, which version of it.
void hashColorConfig(const std::string& colorspace, const GraphSettings& settings, const std::string& baseDir,
                     Hasher& h);

// Converts premultiplied pixels in place (nothing when colorspace is empty).
Status convertColour(ImageD& img, const std::string& colorspace, bool toWorking, const GraphSettings& settings,
                     const std::string& baseDir);

// The same for width × height RGBA floats, `in` to `out` (which may be `in`): converted in double and
// rounded to float once, as a float file stores them.
Status convertColourFloats(const float* in, int width, int height, float* out, const std::string& colorspace,
                           bool toWorking, const GraphSettings& settings, const std::string& baseDir);

}  // namespace gouache::imageio
