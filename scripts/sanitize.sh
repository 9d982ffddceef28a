#!/usr/bin/env bash
# The whole test suite under AddressSanitizer and UndefinedBehaviorSanitizer: a clang build in
# build-sanitize/ (-DGOUACHE_SANITIZE=address,undefined, with the fuzz targets), then ctest there.
#   bash scripts/sanitize.sh [--build-only]
# Leak checking is off for the GL suite. The GL driver (Mesa's llvmpipe and its LLVM) keeps
# allocations until exit and used to unload itself before LeakSanitizer looked; instrumented builds
# now pin the driver's modules (gpu/EglContext.cpp pinDriverModules), and with that the whole
# suite passed leak-checked with no suppressions. But LeakSanitizer's own tracer crashed
# (signal 11 in StopTheWorld) at the exit of 1 test of 447 in a loaded CI run, among llvmpipe's
# threads, which would make CI flaky: GOUACHE_LEAK_CHECK=1 turns it on for a local run. The fuzz
# targets (scripts/fuzz.sh), which run no GL, keep it on.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
generator=()
command -v ninja >/dev/null 2>&1 && generator=(-G Ninja)
if [ ! -f build-sanitize/CMakeCache.txt ]; then
  CC=clang CXX=clang++ cmake -S . -B build-sanitize "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DGOUACHE_SANITIZE=address,undefined -DGOUACHE_FUZZ=ON -DGOUACHE_BUILD_TESTS=ON \
    -DGOUACHE_PYTHON=OFF  # a sanitized module would need libasan preloaded into Python
fi
cmake --build build-sanitize --parallel "$(nproc)"
[ "${1:-}" = --build-only ] && exit 0
export ASAN_OPTIONS="detect_leaks=${GOUACHE_LEAK_CHECK:-0}:strict_string_checks=1:detect_stack_use_after_return=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export GOUACHE_TEST_TIME_SCALE=6  # the tests' own timeouts on the commands they run
ctest --test-dir build-sanitize --output-on-failure --parallel "$(nproc)" --timeout 1800
