// `gouache batch`: many renders in one process (one GPU context, one evaluator and its caches).
//
//   gouache batch a.json b.json c.json [--frames 1-10] ...     every graph, same options
//   gouache batch comp.json --manifest variants.json ...        one graph, a list of variants
//
// A manifest is a JSON array of items (or {"items": [...]}); each item is an object with, all
// optional: "name" (label in messages), "graph" (a graph file instead of the command line's),
// "set" ({"NODE.PARAM": VALUE, ...}, as --set; VALUE is any JSON value), "output" (as -o),
// "frames" (Nuke syntax, as --frames; else the command line's frames), "allow_read" and
// "allow_write" (lists of folders: the sandbox of core/PathPolicy.h, added to the command line's
// --allow-read/--allow-write and to the manifest's own top-level lists, given as
// {"allow_read": [...], "allow_write": [...], "items": [...]}). Relative "graph", "output" and
// folder paths resolve against the manifest's folder.
// Items run in order; a failed item is reported and the batch goes on. Exit code: 0 when every
// item succeeded, else the most severe failure's code (cli/Sequence.h worstExitCode).
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "cli/Sequence.h"
#include "graph/Graph.h"

namespace gouache::cli {

struct BatchArgs {
    std::vector<std::string> graphs;
    std::string manifest;
    std::vector<std::string> sets;  // applied to every item, before the item's own
    FrameOptions frames;
    bool skipExisting = false;
    std::string progress = "auto";
    bool noAsyncIO = false;
    std::string gpu = "auto";
    double cacheMb = kSequenceCacheMiB;
    bool quiet = false;
    std::vector<std::string> allowRead, allowWrite;  // the sandbox for every item
    std::string memoryLimit;                         // --memory-limit for every item's plan ("": the device's)
};

void addBatchOptions(CLI::App* cmd, BatchArgs& args);

struct BatchItem {
    std::string name;
    std::string graph;
    std::vector<std::string> sets;  // "NODE.PARAM=VALUE"
    std::string output;             // "" : the graph's own write nodes
    std::optional<FrameList> frames;
    std::vector<std::string> allowRead, allowWrite;  // the sandbox's folders (empty, both: none)
};

// Loads a graph with overrides and output applied (main.cpp's loadGraph + applyOutput); prints
// its problems and returns an exit code (0: ok).
using BatchLoader = std::function<int(const BatchItem& item, std::optional<Graph>& out)>;

// The items of a manifest (Usage/InvalidGraph/Input errors name the item's JSON pointer).
Result<std::vector<BatchItem>> loadManifest(const std::string& path, const std::string& defaultGraph);

int cmdBatch(const BatchArgs& args, const BatchLoader& load);

}  // namespace gouache::cli
