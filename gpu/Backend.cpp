#include "gpu/Backend.h"

namespace gouache::gpu {

const char* formatName(Format f) { return f == Format::RGBA16F ? "half" : "float"; }

std::size_t bytesPerPixel(Format f) { return f == Format::RGBA16F ? 8 : 16; }

Result<Format> parseFormat(const std::string& s) {
    if (s == "half" || s == "rgba16f" || s == "RGBA16F") return Format::RGBA16F;
    if (s == "float" || s == "rgba32f" || s == "RGBA32F") return Format::RGBA32F;
    return Error(ErrorKind::Usage, "working format must be 'half' or 'float', found '" + s + "'");
}

}  // namespace gouache::gpu

namespace gouache::gpu {

Status Backend::downloadRows(TextureRef source, float* rgba, const std::function<void(int)>& rowsDone) {
    auto img = download(source);
    if (!img.ok()) return img.error();
    std::memcpy(rgba, img->pixels.data(), img->pixels.size() * sizeof(float));
    if (rowsDone) rowsDone(source.size.height);
    return {};
}

}  // namespace gouache::gpu
