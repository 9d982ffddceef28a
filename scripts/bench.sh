#!/usr/bin/env bash
# THE benchmark command: installs what is missing (scripts/setup.sh, then the peers and the plot
# tool with scripts/bench-setup.sh), builds with -DGOUACHE_BUILD_BENCH=ON into build-bench/, runs
#   1. build-bench/bench/gouache_bench   every node family × algorithm/mode × working format:
#                                         GPU time, wall time, error against the fp64 reference
#   2. every other bench/*_bench.cpp executable and bench/*_bench.sh / *_bench.py script, each as
#      `<it> --out bench/results` (a script gets the gouache binary as its first argument instead);
#      one that is missing or fails is noted in the index and skipped
#   3. bench/peers.py                     libvips, oiiotool, GEGL, ocioconvert beside `gouache render`
#   4. bench/pareto.py                    the Pareto plot (run time vs error, log axes)
# and writes bench/results/README.md, the index of every table. Never fails because an optional
# peer, tool or other benchmark is missing; a failed build or a failed gouache_bench does fail it.
#
#   bash scripts/bench.sh [--quick]
# --quick: small sizes and few runs, for checking the harness (5–7 minutes on a busy 2-core machine),
# not for results; it skips the benchmark scripts (they write into bench/results themselves).
# Environment: BENCH_NOTE="text" adds a line about the machine's state to the results (e.g. "taken
# while other builds ran"); BENCH_SIZES (default 512,2048; 4096 is left out on 2-core machines),
# BENCH_REPS (5), PEERS_SIZE (2048), PEERS_RUNS (3), BENCH_OUT (bench/results), BENCH_SKIP (names
# of other benchmarks not to run this time, e.g. io_bench,blur_bench: their earlier results stay).
set -uo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

quick=0
[ "${1:-}" = "--quick" ] && quick=1
sizes="${BENCH_SIZES:-512,2048}"
reps="${BENCH_REPS:-5}"
peers_size="${PEERS_SIZE:-2048}"
peers_runs="${PEERS_RUNS:-5}"
out="${BENCH_OUT:-bench/results}"
if [ $quick -eq 1 ]; then
  sizes="${BENCH_SIZES:-128,256}"; reps="${BENCH_REPS:-5}"; peers_size="${PEERS_SIZE:-256}"; peers_runs="${PEERS_RUNS:-3}"
  out="${BENCH_OUT:-build-bench/quick-results}"
fi
# 4096² only where there is room for it (8+ cores); the README of the results says so.
if [ -z "${BENCH_SIZES:-}" ] && [ $quick -eq 0 ] && [ "$(nproc)" -ge 8 ]; then sizes="512,2048,4096"; fi
mkdir -p "$out/logs"
notes=()
note() { echo "bench: $*"; notes+=("$*"); }
started=$(date -u +"%Y-%m-%d %H:%M UTC")
load_start=$(cut -d' ' -f1-3 /proc/loadavg)
t_start=$(date +%s)

bash scripts/setup.sh || { echo "bench: scripts/setup.sh failed: cannot build" >&2; exit 1; }
bash scripts/bench-setup.sh || note "scripts/bench-setup.sh could not install everything; missing peers are skipped"

build=build-bench
generator=()
command -v ninja >/dev/null 2>&1 && generator=(-G Ninja)
launcher=()
command -v ccache >/dev/null 2>&1 && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S . -B "$build" "${generator[@]}" "${launcher[@]}" -DCMAKE_BUILD_TYPE=Release \
    -DGOUACHE_BUILD_BENCH=ON -DGOUACHE_BUILD_TESTS=OFF || exit 1
else
  cmake "$build" -DGOUACHE_BUILD_BENCH=ON >/dev/null || exit 1
