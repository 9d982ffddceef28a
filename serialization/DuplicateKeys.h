// The graph file's parser: nlohmann's SAX events into the document, with repeated keys reported.
#pragma once

#include <set>
#include <string>
#include <vector>

#include "serialization/GraphJson.h"
#include "serialization/JsonValues.h"

namespace gouache::json {

// Builds the document from nlohmann's SAX events, as its own DOM parser would, and reports
// repeated keys with their JSON pointer (nlohmann silently keeps the last of duplicate keys; a
// duplicated node id would lose a node). Its own parser is no use here: ordered_json finds each
// key by a linear search of the object, and a parser callback rescans the parent at every
// object's end, so a graph of n nodes loads in O(n²) (4 s at 50,000 nodes). Here a key is
// checked against a hashed set and appended, so loading is linear.
class GraphJsonSax final : public nlohmann::json_sax<Json> {
public:
    GraphJsonSax(Json& root, std::vector<Problem>& problems) : root_(root), problems_(problems) {}

    bool null() override { return put(nullptr); }
    bool boolean(bool v) override { return put(v); }
    bool number_integer(number_integer_t v) override { return put(v); }
    bool number_unsigned(number_unsigned_t v) override { return put(v); }
    bool number_float(number_float_t v, const string_t&) override { return put(v); }
    bool string(string_t& v) override { return put(std::move(v)); }
    bool binary(binary_t& v) override { return put(Json::binary(std::move(v))); }
    bool start_object(std::size_t) override { return open(Json::object()); }
    bool start_array(std::size_t) override { return open(Json::array()); }
    bool end_object() override { return close(); }
    bool end_array() override { return close(); }

    bool key(string_t& k) override {
        Frame& f = stack_.back();
        f.key = k;
        auto& members = static_cast<Json::object_t::Container&>(*f.value->get_ptr<Json::object_t*>());
        if (f.keys.insert(k).second) {
            members.emplace_back(k, Json());
            slot_ = &members.back().second;
        } else {
            problems_.push_back({childPointer(), "duplicate key " + quotedForMessage(k) + " (keys must be unique)"});
            for (auto& m : members)  // rare: the last value wins, in the first one's place
                if (m.first == k) slot_ = &m.second;
        }
        return true;
    }

    bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception& ex) override {
        if (ex.id / 100 == 1) throw *static_cast<const Json::parse_error*>(&ex);
        if (ex.id / 100 == 4) throw *static_cast<const Json::out_of_range*>(&ex);
        throw std::runtime_error(ex.what());
    }

private:
    struct Frame {
        Json* value;
        std::string pointer;
        std::unordered_set<std::string> keys;
        std::string key;
    };

    // Where the next value goes: the root, the member whose key came last, or the array's end.
    Json* place(Json&& v) {
        if (stack_.empty()) {
            root_ = std::move(v);
            return &root_;
        }
        Frame& f = stack_.back();
        if (f.value->is_object()) {
            *slot_ = std::move(v);
            return slot_;
        }
        auto& items = *f.value->get_ptr<Json::array_t*>();
        items.push_back(std::move(v));
        return &items.back();
    }
    bool put(Json&& v) {
        place(std::move(v));
        return true;
    }
    bool open(Json&& container) {
        std::string pointer = childPointer();
        Json* at = place(std::move(container));
        stack_.push_back({at, std::move(pointer), {}, {}});
        return true;
    }
    bool close() {
        stack_.pop_back();
        return true;
    }
    std::string childPointer() const {
        if (stack_.empty()) return "";
        const Frame& f = stack_.back();
        return f.value->is_object() ? child(f.pointer, f.key) : child(f.pointer, f.value->size());
    }

    Json& root_;
    std::vector<Problem>& problems_;
    std::vector<Frame> stack_;
    Json* slot_ = nullptr;
};

// The schema pass and the graph build in one walk, so every problem is found in one load.

}  // namespace gouache::json
