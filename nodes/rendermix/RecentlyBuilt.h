// render_mix's memo of host-built lists (tiles, world grid), kept in the evaluator's services.
#pragma once

#include <cstdint>
#include <list>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

#include "core/Hash.h"
#include "graph/NodeServices.h"
#include "nodes/rendermix/Distance.h"

namespace gouache::rendermix {

// Adds the elements to `h` (what the tiles and the grid are built from, with their own params).
inline Hasher& hashElements(Hasher& h, const std::vector<rendermix::Element>& els) {
    for (const auto& e : els) {
        for (double v : e.a) h.f64(v);
        for (double v : e.b) h.f64(v);
        h.i64(e.point ? 1 : 0);
    }
    return h;
}

// The last 4 results of a build by key, one list per T in the evaluator's services (shared by its
// render_mix nodes, graph/NodeServices.h): the tiles and the grid cost ms of host work and depend
// only on what their key hashes, so re-evaluating with the same key points (other params changed,
// a frame sequence, interactive edits of the renderings) reuses them.
template <class T>
struct RecentlyBuilt {
    std::mutex mutex;
    std::list<std::pair<std::uint64_t, std::optional<T>>> recent;  // front = newest
};

// `keyTextures(T&, key)` stamps the LUTs with content keys derived from the key, so the backend
// need not hash their data every pass. Without services (the host-side inspection helpers) it
// builds every time.
template <class T, class Build, class KeyTextures>
std::optional<T> recentlyBuilt(NodeServices* services, std::uint64_t key, const Build& build,
                               const KeyTextures& keyTextures) {
    RecentlyBuilt<T>* memo = services ? &services->cache<RecentlyBuilt<T>>() : nullptr;
    if (memo) {
        std::lock_guard<std::mutex> lock(memo->mutex);
        for (auto it = memo->recent.begin(); it != memo->recent.end(); ++it)
            if (it->first == key) {
                memo->recent.splice(memo->recent.begin(), memo->recent, it);
                return memo->recent.front().second;
            }
    }
    std::optional<T> built = build();
    if (built) keyTextures(*built, key);
    if (!memo) return built;
    std::lock_guard<std::mutex> lock(memo->mutex);
    memo->recent.emplace_front(key, built);
    if (memo->recent.size() > 4) memo->recent.pop_back();
    return built;
}

inline std::uint64_t lutKey(std::uint64_t key, const char* which) { return Hasher().u64(key).str(which).digest(); }

}  // namespace gouache::rendermix
