// What nodes keep between evaluations, in one owner: an Evaluator holds one NodeServices and every
// node reaches it through NodeGpuContext::services() (after the static cache manager of Blender's
// realtime compositor). Two kinds of thing live here:
//   - caches: one instance per C++ type, made on first use and dropped with the evaluator (or
//     clear()), such as render_mix's recently built tiles. A node keeps no function static.
//   - lent objects: owned by the caller for the evaluator's use, such as a frame sequence's I/O
//     threads (nodes/imageio/AsyncIO.h); nullptr where none is lent (synchronous I/O). There is
//     no process-wide instance for a node to consult behind the evaluator's back.
// Safe to use from several threads (the caches' own contents guard themselves).
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <typeindex>

namespace gouache {

class NodeServices {
public:
    NodeServices() = default;
    NodeServices(const NodeServices&) = delete;
    NodeServices& operator=(const NodeServices&) = delete;

    // The one T of this owner (T default-constructible), made on first use.
    template <class T>
    T& cache() {
        std::lock_guard lock(mutex_);
        std::shared_ptr<void>& slot = caches_[std::type_index(typeid(T))];
        if (!slot) slot = std::make_shared<T>();
        return *static_cast<T*>(slot.get());
    }
    // Drops every cache (their memory goes back; the next use makes a fresh one).
    void clear() {
        std::lock_guard lock(mutex_);
        caches_.clear();
    }

    // Lends `object` (nullptr: takes the loan back); the caller keeps it alive while lent.
    template <class T>
    void lend(T* object) {
        std::lock_guard lock(mutex_);
        if (object) lent_[std::type_index(typeid(T))] = object;
        else lent_.erase(std::type_index(typeid(T)));
    }
    template <class T>
    T* lent() const {
        std::lock_guard lock(mutex_);
        auto it = lent_.find(std::type_index(typeid(T)));
        return it == lent_.end() ? nullptr : static_cast<T*>(it->second);
    }

private:
    mutable std::mutex mutex_;
    std::map<std::type_index, std::shared_ptr<void>> caches_;
    std::map<std::type_index, void*> lent_;
};

// Lends an object to a NodeServices for a scope.
template <class T>
class Loan {
public:
    Loan(NodeServices& services, T* object) : services_(services) { services_.lend<T>(object); }
    ~Loan() { services_.lend<T>(nullptr); }
    Loan(const Loan&) = delete;
    Loan& operator=(const Loan&) = delete;

private:
    NodeServices& services_;
};

}  // namespace gouache
