#include "cli/Farm.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <sys/wait.h>

#include "cli/RangePlan.h"
#include "cli/Sequence.h"
#include "cli/Validators.h"
#include "core/FramePattern.h"

namespace gouache::cli {

namespace fs = std::filesystem;

namespace {

void addCommon(CLI::App* cmd, FarmArgs& a) {
    cmd->add_option("GRAPH", a.graph, "graph file (JSON); loaded and checked now, named by absolute path in the tasks")
        ->required();
    cmd->add_option("-o,--output", a.output, "output file pattern (as render -o), e.g. out.####.exr")->check(NonEmpty);
    cmd->add_option("--set", a.sets, "override a param in every task: NODE.PARAM=VALUE");
    cmd->add_option("--size", a.size, "graph size WxH (as render --size)");
    cmd->add_option("--format", a.format, "working format: half or float")->check(CLI::IsMember({"half", "float"}));
    cmd->add_option("--gpu", a.gpu, "EGL platform of the tasks (as render --gpu)");
    cmd->add_option("--allow-read", a.allowRead, "sandbox of every task (as render --allow-read; repeatable)")
        ->check(NonEmpty);
    cmd->add_option("--allow-write", a.allowWrite, "sandbox of every task (as render --allow-write; repeatable)")
        ->check(NonEmpty);
    cmd->add_option("--gouache", a.gouache, "the gouache executable the tasks run (default: this one, absolute path)");
}

// The command every task runs, without its frame arguments.
std::vector<std::string> renderCommand(const FarmArgs& a) {
    std::string exe = a.gouache;
    if (exe.empty()) {
        std::error_code ec;
        exe = fs::read_symlink("/proc/self/exe", ec).string();
        if (ec || exe.empty()) exe = "gouache";
    } else if (exe.find('/') != std::string::npos) {
        exe = fs::absolute(exe).lexically_normal().string();
    }
    std::vector<std::string> cmd{exe, "render", fs::absolute(a.graph).lexically_normal().string()};
    if (!a.output.empty()) cmd.insert(cmd.end(), {"-o", fs::absolute(a.output).lexically_normal().string()});
    for (const auto& s : a.sets) cmd.insert(cmd.end(), {"--set", s});
    if (!a.size.empty()) cmd.insert(cmd.end(), {"--size", a.size});
    if (!a.format.empty()) cmd.insert(cmd.end(), {"--format", a.format});
    if (!a.gpu.empty()) cmd.insert(cmd.end(), {"--gpu", a.gpu});
    for (const auto& d : a.allowRead)
        cmd.insert(cmd.end(), {"--allow-read", fs::absolute(d).lexically_normal().string()});
    for (const auto& d : a.allowWrite)
        cmd.insert(cmd.end(), {"--allow-write", fs::absolute(d).lexically_normal().string()});
    if (!a.memoryLimit.empty()) cmd.insert(cmd.end(), {"--memory-limit", a.memoryLimit});
    cmd.insert(cmd.end(), {"--skip-existing", "--progress", "json"});
    return cmd;
}

std::string joinQuoted(const std::vector<std::string>& words) {
    std::string s;
    for (const auto& w : words) s += (s.empty() ? "" : " ") + shellQuote(w);
    return s;
}

// Deadline splits Arguments itself (no shell): double quotes around words that need them.
std::string joinDoubleQuoted(const std::vector<std::string>& words) {
    std::string s;
    for (const auto& w : words) {
        std::string q = w;
        if (shellQuote(w) != w) {
            q = "\"";
            for (char c : w) q += c == '"' || c == '\\' ? std::string("\\") + c : std::string(1, c);
            q += "\"";
        }
        s += (s.empty() ? "" : " ") + q;
    }
    return s;
}

// Renders nothing: the graph loads and checks with the same overrides the tasks use, and a
// several-frame render has a frame pattern in each write path.
int checkGraph(const FarmArgs& a, const FarmLoader& load, const FrameList& frames,
               std::optional<Graph>* loaded = nullptr) {
    std::optional<Graph> g;
    if (int rc = load(a, g)) return rc;
    if (loaded) *loaded = g;
    if (Status st = checkOutputPatterns(*g, frames, !a.output.empty()); !st.ok())
        return reportError(a.graph + ": ", st.error());
    // The sandbox, on every path param at the first frame, without opening anything (inputs may
    // not exist yet when the job is made): writers' paths must be writable, the rest readable.
    if (g->settings().paths)
        for (const Node& n : g->nodes())
            for (const ParamSpec& spec : n.type->params) {
                if (spec.type != ParamType::Path) continue;
                const std::string value = n.paramSet(frames.frames.front()).getString(spec.name);
                if (value.empty()) continue;
                const std::string path = resolvePath(g->baseDir(), expandFramePattern(value, frames.frames.front()));
                Status st = n.type->isSink() ? allowedToWrite(g->settings(), path, spec.name)
                                             : allowedToRead(g->settings(), path, spec.name);
                if (!st.ok()) return reportError(a.graph + ": /nodes/" + n.id + st.error().param + ": ", st.error());
            }
    return 0;
}

std::string mib(std::size_t bytes) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.0f MiB", double(bytes) / double(1 << 20));
    return buf;
}

// What each array task asks for: the GPU and CPUs by the platform, memory from the plans of its
// chunk's frames (the largest over the chunks) unless --mem gives it.
SlurmResources slurmResources(const FarmArgs& a, const Graph& g, const std::vector<std::vector<int>>& chunks) {
    SlurmResources r;
    const bool device = a.gpu.rfind("device", 0) == 0;
    r.softwareRasteriser = !device;
    r.cpusPerTask = a.cpusPerTask > 0 ? a.cpusPerTask : device ? 2 : 4;
    r.gres = a.gres == "none" ? "" : !a.gres.empty() ? a.gres : device ? "gpu:1" : "";
    if (!a.mem.empty()) {
        r.memBytes = parseByteSize(a.mem).value_or(0);
        r.memWhy = "given (--mem " + a.mem + ")";
        return r;
    }
    const std::size_t limit = a.memoryLimit.empty() ? 0 : parseByteSize(a.memoryLimit).value_or(0);
    HostMemory worst;
    std::size_t worstChunk = 0, planned = 0;
    std::string unplanned;  // the first chunk that could not be planned (an input not there yet)
    for (std::size_t c = 0; c < chunks.size(); ++c) {
        const FrameList frames{chunks[c]};
        const std::size_t budget = std::size_t(cacheBudgetMiB(-1, frames.size()) * 1024 * 1024);
        auto m = estimateHostMemory(g, frames, r.softwareRasteriser, budget, limit);
        if (!m.ok()) {
            if (unplanned.empty()) unplanned = "task " + std::to_string(c) + ": " + m.error().message;
            continue;
        }
        ++planned;
        if (m->total() > worst.total()) worst = *m, worstChunk = c;
    }
    if (!planned) {
        std::fprintf(stderr, "gouache: farm slurm: no #SBATCH --mem line: %s (give --mem)\n",
                     printable(unplanned).c_str());
        return r;
    }
    if (!unplanned.empty())
        std::fprintf(stderr, "gouache: farm slurm: --mem sized from the %zu of %zu task(s) that could be planned; %s\n",
                     planned, chunks.size(), printable(unplanned).c_str());
    r.memBytes = slurmMemWithMargin(worst.total());
    const std::string tiled =
        worst.tiles > 0 ? " of one " + std::to_string(worst.tile.width) + "x" + std::to_string(worst.tile.height) +
                              " tile (render cuts the frame into " + std::to_string(worst.tiles) + ")"
                        : std::string();
    r.memWhy = "the plan's estimate for task " + std::to_string(worstChunk) + ", " + mib(worst.total()) + " = " +
               mib(worst.baseline) + " baseline + " + mib(worst.textures) +
               (r.softwareRasteriser
                    ? " textures" + tiled + (worst.tiles ? "" : " and result cache") + " (llvmpipe: host memory)"
                    : " textures" + tiled + " (GPU memory on the device platform)") +
               " + " + mib(worst.writes) + " write staging + " + mib(worst.reads) +
               " read staging; x1.2, rounded up to 64 MiB" +
               (unplanned.empty() ? std::string()
                                  : "; " + std::to_string(chunks.size() - planned) +
                                        " task(s) could not be planned (an input missing) and ask for the same");
    return r;
}

std::string slurmScript(const FarmArgs& a, const FrameList& frames, const std::vector<std::vector<int>>& chunks,
                        const std::string& logDir, const SlurmResources& res) {
    std::ostringstream s;
    const std::vector<std::string> cmd = renderCommand(a);
    s << "#!/bin/bash\n"
      << "# Written by `gouache farm slurm` (gouache " << GOUACHE_VERSION << "): " << describeFrames(frames) << " of "
      << fs::absolute(a.graph).lexically_normal().string() << ",\n"
      << "# " << chunks.size() << " array task(s) of up to " << a.chunk
      << " frame(s). Task i renders CHUNKS[i]; a failed task is\n"
      << "# retried alone with `sbatch --array=i THIS_SCRIPT` (frames already written are skipped).\n"
      << "#SBATCH --job-name=" << a.jobName << "\n"
      << "#SBATCH --array=0-" << chunks.size() - 1 << "\n"
      << "#SBATCH --output=" << logDir << "/%x_%A_%a.out\n"
      << "#SBATCH --ntasks=1\n";
    if (!a.partition.empty()) s << "#SBATCH --partition=" << a.partition << "\n";
    if (!a.time.empty()) s << "#SBATCH --time=" << a.time << "\n";
    s << "#SBATCH --cpus-per-task=" << res.cpusPerTask << "\n";
    if (res.memBytes) {
        s << "# --mem: " << res.memWhy << "\n";
        s << "#SBATCH --mem=" << ((res.memBytes + (std::size_t(1) << 20) - 1) >> 20) << "M\n";  // MiB, up
    }
    if (!res.gres.empty()) s << "#SBATCH --gres=" << res.gres << "\n";
    if (!a.account.empty()) s << "#SBATCH --account=" << a.account << "\n";
    if (!a.qos.empty()) s << "#SBATCH --qos=" << a.qos << "\n";
    if (!a.dependency.empty()) s << "#SBATCH --dependency=" << a.dependency << "\n";
    for (const auto& line : a.sbatchLines) s << "#SBATCH " << line << "\n";
    s << "set -u\n";
    // llvmpipe starts a thread per core of the machine; the task has the CPUs it asked for.
    if (res.softwareRasteriser) s << "export LP_NUM_THREADS=${SLURM_CPUS_PER_TASK:-" << res.cpusPerTask << "}\n";
    s << "CHUNKS=(\n";
    for (std::size_t i = 0; i < chunks.size(); ++i)
        s << "  " << shellQuote(nukeFrames(chunks[i])) << "  # " << i << "\n";
    s << ")\n"
      << "i=${SLURM_ARRAY_TASK_ID:-}\n"
      << "if ! [[ \"$i\" =~ ^[0-9]+$ ]] || (( i >= ${#CHUNKS[@]} )); then\n"
      << "  echo \"gouache farm: SLURM_ARRAY_TASK_ID='$i' is not an index 0-$(( ${#CHUNKS[@]} - 1 )) of this job "
         "array\" >&2\n"
      << "  exit 2\n"
      << "fi\n"
      << "echo \"gouache farm: task $i on ${HOSTNAME:-?}: frames ${CHUNKS[$i]}\" >&2\n"
      << "exec " << joinQuoted(cmd) << " --frames=\"${CHUNKS[$i]}\"\n";
    return s.str();
}

// Runs `sbatch --parsable SCRIPT`; the job id, or the error with sbatch's message.
Result<std::string> submit(const std::string& script) {
    std::string out;
    FILE* p = popen(("sbatch --parsable " + shellQuote(script) + " 2>&1").c_str(), "r");
    if (!p) return Error(ErrorKind::Usage, "--submit: cannot run sbatch");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) out.append(buf, n);
    const int status = pclose(p);
    while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
        return Error(
            ErrorKind::Usage,
            "--submit: sbatch failed" +
                (WIFEXITED(status) && WEXITSTATUS(status) == 127 ? std::string(" (not installed?)") : std::string()) +
                (out.empty() ? "" : ": " + out) + "; the script is " + script);
    // --parsable prints "jobid" or "jobid;cluster".
    std::string id = out.substr(out.rfind('\n') == std::string::npos ? 0 : out.rfind('\n') + 1);
    return id.substr(0, id.find(';'));
}

