#!/usr/bin/env bash
# Draws a graph's plan (gouache plan GRAPH --dot) with Graphviz: an SVG, or PNG by the extension.
#   bash scripts/plan-picture.sh graphs/watercolor.json docs/watercolor-plan.svg [build/gouache]
set -euo pipefail
graph="$1"; out="$2"; gouache="${3:-build/gouache}"
command -v dot >/dev/null || { echo "plan-picture: needs Graphviz's dot (apt-get install graphviz)" >&2; exit 1; }
"$gouache" plan "$graph" --dot | dot -T"${out##*.}" -o "$out"
echo "plan-picture: wrote $out"
