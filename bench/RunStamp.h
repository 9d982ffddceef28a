// What a benchmark measured and under what load, for its tables: the commit of the source tree
// ("+changes" when the tree differs from it; the results folder being written does not count),
// the date (UTC), and the load average when the run ended. Every table under bench/results carries
// it, and its CSV carries commit and date on every row, so a number quoted from it (the README's
// generated headlines: bench/headlines.py) names what it was measured on.
#pragma once

#include <cstdio>
#include <cstring>
#include <ctime>
#include <fstream>
#include <string>
#include <thread>

namespace gouache::bench {

struct RunStamp {
    std::string commit = "unknown", date, load = "?";
    unsigned cores = 0;
    // "Measured at 1a2b3c4 on 2026-12-24T01:30Z; load average (1 min) 1.2 on 2 cores when the run ended."
    std::string line() const {
        return "Measured at " + commit + " on " + date + "; load average (1 min) " + load + " on " +
               std::to_string(cores) + " cores when the run ended.";
    }
};

// Taken when the run ends (the load average then says what the run shared the machine with).
inline RunStamp runStamp() {
    RunStamp s;
    if (std::FILE* p = ::popen("cd \"" GOUACHE_SOURCE_DIR "\" && git describe --always 2>/dev/null && "
                               "{ git diff --quiet HEAD -- . ':(exclude)bench/results' 2>/dev/null || echo +changes; }",
                               "r")) {
        char buf[128] = {};
        if (std::fgets(buf, sizeof buf, p)) s.commit = std::string(buf, std::strcspn(buf, "\n"));
        if (std::fgets(buf, sizeof buf, p)) s.commit += std::string(buf, std::strcspn(buf, "\n"));
        ::pclose(p);
    }
    if (std::ifstream la("/proc/loadavg"); la) la >> s.load;
    char stamp[32];
    const std::time_t now = std::time(nullptr);
    std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%MZ", std::gmtime(&now));
    s.date = stamp;
    s.cores = std::thread::hardware_concurrency();
    return s;
}

}  // namespace gouache::bench
