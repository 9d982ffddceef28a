#!/usr/bin/env bash
# libFuzzer over what a graph file, a command line or an input image can hold (fuzz/): the graph
# loader, validation and planner; the expression, frame-list and frame-pattern parsers; the EXR and
# TIFF readers.
#   bash scripts/fuzz.sh [SECONDS]        each target SECONDS (default 60); env: FUZZ_JOBS=1
# Builds build-sanitize/ (clang; address + undefined sanitizers; shared with scripts/sanitize.sh)
# when needed. Each target's corpus grows in build-sanitize/corpus/<target>, seeded from
# fuzz/corpus/<target> (and graphs/ for the graph target). A finding (crash, sanitizer report,
# leak, timeout, out-of-memory) is saved under build-sanitize/findings/<target>/ and the script
# fails: fix it and copy the input to fuzz/regressions/<target>/, which every build's tests replay.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
bash scripts/sanitize.sh --build-only
status=0
for target in graph expression image; do
  corpus="build-sanitize/corpus/$target"
  findings="build-sanitize/findings/$target"
  mkdir -p "$corpus" "$findings"
  cp -n fuzz/corpus/"$target"/* "$corpus"/ 2>/dev/null || true
  [ "$target" = graph ] && cp -n graphs/*.json "$corpus"/ 2>/dev/null || true
  echo "fuzz: $target for ${seconds}s (corpus $(ls "$corpus" | wc -l) inputs)"
  # -max_len: graph files are small (the seeds are up to a few KiB); -timeout: one input at most
  # 10 s; -rss_limit_mb: an input that makes the planner allocate more is a finding.
  if ! ASAN_OPTIONS="detect_leaks=1:allocator_may_return_null=0" UBSAN_OPTIONS="print_stacktrace=1" \
       ./build-sanitize/fuzz/gouache_fuzz_"$target" "$corpus" fuzz/corpus/"$target" \
         -max_total_time="$seconds" -max_len=65536 -timeout=10 -rss_limit_mb=2048 \
         -artifact_prefix="$findings/" -print_final_stats=1 >"build-sanitize/fuzz-$target.log" 2>&1; then
    echo "fuzz: $target FOUND something: $(ls "$findings")" >&2
    tail -40 "build-sanitize/fuzz-$target.log" >&2
    status=1
  else
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb" "build-sanitize/fuzz-$target.log" | tr '\n' ' '
    echo
  fi
done
exit $status
