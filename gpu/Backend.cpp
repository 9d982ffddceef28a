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

Status Backend::downloadRows(TextureRef source, float* dst, int channels, const std::function<void(int)>& rowsDone) {
    if (channels != 1 && channels != 3 && channels != 4)
        return Error(ErrorKind::Internal, "downloadRows: channels must be 1, 3 or 4, not " + std::to_string(channels));
    auto img = download(source);
    if (!img.ok()) return img.error();
    const std::size_t n = std::size_t(img->width) * std::size_t(img->height);
    for (std::size_t p = 0; p < n; ++p)
        for (int c = 0; c < channels; ++c) dst[p * std::size_t(channels) + std::size_t(c)] = img->pixels[p * 4 + std::size_t(c)];
    if (rowsDone) rowsDone(source.size.height);
    return {};
}

}  // namespace gouache::gpu
