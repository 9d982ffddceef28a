// `gouache farm`: the Slurm job-array script (chunks, quoting, what each array task runs, exit
// codes passed through) checked by running the generated script with a stand-in for gouache, and
// the OpenCue/Deadline templates. The real Slurm round trip is tests/slurm/slurm-integration.sh.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "core/FrameRange.h"
#include "tests/TestSupport.h"

namespace fs = std::filesystem;

namespace {

struct ShRun {
    int code = -1;
    std::string out;
};

ShRun sh(const std::string& cmd) {
    ShRun r;
    FILE* p = popen((cmd + " 2>&1").c_str(), "r");
    char buf[4096];
    while (std::size_t n = std::fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
    int status = pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

std::string readFile(const fs::path& p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

class Farm : public ::testing::Test {
protected:
    void SetUp() override {
        dir = fs::temp_directory_path() / ("gouache_farm_test_" + std::to_string(getpid()) + "_" +
                                           ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir);
        fs::create_directories(dir);
        graph = (dir / "g.json").string();
        std::ofstream(graph) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
          "nodes": {"c": {"type": "constant", "params": {"color": [1, 0, 0, 1]}},
                    "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.####.png"}}},
          "outputs": ["w"]})";
        // Stands in for gouache in the tasks: records its arguments one per line, exits $FAKE_RC.
        fake = (dir / "fake-gouache").string();
        std::ofstream(fake)
            << "#!/bin/bash\nprintf '%s\\n' \"$@\" > \"$(dirname \"$0\")/args.txt\"\nexit ${FAKE_RC:-0}\n";
        fs::permissions(fake, fs::perms::owner_all);
    }
    void TearDown() override { fs::remove_all(dir); }

    std::string cli(const std::string& args) { return std::string(GOUACHE_CLI) + " " + args; }
    // Writes the script for `frames`/`chunk`; returns its text.
    std::string script(const std::string& frames, int chunk, const std::string& extra = "") {
        ShRun r = sh(cli("farm slurm " + graph + " --frames=" + frames + " --chunk " + std::to_string(chunk) +
                         " --gouache " + fake + " --script " + (dir / "job.sbatch").string() + " --output-dir " +
                         (dir / "logs").string() + " " + extra));
        EXPECT_EQ(r.code, 0) << r.out;
        return readFile(dir / "job.sbatch");
    }
    // The frame lists of the script's CHUNKS array, in order.
    static std::vector<std::string> chunks(const std::string& text) {
        std::vector<std::string> out;
        std::istringstream in(text);
        std::string line;
        bool inside = false;
        while (std::getline(in, line)) {
            if (line == "CHUNKS=(") inside = true;
            else if (line == ")") inside = false;
            else if (inside) out.push_back(line.substr(2, line.find("  #") - 2));
        }
        return out;
    }
    // Runs array task `index` of the script; the arguments the (fake) gouache got.
    ShRun task(int index, int fakeRc = 0) {
        fs::remove(dir / "args.txt");
        return sh("cd / && SLURM_ARRAY_TASK_ID=" + std::to_string(index) + " FAKE_RC=" + std::to_string(fakeRc) +
                  " bash " + (dir / "job.sbatch").string());
    }
    std::vector<std::string> taskArgs() {
        std::vector<std::string> out;
        std::istringstream in(readFile(dir / "args.txt"));
        for (std::string l; std::getline(in, l);) out.push_back(l);
        return out;
    }

    fs::path dir;
    std::string graph, fake;
};

