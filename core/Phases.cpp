#include "core/Phases.h"

#include <time.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include <atomic>
#include <cstdio>
#include <mutex>
#include <thread>

namespace gouache {

namespace {

double clockSeconds(clockid_t clock) {
    timespec ts{};
    clock_gettime(clock, &ts);
    return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}
double monotonicSeconds() { return clockSeconds(CLOCK_MONOTONIC); }

struct Accounts {
    std::mutex mutex;
    PhaseTotals totals;
    double processStart = -1;  // monotonic seconds, estimated by markMain (else the first use)
    std::atomic<std::thread::id> mainThread{};
};

Accounts& accounts() {
    static Accounts a;
    return a;
}

// The calling thread's current phase and since when it runs.
struct ThreadState {
    int phase = -1;  // -1: none
    double since = 0;
};
thread_local ThreadState tls;

void charge(int phase, double seconds) {
    if (phase < 0 || seconds <= 0) return;
    Accounts& a = accounts();
    const bool main = std::this_thread::get_id() == a.mainThread.load();
    std::lock_guard lock(a.mutex);
    (main ? a.totals.mainThread : a.totals.background)[std::size_t(phase)] += seconds;
}

}  // namespace

const char* phaseName(Phase p) {
    switch (p) {
        case Phase::Startup: return "startup";
        case Phase::GpuInit: return "gpu_init";
        case Phase::Prefault: return "prefault";
        case Phase::LoadPlan: return "load_plan";
        case Phase::Decode: return "decode";
        case Phase::Upload: return "upload";
        case Phase::Passes: return "passes";
        case Phase::Readback: return "readback";
        case Phase::Encode: return "encode_write";
        case Phase::Count: break;
    }
    return "?";
}

double PhaseTotals::unaccounted() const {
    double sum = 0;
    for (double s : mainThread) sum += s;
    return wall - sum;
}

PhaseScope::PhaseScope(Phase p) : previous_(Phase(tls.phase)), hadPrevious_(tls.phase >= 0) {
    const double now = monotonicSeconds();
    if (hadPrevious_) charge(tls.phase, now - tls.since);
    tls.phase = int(p);
    tls.since = now;
}

PhaseScope::~PhaseScope() {
    const double now = monotonicSeconds();
    charge(tls.phase, now - tls.since);
    tls.phase = hadPrevious_ ? int(previous_) : -1;
    tls.since = now;
}

namespace phases {

namespace {
double processCpuSeconds() { return clockSeconds(CLOCK_PROCESS_CPUTIME_ID); }
}  // namespace

void markMain() {
    Accounts& a = accounts();
    const double now = monotonicSeconds();
    double start = now - processCpuSeconds();
    // Started by reexecWithHugePages: the first process's start is the user's.
    if (const char* s = std::getenv("GOUACHE_PROCESS_START"); s && *s) {
        char* end = nullptr;
        const double v = std::strtod(s, &end);
        if (end && *end == 0 && v > 0 && v <= now) start = v;
        unsetenv("GOUACHE_PROCESS_START");
    }
    a.mainThread.store(std::this_thread::get_id());
    std::lock_guard lock(a.mutex);
    a.processStart = start;
    a.totals.mainThread[std::size_t(Phase::Startup)] = now - start;
}

void reexecWithHugePages(char** argv) {
    const char* tunables = std::getenv("GLIBC_TUNABLES");
    if (tunables && std::strstr(tunables, "glibc.malloc.hugetlb")) return;  // done, or the user's choice
    // Opt-in: see core/Phases.h.
    const char* opt = std::getenv("GOUACHE_HUGE_PAGES");
    if (!opt || std::strcmp(opt, "1") != 0) return;
    if (std::FILE* f = std::fopen("/sys/kernel/mm/transparent_hugepage/enabled", "r")) {
        char mode[128] = {0};
        const bool got = std::fgets(mode, sizeof mode, f) != nullptr;
        std::fclose(f);
        if (!got || std::strstr(mode, "[never]")) return;
    } else {
        return;  // no THP in this kernel
    }
    const std::string value = tunables && *tunables ? std::string(tunables) + ":glibc.malloc.hugetlb=1"
                                                    : std::string("glibc.malloc.hugetlb=1");
    char start[64];
    std::snprintf(start, sizeof start, "%.9f", monotonicSeconds() - processCpuSeconds());
    if (setenv("GLIBC_TUNABLES", value.c_str(), 1) != 0 || setenv("GOUACHE_PROCESS_START", start, 1) != 0) return;
    execv("/proc/self/exe", argv);
    // exec failed: carry on in this process, as it was.
    if (tunables) setenv("GLIBC_TUNABLES", tunables, 1);
    else unsetenv("GLIBC_TUNABLES");
    unsetenv("GOUACHE_PROCESS_START");
}

PhaseTotals snapshot() {
    Accounts& a = accounts();
    const double now = monotonicSeconds();
    std::lock_guard lock(a.mutex);
    if (a.processStart < 0) a.processStart = now;
    PhaseTotals t = a.totals;
    t.wall = now - a.processStart;
    // The calling thread's open phase counts up to now.
    if (tls.phase >= 0) {
        const bool main = std::this_thread::get_id() == a.mainThread.load();
        (main ? t.mainThread : t.background)[std::size_t(tls.phase)] += now - tls.since;
    }
    return t;
}

std::string describe(const PhaseTotals& t) {
    std::string out;
    char line[128];
    for (int p = 0; p < int(Phase::Count); ++p) {
        std::snprintf(line, sizeof line, "phase %-13s %9.1f ms\n", phaseName(Phase(p)), t.mainThread[p] * 1e3);
        out += line;
    }
    std::snprintf(line, sizeof line, "phase %-13s %9.1f ms\n", "unaccounted", t.unaccounted() * 1e3);
    out += line;
    std::snprintf(line, sizeof line, "phase %-13s %9.1f ms (process start to now)\n", "wall", t.wall * 1e3);
    out += line;
    for (int p = 0; p < int(Phase::Count); ++p)
        if (t.background[p] > 0) {
            std::snprintf(line, sizeof line, "phase %-13s %9.1f ms on I/O threads (overlapping the above)\n",
                          phaseName(Phase(p)), t.background[p] * 1e3);
            out += line;
        }
    return out;
}

}  // namespace phases
}  // namespace gouache
