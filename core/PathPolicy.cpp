#include "core/PathPolicy.h"

#include <algorithm>

#include <filesystem>
#include <system_error>

namespace gouache {

namespace fs = std::filesystem;

std::string resolvedForPolicy(const std::string& path) {
    std::error_code ec;
    fs::path abs = fs::absolute(fs::path(path), ec);
    if (ec) return {};
    fs::path resolved = fs::weakly_canonical(abs, ec);
    if (ec) return {};
    return resolved.lexically_normal().string();
}

namespace {

bool inside(const std::string& resolved, const std::string& dir) {
    if (resolved == dir) return true;
    const std::string prefix = dir.back() == '/' ? dir : dir + "/";
    return resolved.compare(0, prefix.size(), prefix) == 0;
}

std::string list(const std::vector<std::string>& dirs) {
    std::string s;
    for (const auto& d : dirs) s += (s.empty() ? "" : ", ") + d;
    return s;
}

std::optional<std::string> refuse(const std::string& path, const std::vector<std::string>& dirs,
                                  const std::vector<std::string>& files, const char* what, const char* option) {
    const std::string resolved = resolvedForPolicy(path);
    if (!resolved.empty()) {
        for (const auto& d : dirs)
            if (inside(resolved, d)) return std::nullopt;
        for (const auto& f : files)
            if (resolved == f) return std::nullopt;
    }
    std::string where = resolved.empty()   ? "cannot be resolved"
                        : resolved == path ? "is"
                                           : "resolves to " + resolved + ",";
    if (dirs.empty()) return path + ": " + what + " is not allowed in this run (no " + option + " folder given)";
    return printable(path) + " " + where + " outside the folders this run may " + what + " (" + option + " " +
           list(dirs) + ")";
}

}  // namespace

Result<PathPolicy> PathPolicy::make(const std::vector<std::string>& readDirs,
                                    const std::vector<std::string>& writeDirs) {
    PathPolicy p;
    for (const auto* dirs : {&readDirs, &writeDirs})
        for (const std::string& d : *dirs) {
            const char* option = dirs == &readDirs ? "--allow-read" : "--allow-write";
            std::error_code ec;
            if (d.empty()) return Error(ErrorKind::Usage, std::string(option) + ": the folder is empty");
            if (!fs::is_directory(d, ec))
                return Error(ErrorKind::Usage, std::string(option) + " " + d + ": not an existing folder");
            fs::path c = fs::canonical(d, ec);
            if (ec) return Error(ErrorKind::Usage, std::string(option) + " " + d + ": " + ec.message());
            (dirs == &readDirs ? p.readDirs_ : p.writeDirs_).push_back(c.string());
        }
    return p;
}

std::optional<std::string> PathPolicy::refuseRead(const std::string& path) const {
    // What may be written may be read (a sequence reading an earlier step's output).
    std::vector<std::string> dirs = readDirs_;
    dirs.insert(dirs.end(), writeDirs_.begin(), writeDirs_.end());
    std::vector<std::string> files = readFiles_;
    files.insert(files.end(), writeFiles_.begin(), writeFiles_.end());
    return refuse(path, dirs, files, "read", "--allow-read/--allow-write");
}

std::optional<std::string> PathPolicy::refuseWrite(const std::string& path) const {
    return refuse(path, writeDirs_, writeFiles_, "write", "--allow-write");
}

void PathPolicy::allowFile(const std::string& path, bool write) {
    const std::string resolved = resolvedForPolicy(path);
    if (!resolved.empty()) (write ? writeFiles_ : readFiles_).push_back(resolved);
}

bool PathPolicy::namedByOperator(const std::string& path) const {
    const std::string resolved = resolvedForPolicy(path);
    return !resolved.empty() && std::find(readFiles_.begin(), readFiles_.end(), resolved) != readFiles_.end();
}

}  // namespace gouache