TEST_F(Farm, SlurmScriptCutsTenFramesIntoChunksOfFour) {
    const std::string text = script("1-10", 4, "--partition debug --job-name shot_010");
    EXPECT_NE(text.find("#SBATCH --array=0-2\n"), std::string::npos) << text;
    EXPECT_NE(text.find("#SBATCH --partition=debug\n"), std::string::npos);
    EXPECT_NE(text.find("#SBATCH --job-name=shot_010\n"), std::string::npos);
    EXPECT_NE(text.find("#SBATCH --output=" + (dir / "logs").string() + "/%x_%A_%a.out\n"), std::string::npos) << text;
    EXPECT_TRUE(fs::is_directory(dir / "logs"));  // sbatch would not create it
    EXPECT_EQ(chunks(text), (std::vector<std::string>{"1-4", "5-8", "9-10"}));

    // Task 1 runs gouache render on frames 5-8 of the absolute graph path, from any folder.
    ShRun r = task(1);
    EXPECT_EQ(r.code, 0) << r.out;
    const auto args = taskArgs();
    const std::vector<std::string> expect{"render", graph, "--skip-existing", "--progress", "json", "--frames=5-8"};
    EXPECT_EQ(args, expect);
}

TEST_F(Farm, TaskExitCodeIsGouachesAndBadIndicesFail) {
    script("1-10", 4);
    EXPECT_EQ(task(2, 6).code, 6);  // a write failure stays a write failure for the farm
    EXPECT_EQ(taskArgs().back(), "--frames=9-10");
    EXPECT_EQ(task(3).code, 2);  // past the last chunk
    EXPECT_EQ(sh("SLURM_ARRAY_TASK_ID= bash " + (dir / "job.sbatch").string()).code, 2);
}

TEST_F(Farm, ChunksOfStepsNegativesAndListsReadBackAsTheSameFrames) {
    struct Case {
        std::string frames;
        int chunk;
        std::vector<std::string> expect;
    };
    const std::vector<Case> cases{
        {"1-20x2", 4, {"1-7x2", "9-15x2", "17,19"}},
        {"-3--1,5,7,9,20-10x5", 2, {"-3--2", "-1,5", "7,9", "20,15", "10"}},
        {"10-1", 3, {"10-8", "7-5", "4-2", "1"}},
        {"-5-5x5", 10, {"-5-5x5"}},
        {"1,2,4,8,16", 5, {"1-2,4,8,16"}},
        {"7", 10, {"7"}},
    };
    for (const auto& c : cases) {
        const auto got = chunks(script(c.frames, c.chunk));
        EXPECT_EQ(got, c.expect) << c.frames;
        // Together the chunks are the list, in its order.
        std::vector<int> all;
        for (const auto& t : got) {
            auto part = gouache::parseFrameRanges(t);
            ASSERT_TRUE(part.ok()) << t;
            all.insert(all.end(), part->frames.begin(), part->frames.end());
        }
        EXPECT_EQ(all, gouache::parseFrameRanges(c.frames)->frames) << c.frames;
    }
    // Each task's --frames is its chunk (a negative first frame needs the = form).
    script("-3--1,5,7,9,20-10x5", 2);
    ASSERT_EQ(task(0).code, 0);
    EXPECT_EQ(taskArgs().back(), "--frames=-3--2");
}

TEST_F(Farm, OverridesAndOutputAreQuotedAndAbsolute) {
    const std::string out = "my frames/it's.####.exr";  // a space and a quote survive the shell
    script("1-3", 2, "--set 'c.color=[0,1,0,1]' -o \"" + (dir / out).string() + "\" --format half");
    ASSERT_EQ(task(0).code, 0);
    const std::vector<std::string> expect{
        "render",          graph,        "-o",   (dir / out).string(), "--set", "c.color=[0,1,0,1]", "--format", "half",
        "--skip-existing", "--progress", "json", "--frames=1-2"};
    EXPECT_EQ(taskArgs(), expect);
}

