// I/O threads for sequence renders: while the GPU works on frame N, a prefetch thread decodes
// the files frame N+1 reads, and writer threads encode and (atomically) write the frames already
// downloaded. The owner lends it to the evaluator (Evaluator::services().lend, or a Loan), and the
// read and write nodes (nodes/imageio/Read.cpp, Write.cpp) use it when one is lent and fall back to synchronous
// I/O otherwise, so single renders, tests and the C++ API are unchanged.
//
// Lifetime rule: queued writes hold views of the graph's node params (ParamSet); the owner must
// call drain() before the graph is changed or destroyed.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "core/Image.h"
#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/Graph.h"

namespace gouache::imageio {

// The file a read or write node uses at settings.frame: its `path` param with frame patterns
// (core/FramePattern.h) expanded, resolved against baseDir.
std::string nodeFilePath(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir);

// What a read node's GPU path uploads: decoded pixels, or — for a file that stores exactly the
// texture's RGBA float rows (an uncompressed float TIFF) — the file's own bytes, mapped, so that
// the upload reads the page cache and no image-sized buffer is touched.
struct ReadPixels {
    ImageF image;   // decoded; empty when `mapped` or `half` is set
    ImageH half;    // a half file's own bits for a half texture (RGBA interleaved)
    ImageU8 bytes;  // an 8-bit file's own bytes (RGBA), decoded on the GPU through `decode`
    const gpu::ByteDecodeTable* decode = nullptr;  // set with `bytes`; shared, lives to process end
    const void* mapped = nullptr;                  // interleaved RGBA float, row 0 at the top, any alignment
    std::shared_ptr<const void> mapping;           // keeps `mapped` valid
    Size size;
};
// Defined in nodes/imageio/Read.cpp; safe on any thread.
Result<ReadPixels> loadReadNode(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir);

struct AsyncIOOptions {
    int readThreads = 1;       // decoders (a single frame's reads all at once: one per file, up to the cores)
    int writeThreads = 1;      // encoders; EXR compression is itself multi-threaded by OpenEXR
    int maxPendingWrites = 3;  // submitWrite blocks beyond this (bounds memory: one image each)
    bool asyncWrites = true;   // false: writes stay synchronous (one frame: nothing to overlap them with)
};

class AsyncIO {
public:
    explicit AsyncIO(AsyncIOOptions options = {});
    ~AsyncIO();  // waits for every queued job
    AsyncIO(const AsyncIO&) = delete;
    AsyncIO& operator=(const AsyncIO&) = delete;

    // Starts decoding, for `settings.frame`, the files of the given read nodes of `graph` whose
    // path has a frame pattern (static reads come from the result cache instead). Entries are
    // keyed by node id and file, so the graph must not change until they are taken.
    // With includeStatic, reads without a frame pattern too (the first frame, before the GPU starts).
    void prefetch(const Graph& graph, const std::vector<int>& readNodes, const GraphSettings& settings,
                  bool includeStatic = false);
    bool asyncWrites() const { return options_.asyncWrites; }
    // The prefetched image for this read (waiting for it if still decoding), or nullopt when it
    // was not prefetched or the file changed (size or mtime) since.
    std::optional<Result<ReadPixels>> takePrefetched(const std::string& nodeId, const ParamSet& params,
                                                     const GraphSettings& settings, const std::string& baseDir);
    // Drops prefetched images of `frame` nobody took (e.g. a read that came from the cache).
    void discardFrame(int frame);

    // Queues an encode + write; blocks while maxPendingWrites are queued. Always Ok: failures
    // are collected and returned by takeWriteErrors()/drain().
    Status submitWrite(std::function<Status()> job);
    // Errors of writes finished so far (cleared by the call).
    std::vector<Error> takeWriteErrors();
    // Waits for every queued write; returns the errors of all writes not yet taken.
    std::vector<Error> drain();

    std::size_t prefetchHits() const { return hits_; }
    std::size_t prefetchMisses() const { return misses_; }

private:
    struct Prefetched {
        int frame = 0;
        std::string stamp;  // size + mtime when the decode started
        bool done = false;
        std::optional<Result<ReadPixels>> result;
    };
    void workerLoop(std::deque<std::function<void()>>& queue, bool& stop);

    AsyncIOOptions options_;
    std::mutex mutex_;
    std::condition_variable cv_;  // any state change
    std::deque<std::function<void()>> readQueue_, writeQueue_;
    bool stop_ = false;
    int pendingWrites_ = 0;
    std::vector<Error> writeErrors_;
    std::map<std::string, Prefetched> prefetched_;  // by read key
    std::size_t hits_ = 0, misses_ = 0;
    std::vector<std::thread> threads_;
};

}  // namespace gouache::imageio
