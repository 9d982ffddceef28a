// Nothing half-written: outputs go to a temporary file in the destination folder (same file
// system, same extension so format detection still works) and are renamed into place.
#pragma once

#include <string>

#include "core/Result.h"

namespace gouache {

// "dir/name.exr" → "dir/.name.gouache-tmp-<pid>-<n>.exr"
std::string temporaryPathFor(const std::string& finalPath);
// Renames tmp over final (atomic on POSIX); removes tmp on failure. Errors are ErrorKind::Write.
Status commitTemporary(const std::string& tmpPath, const std::string& finalPath);
// Removes a temporary file left by a failed write (ignores errors).
void discardTemporary(const std::string& tmpPath);

// Inputs are regular files: a folder, a device (/dev/zero, /dev/urandom), a FIFO or a socket
// would be refused late or read for ever. Empty when `path` is a regular file (symlinks
// followed) or does not exist (the open then says so); else why not, e.g. "is a FIFO".
std::string notARegularFile(const std::string& path);

}  // namespace gouache