// The sandbox is checked when the script is made and passed to every task, folders absolute.
TEST_F(Farm, SandboxFoldersReachEveryTaskAndAreCheckedNow) {
    const std::string out = (dir / "out.####.exr").string();
    script("1-2", 2, "-o " + out + " --allow-read " + dir.string() + " --allow-write " + dir.string());
    ASSERT_EQ(task(0).code, 0);
    const std::vector<std::string> expect{"render",
                                          graph,
                                          "-o",
                                          out,
                                          "--allow-read",
                                          dir.string(),
                                          "--allow-write",
                                          dir.string(),
                                          "--skip-existing",
                                          "--progress",
                                          "json",
                                          "--frames=1-2"};
    EXPECT_EQ(taskArgs(), expect);
    fs::create_directories(dir / "elsewhere");
    ShRun refused = sh(cli("farm slurm " + graph + " --frames 1-2 -o " + out + " --allow-write " +
                           (dir / "elsewhere").string() + " --script " + (dir / "r.sbatch").string()));
    EXPECT_EQ(refused.code, 9) << refused.out;
    EXPECT_FALSE(fs::exists(dir / "r.sbatch"));
}

TEST_F(Farm, ProblemsAreReportedBeforeAnyScriptIsWritten) {
    const std::string base = "farm slurm " + graph + " --script " + (dir / "s.sbatch").string();
    EXPECT_EQ(sh(cli(base)).code, 2);                      // no --frames
    EXPECT_EQ(sh(cli(base + " --frames 1-5x0")).code, 2);  // bad step
    EXPECT_EQ(sh(cli(base + " --frames 1-5 --chunk 0")).code, 2);
    EXPECT_EQ(sh(cli(base + " --frames 1-5 --set c.nope=1")).code, 2);  // unknown param
    EXPECT_EQ(sh(cli(base + " --frames 1-5 --job-name 'a b'")).code, 2);
    ShRun noPattern = sh(cli(base + " --frames 1-5 -o " + (dir / "one.exr").string()));
    EXPECT_EQ(noPattern.code, 2);
    EXPECT_NE(noPattern.out.find("no frame pattern"), std::string::npos) << noPattern.out;
    std::ofstream(dir / "bad.json") << "{";
    EXPECT_EQ(sh(cli("farm slurm " + (dir / "bad.json").string() + " --frames 1-5")).code, 3);
    EXPECT_FALSE(fs::exists(dir / "s.sbatch"));
}

TEST_F(Farm, SubmitWithoutSbatchFailsAndKeepsTheScript) {
    fs::create_directories(dir / "empty-path");
    ShRun r = sh("PATH=" + (dir / "empty-path").string() + " " +
                 cli("farm slurm " + graph + " --frames 1-4 --submit --output-dir " + (dir / "logs").string()));
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_NE(r.out.find("sbatch"), std::string::npos) << r.out;
    EXPECT_TRUE(fs::exists(dir / "logs" / "gouache.sbatch"));
}

TEST_F(Farm, OpenCueAndDeadlineTemplatesUseTheirFrameTokens) {
    ShRun cue = sh(cli("farm opencue " + graph + " --gouache " + fake));
    EXPECT_EQ(cue.code, 0) << cue.out;
    EXPECT_EQ(cue.out,
              fake + " render " + graph + " --skip-existing --progress json --start #FRAME_START# --end #FRAME_END#\n");
    ShRun dl = sh(cli("farm deadline " + graph + " --gouache " + fake + " --frames 1-100 --chunk 5"));
    EXPECT_EQ(dl.code, 0) << dl.out;
    EXPECT_NE(dl.out.find("Plugin=CommandLine\n"), std::string::npos) << dl.out;
    EXPECT_NE(dl.out.find("Frames=1-100\nChunkSize=5\n"), std::string::npos) << dl.out;
    EXPECT_NE(dl.out.find("Executable=" + fake + "\n"), std::string::npos) << dl.out;
    EXPECT_NE(dl.out.find("Arguments=render " + graph +
                          " --skip-existing --progress json --start <STARTFRAME> --end <ENDFRAME>\n"),
              std::string::npos)
        << dl.out;
    // A graph whose write path has no pattern would overwrite one file per task.
    EXPECT_EQ(sh(cli("farm opencue " + graph + " -o " + (dir / "one.exr").string())).code, 2);
}

}  // namespace

