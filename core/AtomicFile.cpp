#include "core/AtomicFile.h"

#include <signal.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <set>

namespace gouache {

namespace {

// Live temporaries, readable from a signal handler: fixed slots, each free (0), being written
// (1) or holding a path (2). A process has a few writes in flight; one without a slot is simply
// not removed on a signal (the next run's folder scan still gets it).
struct TemporarySlot {
    std::atomic<int> state{0};
    char path[4096];
};
TemporarySlot g_temporaries[256];

void registerTemporary(const std::string& path) {
    if (path.size() >= sizeof(TemporarySlot::path)) return;
    for (auto& slot : g_temporaries) {
        int expected = 0;
        if (!slot.state.compare_exchange_strong(expected, 1)) continue;
        std::memcpy(slot.path, path.c_str(), path.size() + 1);
        slot.state.store(2);
        return;
    }
}

void unregisterTemporary(const std::string& path) {
    for (auto& slot : g_temporaries)
        if (slot.state.load() == 2 && path == slot.path) {
            slot.state.store(0);
            return;
        }
}

extern "C" void removeTemporariesAndExit(int) {
    // Another thread (an encoder) may be inside open(O_CREAT) of a registered temporary while
    // this runs: its file can appear after the first unlink, and _exit lets that syscall finish.
    // So unlink, give such a call time to complete (20 ms; every call here is async-signal-safe),
    // and unlink again. A hostile campaign caught one left behind with a single pass.
    for (int pass = 0; pass < 2; ++pass) {
        for (auto& slot : g_temporaries)
            if (slot.state.load() == 2) ::unlink(slot.path);
        if (pass == 0) {
            struct timespec wait {
                0, 20 * 1000 * 1000
            };
            ::nanosleep(&wait, nullptr);
        }
    }
    ::_exit(kExitInterrupted);
}

// ".<stem>.gouache-tmp-<pid>-<n><ext>": the pid of the process that made it, or 0.
long temporaryOwner(const std::string& name) {
    const std::string tag = ".gouache-tmp-";
    if (name.empty() || name[0] != '.') return 0;
    const auto at = name.rfind(tag);
    if (at == std::string::npos) return 0;
    long pid = 0;
    std::size_t i = at + tag.size();
    for (; i < name.size() && name[i] >= '0' && name[i] <= '9'; ++i) pid = pid * 10 + (name[i] - '0');
    return i < name.size() && name[i] == '-' ? pid : 0;
}

// Once per folder and process: temporaries whose process is gone (a SIGKILL, a crash) are removed.
void removeStaleTemporaries(const std::filesystem::path& folder) {
    static std::mutex mutex;
    static std::set<std::string> scanned;
    {
        std::lock_guard<std::mutex> lock(mutex);
        if (!scanned.insert(folder.string()).second) return;
    }
    std::error_code ec;
    for (std::filesystem::directory_iterator it(folder.empty() ? "." : folder, ec), end; !ec && it != end;
         it.increment(ec)) {
        const long pid = temporaryOwner(it->path().filename().string());
        if (pid <= 0 || pid == long(::getpid())) continue;
        if (::kill(pid_t(pid), 0) == 0 || errno != ESRCH) continue;  // alive, or not ours to judge
        std::error_code rm;
        std::filesystem::remove(it->path(), rm);
    }
}

}  // namespace

std::string temporaryPathFor(const std::string& finalPath) {
    static std::atomic<unsigned> counter{0};
    namespace fs = std::filesystem;
    fs::path p(finalPath);
    removeStaleTemporaries(p.parent_path());
    std::string name = "." + p.stem().string() + ".gouache-tmp-" + std::to_string(::getpid()) + "-" +
                       std::to_string(counter++) + p.extension().string();
    std::string path = (p.parent_path() / name).string();
    registerTemporary(path);
    return path;
}

Status commitTemporary(const std::string& tmpPath, const std::string& finalPath) {
    const int renamed = std::rename(tmpPath.c_str(), finalPath.c_str());
    const int err = errno;
    if (renamed != 0) std::remove(tmpPath.c_str());
    unregisterTemporary(tmpPath);
    if (renamed != 0)
        return Error(ErrorKind::Write, finalPath + ": cannot rename temporary file into place: " + std::strerror(err));
    return {};
}

void discardTemporary(const std::string& tmpPath) {
    std::remove(tmpPath.c_str());
    unregisterTemporary(tmpPath);
}

void removeTemporariesOnSignals() {
    struct sigaction sa {};
    sa.sa_handler = removeTemporariesAndExit;
    sigemptyset(&sa.sa_mask);
    for (int sig : {SIGTERM, SIGINT, SIGHUP}) sigaction(sig, &sa, nullptr);
}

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
