#include "core/HostMemory.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace gouache {

namespace {

// The first number after `key` at the start of a line of `path` ("MemAvailable:", "inactive_file").
bool readKeyed(const std::string& path, const std::string& key, unsigned long long& value) {
    std::ifstream in(path);
    std::string line;
    while (std::getline(in, line))
        if (line.compare(0, key.size(), key) == 0 && line.size() > key.size() &&
            (line[key.size()] == ' ' || line[key.size()] == '\t' || line[key.size()] == ':')) {
            std::istringstream rest(line.substr(key.size() + 1));
            if (rest >> value) return true;
        }
    return false;
}

// A file holding one number, or "max" (no limit: false).
bool readNumber(const std::string& path, unsigned long long& value) {
    std::ifstream in(path);
    std::string word;
    if (!(in >> word) || word == "max") return false;
    try {
        std::size_t used = 0;
        value = std::stoull(word, &used);
        return used == word.size();
    } catch (...) {
        return false;
    }
}

std::string gib(unsigned long long bytes) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f GiB", double(bytes) / double(1ull << 30));
    return buf;
}

struct CgroupFiles {
    const char* limit;
    const char* usage;
    const char* inactive;  // in memory.stat
};

// The tightest limit − usage over `mount`/`path` and its ancestors within the mount.
void boundByCgroup(const std::string& mount, const std::string& path, const CgroupFiles& files, AvailableMemory& m) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (!fs::is_directory(mount, ec)) return;
    fs::path dir = fs::path(mount) / fs::path(path).relative_path();
    const fs::path top = fs::path(mount).lexically_normal();
    while (true) {
        unsigned long long limit = 0, usage = 0, inactive = 0;
        // v1 writes "no limit" as LONG_MAX rounded down to a page.
        if (readNumber((dir / files.limit).string(), limit) && limit < (1ull << 62) &&
            readNumber((dir / files.usage).string(), usage)) {
            readKeyed((dir / "memory.stat").string(), files.inactive, inactive);
            const unsigned long long used = usage > inactive ? usage - inactive : 0;
            const std::size_t left = limit > used ? std::size_t(limit - used) : 0;
            if (!m.known || left < m.availableBytes) {
                m.known = true;
                m.availableBytes = left;
                const std::string rel = dir.lexically_normal().lexically_relative(top).generic_string();
                m.source = "the memory cgroup /" + (rel == "." ? std::string() : rel) + " (limit " + gib(limit) + ")";
            }
        }
        if (dir.lexically_normal() == top || !dir.has_parent_path()) break;
        const fs::path parent = dir.parent_path();
        if (parent.lexically_normal().string().size() < top.string().size()) break;
        dir = parent;
    }
}

}  // namespace

AvailableMemory hostMemoryAvailable(const std::string& root) {
    AvailableMemory m;
    unsigned long long kib = 0;
    if (readKeyed(root + "/proc/meminfo", "MemAvailable", kib)) {
        m.known = true;
        m.availableBytes = std::size_t(kib) * 1024;
        m.source = "the host's available memory";
    }
    std::ifstream cg(root + "/proc/self/cgroup");
    std::string line;
    while (std::getline(cg, line)) {
        // "0::/path" (v2) or "4:memory:/path" (v1; controllers may be listed together: "4:cpu,memory:/p").
        const std::size_t a = line.find(':'), b = a == std::string::npos ? a : line.find(':', a + 1);
        if (b == std::string::npos) continue;
        const std::string controllers = line.substr(a + 1, b - a - 1), path = line.substr(b + 1);
        if (controllers.empty() && line.compare(0, a, "0") == 0) {
            boundByCgroup(root + "/sys/fs/cgroup", path, {"memory.max", "memory.current", "inactive_file"}, m);
        } else {
            std::istringstream list(controllers);
            std::string c;
            while (std::getline(list, c, ','))
                if (c == "memory")
                    boundByCgroup(root + "/sys/fs/cgroup/memory", path,
                                  {"memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file"}, m);
        }
    }
    return m;
}

}  // namespace gouache
