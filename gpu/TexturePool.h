// Textures keyed by (width, height, format): a released texture waits in a free list and is
// handed out again for the next request of the same key. GL-free: the owner supplies the
// create and destroy functions, so the accounting is testable without a context.
#pragma once

#include <functional>
#include <map>
#include <tuple>
#include <unordered_set>
#include <vector>

#include "gpu/Backend.h"

namespace gouache::gpu {

class TexturePool {
public:
    using Create = std::function<Result<TextureRef>(Size, Format)>;
    using Destroy = std::function<void(TextureRef)>;

    TexturePool(Create create, Destroy destroy) : create_(std::move(create)), destroy_(std::move(destroy)) {}
    ~TexturePool();
    TexturePool(const TexturePool&) = delete;
    TexturePool& operator=(const TexturePool&) = delete;

    Result<TextureRef> acquire(Size size, Format format);
    void release(TextureRef texture);      // releasing an unknown or already released texture is ignored
    void trim(std::size_t keepBytes = 0);  // destroys free textures until at most keepBytes remain
    // Live + free within capBytes where free textures can make room (Backend::setPoolCapacity).
    void setCapacity(std::size_t capBytes) { capacity_ = capBytes; }
    // A texture made outside the pool (an 8-bit one, GlBackend::uploadBytes) counts in the live
    // and peak figures while it lives, so that they say what the GPU holds.
    void countOutside(TextureRef texture);
    void uncountOutside(TextureRef texture);

    std::uint64_t created() const { return created_; }
    int live() const { return int(live_.size()); }
    int peakLive() const { return peakLive_; }
    std::size_t liveBytes() const { return liveBytes_; }
    std::size_t peakLiveBytes() const { return peakLiveBytes_; }
    std::size_t freeBytes() const { return freeBytes_; }
    void resetPeaks() {
        peakLive_ = live();
        peakLiveBytes_ = liveBytes_;
    }

private:
    using Key = std::tuple<int, int, int>;
    Create create_;
    Destroy destroy_;
    std::map<Key, std::vector<TextureRef>> free_;
    std::unordered_set<std::uint32_t> live_;
    std::uint64_t created_ = 0;
    int peakLive_ = 0;
    std::size_t liveBytes_ = 0, peakLiveBytes_ = 0, freeBytes_ = 0;
    std::size_t capacity_ = 0;
};

}  // namespace gouache::gpu
