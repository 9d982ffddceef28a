#include "core/PixelAllocator.h"

#include <sys/mman.h>

#include <algorithm>
#include <cstdlib>
#include <mutex>
#include <vector>

namespace gouache::pixelmemory {

namespace {

constexpr std::size_t kLarge = std::size_t(2) << 20;         // from here on: mapped, huge pages
constexpr std::size_t kCacheLimit = std::size_t(512) << 20;  // freed mappings kept for reuse, in all
constexpr std::size_t kCacheEntries = 8;

struct Cache {
    std::mutex mutex;
    std::vector<std::pair<void*, std::size_t>> free;  // mapping, its length
    std::size_t bytes = 0;
};

Cache& cache() {
    static Cache* c = new Cache;  // never destroyed: images may outlive static destructors
    return *c;
}

// $GOUACHE_HUGE_PAGES=1 (see core/Phases.h for why it is off by default).
bool hugePages() {
    static const bool on = [] {
        const char* v = std::getenv("GOUACHE_HUGE_PAGES");
        return v && v[0] == '1' && v[1] == 0;
    }();
    return on;
}

std::size_t mappedLength(std::size_t bytes) {
    constexpr std::size_t page = std::size_t(2) << 20;
    return (bytes + page - 1) / page * page;
}

}  // namespace

void* allocate(std::size_t bytes) {
    if (bytes < kLarge || !hugePages()) {
        void* p = std::malloc(bytes ? bytes : 1);
        if (!p) throw std::bad_alloc();
        return p;
    }
    const std::size_t len = mappedLength(bytes);
    std::vector<std::pair<void*, std::size_t>> stale;
    {
        Cache& c = cache();
        std::lock_guard lock(c.mutex);
        for (std::size_t i = 0; i < c.free.size(); ++i)
            if (c.free[i].second == len) {
                void* p = c.free[i].first;
                c.free.erase(c.free.begin() + std::ptrdiff_t(i));
                c.bytes -= len;
                return p;
            }
        // Sizes nobody asks for now: give them back rather than grow the process.
        stale.swap(c.free);
        c.bytes = 0;
    }
    for (auto [q, n] : stale) munmap(q, n);
    void* p = mmap(nullptr, len, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
    madvise(p, len, MADV_HUGEPAGE);  // advice only: without THP this is ordinary memory
#endif
    return p;
}

void deallocate(void* p, std::size_t bytes) {
    if (!p) return;
    if (bytes < kLarge || !hugePages()) {
        std::free(p);
        return;
    }
    const std::size_t len = mappedLength(bytes);
    {
        Cache& c = cache();
        std::lock_guard lock(c.mutex);
        if (c.free.size() < kCacheEntries && c.bytes + len <= kCacheLimit) {
            c.free.emplace_back(p, len);
            c.bytes += len;
            return;
        }
    }
    munmap(p, len);
}

Prefault::Prefault(std::size_t bytes) : bytes_(bytes) {
    if (bytes_ == 0) return;
    // From the heap, so that the memory stays in it when freed (cli::tuneAllocatorForFrames keeps
    // glibc from trimming or mapping large blocks) and the next large allocations, the driver's
    // included, find it faulted in.
    block_ = static_cast<char*>(std::malloc(bytes_));
    if (!block_) return;
    thread_ = std::thread([this] { work(); });
}

void Prefault::work() {
    constexpr std::size_t kChunk = std::size_t(4) << 20;
    const std::size_t chunks = (bytes_ + kChunk - 1) / kChunk;
    for (std::size_t c = next_.fetch_add(1); c < chunks; c = next_.fetch_add(1)) {
        volatile char* p = block_ + c * kChunk;
        const std::size_t n = std::min(kChunk, bytes_ - c * kChunk);
        for (std::size_t i = 0; i < n; i += 4096) p[i] = 0;
    }
}

void Prefault::finish() {
    if (!block_) return;
    work();  // the calling thread takes what is left, beside the worker
    if (thread_.joinable()) thread_.join();
    std::free(block_);
    block_ = nullptr;
}

Prefault::~Prefault() { finish(); }

}  // namespace gouache::pixelmemory
