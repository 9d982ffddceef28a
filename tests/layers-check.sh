#!/usr/bin/env bash
# The layers the build states (CMakeLists.txt: each library source sees only its layer and the
# ones below), tried: compiled with gpu/'s view of the tree, an include of graph/ must fail for
# want of the file, and an include of core/ must compile. And GL never leaves gpu/: no source
# outside it includes the GL or EGL headers.
#   layers-check.sh CXX BUILD_DIR SOURCE_DIR
set -u
cxx="$1" build="$2" src="$3"
view="$build/layer-views/gpu"
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
[ -d "$view/core" ] && [ -d "$view/gpu" ] || { echo "FAILED: no layer view at $view"; exit 1; }
[ -e "$view/graph" ] && { echo "FAILED: gpu's view holds graph/"; exit 1; }
echo '#include "graph/Plan.h"' > "$work/up.cpp"
echo '#include "core/Rect.h"' > "$work/down.cpp"
if out=$("$cxx" -std=c++20 -fsyntax-only -I"$view" "$work/up.cpp" 2>&1); then
  echo "FAILED: gpu/ including graph/Plan.h compiled"; exit 1
fi
echo "$out" | grep -q "graph/Plan.h" || { echo "FAILED: the upward include failed, but not for want of graph/Plan.h:"; echo "$out"; exit 1; }
"$cxx" -std=c++20 -fsyntax-only -I"$view" "$work/down.cpp" || { echo "FAILED: gpu/ including core/Rect.h did not compile"; exit 1; }
if hits=$(grep -rlE '#include *[<"](epoxy/|EGL/|GL/|GLES)' "$src"/core "$src"/graph "$src"/nodes "$src"/serialization "$src"/cli); then
  echo "FAILED: GL outside gpu/:"; echo "$hits"; exit 1
fi
echo "ok: an upward include fails to compile (graph/Plan.h from gpu/), a downward one compiles, GL stays in gpu/"
