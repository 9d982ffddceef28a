// The result cache's policy, once: entries keyed by content hash, least recently put first out
// once their bytes pass the budget, an entry larger than the budget never kept, a budget of 0
// keeping nothing. The evaluator's ResultCache holds textures under it; `gouache plan`'s model
// of a frame range (cli/PlanCommand.cpp) holds sizes under it, so the two cannot disagree on what a
// later frame finds in the cache. Every entry that leaves (evicted, refused, cleared) is handed
// back to the caller, who frees what it stands for.
#pragma once

#include <cstddef>
#include <cstdint>
#include <list>
#include <optional>
#include <unordered_map>
#include <vector>

namespace gouache {

template <class Payload>
class CachePolicy {
public:
    explicit CachePolicy(std::size_t budget = 0) : budget_(budget) {}

    bool enabled() const { return budget_ > 0; }
    bool contains(std::uint64_t hash) const { return index_.count(hash) != 0; }
    std::size_t bytes() const { return bytes_; }
    std::size_t budget() const { return budget_; }
    std::size_t entries() const { return lru_.size(); }
    std::uint64_t evictions() const { return evictions_; }

    // Removes the entry and hands it to the caller.
    std::optional<Payload> take(std::uint64_t hash) {
        auto it = index_.find(hash);
        if (it == index_.end()) return std::nullopt;
        Payload p = std::move(it->second->payload);
        bytes_ -= it->second->bytes;
        lru_.erase(it->second);
        index_.erase(it);
        return p;
    }
    // Keeps `payload` as the most recent entry; returns what leaves: the payload itself when it
    // is not kept (caching off, larger than the budget, the hash already held), else the entries
    // evicted to make room.
    std::vector<Payload> put(std::uint64_t hash, Payload payload, std::size_t bytes) {
        std::vector<Payload> out;
        if (!enabled() || bytes > budget_ || contains(hash)) {
            out.push_back(std::move(payload));
            return out;
        }
        lru_.push_front({hash, std::move(payload), bytes});
        index_[hash] = lru_.begin();
        bytes_ += bytes;
        evictTo(budget_, out);
        return out;
    }
    std::vector<Payload> setBudget(std::size_t budget) {
        budget_ = budget;
        std::vector<Payload> out;
        evictTo(budget_, out);
        return out;
    }
    std::vector<Payload> clear() {
        std::vector<Payload> out;
        for (auto& e : lru_) out.push_back(std::move(e.payload));
        lru_.clear();
        index_.clear();
        bytes_ = 0;
        return out;
    }

private:
    struct Entry {
        std::uint64_t hash;
        Payload payload;
        std::size_t bytes;
    };
    void evictTo(std::size_t limit, std::vector<Payload>& out) {
        while (bytes_ > limit && !lru_.empty()) {
            Entry& e = lru_.back();
            bytes_ -= e.bytes;
            out.push_back(std::move(e.payload));
            index_.erase(e.hash);
            lru_.pop_back();
            ++evictions_;
        }
    }

    std::size_t budget_;
    std::size_t bytes_ = 0;
    std::uint64_t evictions_ = 0;
    std::list<Entry> lru_;  // front = most recently put
    std::unordered_map<std::uint64_t, typename std::list<Entry>::iterator> index_;
};

}  // namespace gouache