fi
# The command and gouache_bench are needed; every other benchmark is optional (one that does not
# build is noted and skipped).
cmake --build "$build" --parallel "$(nproc)" --target gouache_cli gouache_bench || { echo "bench: build failed" >&2; exit 1; }
declare -A unbuilt=()
for src in bench/*_bench.cpp; do
  [ -e "$src" ] || continue
  name=$(basename "$src" .cpp)
  [ "$name" = gouache_bench ] && continue
  cmake --build "$build" --parallel "$(nproc)" --target "$name" > "$out/logs/build-$name.log" 2>&1 \
    || { unbuilt[$name]=1; note "$name: does not build, skipped (log: logs/build-$name.log)"; }
done
gouache="$root/$build/gouache"
"$gouache" info > "$out/logs/gouache-info.txt" 2>&1 || true

# 1. Every node family. The Gaussian's algorithms have their own sweep (blur_bench) when it exists.
skip=()
[ -x "$build/bench/blur_bench" ] && skip=(--skip blur)
echo "bench: gouache_bench --sizes $sizes --reps $reps ${skip[*]}"
if ! "$build/bench/gouache_bench" --sizes "$sizes" --reps "$reps" --out "$out" "${skip[@]}" 2>&1 | tee "$out/logs/gouache_bench.log"; then
  echo "bench: gouache_bench failed (log: $out/logs/gouache_bench.log)" >&2
  exit 1
fi

# 2. The other benchmarks, whichever exist. Executables come from bench/*_bench.cpp.
for src in bench/*_bench.cpp bench/*_bench.sh bench/*_bench.py; do
  [ -e "$src" ] || continue
  name=$(basename "$src"); name=${name%.*}
  [ "$name" = gouache_bench ] && continue
  [ -n "${unbuilt[$name]:-}" ] && continue
  if [[ ",${BENCH_SKIP:-}," == *",$name,"* ]]; then
    note "$name: skipped on request (BENCH_SKIP); results it wrote before are kept"; continue
  fi
  log="$out/logs/$name.log"
  case "$src" in
    *.cpp) cmd=("$build/bench/$name" --out "$out")
           # Arguments that keep each one inside the run's budget (their own defaults otherwise).
           case "$name:$quick" in
             blur_bench:0)     cmd+=(--sizes "$sizes" --sigmas 1,2,4,8,16,32 --big-sigmas 2,16 --reps "$reps") ;;
             blur_bench:1)     cmd+=(--sizes "$sizes" --sigmas 2,8 --reps 3) ;;
             fusion_bench:1)   cmd+=(--sizes "$sizes" --reps 3) ;;
             roi_bench:1)      cmd+=(--size 256 --reps 3) ;;
             sequence_bench:1) cmd+=(--size 128 --frames 4 --reps 1) ;;
           esac ;;
    *.sh)  cmd=(bash "$src" "$gouache") ;;
    *.py)  cmd=(python3 "$src" "$gouache") ;;
  esac
  # Scripts write into bench/results themselves: not from a --quick run.
  if [ $quick -eq 1 ] && [ "${src##*.}" != cpp ]; then note "$name: a script, not run by --quick"; continue; fi
  if [ "${cmd[0]}" != bash ] && [ "${cmd[0]}" != python3 ] && [ ! -x "${cmd[0]}" ]; then
    note "$name: not built, skipped"; continue
  fi
  echo "bench: $name: ${cmd[*]}"
  "${cmd[@]}" > "$log" 2>&1; rc=$?
  if [ $rc -ne 0 ]; then note "$name: exited $rc, skipped (log: logs/$name.log)"; else echo "bench: $name done"; fi
done

# 3. Peers, same run, same inputs.
peer_note="${BENCH_NOTE:-}"
if command -v python3 >/dev/null 2>&1; then
  python3 bench/peers.py --gouache "$gouache" --size "$peers_size" --runs "$peers_runs" --out "$out" \
    --work "$build/peers-work" --note "$peer_note" 2>&1 | tee "$out/logs/peers.log" \
    || note "peers.py failed (log: logs/peers.log)"
  # 4. The plot.
  python3 bench/pareto.py --results "$out" 2>&1 | tee "$out/logs/pareto.log" || note "pareto.py failed (log: logs/pareto.log)"
  # 5. The README's whole-process headlines, from the files just written.
  [ "$out" = bench/results ] && { python3 bench/headlines.py --update README.md || note "headlines.py failed"; }
else
  note "python3 not found: no peers, no plot"
fi

# The index.
t_end=$(date +%s)
load_end=$(cut -d' ' -f1-3 /proc/loadavg)
{
  echo "# Benchmark results"
  echo
  echo "Written by \`bash scripts/bench.sh\` (the one benchmark command; see the README's Benchmarks section)."
  echo
  echo "- Run: $started, $(( (t_end - t_start) / 60 )) min $(( (t_end - t_start) % 60 )) s in all (build included)"
  echo "- Machine: $(nproc) CPU cores, $(awk '/MemTotal/ {printf "%.0f GiB", $2/1048576}' /proc/meminfo); $(sed -n 's/^device: //p' "$out/logs/gouache_bench.log" | head -1)"
  echo "- Load average (1, 5, 15 min): $load_start at the start, $load_end at the end"
  [ -n "$peer_note" ] && echo "- Note: $peer_note"
  echo "- Node sizes: $sizes (4096² only on machines with 8+ cores); $reps timed runs each; peers at ${peers_size}², $peers_runs runs each"
  echo
  echo "| file | what |"
  echo "|---|---|"
  for f in "$out"/*.md "$out"/*.csv "$out"/*.png; do
    [ -e "$f" ] || continue
    b=$(basename "$f")
    [ "$b" = README.md ] && continue
    case "$b" in
      nodes.*) what="every node family × algorithm/mode × format: GPU ms, wall ms, error vs fp64 (gouache_bench)" ;;
      peers-phases.*) what="where gouache's time goes per peers row: wall ms per phase, from the same runs (peers.py)" ;;
      peers.*) what="whole-process times beside libvips, oiiotool, GEGL, ocioconvert; peer/gouache ratios (peers.py)" ;;
      startup.*) what="start-up of commands that do no image work, and whether they load OpenImageIO (startup_bench.sh)" ;;
      bandwidth.*) what="a copy pass's bytes/s against the device's own texture copy (bandwidth_bench)" ;;
      agreement.*) what="peers as independent oracles: max abs / RMS difference (peers.py)" ;;
      pareto.png) what="trade-offs: blur's algorithms per sigma with their Pareto fronts and stated tolerance, float and half; float vs half per node (pareto.py)" ;;
      tiled.*) what="tiled evaluation, 1k² to 32k² in 2 GiB: time per megapixel, peak RSS, halo overhead, the 32k² crop against untiled 4096² (tiled_bench.py, run by hand: about 6 minutes)" ;;
      render-mix-keypoints.md) what="render_mix 4 vs 64 key points, image and world space: runs by hand with gouache_bench --filter, dated in the file" ;;
      *) what="from ${b%.*}_bench" ;;
    esac
    echo "| [$b]($b) | $what |"
  done
  echo
  echo "Logs of this run: [logs/](logs/)."
  if [ ${#notes[@]} -gt 0 ]; then
    echo
    echo "Notes from this run:"
    for n in "${notes[@]}"; do echo "- $n"; done
  fi
} > "$out/README.md"
echo "bench: wrote $out/README.md ($(( (t_end - t_start) )) s)"
