#include "core/FramePattern.h"

#include <cctype>
#include <cstdlib>
#include <string>

namespace gouache {

namespace {

// If s[i] starts %d or %0Nd / %Nd, returns its length and the padding; else 0.
std::size_t printfToken(const std::string& s, std::size_t i, int& pad) {
    if (s[i] != '%') return 0;
    std::size_t p = i + 1;
    int width = 0;
    while (p < s.size() && std::isdigit(static_cast<unsigned char>(s[p])) && p - i < 5)
        width = width * 10 + (s[p++] - '0');
    if (p < s.size() && s[p] == 'd') {
        pad = width;
        return p + 1 - i;
    }
    return 0;
}

std::string padded(int frame, int digits) {
    // The magnitude as digits, zero-padded; the sign (if any) in front.
    long long mag = std::llabs(static_cast<long long>(frame));
    std::string d = std::to_string(mag);
    if (int(d.size()) < digits) d.insert(0, std::size_t(digits) - d.size(), '0');
    return frame < 0 ? "-" + d : d;
}

}  // namespace

bool hasFramePattern(const std::string& path) {
    int pad = 0;
    for (std::size_t i = 0; i < path.size(); ++i)
        if (path[i] == '#' || printfToken(path, i, pad)) return true;
    return false;
}

std::string expandFramePattern(const std::string& path, int frame) {
    std::string out;
    out.reserve(path.size() + 8);
    for (std::size_t i = 0; i < path.size();) {
        int pad = 0;
        if (path[i] == '#') {
            std::size_t j = i;
            while (j < path.size() && path[j] == '#') ++j;
            out += padded(frame, int(j - i));
            i = j;
        } else if (std::size_t n = printfToken(path, i, pad)) {
            out += padded(frame, pad);
            i += n;
        } else {
            out += path[i++];
        }
    }
    return out;
}

}  // namespace gouache