int cmdSlurm(const FarmArgs& a, const FarmLoader& load) {
    if (a.frames.empty()) return reportError("", Error(ErrorKind::Usage, "farm slurm: --frames is required"));
    auto frames = parseFrameRanges(a.frames);
    if (!frames.ok()) return reportError("--frames: ", frames.error());
    std::optional<Graph> graph;
    if (int rc = checkGraph(a, load, *frames, &graph)) return rc;
    const auto chunks = chunkFrames(*frames, a.chunk);

    std::error_code ec;
    std::string logDir = fs::absolute(a.logDir.empty() ? "." : a.logDir).lexically_normal().string();
    while (logDir.size() > 1 && logDir.back() == '/') logDir.pop_back();
    for (char c : a.jobName)
        if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.'))
            return reportError(
                "", Error(ErrorKind::Usage,
                          "--job-name may hold letters, digits, '_', '-' and '.' only, found '" + a.jobName + "'"));
    // Both go into the script as #SBATCH lines: a newline or a shell character would be a command.
    auto onlyChars = [](const std::string& v, const char* extra) {
        for (char c : v)
            if (!(std::isalnum(static_cast<unsigned char>(c)) || std::strchr(extra, c))) return false;
        return true;
    };
    if (!onlyChars(a.partition, "_-.,"))
        return reportError(
            "", Error(ErrorKind::Usage, "--partition may hold letters, digits, '_', '-', '.' and ',' only, found " +
                                            ("'" + printable(a.partition) + "'")));
    if (!onlyChars(a.time, ":-"))
        return reportError(
            "", Error(ErrorKind::Usage, "--time is Slurm's [D-]HH:MM:SS or minutes (digits, ':' and '-'), found " +
                                            ("'" + printable(a.time) + "'")));
    struct Word {
        const char* option;
        const std::string& value;
        const char* extra;
        const char* what;
    };
    for (const Word& w : {Word{"--account", a.account, "_-.", "letters, digits, '_', '-' and '.'"},
                          Word{"--qos", a.qos, "_-.", "letters, digits, '_', '-' and '.'"},
                          Word{"--dependency", a.dependency, ":,?_+-", "Slurm's type:jobid[:jobid][,...] or singleton"},
                          Word{"--gres", a.gres, ":,_.-", "Slurm's name[:type]:count[,...]"}})
        if (!onlyChars(w.value, w.extra))
            return reportError("", Error(ErrorKind::Usage, std::string(w.option) + " is " + w.what + ", found '" +
                                                               printable(w.value) + "'"));
    for (const auto& line : a.sbatchLines)
        if (line.size() < 2 || line[0] != '-' || printable(line) != line || line.find('\n') != std::string::npos)
            return reportError("", Error(ErrorKind::Usage,
                                         "--sbatch takes one sbatch option per use, e.g. "
                                         "--sbatch=--exclusive; found '" +
                                             printable(line) + "'"));
    for (const std::string* size : {&a.mem, &a.memoryLimit})
        if (!size->empty() && parseByteSize(*size).value_or(0) < (std::size_t(1) << 20))
            return reportError(
                "", Error(ErrorKind::Usage, std::string(size == &a.mem ? "--mem" : "--memory-limit") +
                                                " is a size of at least 1 MiB such as 8G or 512MiB, found '" +
                                                printable(*size) + "'"));
    const SlurmResources resources = slurmResources(a, *graph, chunks);
    // sbatch does not create the folder of --output; a task would fail without a log.
    fs::create_directories(logDir, ec);
    if (ec) return reportError("", Error(ErrorKind::Write, logDir + ": cannot create the log folder: " + ec.message()));
    const std::string text = slurmScript(a, *frames, chunks, logDir, resources);

    std::string scriptPath = a.script;
    if (scriptPath.empty() && a.submit) scriptPath = logDir + "/" + a.jobName + ".sbatch";
    if (scriptPath.empty()) {
        std::fputs(text.c_str(), stdout);
        return 0;
    }
    scriptPath = fs::absolute(scriptPath).lexically_normal().string();
    // A FIFO or a device would block or swallow the script: only a regular file (or a new one).
    if (fs::exists(scriptPath, ec) && !fs::is_regular_file(scriptPath, ec))
        return reportError("", Error(ErrorKind::Write, scriptPath + ": --script exists and is not a regular file"));
    {
        std::ofstream f(scriptPath, std::ios::binary | std::ios::trunc);
        f << text;
        if (!f.flush()) return reportError("", Error(ErrorKind::Write, scriptPath + ": cannot write the script"));
    }
    fs::permissions(scriptPath, fs::perms::owner_exec | fs::perms::group_exec, fs::perm_options::add, ec);
    if (!a.submit) {
        std::printf("wrote %s: %zu array task(s), %s in chunks of %d\n", scriptPath.c_str(), chunks.size(),
                    describeFrames(*frames).c_str(), a.chunk);
        return 0;
    }
    auto id = submit(scriptPath);
    if (!id.ok()) return reportError("", id.error());
    std::printf("submitted job %s: array 0-%zu, %s in chunks of %d; script %s, logs %s/%s_%s_<task>.out\n", id->c_str(),
                chunks.size() - 1, describeFrames(*frames).c_str(), a.chunk, scriptPath.c_str(), logDir.c_str(),
                a.jobName.c_str(), id->c_str());
    return 0;
}

