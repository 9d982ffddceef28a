// core/HostMemory.h: the host's available memory bounded by the process's memory cgroup, read
// from a fake /proc and /sys/fs/cgroup (v2 and v1), no device.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/HostMemory.h"
#include "tests/TestSupport.h"

namespace {

void put(const std::string& path, const std::string& text) {
    std::filesystem::create_directories(std::filesystem::path(path).parent_path());
    std::ofstream(path) << text;
}

constexpr std::size_t kGiB = std::size_t(1) << 30;

}  // namespace

TEST(HostMemory, MemAvailableWithoutACgroupLimit) {
    const std::string root = gouache::test::makeTempDir("hostmem-none");
    put(root + "/proc/meminfo", "MemTotal:       24000000 kB\nMemFree:  100 kB\nMemAvailable:   20971520 kB\n");
    put(root + "/proc/self/cgroup", "0::/user.slice\n");
    put(root + "/sys/fs/cgroup/user.slice/memory.max", "max\n");
    put(root + "/sys/fs/cgroup/user.slice/memory.current", "123456\n");
    const gouache::AvailableMemory m = gouache::hostMemoryAvailable(root);
    EXPECT_EQ(m.availableBytes, 20 * kGiB);
    EXPECT_EQ(m.source, "the host's available memory");
}

// Slurm's --mem=8G (task/cgroup): the job's cgroup holds 8 GiB, of which 3 are in use, one of
// those inactive file pages the kernel reclaims first: 6 GiB left, though the host has 20 free.
TEST(HostMemory, ACgroupV2LimitBoundsIt) {
    const std::string root = gouache::test::makeTempDir("hostmem-v2");
    put(root + "/proc/meminfo", "MemAvailable:   20971520 kB\n");
    put(root + "/proc/self/cgroup", "0::/system.slice/slurmstepd.scope/job_12/step_0\n");
    const std::string job = root + "/sys/fs/cgroup/system.slice/slurmstepd.scope/job_12";
    put(job + "/memory.max", std::to_string(8 * kGiB) + "\n");
    put(job + "/memory.current", std::to_string(3 * kGiB) + "\n");
    put(job + "/memory.stat", "anon 1000\nactive_file 5\ninactive_file " + std::to_string(kGiB) + "\n");
    put(job + "/step_0/memory.max", "max\n");
    put(job + "/step_0/memory.current", "4096\n");
    const gouache::AvailableMemory m = gouache::hostMemoryAvailable(root);
    EXPECT_EQ(m.availableBytes, 6 * kGiB);
    EXPECT_EQ(m.source, "the memory cgroup /system.slice/slurmstepd.scope/job_12 (limit 8.0 GiB)");
    // The host tighter than the cgroup: the host's.
    put(root + "/proc/meminfo", "MemAvailable:   1048576 kB\n");
    EXPECT_EQ(gouache::hostMemoryAvailable(root).availableBytes, kGiB);
}

// cgroup v1 (memory controller listed with others), "no limit" written as LONG_MAX rounded to a
// page, and a container whose own cgroup path is not visible: its mount's files apply.
TEST(HostMemory, ACgroupV1LimitBoundsIt) {
    const std::string root = gouache::test::makeTempDir("hostmem-v1");
    put(root + "/proc/meminfo", "MemAvailable:   20971520 kB\n");
    put(root + "/proc/self/cgroup", "5:cpuacct,cpu:/\n4:memory:/docker/abc\n0::/\n");
    const std::string mem = root + "/sys/fs/cgroup/memory";
    put(mem + "/memory.limit_in_bytes", std::to_string(2 * kGiB) + "\n");
    put(mem + "/memory.usage_in_bytes", std::to_string(kGiB) + "\n");
    put(mem + "/memory.stat", "cache 10\ninactive_file 999999\ntotal_inactive_file " + std::to_string(kGiB / 2) + "\n");
    gouache::AvailableMemory m = gouache::hostMemoryAvailable(root);
    EXPECT_EQ(m.availableBytes, kGiB + kGiB / 2);
    EXPECT_EQ(m.source, "the memory cgroup / (limit 2.0 GiB)");
    put(mem + "/memory.limit_in_bytes", "9223372036854771712\n");
    m = gouache::hostMemoryAvailable(root);
    EXPECT_EQ(m.availableBytes, 20 * kGiB);
    // A cgroup at its limit: known, nothing left (not "not known", which would bound nothing).
    put(mem + "/memory.limit_in_bytes", std::to_string(2 * kGiB) + "\n");
    put(mem + "/memory.usage_in_bytes", std::to_string(3 * kGiB) + "\n");
    m = gouache::hostMemoryAvailable(root);
    EXPECT_TRUE(m.known);
    EXPECT_EQ(m.availableBytes, 0u);
    // Nothing readable: not known, never a guess.
    EXPECT_FALSE(gouache::hostMemoryAvailable(root + "/nowhere").known);
}
