// Error values that travel with results (OpenImageIO style): the hot path never throws.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace gouache {

// What kind of failure; the CLI maps each kind to its own exit code.
enum class ErrorKind {
    Internal,      // a bug or an unexpected state
    Usage,         // bad command line or API misuse
    InvalidGraph,  // JSON syntax, schema or graph validation
    Input,         // a missing or unreadable input file
    Gpu,           // EGL/GL initialisation failure
    Execution,     // a pass failed at run time (shader compile, GL error)
    Write,         // an output could not be written
    Forbidden,     // a path outside the folders the sandbox allows (core/PathPolicy.h)
};

const char* errorKindName(ErrorKind kind);

// Exit codes of the `gouache` command, one per kind (documented in `gouache --help` and the
// README): 0 ok, 1 internal, 2 usage, 3 invalid graph, 4 unreadable input, 5 GPU/EGL
// initialisation, 6 write failure, 7 GPU execution failure; 8 is a stop by signal (core/AtomicFile.h);
// 9 a path the sandbox refuses.
// Never 33 and never above 125.
int exitCodeFor(ErrorKind kind);

struct Error {
    ErrorKind kind = ErrorKind::Internal;
    // One line: where it happened (function, JSON pointer, node id or file) and what.
    std::string message;
    // Where in its node the problem lies, as a JSON pointer suffix ("/params/path"), for errors
    // a node type reports about one of its params; the plan prefixes the node's pointer.
    std::string param;

    Error() = default;
    Error(ErrorKind k, std::string m) : kind(k), message(std::move(m)) {}
    // This error, about the param `name` ("/params/<name>").
    Error&& about(const std::string& name) && {
        param = "/params/" + name;
        return std::move(*this);
    }
};

// Several problems found at once (validation reports every problem, not the first).
struct Problem {
    std::string where;    // JSON pointer such as /nodes/blur1/params/sigma
    std::string message;  // what was expected and what was found
    // A pointer through a hostile key can be any length: past 200 characters it is cut, saying so.
    std::string line() const {
        if (where.empty()) return message;
        if (where.size() <= 200) return where + ": " + message;
        return where.substr(0, 160) + "... (a pointer of " + std::to_string(where.size()) + " characters): " + message;
    }
};

template <class T>
class [[nodiscard]] Result {
public:
    Result(T value) : v_(std::move(value)) {}
    Result(Error error) : v_(std::move(error)) {}

    bool ok() const { return v_.index() == 0; }
    explicit operator bool() const { return ok(); }
    bool has_error() const { return !ok(); }

    T& value() & { return std::get<0>(v_); }
    const T& value() const& { return std::get<0>(v_); }
    T&& value() && { return std::get<0>(std::move(v_)); }
    T* operator->() { return &value(); }
    const T* operator->() const { return &value(); }
    T& operator*() & { return value(); }
    const T& operator*() const& { return value(); }

    const Error& error() const { return std::get<1>(v_); }
    const std::string& geterror() const { return error().message; }

private:
    std::variant<T, Error> v_;
};

template <>
class [[nodiscard]] Result<void> {
public:
    Result() = default;
    Result(Error error) : e_(std::move(error)) {}
    bool ok() const { return !e_.has_value(); }
    explicit operator bool() const { return ok(); }
    bool has_error() const { return !ok(); }
    const Error& error() const { return *e_; }
    const std::string& geterror() const { return e_->message; }

private:
    std::optional<Error> e_;
};

using Status = Result<void>;

inline Error makeError(ErrorKind kind, std::string message) { return Error(kind, std::move(message)); }

// One message line as it may be printed: control characters (a NUL, a newline from a hostile
// value) written as \xNN, so the line is neither cut short nor split.
inline std::string printable(const std::string& line) {
    static const char* hex = "0123456789abcdef";
    std::string out;
    out.reserve(line.size());
    for (unsigned char c : line) {
        if (c < 0x20 || c == 0x7f) {
            out += "\\x";
            out += hex[c >> 4];
            out += hex[c & 15];
        } else {
            out += char(c);
        }
    }
    return out;
}

}  // namespace gouache

// Propagate an error from an expression returning Result<...>.
#define GOUACHE_TRY(expr)                                        \
    do {                                                         \
        auto&& gouache_try_r_ = (expr);                          \
        if (!gouache_try_r_.ok()) return gouache_try_r_.error(); \
    } while (0)
