#!/usr/bin/env bash
# README command 2 (and what .ci/run calls): builds Gouache and runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --tests
bash scripts/build.sh
./build/gouache info
ctest --test-dir build --output-on-failure --parallel "$(nproc)" --timeout 900
[ "${GOUACHE_QUICK_TESTS:-0}" = 1 ] && exit 0
# The same suite under AddressSanitizer + UndefinedBehaviorSanitizer (clang, build-sanitize/),
# then each fuzz target for a minute.
bash scripts/sanitize.sh
bash scripts/fuzz.sh "${FUZZ_SECONDS:-60}"
