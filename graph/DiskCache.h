// An optional persistent result cache on disk, shared between processes: EXR files named
//     <value hash, 16 hex digits>-<half|float>-v<engine version>.exr
// so that a second process rendering the same static branches reads them back instead of
// computing them (`gouache render --disk-cache DIR`, or $GOUACHE_DISK_CACHE).
//
// Exactness: a file holds the value in the working format's own precision (float EXR for RGBA32F,
// half EXR for RGBA16F, lossless zip compression), so the readback is bit-identical to what the
// GPU produced. The content hash already covers the type, version, params, sizes, inputs and
// working format; the format and engine version are in the name as well, so another build or
// format never hits, and the header repeats hash, format and version as a check.
//
// Safety: files are written to a temporary name in the folder and renamed into place (atomic on
// POSIX), so concurrent processes never see half a file; two processes storing the same value
// both write complete files and the last rename wins. A file that cannot be used (truncated,
// corrupt, wrong header or size) is ignored with a warning and the value is recomputed and
// stored again; it is never a crash or a wrong image.
//
// Budget: with a size budget, storing prunes the oldest files (by modification time; a hit
// touches its file) until the folder's cache files fit.
//
// Policy (which values are stored: diskCacheWorthy): values that are worth keeping across
// processes — made by a node that is not time-dependent (Plan::timeDependent: the same on every
// frame), that reads at least one input (leaves are a file read or one generator pass, no dearer
// than reading the cache file back), computed over their whole extent (not a region of interest
// part), and not a fused link (never in memory). Sinks make no values.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/Image.h"
#include "core/Result.h"
#include "gpu/Backend.h"
#include "graph/Graph.h"
#include "graph/Plan.h"

namespace gouache {

class DiskCache {
public:
    // Creates the folder when missing. budgetBytes 0: no limit. Errors are ErrorKind::Usage.
    static Result<std::unique_ptr<DiskCache>> open(const std::string& dir, std::size_t budgetBytes = 0);

    const std::string& dir() const { return dir_; }
    std::size_t budget() const { return budget_; }

    // "<dir>/<hash>-<half|float>-v<version>.exr"
    std::string fileFor(std::uint64_t hash, gpu::Format format) const;
    bool has(std::uint64_t hash, gpu::Format format) const;  // a file of that name exists (and is not known bad)
    // The stored value, checked (header hash, format, version, 4 channels, pixel type and, when
    // given, the size); nothing when absent; a warning and nothing when unusable.
    std::optional<ImageF> load(std::uint64_t hash, gpu::Format format, std::optional<Size> size = std::nullopt);
    // Writes the value atomically, then prunes to the budget. A failure is a warning (the cache
    // is an optimisation), returned too.
    Status store(std::uint64_t hash, gpu::Format format, const ImageF& image);
    // Removes the oldest cache files until the folder's cache files take at most `bytes`.
    void pruneTo(std::size_t bytes);
    // Total size of the cache files in the folder.
    std::size_t bytesOnDisk() const;

    // Warnings go to the sink (default: stderr, "gouache: warning: ...") and are kept for
    // takeWarnings() (tests).
    void setWarningSink(std::function<void(const std::string&)> sink) { sink_ = std::move(sink); }
    std::vector<std::string> takeWarnings();

    struct Stats {
        int hits = 0;      // values read back
        int stores = 0;    // values written
        int rejected = 0;  // unusable files ignored
    };
    const Stats& stats() const { return stats_; }

private:
    DiskCache(std::string dir, std::size_t budget) : dir_(std::move(dir)), budget_(budget) {}
    void warn(const std::string& message);

    std::string dir_;
    std::size_t budget_;
    std::set<std::string> bad_;  // files found unusable in this process (until stored again)
    std::function<void(const std::string&)> sink_;
    std::vector<std::string> warnings_;
    Stats stats_;
};

// Whether the evaluator stores this computed value (the policy above). `step` made it.
bool diskCacheWorthy(const Graph& graph, const Plan& plan, const PlanStep& step, const ValueInfo& value);

}  // namespace gouache