// A frame render tiles by itself (32768² under --memory-limit 2GiB: tiled EXR output) asks for one
// tile's textures and bands of rows, not the frame's 48 GiB of textures and 64 GiB of staging.
TEST_F(Farm, SlurmMemoryOfATiledFrameIsOneTiles) {
    std::ofstream(dir / "huge.json") << R"({"format": "gouache-graph", "version": 1,
        "settings": {"width": 32768, "height": 32768},
        "nodes": {"n": {"type": "noise"}, "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 8}},
                  "c": {"type": "constant", "params": {"color": [0.2, 0.1, 0, 0.3]}},
                  "o": {"type": "over", "inputs": {"fg": "c", "bg": "b"}}, "g": {"type": "grade", "inputs": {"in": "o"}},
                  "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "huge.####.exr"}}},
        "outputs": ["w"]})";
    auto mem = [&](const std::string& extra) {
        ShRun r =
            sh(cli("farm slurm " + (dir / "huge.json").string() + " --frames 1-4 --gouache " + fake + " " + extra));
        EXPECT_EQ(r.code, 0) << r.out;
        const auto at = r.out.find("#SBATCH --mem=");
        EXPECT_NE(at, std::string::npos) << r.out;
        return std::make_pair(at == std::string::npos ? 0.0 : std::stod(r.out.substr(at + 14)), r.out);
    };
    const auto [tiledMiB, tiled] = mem("--memory-limit 2GiB");
    EXPECT_NE(tiled.find("textures of one 4096x8192 tile (render cuts the frame into 32)"), std::string::npos) << tiled;
    // One tile's 1601 MiB of textures and the baseline, x1.2: under 2.5 GiB (bench/results/tiled.md
    // measured 1743 MiB peak RSS for this render).
    EXPECT_GT(tiledMiB, 1743);
    EXPECT_LT(tiledMiB, 2560);
    const auto [untiledMiB, untiled] = mem("");
    EXPECT_EQ(untiled.find(" tile (render cuts"), std::string::npos) << "fits every device's texture: untiled";
    EXPECT_GT(untiledMiB, 100000) << untiled;
}

// What each array task asks Slurm for: the platform's GPU and CPUs, the account, QoS, dependency
// and extra lines as given, and memory sized from the plan unless given.
TEST_F(Farm, SlurmAsksForWhatThePlanNeeds) {
    std::string text = script("1-10", 4);
    EXPECT_NE(text.find("#SBATCH --cpus-per-task=4\n"), std::string::npos) << text;
    EXPECT_NE(text.find("export LP_NUM_THREADS=${SLURM_CPUS_PER_TASK:-4}\n"), std::string::npos)
        << "llvmpipe's threads";
    EXPECT_EQ(text.find("--gres"), std::string::npos) << "no GPU asked for without --gpu device";
    EXPECT_NE(text.find("# --mem: the plan's estimate for task 0, "), std::string::npos) << text;
    // An 8x8 graph: the baseline and the margin only (128 MiB x1.2 → 192M after rounding up).
    EXPECT_NE(text.find("#SBATCH --mem=192M\n"), std::string::npos) << text;

    text = script("1-10", 4,
                  "--gpu device:1 --account vfx_show --qos high --dependency afterok:1234:1235 "
                  "--sbatch=--exclusive --sbatch=--constraint=a100 --mem 6G");
    for (const char* line :
         {"#SBATCH --gres=gpu:1\n", "#SBATCH --cpus-per-task=2\n", "#SBATCH --account=vfx_show\n",
          "#SBATCH --qos=high\n", "#SBATCH --dependency=afterok:1234:1235\n", "#SBATCH --exclusive\n",
          "#SBATCH --constraint=a100\n", "#SBATCH --mem=6144M\n", "# --mem: given (--mem 6G)\n"})
        EXPECT_NE(text.find(line), std::string::npos) << line << text;
    EXPECT_EQ(text.find("LP_NUM_THREADS"), std::string::npos) << "the device platform does not rasterise on CPUs";
    text = script("1-10", 4, "--mem 1536K");
    EXPECT_NE(text.find("#SBATCH --mem=2M\n"), std::string::npos) << "MiB, rounded up" << text;
    text = script("1-10", 4, "--gpu device --gres none --cpus-per-task 8 --memory-limit 2G");
    EXPECT_EQ(text.find("--gres"), std::string::npos);
    EXPECT_NE(text.find("#SBATCH --cpus-per-task=8\n"), std::string::npos);
    task(0);
    const auto args = taskArgs();
    EXPECT_NE(std::find(args.begin(), args.end(), "--memory-limit"), args.end()) << "the tasks get the limit";

    // Values that would end the #SBATCH line or the script are refused before anything is written.
    for (const char* bad :
         {"--account 'a b'", "--qos 'x;rm'", "--dependency 'afterok:1 2'", "--gres 'gpu:1;x'", "--sbatch=exclusive",
          "--sbatch=$'--x\\n--y'", "--mem lots", "--memory-limit 0", "--mem 100K"}) {
        ShRun r =
            sh(cli("farm slurm " + graph + " --frames 1-4 --script " + (dir / "bad.sbatch").string() + " " + bad));
        EXPECT_EQ(r.code, 2) << bad << ": " << r.out;
        EXPECT_FALSE(fs::exists(dir / "bad.sbatch")) << bad;
    }
}

