#!/usr/bin/env bash
# The README's picture of a render report: renders graphs/watercolor.json with --report in a
# scratch folder, screenshots the top of the page in headless chromium, and writes the PNG.
#   bash scripts/report-picture.sh [OUT.png] [build/gouache]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/watercolor-report.png}"; gouache="$(realpath "${2:-build/gouache}")"
browser="$(command -v chromium || command -v chromium-browser || true)"
[ -n "$browser" ] || { echo "report-picture: needs chromium (apt-get install chromium)" >&2; exit 1; }
work="$(mktemp -d)"; trap 'rm -rf "$work"' EXIT
cp graphs/watercolor.json "$work/"; ln -s "$PWD/graphs/assets" "$work/assets"
(cd "$work" && "$gouache" render watercolor.json -q --report report.html)
"$browser" --headless=new --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,1500 \
  --screenshot="$work/shot.png" "file://$work/report.html" >/dev/null 2>&1
cp "$work/shot.png" "$out"
echo "report-picture: wrote $out"
