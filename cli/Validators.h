// Command-line checks shared by the subcommands: values that are nonsense are usage errors
// (exit 2) with their option's name, not silently read as "unset" or as a number.
#pragma once

#include <CLI/CLI.hpp>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <string>

namespace gouache::cli {

// An option given with an empty value (--frames '', -o ''): a mistake, not "unset".
inline const CLI::Validator NonEmpty(
    [](std::string& s) { return s.empty() ? std::string("must not be empty") : std::string(); }, "NONEMPTY");

// A finite number ≥ 0 (CLI::NonNegativeNumber lets nan and inf through).
inline const CLI::Validator FiniteNonNegative(
    [](std::string& s) {
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        if (s.empty() || !end || *end != '\0' || !std::isfinite(v) || v < 0)
            return "must be a finite number >= 0, found '" + s + "'";
        return std::string();
    },
    "NUMBER>=0");

// A byte count: digits with an optional unit K, M, G, T (or KiB, MiB, GiB, TiB; powers of 1024),
// e.g. 8G, 512MiB, 1073741824. Nothing when it is not one (or is 0, or overflows).
inline std::optional<std::size_t> parseByteSize(const std::string& s) {
    std::size_t i = 0;
    unsigned long long v = 0;
    while (i < s.size() && s[i] >= '0' && s[i] <= '9') {
        if (v > (~0ull - 9) / 10) return std::nullopt;
        v = v * 10 + unsigned(s[i++] - '0');
    }
    if (i == 0) return std::nullopt;
    std::string unit = s.substr(i);
    if (unit.size() == 3 && (unit[1] == 'i' || unit[1] == 'I') && (unit[2] == 'B' || unit[2] == 'b')) unit.resize(1);
    int shift = 0;
    if (unit.empty() || unit == "B") shift = 0;
    else if (unit.size() == 1 && std::string("kKmMgGtT").find(unit[0]) != std::string::npos)
        shift = 10 * int(1 + std::string("KMGT").find(char(std::toupper(unit[0]))));
    else return std::nullopt;
    if (v == 0 || (shift && v > (~0ull >> shift))) return std::nullopt;
    return std::size_t(v << shift);
}

inline const CLI::Validator ByteSize(
    [](std::string& s) {
        return parseByteSize(s) ? std::string()
                                : "must be a size in bytes such as 8G, 512MiB or 1073741824, found '" + s + "'";
    },
    "BYTES");

}  // namespace gouache::cli