int cmdTemplate(const FarmArgs& a, const FarmLoader& load, bool deadline) {
    // A farm task renders several frames: every write path needs a frame pattern.
    if (int rc = checkGraph(a, load, FrameList{{0, 1}})) return rc;
    std::vector<std::string> cmd = renderCommand(a);
    const std::string start = deadline ? "<STARTFRAME>" : "#FRAME_START#";
    const std::string end = deadline ? "<ENDFRAME>" : "#FRAME_END#";
    if (!deadline) {
        // OpenCue: the layer's command; the chunk size is the layer's.
        std::printf("%s --start %s --end %s\n", joinQuoted(cmd).c_str(), start.c_str(), end.c_str());
        return 0;
    }
    // Deadline's CommandLine plugin: a job info file and a plugin info file (deadlinecommand JOB PLUGIN).
    std::vector<std::string> args(cmd.begin() + 1, cmd.end());
    std::printf("# job info file\nPlugin=CommandLine\nName=%s\n", a.jobName.c_str());
    if (!a.frames.empty()) {
        auto frames = parseFrameRanges(a.frames);
        if (!frames.ok()) return reportError("--frames: ", frames.error());
        std::printf("Frames=%s\nChunkSize=%d\n", a.frames.c_str(), a.chunk);
    }
    std::printf("# plugin info file\nExecutable=%s\nArguments=%s --start %s --end %s\n", cmd[0].c_str(),
                joinDoubleQuoted(args).c_str(), start.c_str(), end.c_str());
    return 0;
}

}  // namespace

