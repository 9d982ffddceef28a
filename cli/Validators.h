// Command-line checks shared by the subcommands: values that are nonsense are usage errors
// (exit 2) with their option's name, not silently read as "unset" or as a number.
#pragma once

#include <CLI/CLI.hpp>

#include <cmath>
#include <cstdlib>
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

}  // namespace gouache::cli
