// The DateTime that Gouache writes into file headers (EXR capDate, TIFF DateTime, ...).
//
// OpenImageIO stamps the current time into every EXR it writes unless the spec has a DateTime,
// which would make two renders of the same graph differ in that header field. Output must be
// bit-identical across runs, so the stamp is deterministic: $SOURCE_DATE_EPOCH (seconds since
// 1970, the reproducible-builds convention) when it is set to a number, else the fixed value
// 1970:01:01 00:00:00 (epoch 0). Format: "YYYY:MM:DD HH:MM:SS", UTC, as EXIF and OIIO write it.
#pragma once

#include <cerrno>
#include <cstdlib>
#include <ctime>
#include <optional>
#include <string>

namespace gouache {

// $SOURCE_DATE_EPOCH when set to a non-negative integer, else nothing.
inline std::optional<long long> sourceDateEpoch() {
    const char* env = std::getenv("SOURCE_DATE_EPOCH");
    if (!env || !*env) return std::nullopt;
    char* end = nullptr;
    errno = 0;
    long long v = std::strtoll(env, &end, 10);
    if (errno != 0 || *end != '\0' || v < 0) return std::nullopt;
    return v;
}

inline std::string headerDateTime() {
    const std::time_t t = std::time_t(sourceDateEpoch().value_or(0));
    std::tm tm{};
    if (!gmtime_r(&t, &tm)) return "1970:01:01 00:00:00";
    char buf[64];
    if (std::strftime(buf, sizeof buf, "%Y:%m:%d %H:%M:%S", &tm) == 0) return "1970:01:01 00:00:00";
    return buf;
}

}  // namespace gouache