std::string shellQuote(const std::string& t) {
    bool plain = !t.empty();
    for (char c : t)
        if (!(std::isalnum(static_cast<unsigned char>(c)) ||
              std::string_view("_@%+=:,./-").find(c) != std::string_view::npos))
            plain = false;
    if (plain) return t;
    std::string q = "'";
    for (char c : t) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

std::size_t slurmMemWithMargin(std::size_t estimate) {
    const std::size_t step = std::size_t(64) << 20;
    const auto withMargin = std::size_t(double(estimate) * kSlurmMemMargin);
    return (withMargin + step - 1) / step * step;
}

std::vector<std::vector<int>> chunkFrames(const FrameList& list, int chunk) {
    std::vector<std::vector<int>> out;
    const std::size_t n = chunk < 1 ? 1 : std::size_t(chunk);
    for (std::size_t i = 0; i < list.frames.size(); i += n)
        out.emplace_back(list.frames.begin() + i, list.frames.begin() + std::min(list.frames.size(), i + n));
    return out;
}

std::string nukeFrames(const std::vector<int>& f) {
    std::string s;
    std::size_t i = 0;
    while (i < f.size()) {
        // The longest arithmetic run from i (two frames make a range only when consecutive).
        std::size_t j = i;
        if (i + 1 < f.size()) {
            const long long d = static_cast<long long>(f[i + 1]) - f[i];
            j = i + 1;
            while (j + 1 < f.size() && static_cast<long long>(f[j + 1]) - f[j] == d) ++j;
            if (j == i + 1 && d != 1 && d != -1) j = i;
        }
        if (!s.empty()) s += ",";
        if (j == i) {
            s += std::to_string(f[i]);
        } else {
            const long long step = std::llabs(static_cast<long long>(f[i + 1]) - f[i]);
            s += std::to_string(f[i]) + "-" + std::to_string(f[j]);
            if (step != 1) s += "x" + std::to_string(step);
        }
        i = j + 1;
    }
    return s;
}

CLI::App* addFarmCommands(CLI::App& app, FarmArgs& a) {
    CLI::App* farm =
        app.add_subcommand("farm", "render on a farm: Slurm job arrays, OpenCue and Deadline command templates");
    farm->require_subcommand(1);
    a.slurm =
        farm->add_subcommand("slurm", "write (and with --submit, sbatch) a job-array script: one array task per chunk");
    addCommon(a.slurm, a);
    a.slurm->add_option("--frames", a.frames, "frames in Nuke's syntax: 1-1000, 1-100x2, 1,5,10-20 (required)")
        ->check(NonEmpty);
    a.slurm->add_option("--chunk", a.chunk, "frames per array task (default 10)")->check(CLI::Range(1, 1000000));
    a.slurm->add_option("--partition", a.partition, "Slurm partition (#SBATCH --partition)");
    a.slurm->add_option("--time", a.time, "time limit per task (#SBATCH --time), e.g. 00:30:00");
    a.slurm->add_option("--job-name", a.jobName, "job name (default gouache)");
    a.slurm->add_option("--output-dir", a.logDir, "folder of the task logs NAME_JOB_TASK.out (default: here; created)");
    a.slurm->add_option("--script", a.script,
                        "where to write the script (default: stdout; with --submit OUTPUT_DIR/NAME.sbatch)");
    a.slurm->add_flag("--submit", a.submit, "submit the script with sbatch and print the job id");
    a.slurm->add_option("--mem", a.mem,
                        "memory per task (#SBATCH --mem), e.g. 8G; default: the plan's estimate for the chunk's "
                        "frames x1.2 (the script says how it was sized)");
    a.slurm->add_option("--memory-limit", a.memoryLimit,
                        "texture memory limit of every task (render --memory-limit); bounds the textures in the "
                        "--mem estimate");
    a.slurm->add_option("--gres", a.gres,
                        "generic resources (#SBATCH --gres); default gpu:1 with --gpu device[:N], "
                        "none otherwise; 'none' for no line");
    a.slurm
        ->add_option("--cpus-per-task", a.cpusPerTask,
                     "CPUs per task (#SBATCH --cpus-per-task; llvmpipe's LP_NUM_THREADS follows it); default 2 "
                     "with --gpu device, else 4")
        ->check(CLI::Range(1, 4096));
    a.slurm->add_option("--account", a.account, "Slurm account (#SBATCH --account)");
    a.slurm->add_option("--qos", a.qos, "quality of service (#SBATCH --qos)");
    a.slurm->add_option("--dependency", a.dependency,
                        "run after other jobs (#SBATCH --dependency), e.g. afterok:1234 for a comp after its renders");
    a.slurm->add_option("--sbatch", a.sbatchLines,
                        "an extra #SBATCH line's option, e.g. --sbatch=--exclusive (repeatable)");
    a.opencue = farm->add_subcommand("opencue", "print the OpenCue layer command (#FRAME_START# / #FRAME_END#)");
    addCommon(a.opencue, a);
    a.deadline =
        farm->add_subcommand("deadline", "print Deadline CommandLine job and plugin info (<STARTFRAME> / <ENDFRAME>)");
    addCommon(a.deadline, a);
    a.deadline->add_option("--frames", a.frames, "the job's frame list (Frames=), Nuke syntax")->check(NonEmpty);
    a.deadline->add_option("--chunk", a.chunk, "frames per task (ChunkSize=, default 10)")
        ->check(CLI::Range(1, 1000000));
    a.deadline->add_option("--job-name", a.jobName, "job name (default gouache)");
    return farm;
}

int cmdFarm(const FarmArgs& a, const FarmLoader& load) {
    if (a.slurm && *a.slurm) return cmdSlurm(a, load);
    if (a.opencue && *a.opencue) return cmdTemplate(a, load, false);
    if (a.deadline && *a.deadline) return cmdTemplate(a, load, true);
    return reportError("", Error(ErrorKind::Usage, "farm: name slurm, opencue or deadline"));
}

}  // namespace gouache::cli
