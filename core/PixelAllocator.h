// Host memory for image pixels. A 2048² RGBA float image is 64 MiB, and touching fresh pages
// costs more than the work done on them (0.5–1 ms per MiB in a VM): this allocator gives large
// buffers transparent huge pages (madvise: first touch of 64 MiB ~9 ms instead of 35–70) and
// keeps a few freed ones for the next image of the same size, so a sequence's frames reuse
// memory that is already mapped. Small buffers come from the ordinary heap.
#pragma once

#include <cstddef>
#include <new>

namespace gouache {

namespace pixelmemory {
void* allocate(std::size_t bytes);
void deallocate(void* p, std::size_t bytes);
// Large mappings the process holds for reuse (bytes), and how many allocations reused one.
std::size_t cachedBytes();
std::size_t reuses();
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
    bool operator==(const PixelAllocator<U>&) const noexcept { return true; }
};

}  // namespace gouache
