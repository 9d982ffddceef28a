#!/usr/bin/env bash
# The checks that need a real GPU, as one command (under 5 minutes on a 16-core machine with an
# NVIDIA GPU): builds Gouache with its benchmarks, prints `gouache info` (which must say "EGL
# platform: device" there), then runs the fusion bench, the peers rows with their phase breakdown,
# the bandwidth bench (a copy pass's bytes/s against the device's own texture copy) and readback
# into mapped pixel buffers against plain memory (readback.md), writing
# every table to OUT (default bench/results/gpu/). Each table names the device it ran on, so a
# run on llvmpipe (how this script is tested on CPU-only machines) is never mistaken for a GPU's.
#
#   bash scripts/gpu-check.sh [OUT]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-bench/results/gpu}"
start=$(date +%s)
bash scripts/setup.sh
bash scripts/bench-setup.sh || echo "gpu-check: some peers are missing; their rows are left out"
generator=()
command -v ninja >/dev/null 2>&1 && generator=(-G Ninja)
build=build-gpu-check
cmake -S . -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DGOUACHE_BUILD_TESTS=OFF -DGOUACHE_BUILD_BENCH=ON >/dev/null
cmake --build "$build" --parallel "$(nproc)" --target gouache_cli gouache_oiio fusion_bench bandwidth_bench
mkdir -p "$out"
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
{
  echo "commit: $commit"
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "cores: $(nproc)"
  "$build/gouache" info
} | tee "$out/info.txt"
grep -q "^EGL platform: device" "$out/info.txt" ||
  echo "gpu-check: NOTE: not on the EGL device platform (no GPU used); the tables are this device's"
"$build/bench/fusion_bench" --sizes 512,2048 --out "$out"
"$build/bench/bandwidth_bench" --sizes 2048,4096 --out "$out"
python3 bench/peers.py --gouache "$build/gouache" --runs 5 --out "$out" --work "$build/peers-work" \
  --note "scripts/gpu-check.sh at $commit"
# Readback into mapped pixel buffers (the default) against plain host memory: where a GPU copies
# on its own, the mapped path should win.
bash bench/readback_bench.sh "$build/gouache" --out "$out" || echo "gpu-check: the readback bench failed"
echo "gpu-check: done in $(( $(date +%s) - start )) s; tables in $out"