// The --mem estimate holds: a 3-frame 1024² render's measured peak RSS is below what the script
// asks for, and the request is not wildly above it.
GPU_TEST(FarmMemory, SlurmMemCoversTheMeasuredPeakOfARender) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "AddressSanitizer's shadow memory is not what a farm task holds";
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
    GTEST_SKIP() << "AddressSanitizer's shadow memory is not what a farm task holds";
#endif
#endif
    const fs::path dir = fs::temp_directory_path() / ("gouache_farm_mem_" + std::to_string(getpid()));
    fs::create_directories(dir);
    const std::string g = (dir / "big.json").string();
    auto cli = [](const std::string& args) { return std::string(GOUACHE_CLI) + " " + args; };
    std::ofstream(g) << R"({"format": "gouache-graph", "version": 1, "settings": {"width": 1024, "height": 1024},
      "nodes": {"n": {"type": "noise"}, "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 4}},
                "m": {"type": "noise", "params": {"z": {"expr": "frame * 0.1"}}},
                "c": {"type": "over", "inputs": {"fg": "m", "bg": "b"}},
                "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "big.####.exr"}}},
      "outputs": ["w"]})";
    ShRun s = sh(cli("farm slurm " + g + " --frames 1-3 --chunk 3"));
    ASSERT_EQ(s.code, 0) << s.out;
    const auto at = s.out.find("#SBATCH --mem=");
    ASSERT_NE(at, std::string::npos) << s.out;
    const double askedMiB = std::stod(s.out.substr(at + 14));
    // The peak RSS of one render process, as the kernel counts it (a fresh parent: RUSAGE_CHILDREN).
    ShRun r =
        sh("python3 -c 'import resource, subprocess, sys; "
           "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
           "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, rc)' " +
           cli("render " + g + " --frames 1-3 -q"));
    ASSERT_EQ(r.code, 0) << r.out;
    std::istringstream in(r.out);
    double rssKiB = 0;
    int rc = -1;
    in >> rssKiB >> rc;
    fs::remove_all(dir);
    ASSERT_EQ(rc, 0) << r.out;
    const double rssMiB = rssKiB / 1024.0;
    std::printf("[farm] 1024² x3 frames: peak RSS %.0f MiB, --mem %.0f MiB\n", rssMiB, askedMiB);
    EXPECT_LT(rssMiB, askedMiB);
    EXPECT_LT(askedMiB, 4 * rssMiB) << "the estimate is an upper bound, not a guess";
}
