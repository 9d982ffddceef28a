// Graph traversals recurse once per node along a chain (validation's cycle search, the plan's
// size and hash resolution, scheduling). A thread's default stack (8 MiB) holds about 15,000
// levels, so a graph of 20,000 chained nodes used to end in a stack overflow. Such graphs are
// within the limits (kMaxGraphNodes): their traversals run on a thread of their own whose stack
// is sized to the depth they can reach. The stack is reserved address space; only the pages a
// traversal touches are ever faulted in.
#pragma once

#include <pthread.h>

#include <algorithm>
#include <cstddef>
#include <exception>
#include <optional>
#include <utility>

namespace gouache {

// The most nodes a graph may have (refused by Graph::validate and the loader with a message).
inline constexpr std::size_t kMaxGraphNodes = 50000;

// Runs f() and returns its result; where `depth` levels of recursion might not fit the calling
// thread's stack, on a thread with room for them (kStackPerLevel bytes each), joined before
// returning. Exceptions travel back to the caller.
template <class F>
auto withStackForDepth(std::size_t depth, F&& f) -> decltype(f()) {
    constexpr std::size_t kDirect = 4096;         // well inside a default stack
    constexpr std::size_t kStackPerLevel = 4096;  // ~7× what a level of the plan uses (measured)
    using R = decltype(f());
    if (depth <= kDirect) return f();
    struct Job {
        F* f;
        std::optional<R> result;
        std::exception_ptr error;
        static void* run(void* p) {
            Job* j = static_cast<Job*>(p);
            try {
                j->result.emplace((*j->f)());
            } catch (...) {
                j->error = std::current_exception();
            }
            return nullptr;
        }
    } job{&f, std::nullopt, nullptr};
    pthread_attr_t attr;
    pthread_attr_init(&attr);
    pthread_attr_setstacksize(&attr, std::max<std::size_t>(std::size_t(8) << 20, (depth + 64) * kStackPerLevel));
    pthread_t thread;
    const bool started = pthread_create(&thread, &attr, &Job::run, &job) == 0;
    pthread_attr_destroy(&attr);
    if (!started) return f();  // no thread to be had: try where we are
    pthread_join(thread, nullptr);
    if (job.error) std::rethrow_exception(job.error);
    return std::move(*job.result);
}

}  // namespace gouache
