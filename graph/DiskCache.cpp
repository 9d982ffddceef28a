#include "graph/DiskCache.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <system_error>

#include "core/AtomicFile.h"
#include "core/DateStamp.h"
#include "core/Hash.h"
#include "core/ImageFile.h"
#include "core/Phases.h"

#ifndef GOUACHE_VERSION
#define GOUACHE_VERSION "unknown"
#endif

namespace gouache {

namespace fs = std::filesystem;

namespace {

const char* formatTag(gpu::Format f) { return f == gpu::Format::RGBA16F ? "half" : "float"; }

// Only files of our naming scheme are ever pruned: "<16 hex>-<half|float>-v<...>.exr".
bool isCacheFileName(const std::string& name) {
    if (name.size() < 16 + 1 + 4 + 2 + 4 || name.front() == '.') return false;
    for (int i = 0; i < 16; ++i)
        if (!std::isxdigit(static_cast<unsigned char>(name[i]))) return false;
    if (name[16] != '-') return false;
    const std::string rest = name.substr(17);
    if (rest.rfind("half-v", 0) != 0 && rest.rfind("float-v", 0) != 0) return false;
    return name.size() > 4 && name.compare(name.size() - 4, 4, ".exr") == 0;
}

std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

}  // namespace

Result<std::unique_ptr<DiskCache>> DiskCache::open(const std::string& dir, std::size_t budgetBytes) {
    if (dir.empty()) return Error(ErrorKind::Usage, "disk cache: the folder name is empty");
    std::error_code ec;
    fs::path p = fs::absolute(dir, ec);
    if (ec) return Error(ErrorKind::Usage, "disk cache: " + dir + ": " + ec.message());
    if (fs::exists(p, ec) && !fs::is_directory(p, ec))
        return Error(ErrorKind::Usage, "disk cache: " + p.string() + " exists and is not a folder");
    fs::create_directories(p, ec);
    if (ec) return Error(ErrorKind::Usage, "disk cache: cannot create " + p.string() + ": " + ec.message());
    return std::unique_ptr<DiskCache>(new DiskCache(p.string(), budgetBytes));
}

std::string DiskCache::fileFor(std::uint64_t hash, gpu::Format format) const {
    return (fs::path(dir_) / (hashToHex(hash) + "-" + formatTag(format) + "-v" + GOUACHE_VERSION + ".exr")).string();
}

bool DiskCache::has(std::uint64_t hash, gpu::Format format) const {
    const std::string f = fileFor(hash, format);
    if (bad_.count(f)) return false;
    std::error_code ec;
    return fs::is_regular_file(f, ec);
}

void DiskCache::warn(const std::string& message) {
    warnings_.push_back(message);
    if (sink_) sink_(message);
    else std::fprintf(stderr, "gouache: warning: %s\n", message.c_str());
}

std::vector<std::string> DiskCache::takeWarnings() {
    std::vector<std::string> w;
    w.swap(warnings_);
    return w;
}

std::optional<ImageF> DiskCache::load(std::uint64_t hash, gpu::Format format, std::optional<Size> size) {
    const std::string file = fileFor(hash, format);
    if (bad_.count(file)) return std::nullopt;
    std::error_code ec;
    if (!fs::is_regular_file(file, ec)) return std::nullopt;
    auto reject = [&](const std::string& why) -> std::optional<ImageF> {
        bad_.insert(file);
        ++stats_.rejected;
        warn("disk cache: ignoring " + file + ": " + oneLine(why) + "; the value is recomputed");
        return std::nullopt;
    };
    PhaseScope phase(Phase::Decode);
    using imagefile::PixelType;
    std::string err;
    auto in = imagefile::exrCodec().open(file, err);
    if (!in) return reject(err);
    const imagefile::ImagePart spec = in->parts().front();
    const PixelType want = format == gpu::Format::RGBA16F ? PixelType::Half : PixelType::Float;
    if (spec.attribute("gouache/cache_hash") != hashToHex(hash))
        return reject("its header names another value (gouache/cache_hash '" + spec.attribute("gouache/cache_hash") +
                      "')");
    if (spec.attribute("gouache/version") != GOUACHE_VERSION) return reject("written by another engine version");
    if (in->parts().size() != 1 || spec.channels.size() != 4 || spec.mixedTypes() || spec.type != want || spec.deep ||
        spec.depth > 1 || spec.channels != std::vector<std::string>{"R", "G", "B", "A"})
        return reject("not a 4-channel " + std::string(formatTag(format)) + " image");
    if (spec.width <= 0 || spec.height <= 0 || (size && !(*size == Size{spec.width, spec.height})))
        return reject("its size " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                      " is not the value's");
    ImageF img(spec.width, spec.height);
    if (!in->read(0, 0, 4, PixelType::Float, img.pixels.data())) return reject(in->error());
    in.reset();
    // A hit makes the file young again, so pruning drops what has not been used for longest.
    fs::last_write_time(file, fs::file_time_type::clock::now(), ec);
    ++stats_.hits;
    return img;
}

Status DiskCache::store(std::uint64_t hash, gpu::Format format, const ImageF& image) {
    const std::string file = fileFor(hash, format);
    auto fail = [&](const std::string& tmp, const std::string& why) -> Status {
        if (!tmp.empty()) discardTemporary(tmp);
        std::string msg = "disk cache: cannot store " + file + ": " + oneLine(why);
        warn(msg);
        return Error(ErrorKind::Write, msg);
    };
    const std::string tmp = temporaryPathFor(file);
    PhaseScope phase(Phase::Encode);
    imagefile::ImagePart spec;
    spec.width = image.width;
    spec.height = image.height;
    spec.type = format == gpu::Format::RGBA16F ? imagefile::PixelType::Half : imagefile::PixelType::Float;
    spec.channels = {"R", "G", "B", "A"};
    spec.channelTypes.assign(4, spec.type);
    spec.alpha = 3;
    spec.compression = "zip";  // lossless
    spec.attributes = {{"gouache/cache_hash", hashToHex(hash)},
                       {"gouache/version", GOUACHE_VERSION},
                       {"gouache/format", formatTag(format)},
                       {"Software", "Gouache " GOUACHE_VERSION " disk cache"},
                       {"DateTime", headerDateTime()}};  // deterministic bytes (core/DateStamp.h)
    std::string err;
    if (!imagefile::exrCodec().write(tmp, {spec}, {image.pixels.data()}, err)) return fail(tmp, err);
    if (Status st = commitTemporary(tmp, file); !st.ok()) return fail("", st.error().message);
    bad_.erase(file);
    ++stats_.stores;
    if (budget_ > 0) pruneTo(budget_);
    return {};
}

std::size_t DiskCache::bytesOnDisk() const {
    std::size_t total = 0;
    std::error_code ec;
    for (fs::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
        if (!isCacheFileName(it->path().filename().string())) continue;
        std::error_code e2;
        auto sz = it->file_size(e2);
        if (!e2) total += std::size_t(sz);
    }
    return total;
}

void DiskCache::pruneTo(std::size_t bytes) {
    struct Entry {
        fs::path path;
        fs::file_time_type mtime;
        std::size_t size;
    };
    std::vector<Entry> entries;
    std::size_t total = 0;
    std::error_code ec;
    for (fs::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
        if (!isCacheFileName(it->path().filename().string())) continue;
        std::error_code e2;
        Entry e{it->path(), it->last_write_time(e2), 0};
        auto sz = it->file_size(e2);
        if (e2) continue;  // vanished (another process pruned it)
        e.size = std::size_t(sz);
        total += e.size;
        entries.push_back(std::move(e));
    }
    std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.mtime < b.mtime; });
    for (const auto& e : entries) {
        if (total <= bytes) break;
        std::error_code e2;
        fs::remove(e.path, e2);  // another process may have removed it already: fine
        total -= e.size;
    }
}

bool diskCacheWorthy(const Graph& graph, const Plan& plan, const PlanStep& step, const ValueInfo& value) {
    const Node& node = graph.nodes().at(std::size_t(step.node));
    if (node.type->isSink()) return false;
    if (step.outsideRegion || value.fused) return false;
    if (!value.region.empty() && !(value.region == Rect::of(value.size))) return false;  // a part only
    if (std::size_t(step.node) < plan.timeDependent.size() && plan.timeDependent[std::size_t(step.node)]) return false;
    bool readsInput = false;
    for (const auto& in : step.inputs) readsInput = readsInput || in.has_value();
    return readsInput;
}

}  // namespace gouache
