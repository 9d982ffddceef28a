// Work spread over the cores by the codecs (EXR chunks, TIFF strips).
#pragma once

#include <algorithm>
#include <functional>
#include <thread>
#include <vector>

namespace gouache::imagefile {

// Runs `work` (which takes chunks from a shared counter until none is left) on the calling thread
// and on up to one more thread per core, no more threads than there are chunks.
template <class Work>
void onEveryCore(int chunks, Work& work) {
    const int threads = std::clamp(int(std::thread::hardware_concurrency()), 1, std::max(1, chunks));
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(std::ref(work));
    work();
    for (auto& t : pool) t.join();
}

}  // namespace gouache::imagefile
