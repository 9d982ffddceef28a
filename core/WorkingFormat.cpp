#include "core/WorkingFormat.h"

namespace gouache {

const char* formatName(WorkingFormat f) { return f == WorkingFormat::RGBA16F ? "half" : "float"; }

std::size_t bytesPerPixel(WorkingFormat f) { return f == WorkingFormat::RGBA16F ? 8 : 16; }

Result<WorkingFormat> parseFormat(const std::string& s) {
    if (s == "half" || s == "rgba16f" || s == "RGBA16F") return WorkingFormat::RGBA16F;
    if (s == "float" || s == "rgba32f" || s == "RGBA32F") return WorkingFormat::RGBA32F;
    return Error(ErrorKind::Usage, "working format must be 'half' or 'float', found '" + s + "'");
}

}  // namespace gouache
