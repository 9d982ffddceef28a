// Host memory for image pixels. A 2048² RGBA float image is 64 MiB, and touching fresh pages
// costs more than the work done on them (0.5–1 ms per MiB in a VM). By default pixels come from
// the heap, which cli::tuneAllocatorForFrames keeps from trimming or mapping large blocks, so
// freed images are reused by the next ones (a sequence's frames, a readback after uploads), and
// prefault() can fault memory in ahead of need on an idle core. With $GOUACHE_HUGE_PAGES=1 large
// buffers are mapped with transparent huge pages instead, a few freed ones kept for reuse (see
// core/Phases.h for when that pays).
#pragma once

#include <atomic>
#include <cstddef>
#include <new>
#include <thread>
#include <utility>

namespace gouache {

namespace pixelmemory {
void* allocate(std::size_t bytes);
void deallocate(void* p, std::size_t bytes);
// Grows the heap by `bytes` and touches every page on a thread of its own; finish() helps with
// what is left, waits, and frees it again: the process's next large allocations (pixels, a
// software rasteriser's textures) then land on faulted-in memory.
class Prefault {
public:
    explicit Prefault(std::size_t bytes);
    ~Prefault();
    void finish();
    Prefault(const Prefault&) = delete;
    Prefault& operator=(const Prefault&) = delete;

private:
    void work();
    std::size_t bytes_;
    char* block_ = nullptr;
    std::atomic<std::size_t> next_{0};
    std::thread thread_;
};
}  // namespace pixelmemory

template <class T>
struct PixelAllocator {
    using value_type = T;
    PixelAllocator() = default;
    template <class U>
    PixelAllocator(const PixelAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) { return static_cast<T*>(pixelmemory::allocate(n * sizeof(T))); }
    void deallocate(T* p, std::size_t n) noexcept { pixelmemory::deallocate(p, n * sizeof(T)); }
    template <class U>
    bool operator==(const PixelAllocator<U>&) const noexcept {
        return true;
    }
    // Construction without a value leaves a pixel uninitialised (Image's NoInit constructor, for
    // buffers that are overwritten whole: zeroing 64 MiB first costs ~10 ms); with a value, as
    // std::allocator constructs.
    template <class U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;
    }
    template <class U, class... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

}  // namespace gouache
