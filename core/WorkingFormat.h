// The working format: every intermediate value of a graph is RGBA in one of these. It is a
// property of the graph (settings.working_format, `--format`), so it lives here, below the GPU
// layer that allocates textures in it (gpu::Format is this type).
#pragma once

#include <cstddef>
#include <string>

#include "core/Result.h"

namespace gouache {

enum class WorkingFormat { RGBA16F, RGBA32F };

const char* formatName(WorkingFormat f);                  // "half" / "float"
std::size_t bytesPerPixel(WorkingFormat f);               // 8 / 16
Result<WorkingFormat> parseFormat(const std::string& s);  // accepts half|float|rgba16f|rgba32f

}  // namespace gouache
