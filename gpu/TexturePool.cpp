#include "gpu/TexturePool.h"

#include <algorithm>

namespace gouache::gpu {

TexturePool::~TexturePool() { trim(0); }

Result<TextureRef> TexturePool::acquire(Size size, Format format) {
    Key key{size.width, size.height, int(format)};
    TextureRef t;
    auto it = free_.find(key);
    if (it != free_.end() && !it->second.empty()) {
        t = it->second.back();
        it->second.pop_back();
        freeBytes_ -= t.bytes();
    } else {
        // Over the cap: free textures of other sizes go first, the largest first.
        const std::size_t bytes = std::size_t(size.width) * std::size_t(size.height) * bytesPerPixel(format);
        while (capacity_ && freeBytes_ && liveBytes_ + freeBytes_ + bytes > capacity_) {
            auto largest = free_.end();
            for (auto f = free_.begin(); f != free_.end(); ++f)
                if (!f->second.empty() &&
                    (largest == free_.end() || f->second.back().bytes() > largest->second.back().bytes()))
                    largest = f;
            freeBytes_ -= largest->second.back().bytes();
            destroy_(largest->second.back());
            largest->second.pop_back();
        }
        auto r = create_(size, format);
        if (!r.ok()) return r;
        t = *r;
        ++created_;
    }
    live_.insert(t.id);
    liveBytes_ += t.bytes();
    peakLive_ = std::max(peakLive_, live());
    peakLiveBytes_ = std::max(peakLiveBytes_, liveBytes_);
    return t;
}

void TexturePool::release(TextureRef t) {
    if (!live_.erase(t.id)) return;
    liveBytes_ -= t.bytes();
    free_[Key{t.size.width, t.size.height, int(t.format)}].push_back(t);
    freeBytes_ += t.bytes();
}

void TexturePool::countOutside(TextureRef t) {
    if (!live_.insert(t.id).second) return;
    liveBytes_ += t.bytes();
    peakLive_ = std::max(peakLive_, live());
    peakLiveBytes_ = std::max(peakLiveBytes_, liveBytes_);
}

void TexturePool::uncountOutside(TextureRef t) {
    if (live_.erase(t.id)) liveBytes_ -= t.bytes();
}

void TexturePool::trim(std::size_t keepBytes) {
    for (auto& [key, list] : free_) {
        while (!list.empty() && freeBytes_ > keepBytes) {
            freeBytes_ -= list.back().bytes();
            destroy_(list.back());
            list.pop_back();
        }
    }
}

}  // namespace gouache::gpu
