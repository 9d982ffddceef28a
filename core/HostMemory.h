// How much memory this process may still take on the host: the kernel's MemAvailable, bounded by
// the memory cgroup it runs in (Slurm's --mem through task/cgroup, a container's limit), since a
// process beyond its cgroup's limit is killed however much the machine has free. Textures on a
// software rasteriser (Mesa's llvmpipe) live there, so the GL backend's memory limit and the
// default --memory-limit of render come from it.
#pragma once

#include <cstddef>
#include <string>

namespace gouache {

struct AvailableMemory {
    bool known = false;              // read from /proc/meminfo or a cgroup
    std::size_t availableBytes = 0;  // with known: may be 0 (a cgroup at its limit)
    std::string source;              // "MemAvailable" or "the memory cgroup /slurm/uid_0/job_12 (limit 8.0 GiB)"
};

// `root` prefixes every path read (/proc/meminfo, /proc/self/cgroup, /sys/fs/cgroup/…), for tests.
// cgroup v2 and v1 are both read; the cgroup's share is its limit less its usage, where the usage
// leaves out inactive file pages (the kernel reclaims those before it kills), and every ancestor's
// limit applies too.
AvailableMemory hostMemoryAvailable(const std::string& root = "");

}  // namespace gouache
