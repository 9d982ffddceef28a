#include "cli/Batch.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli/Validators.h"
#include "core/AtomicFile.h"
#include "gpu/GlBackend.h"
#include "graph/Evaluator.h"
#include "graph/Plan.h"

namespace gouache::cli {

namespace fs = std::filesystem;

void addBatchOptions(CLI::App* cmd, BatchArgs& a) {
    cmd->add_option("GRAPHS", a.graphs, "graph files (with --manifest: at most one, the default graph of the items)");
    cmd->add_option(
        "--manifest", a.manifest,
        "JSON list of items {\"name\", \"graph\", \"set\": {\"NODE.PARAM\": VALUE}, \"output\", \"frames\"}");
    cmd->add_option("--set", a.sets, "override a param in every item: NODE.PARAM=VALUE");
    cmd->add_option("--frames", a.frames.frames, "frames in Nuke's syntax (items without their own \"frames\")")
        ->check(NonEmpty);
    cmd->add_option("--start", a.frames.start, "first frame (with --end)");
    cmd->add_option("--end", a.frames.end, "last frame, inclusive (with --start)");
    cmd->add_option("--step", a.frames.step, "frame step with --start/--end");
    cmd->add_flag("--skip-existing", a.skipExisting,
                  "skip frames whose every output file exists and opens as an image");
    cmd->add_option("--progress", a.progress,
                    "bar (stderr), json (JSON lines on stdout) or none; default: bar on a terminal")
        ->check(CLI::IsMember({"auto", "bar", "json", "none"}));
    cmd->add_flag("--no-io-threads", a.noAsyncIO, "read and write files on the GPU thread");
    cmd->add_option("--gpu", a.gpu, "EGL platform: auto, surfaceless, device or device:N");
    cmd->add_option("--cache-size", a.cacheMb, "result cache budget in MiB, shared by all items (default 512)")
        ->check(FiniteNonNegative);
    cmd->add_flag("-q,--quiet", a.quiet, "print only failures and the summary");
    cmd->add_option("--allow-read", a.allowRead,
                    "sandbox for every item: files may be read only under this folder (repeatable)")
        ->check(NonEmpty);
    cmd->add_option("--allow-write", a.allowWrite,
                    "sandbox for every item: outputs may be written only under this folder (repeatable)")
        ->check(NonEmpty);
    cmd->add_option("--memory-limit", a.memoryLimit,
                    "texture memory each item's plan may take at its peak (8G, 512MiB, bytes); an item beyond it, or "
                    "beyond the device's memory, fails before any of its frames (exit 3) and the batch goes on")
        ->check(ByteSize);
}

Result<std::vector<BatchItem>> loadManifest(const std::string& path, const std::string& defaultGraph) {
    if (std::string why = notARegularFile(path); !why.empty())
        return Error(ErrorKind::Input, path + ": cannot read the manifest: " + why);
    std::ifstream in(path);
    if (!in) return Error(ErrorKind::Input, path + ": cannot read the manifest");
    std::stringstream ss;
    ss << in.rdbuf();
    nlohmann::json j = nlohmann::json::parse(ss.str(), nullptr, false);
    if (j.is_discarded()) return Error(ErrorKind::InvalidGraph, path + ": not valid JSON");
    const fs::path base = fs::absolute(path).parent_path();
    auto here = [&](const std::string& p) {
        return fs::path(p).is_absolute() ? p : (base / p).lexically_normal().string();
    };
    // "allow_read" / "allow_write": lists of folder names.
    auto folders = [&](const nlohmann::json& v, const std::string& at, std::vector<std::string>& into) -> Status {
        if (!v.is_array()) return Error(ErrorKind::InvalidGraph, at + ": expected a list of folders");
        for (std::size_t i = 0; i < v.size(); ++i) {
            if (!v[i].is_string() || v[i].get<std::string>().empty())
                return Error(ErrorKind::InvalidGraph, at + "/" + std::to_string(i) + ": expected a folder name");
            into.push_back(here(v[i].get<std::string>()));
        }
        return {};
    };
    std::vector<std::string> allowRead, allowWrite;  // the manifest's own, for every item
    if (j.is_object() && j.contains("items")) {
        for (auto it = j.begin(); it != j.end(); ++it) {
            const std::string at = path + ": /" + it.key();
            if (it.key() == "allow_read") GOUACHE_TRY(folders(it.value(), at, allowRead));
            else if (it.key() == "allow_write") GOUACHE_TRY(folders(it.value(), at, allowWrite));
            else if (it.key() != "items")
                return Error(ErrorKind::InvalidGraph, at + ": unknown key (expected items, allow_read, allow_write)");
        }
        nlohmann::json list = std::move(j["items"]);
        j = std::move(list);
    }
    if (!j.is_array())
        return Error(ErrorKind::InvalidGraph, path + ": expected a JSON array of items (or {\"items\": [...]})");
    std::vector<BatchItem> items;
    for (std::size_t i = 0; i < j.size(); ++i) {
        const auto& e = j[i];
        const std::string at = path + ": /" + std::to_string(i);
        if (!e.is_object()) return Error(ErrorKind::InvalidGraph, at + ": expected an object");
        BatchItem item;
        item.allowRead = allowRead;
        item.allowWrite = allowWrite;
        for (auto it = e.begin(); it != e.end(); ++it) {
            const std::string& k = it.key();
            const auto& v = it.value();
            if (k == "name" || k == "graph" || k == "output" || k == "frames") {
                if (!v.is_string()) return Error(ErrorKind::InvalidGraph, at + "/" + k + ": expected a string");
                std::string s = v.get<std::string>();
                if (k == "name") item.name = s;
                if (k == "graph") item.graph = here(s);
                if (k == "output") item.output = here(s);
                if (k == "frames") {
                    auto f = parseFrameRanges(s);
                    if (!f.ok()) return Error(ErrorKind::InvalidGraph, at + "/frames: " + f.error().message);
                    item.frames = *f;
                }
            } else if (k == "allow_read" || k == "allow_write") {
                GOUACHE_TRY(folders(v, at + "/" + k, k == "allow_read" ? item.allowRead : item.allowWrite));
            } else if (k == "set") {
                if (!v.is_object())
                    return Error(ErrorKind::InvalidGraph, at + "/set: expected {\"NODE.PARAM\": VALUE, ...}");
                for (auto s = v.begin(); s != v.end(); ++s) item.sets.push_back(s.key() + "=" + s.value().dump());
            } else {
                return Error(ErrorKind::InvalidGraph,
                             at + "/" + k +
                                 ": unknown key (expected name, graph, set, output, frames, allow_read, allow_write)");
            }
        }
        if (item.graph.empty()) item.graph = defaultGraph;
        if (item.graph.empty()) return Error(ErrorKind::Usage, at + ": no \"graph\" and no graph on the command line");
        if (item.name.empty()) item.name = "item " + std::to_string(i + 1);
        items.push_back(std::move(item));
    }
    if (items.empty()) return Error(ErrorKind::InvalidGraph, path + ": the manifest has no items");
    return items;
}

int cmdBatch(const BatchArgs& a, const BatchLoader& load) {
    auto common = framesFromOptions(a.frames);
    if (!common.ok()) return reportError("", common.error());

    std::vector<BatchItem> items;
    if (!a.manifest.empty()) {
        if (a.graphs.size() > 1)
            return reportError("",
                               Error(ErrorKind::Usage, "with --manifest give at most one graph (the items' default)"));
        auto m = loadManifest(a.manifest, a.graphs.empty() ? "" : a.graphs[0]);
        if (!m.ok()) return reportError("", m.error());
        items = std::move(*m);
    } else {
        if (a.graphs.empty()) return reportError("", Error(ErrorKind::Usage, "batch: give graph files or --manifest"));
        for (const auto& g : a.graphs) items.push_back(BatchItem{g, g, {}, "", std::nullopt, {}, {}});
    }
    for (auto& item : items) {
        item.sets.insert(item.sets.begin(), a.sets.begin(), a.sets.end());
        item.allowRead.insert(item.allowRead.begin(), a.allowRead.begin(), a.allowRead.end());
        item.allowWrite.insert(item.allowWrite.begin(), a.allowWrite.begin(), a.allowWrite.end());
    }

    const ProgressMode progress = parseProgress(a.progress);
    const bool quiet = a.quiet || progress == ProgressMode::Json;
    auto opts = gpu::parseGpuOption(a.gpu);
    if (!opts.ok()) return reportError("", opts.error());
    auto backend = gpu::GlBackend::create(*opts);
    if (!backend.ok()) return reportError("", backend.error());
    if (!quiet) std::printf("gpu: %s\n", (*backend)->describe().c_str());
    EvaluatorOptions eo;
    eo.cacheBytes = std::size_t(a.cacheMb * 1024 * 1024);
    eo.fuse = true;           // as `render` runs it (graph/Fusion.h)
    eo.foldConstants = true;  // likewise: pixel-wise nodes of constants at plan time
    eo.memoryLimit = a.memoryLimit.empty() ? 0 : parseByteSize(a.memoryLimit).value_or(0);
    eo.memoryLimitSource = "--memory-limit " + a.memoryLimit;
    // What an item's plan is held to before its first frame: the device's own limits and
    // --memory-limit, with the evaluator's messages.
    const gpu::DeviceLimits limits = (*backend)->limits().cappedAt(eo.memoryLimit, eo.memoryLimitSource);
    Evaluator ev(**backend, eo);

    std::vector<Error> failures;
    int worstCode = 0, ok = 0;
    auto rank = [](int code) {  // severity of an exit code, as worstExitCode orders kinds
        static const int order[] = {1, 5, 7, 6, 4, 3, 2};
        for (int i = 0; i < 7; ++i)
            if (order[i] == code) return 7 - i;
        return code ? 8 : 0;
    };
    for (std::size_t i = 0; i < items.size(); ++i) {
        const BatchItem& item = items[i];
        const std::string label = item.name;
        auto t0 = std::chrono::steady_clock::now();
        int code = 0;
        SequenceSummary sum;
        {
            std::optional<Graph> g;
            code = load(item, g);
            if (code == 0) {
                FrameList frames = item.frames ? *item.frames : common->value_or(FrameList{{g->settings().frame}});
                Status st = checkOutputPatterns(*g, frames, !item.output.empty());
                if (st.ok()) {
                    g->settings().frame = frames.frames.front();
                    // A bad graph, or one too big for the device, fails before any frame.
                    PlanOptions po;
                    po.fuse = eo.fuse;
                    po.foldConstants = eo.foldConstants;
                    po.inPlace = inPlaceRule(eo);
                    auto plan = Plan::build(*g, po);
                    if (!plan.ok()) st = plan.error();
                    else st = checkPlanFits(*g, *plan, limits);
                }
                if (!st.ok()) {
                    code = reportError(item.graph + ": ", st.error());
                } else {
                    SequenceOptions so;
                    so.frames = frames;
                    so.skipExisting = a.skipExisting;
                    so.progress = progress;
                    so.asyncIO = !a.noAsyncIO;
                    so.quiet = quiet;
                    so.item = label;
                    // renderSequence drains every write before `g` goes out of scope.
                    sum = renderSequence(
                        *g, ev, [&](const Graph& gr) { return ev.evaluate(gr); }, so);
                    for (const auto& e : sum.errors) reportError(item.graph + ": ", e);
                    code = worstExitCode(sum.errors);
                }
            }
        }
        double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (code == 0) ++ok;
        if (rank(code) > rank(worstCode)) worstCode = code;
        if (progress == ProgressMode::Json) {
            nlohmann::ordered_json j{{"event", "item"},        {"item", label},
                                     {"index", i + 1},         {"total", items.size()},
                                     {"graph", item.graph},    {"status", code == 0 ? "ok" : "failed"},
                                     {"exit_code", code},      {"rendered", sum.rendered},
                                     {"skipped", sum.skipped}, {"elapsed", std::round(seconds * 1000.0) / 1000.0}};
            std::printf("%s\n", j.dump().c_str());
            std::fflush(stdout);
        } else if (!a.quiet || code != 0) {
            std::printf("batch %zu/%zu %s: %s (%d rendered, %d skipped, %.3f s)\n", i + 1, items.size(), label.c_str(),
                        code == 0 ? "ok" : ("failed, exit " + std::to_string(code)).c_str(), sum.rendered, sum.skipped,
                        seconds);
        }
    }
    if (progress != ProgressMode::Json) std::printf("batch: %d of %zu item(s) ok\n", ok, items.size());
    return worstCode;
}

}  // namespace gouache::cli
