// Where a process's wall time goes, phase by phase (`render --stats`, the `end` event of
// `--progress json`, bench/peers.py).
//
// Each thread charges its wall time to the phase it is in. Phases nest: entering one pauses the
// one around it on the same thread, so on one thread the phases never overlap and their sum is
// that thread's measured time. The main thread's phases plus "unaccounted" add up to the
// process's wall time; work on the I/O threads of a sequence overlaps the main thread and is
// reported apart (`PhaseTotals::background`).
#pragma once

#include <array>
#include <cstdint>
#include <string>

namespace gouache {

enum class Phase : int {
    Startup,   // exec to main: dynamic loading, relocations, static initialisers
    GpuInit,   // EGL display, context and GL function loading
    Prefault,  // what is left of faulting in texture memory ahead of need (software rasteriser)
    LoadPlan,  // graph file, schema, plan (image headers included)
    Decode,    // image files read and decoded to pixels
    Upload,    // pixels to textures
    Passes,    // the evaluator's own work: GPU passes and their submission
    Readback,  // textures to pixels
    Encode,    // pixels encoded and written (temporary file + rename)
    Count
};

const char* phaseName(Phase p);  // "startup", "gpu_init", ...

struct PhaseTotals {
    std::array<double, std::size_t(Phase::Count)> mainThread{};  // seconds
    std::array<double, std::size_t(Phase::Count)> background{};  // seconds, summed over other threads
    double wall = 0;                                             // process start to now
    double unaccounted() const;                                  // wall minus the main thread's phases
};

// Charges the calling thread's time to `p` for the scope's life (the enclosing phase resumes after).
class PhaseScope {
public:
    explicit PhaseScope(Phase p);
    ~PhaseScope();
    PhaseScope(const PhaseScope&) = delete;
    PhaseScope& operator=(const PhaseScope&) = delete;

private:
    Phase previous_;
    bool hadPrevious_;
};

namespace phases {
// Marks the calling thread as the main one and records the start-up phase: the process's CPU
// time before this call (exec to main runs on one thread, so with the binary and its libraries
// in the page cache this is its wall time too). Call first thing in main.
void markMain();
// With $GOUACHE_HUGE_PAGES=1: re-executes the process (same argv, same environment plus
// glibc.malloc.hugetlb=1 in $GLIBC_TUNABLES) unless that tunable is already set or the kernel has
// transparent huge pages off. Returns only when it does not re-execute. The new process's
// start-up phase starts at this process's start ($GOUACHE_PROCESS_START carries it).
// Off by default: on a bare machine huge pages halve a 2048² render (the driver's textures are
// zeroed 2 MiB at a time), but in a VM that hands freed 2 MiB blocks back to its host (free page
// reporting, as this project's machines do) every huge page faults on the host again, and the
// same render takes twice as long after other processes ran (bench/results/peers.md).
void reexecWithHugePages(char** argv);
// Everything charged so far, and the wall time since the process started (exec, not main).
PhaseTotals snapshot();
// One line per phase with a non-zero time ("phase decode   12.3 ms"), the main thread's first.
std::string describe(const PhaseTotals& t);
}  // namespace phases

}  // namespace gouache
