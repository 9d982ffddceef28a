// Which folders a run may read from and write to: the sandbox for graphs from elsewhere (a farm
// or a web service running graphs it did not write). `--allow-read DIR` / `--allow-write DIR`
// (repeatable; `allow_read` / `allow_write` in a batch manifest) turn it on. Without them there is
// no restriction: a graph may name any file the process can open, as any program may.
//
// The trust model: the command line, the environment ($OCIO, $GOUACHE_*) and the disk cache
// folder are the operator's and are not restricted; everything a graph names is — every read
// node's file, every writer's file, OCIO configs and LUT files, the graph's `ocio_config`, and
// the LUT files a config the graph names reads (the operator's --ocio config reads its own).
// Once the sandbox is on, reads are allowed under the read and the write folders, writes only
// under the write folders (no --allow-write: no output may be written). A path is judged by
// where it resolves: relative to the graph's folder, `..` applied, and every symlink of the part
// that exists followed, so neither `..` nor a link leads out. Checked when the graph is planned
// (validate and plan too) and again when each file is opened; a folder changed in between by
// someone else (a race) is outside what this guards against.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "core/Result.h"

namespace gouache {

class PathPolicy {
public:
    // Every folder must exist; each is kept resolved (absolute, symlinks followed).
    static Result<PathPolicy> make(const std::vector<std::string>& readDirs, const std::vector<std::string>& writeDirs);

    // Nothing when `path` (absolute, or relative to the working folder) may be read / written;
    // else one line saying where it resolves and which folders are allowed.
    std::optional<std::string> refuseRead(const std::string& path) const;
    std::optional<std::string> refuseWrite(const std::string& path) const;

    // One file the operator named on the command line (--ocio, -o): allowed as well.
    void allowFile(const std::string& path, bool write);
    // Whether `path` is such a file (read): an operator's OCIO config reads its own LUTs freely.
    bool namedByOperator(const std::string& path) const;

    const std::vector<std::string>& readDirs() const { return readDirs_; }
    const std::vector<std::string>& writeDirs() const { return writeDirs_; }

private:
    std::vector<std::string> readDirs_, writeDirs_, readFiles_, writeFiles_;
};

// `path` absolute, `..` applied and the symlinks of its existing part followed ("" if the
// file system cannot say).
std::string resolvedForPolicy(const std::string& path);

}  // namespace gouache
