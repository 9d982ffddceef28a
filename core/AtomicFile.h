// Nothing half-written: outputs go to a temporary file in the destination folder (same file
// system, same extension so format detection still works) and are renamed into place.
#pragma once

#include <string>

#include "core/Result.h"

namespace gouache {

// "dir/name.exr" → "dir/.name.gouache-tmp-<pid>-<n>.exr". The name is registered until
// commitTemporary or discardTemporary, so that a SIGTERM, SIGINT or SIGHUP removes the file
// (removeTemporariesOnSignals). The first time a process writes into a folder, it removes the
// temporaries there that processes no longer alive left (a SIGKILL, a power cut), by name.
std::string temporaryPathFor(const std::string& finalPath);
// Renames tmp over final (atomic on POSIX); removes tmp on failure. Errors are ErrorKind::Write.
Status commitTemporary(const std::string& tmpPath, const std::string& finalPath);
// Removes a temporary file left by a failed write (ignores errors).
void discardTemporary(const std::string& tmpPath);

// The exit code of a process stopped by SIGTERM, SIGINT or SIGHUP (cli's exit-code table).
inline constexpr int kExitInterrupted = 8;
// Installs handlers for SIGTERM, SIGINT and SIGHUP that remove the registered temporaries and
// exit with kExitInterrupted (a SIGKILL cannot be caught: the next run's folder scan cleans up).
void removeTemporariesOnSignals();

// Inputs are regular files: a folder, a device (/dev/zero, /dev/urandom), a FIFO or a socket
// would be refused late or read for ever. Empty when `path` is a regular file (symlinks
// followed) or does not exist (the open then says so); else why not, e.g. "is a FIFO".
std::string notARegularFile(const std::string& path);

}  // namespace gouache
