#include "core/FrameRange.h"

#include <cctype>
#include <climits>
#include <unordered_set>

namespace gouache {

namespace {

Error bad(const std::string& token, const std::string& what) {
    return Error(ErrorKind::Usage, "--frames: bad token '" + token + "': " + what);
}

// Reads an optionally negative integer at s[pos]; false when there are no digits.
bool readInt(const std::string& s, std::size_t& pos, std::int64_t& out) {
    std::size_t p = pos;
    bool neg = false;
    if (p < s.size() && s[p] == '-') neg = true, ++p;
    std::size_t digits = p;
    std::int64_t v = 0;
    while (p < s.size() && std::isdigit(static_cast<unsigned char>(s[p]))) {
        v = v * 10 + (s[p] - '0');
        if (v > std::int64_t(INT_MAX)) return false;
        ++p;
    }
    if (p == digits) return false;
    out = neg ? -v : v;
    pos = p;
    return true;
}

class Builder {
public:
    // Appends first..last by step (counting down when last < first); false when too long.
    bool add(std::int64_t first, std::int64_t last, std::int64_t step) {
        const std::int64_t dir = last >= first ? 1 : -1;
        for (std::int64_t f = first; dir > 0 ? f <= last : f >= last; f += dir * step) {
            if (seen_.insert(int(f)).second) list_.frames.push_back(int(f));
            if (list_.frames.size() > kMaxFrames) return false;
        }
        return true;
    }
    FrameList take() { return std::move(list_); }

private:
    FrameList list_;
    std::unordered_set<int> seen_;
};

Status tooMany(const std::string& token) {
    return Error(ErrorKind::Usage,
                 "--frames: '" + token + "' makes more than " + std::to_string(kMaxFrames) + " frames");
}

}  // namespace

Result<FrameList> parseFrameRanges(const std::string& text) {
    Builder b;
    std::size_t i = 0;
    bool any = false;
    while (i < text.size()) {
        char c = text[i];
        if (c == ',' || c == ' ' || c == '\t') {
            ++i;
            continue;
        }
        std::size_t end = text.find_first_of(", \t", i);
        if (end == std::string::npos) end = text.size();
        const std::string tok = text.substr(i, end - i);
        i = end;

        std::size_t p = 0;
        std::int64_t first = 0, last = 0, step = 1;
        if (!readInt(tok, p, first)) return bad(tok, "expected a frame number such as 5, -3, 1-10 or 1-10x2");
        last = first;
        bool ranged = false;
        if (p < tok.size() && tok[p] == '-') {
            ++p;
            ranged = true;
            if (!readInt(tok, p, last)) return bad(tok, "expected the last frame after '-' (e.g. 1-10, -8--5)");
        }
        if (p < tok.size() && (tok[p] == 'x' || tok[p] == 'X')) {
            if (!ranged) return bad(tok, "a step needs a range (e.g. 1-10x2)");
            ++p;
            std::size_t before = p;
            if (!readInt(tok, p, step) || tok[before] == '-')
                return bad(tok, "the step after 'x' must be a positive integer");
            if (step < 1) return bad(tok, "the step after 'x' must be a positive integer");
        }
        if (p != tok.size()) return bad(tok, "unexpected '" + tok.substr(p) + "'");
        if (!b.add(first, last, step)) return tooMany(tok).error();
        any = true;
    }
    if (!any) return Error(ErrorKind::Usage, "--frames: empty frame list");
    return b.take();
}

Result<FrameList> frameRangeFromStartEnd(std::int64_t start, std::int64_t end, std::int64_t step) {
    if (start < INT_MIN || start > INT_MAX || end < INT_MIN || end > INT_MAX)
        return Error(ErrorKind::Usage, "--start/--end: frame numbers must fit in 32 bits");
    if (step < 1) return Error(ErrorKind::Usage, "--step must be a positive integer, found " + std::to_string(step));
    Builder b;
    if (!b.add(start, end, step)) return tooMany(std::to_string(start) + "-" + std::to_string(end)).error();
    return b.take();
}

std::string describeFrames(const FrameList& list) {
    if (list.empty()) return "no frames";
    if (list.size() == 1) return "frame " + std::to_string(list.frames[0]);
    std::string s = "frames ";
    if (list.size() <= 6) {
        for (std::size_t i = 0; i < list.size(); ++i) s += (i ? "," : "") + std::to_string(list.frames[i]);
        return s;
    }
    return s + std::to_string(list.frames.front()) + ".." + std::to_string(list.frames.back()) + " (" +
           std::to_string(list.size()) + " frames)";
}

}  // namespace gouache
