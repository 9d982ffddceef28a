#!/usr/bin/env bash
# The `gpu` / `nogpu` labels hold: the whole test binary, run where no GL driver can be found
# (libglvnd given no EGL vendor), passes, and the tests it skips are exactly the GPU_TESTs.
#   nogpu-check.sh GOUACHE_TESTS EXPECTED_SKIPS
set -u
tests="$1" expected="$2"
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
cd "$work" || exit 1
__EGL_VENDOR_LIBRARY_FILENAMES=/nonexistent "$tests" --gtest_brief=1 > log.txt 2>&1
rc=$?
skipped=$(sed -n -E 's/^\[  SKIPPED \] ([0-9]+) tests?[.,].*/\1/p' log.txt | head -1)
if [ "$rc" -ne 0 ]; then
  echo "FAILED: without GL the test binary exits $rc (a test outside GPU_TEST needs GL, or one failed):"
  grep -E '^\[  FAILED  \]|Failure|testBackend' log.txt | head -40
  exit 1
fi
if [ "${skipped:-0}" != "$expected" ]; then
  echo "FAILED: without GL ${skipped:-0} tests were skipped, $expected are written GPU_TEST"; tail -20 log.txt; exit 1
fi
echo "ok: without GL every test passes but the $expected GPU_TESTs, which skip"
grep -m1 'no OpenGL context' log.txt
