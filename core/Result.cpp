#include "core/Result.h"

namespace gouache {

const char* errorKindName(ErrorKind kind) {
    switch (kind) {
        case ErrorKind::Internal: return "internal error";
        case ErrorKind::Usage: return "usage error";
        case ErrorKind::InvalidGraph: return "invalid graph";
        case ErrorKind::Input: return "input error";
        case ErrorKind::Gpu: return "GPU initialisation error";
        case ErrorKind::Execution: return "execution error";
        case ErrorKind::Write: return "write error";
        case ErrorKind::Forbidden: return "path not allowed";
    }
    return "error";
}

int exitCodeFor(ErrorKind kind) {
    switch (kind) {
        case ErrorKind::Internal: return 1;
        case ErrorKind::Usage: return 2;
        case ErrorKind::InvalidGraph: return 3;
        case ErrorKind::Input: return 4;
        case ErrorKind::Gpu: return 5;
        case ErrorKind::Write: return 6;
        case ErrorKind::Execution: return 7;
        case ErrorKind::Forbidden: return 9;
    }
    return 1;
}

}  // namespace gouache
