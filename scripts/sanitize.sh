#!/usr/bin/env bash
# The whole test suite under AddressSanitizer and UndefinedBehaviorSanitizer: a clang build in
# build-sanitize/ (-DGOUACHE_SANITIZE=address,undefined, with the fuzz targets), then ctest there.
#   bash scripts/sanitize.sh [--build-only]
# Leak checking is on, with no suppressions: the GL driver (Mesa's llvmpipe and its LLVM) keeps
# allocations until exit and used to unload itself before LeakSanitizer looked, leaving leaks of
# no module; instrumented builds now pin the driver's modules once a context is current
# (gpu/EglContext.cpp pinDriverModules), so what the driver keeps stays reachable. The CLI's
# normal exit after a render is _Exit, which no leak check sees (an explicit __lsan_do_leak_check
# there crashed LeakSanitizer's tracer among llvmpipe's and OpenEXR's threads); its other exits,
# and every test process, are checked.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
generator=()
command -v ninja >/dev/null 2>&1 && generator=(-G Ninja)
if [ ! -f build-sanitize/CMakeCache.txt ]; then
  CC=clang CXX=clang++ cmake -S . -B build-sanitize "${generator[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DGOUACHE_SANITIZE=address,undefined -DGOUACHE_FUZZ=ON -DGOUACHE_BUILD_TESTS=ON
fi
cmake --build build-sanitize --parallel "$(nproc)"
[ "${1:-}" = --build-only ] && exit 0
export ASAN_OPTIONS="detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
export GOUACHE_TEST_TIME_SCALE=6  # the tests' own timeouts on the commands they run
ctest --test-dir build-sanitize --output-on-failure --parallel "$(nproc)" --timeout 1800
