#include "nodes/imageio/AsyncIO.h"

#include <algorithm>
#include <atomic>
#include <filesystem>

#include "core/FramePattern.h"
#include "core/Phases.h"

namespace gouache::imageio {

namespace fs = std::filesystem;

namespace {

// Size and mtime: a file rewritten between prefetch and use is decoded again.
std::string fileStamp(const std::string& path) {
    std::error_code ec;
    auto size = fs::file_size(path, ec);
    if (ec) return "missing";
    auto mtime = fs::last_write_time(path, ec);
    return std::to_string(size) + "@" + (ec ? std::string("?") : std::to_string(mtime.time_since_epoch().count()));
}

std::string readKey(const std::string& nodeId, const std::string& path) { return nodeId + '\n' + path; }

}  // namespace

std::string nodeFilePath(const ParamSet& params, const GraphSettings& settings, const std::string& baseDir) {
    return resolvePath(baseDir, expandFramePattern(params.getString("path"), settings.frame));
}

AsyncIO::AsyncIO(AsyncIOOptions options) : options_(options) {
    if (options_.writeThreads < 1) options_.writeThreads = 1;
    if (options_.maxPendingWrites < 1) options_.maxPendingWrites = 1;
    for (int i = 0; i < std::max(1, options_.readThreads); ++i)
        threads_.emplace_back([this] { workerLoop(readQueue_, stop_); });
    for (int i = 0; i < options_.writeThreads; ++i) threads_.emplace_back([this] { workerLoop(writeQueue_, stop_); });
}

AsyncIO::~AsyncIO() {
    {
        std::unique_lock lock(mutex_);
        // Finish what was queued: a write the user was promised must not be dropped.
        cv_.wait(lock, [&] { return readQueue_.empty() && writeQueue_.empty() && pendingWrites_ == 0; });
        stop_ = true;
    }
    cv_.notify_all();
    for (auto& t : threads_) t.join();
}

void AsyncIO::workerLoop(std::deque<std::function<void()>>& queue, bool& stop) {
    std::unique_lock lock(mutex_);
    while (true) {
        cv_.wait(lock, [&] { return stop || !queue.empty(); });
        if (queue.empty()) return;  // stop requested and nothing left
        auto job = std::move(queue.front());
        queue.pop_front();
        lock.unlock();
        job();
        lock.lock();
        cv_.notify_all();
    }
}

void AsyncIO::prefetch(const Graph& graph, const std::vector<int>& readNodes, const GraphSettings& settings,
                       bool includeStatic) {
    for (int index : readNodes) {
        const Node& node = graph.nodes().at(std::size_t(index));
        if (node.type->name != "read") continue;
        ParamSet ps = node.paramSet(settings.frame);
        if (!includeStatic && !hasFramePattern(ps.getString("path"))) continue;
        std::string path = nodeFilePath(ps, settings, graph.baseDir());
        std::string key = readKey(node.id, path);
        std::string stamp = fileStamp(path);
        std::unique_lock lock(mutex_);
        if (prefetched_.count(key)) continue;
        prefetched_[key] = Prefetched{settings.frame, stamp, false, std::nullopt};
        std::string baseDir = graph.baseDir();
        readQueue_.push_back([this, ps, settings, baseDir, key] {
            auto img = loadReadNode(ps, settings, baseDir);
            std::lock_guard g(mutex_);
            auto it = prefetched_.find(key);
            if (it == prefetched_.end()) return;  // discarded meanwhile
            it->second.result.emplace(std::move(img));
            it->second.done = true;
        });
        lock.unlock();
        cv_.notify_all();
    }
}

std::optional<Result<ReadPixels>> AsyncIO::takePrefetched(const std::string& nodeId, const ParamSet& params,
                                                          const GraphSettings& settings, const std::string& baseDir) {
    std::string path = nodeFilePath(params, settings, baseDir);
    std::string key = readKey(nodeId, path);
    std::unique_lock lock(mutex_);
    auto it = prefetched_.find(key);
    if (it == prefetched_.end()) {
        ++misses_;
        return std::nullopt;
    }
    {
        PhaseScope waiting(Phase::Decode);  // the decode this thread waits for is its time too
        cv_.wait(lock, [&] { return it->second.done; });
    }
    Prefetched entry = std::move(it->second);
    prefetched_.erase(it);
    lock.unlock();
    if (entry.stamp != fileStamp(path)) {
        std::lock_guard g(mutex_);
        ++misses_;
        return std::nullopt;
    }
    std::lock_guard g(mutex_);
    ++hits_;
    return std::move(entry.result);
}

void AsyncIO::discardFrame(int frame) {
    std::unique_lock lock(mutex_);
    // A decode still running finds its entry gone and drops the image.
    std::erase_if(prefetched_, [&](const auto& kv) { return kv.second.frame == frame; });
}

Status AsyncIO::submitWrite(std::function<Status()> job) {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return pendingWrites_ < options_.maxPendingWrites; });
    ++pendingWrites_;
    writeQueue_.push_back([this, job = std::move(job)] {
        Status st = job();
        std::lock_guard g(mutex_);
        if (!st.ok()) writeErrors_.push_back(st.error());
        --pendingWrites_;
    });
    lock.unlock();
    cv_.notify_all();
    return {};
}

std::vector<Error> AsyncIO::takeWriteErrors() {
    std::lock_guard g(mutex_);
    return std::exchange(writeErrors_, {});
}

std::vector<Error> AsyncIO::drain() {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return writeQueue_.empty() && pendingWrites_ == 0; });
    return std::exchange(writeErrors_, {});
}

}  // namespace gouache::imageio
