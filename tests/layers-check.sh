#!/usr/bin/env bash
# The layers the build states (CMakeLists.txt: one target per layer, whose sources see only their
# layer and the ones below), tried: compiled with the include directories of the gpu layer's
# target (GPU_INCLUDES, colon-separated, as CMake has them), an include of graph/ must fail for
# want of the file, and an include of core/ must compile. And GL never leaves gpu/: no source
# outside it includes the GL or EGL headers.
#   layers-check.sh CXX BUILD_DIR SOURCE_DIR GPU_INCLUDES
set -u
cxx="$1" build="$2" src="$3" includes="$4"
view="$build/layer-views/gpu"
flags=()
IFS=: read -ra dirs <<< "$includes"
for d in "${dirs[@]}"; do flags+=("-I$d"); done
case ":$includes:" in *":$view:"*) ;; *) echo "FAILED: the gpu target does not compile against its view $view (it has: $includes)"; exit 1;; esac
case ":$includes:" in *":$src:"*) echo "FAILED: the gpu target sees the whole source root $src"; exit 1;; esac
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
[ -d "$view/core" ] && [ -d "$view/gpu" ] || { echo "FAILED: no layer view at $view"; exit 1; }
[ -e "$view/graph" ] && { echo "FAILED: gpu's view holds graph/"; exit 1; }
echo '#include "graph/Plan.h"' > "$work/up.cpp"
echo '#include "core/Rect.h"' > "$work/down.cpp"
if out=$("$cxx" -std=c++20 -fsyntax-only "${flags[@]}" "$work/up.cpp" 2>&1); then
  echo "FAILED: gpu/ including graph/Plan.h compiled"; exit 1
fi
echo "$out" | grep -q "graph/Plan.h" || { echo "FAILED: the upward include failed, but not for want of graph/Plan.h:"; echo "$out"; exit 1; }
"$cxx" -std=c++20 -fsyntax-only "${flags[@]}" "$work/down.cpp" || { echo "FAILED: gpu/ including core/Rect.h did not compile"; exit 1; }
if hits=$(grep -rlE '#include *[<"](epoxy/|EGL/|GL/|GLES)' "$src"/core "$src"/graph "$src"/nodes "$src"/serialization "$src"/cli); then
  echo "FAILED: GL outside gpu/:"; echo "$hits"; exit 1
fi
echo "ok: an upward include fails to compile (graph/Plan.h from gpu/), a downward one compiles, GL stays in gpu/"
