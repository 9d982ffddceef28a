#include "gpu/NullBackend.h"

#include <algorithm>

namespace gouache::gpu {

Result<TextureRef> NullBackend::acquireTexture(Size size, Format format) {
    TextureRef t;
    auto it = std::find_if(free_.begin(), free_.end(),
                           [&](const TextureRef& f) { return f.size == size && f.format == format; });
    if (it != free_.end()) {
        t = *it;
        free_.erase(it);
    } else {
        t = {next_++, size, format, nullptr, {}};
        ++stats_.texturesCreated;
    }
    ++stats_.liveTextures;
    stats_.liveBytes += t.bytes();
    stats_.peakLiveTextures = std::max(stats_.peakLiveTextures, stats_.liveTextures);
    stats_.peakLiveBytes = std::max(stats_.peakLiveBytes, stats_.liveBytes);
    return t;
}

void NullBackend::releaseTexture(TextureRef texture) {
    texture = texture.allocated();
    --stats_.liveTextures;
    stats_.liveBytes -= texture.bytes();
    free_.push_back(texture);
}

}  // namespace gouache::gpu
