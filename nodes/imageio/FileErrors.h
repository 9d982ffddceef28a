// The image family's error wording: one line, the file named once, without the temporary's name.
#pragma once

#include <algorithm>
#include <cctype>
#include <string>

#include "core/ImageFile.h"
#include "core/Result.h"

namespace gouache::imageio {

inline std::string trim(const std::string& s) {
    std::size_t b = s.find_first_not_of(" \t");
    if (b == std::string::npos) return {};
    std::size_t e = s.find_last_not_of(" \t");
    return s.substr(b, e - b + 1);
}

inline std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// Codec messages can span lines and mention the temporary file; errors are one line and name the
// file the user asked for.
inline std::string tidyIoError(std::string msg, const std::string& tmpPath = {}, const std::string& finalPath = {}) {
    if (!tmpPath.empty()) {
        for (std::size_t pos = msg.find(tmpPath); pos != std::string::npos; pos = msg.find(tmpPath, pos)) {
            msg.replace(pos, tmpPath.size(), finalPath);
            pos += finalPath.size();
        }
    }
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    msg = trim(msg);
    return msg.empty() ? "unknown image I/O error" : msg;
}

// The codecs' messages start with the path they were given; ours add it themselves.
inline std::string stripPathPrefix(const std::string& msg, const std::string& path) {
    const std::string prefix = path + ": ";
    return msg.compare(0, prefix.size(), prefix) == 0 ? msg.substr(prefix.size()) : msg;
}

inline Error inputError(const std::string& path, const std::string& what) {
    return Error(ErrorKind::Input, path + ": " + what);
}

inline Error writeError(const std::string& path, const std::string& what) {
    return Error(ErrorKind::Write, path + ": " + what);
}

inline std::string oneLine(std::string s) {
    for (char& c : s)
        if (c == '\n' || c == '\r') c = ' ';
    return s;
}

inline bool isIntegerFormat(imagefile::PixelType t) { return imagefile::isSmallInteger(t); }

}  // namespace gouache::imageio
