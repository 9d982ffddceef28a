#!/usr/bin/env bash
# Every C++ source is as .clang-format says (clang-format 14 from Debian; exit 77, skipped, where
# it is not installed). A file that differs is named with the first lines of its diff.
#   format-check.sh SOURCE_DIR
set -u
src="$1"
command -v clang-format > /dev/null || { echo "clang-format is not installed: skipped"; exit 77; }
cd "$src" || exit 1
bad=0
while IFS= read -r f; do
  if ! out=$(clang-format --style=file "$f" | diff -u "$f" - 2>&1); then
    echo "not formatted: $f (clang-format -i $f)"; echo "$out" | sed -n 3,12p; bad=$((bad + 1))
  fi
done < <(find core gpu graph nodes serialization cli python tests bench fuzz tools examples -name '*.cpp' -o -name '*.h' | sort)
[ "$bad" -eq 0 ] || { echo "FAILED: $bad files differ from .clang-format"; exit 1; }
echo "ok: every source is formatted"
