#include "core/AtomicFile.h"

#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace gouache {

std::string temporaryPathFor(const std::string& finalPath) {
    static std::atomic<unsigned> counter{0};
    namespace fs = std::filesystem;
    fs::path p(finalPath);
    std::string name = "." + p.stem().string() + ".gouache-tmp-" + std::to_string(::getpid()) + "-" +
                       std::to_string(counter++) + p.extension().string();
    return (p.parent_path() / name).string();
}

Status commitTemporary(const std::string& tmpPath, const std::string& finalPath) {
    if (std::rename(tmpPath.c_str(), finalPath.c_str()) != 0) {
        int err = errno;
        std::remove(tmpPath.c_str());
        return Error(ErrorKind::Write, finalPath + ": cannot rename temporary file into place: " + std::strerror(err));
    }
    return {};
}

void discardTemporary(const std::string& tmpPath) { std::remove(tmpPath.c_str()); }

std::string notARegularFile(const std::string& path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) return {};
    if (S_ISREG(st.st_mode)) return {};
    if (S_ISDIR(st.st_mode)) return "is a folder, not a file";
    if (S_ISFIFO(st.st_mode)) return "is a FIFO (a named pipe), not a regular file";
    if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode)) return "is a device, not a regular file";
    if (S_ISSOCK(st.st_mode)) return "is a socket, not a regular file";
    return "is not a regular file";
}

}  // namespace gouache
