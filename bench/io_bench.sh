#!/usr/bin/env bash
# I/O-overlap benchmark (issue #7): a FRAMES-frame 1920x1080 half-float RGBA EXR sequence (zip,
# OIIO's default compression), read -> one cheap pixel op (gamma) -> write, compared with
# oiiotool reading and writing the same frames in one process (its fastest fair form: no pixel
# op, no float conversion it does not need). Gouache runs twice: with its I/O threads (the
# default) and with --no-io-threads (read, GPU, download, encode all on one thread).
# Paired whole-process timing, median of PAIRS pairs (shared/tools/pair-time).
#   bash bench/io_bench.sh [GOUACHE_BINARY]      env: FRAMES=50 PAIRS=5 WORK=/tmp/gouache-io-bench
# Writes bench/results/io.csv, io.md and logs/io_bench.log.
set -euo pipefail
cd "$(dirname "$0")/.."
gouache="$(realpath "${1:-build/gouache}")"
frames="${FRAMES:-50}"
work="${WORK:-/tmp/gouache-io-bench}"
command -v oiiotool >/dev/null || { echo "io_bench: oiiotool not found (Debian: openimageio-tools)" >&2; exit 1; }
[ -x "$gouache" ] || { echo "io_bench: no gouache binary at $gouache" >&2; exit 1; }

mkdir -p "$work/in" "$work/oiio" "$work/async" "$work/sync"
# Inputs: noise (compresses like film grain, not like a flat card), a different seed per frame.
for f in $(seq 1 "$frames"); do
  in="$work/in/in.$(printf %04d "$f").exr"
  [ -f "$in" ] || oiiotool --pattern "noise:type=uniform:min=0:max=1:seed=$f" 1920x1080 4 -d half -o "$in"
done
cat > "$work/io.json" <<JSON
{"format": "gouache-graph", "version": 1, "settings": {"width": 1920, "height": 1080},
 "nodes": {"r": {"type": "read", "params": {"path": "in/in.####.exr"}},
           "g": {"type": "gamma", "inputs": {"in": "r"}, "params": {"gamma": [1.2, 1.2, 1.2]}},
           "w": {"type": "write", "inputs": {"in": "g"}, "params": {"path": "async/out.####.exr"}}}}
JSON

# Paired timing with shared/tools/pair-time (beside the checkout, as on every machine here):
# A and B in turn, PAIRS times after a warm-up; median walls, peak RSS, median A/B.
pair_time=""
for t in ../shared/tools/pair-time "$(dirname "$0")/../../shared/tools/pair-time"; do [ -x "$t" ] && pair_time="$(realpath "$t")" && break; done
[ -n "$pair_time" ] || { echo "io_bench: shared/tools/pair-time not found" >&2; exit 1; }
pairs="${PAIRS:-5}"
cd "$work"
log_oiio=$("$pair_time" -n "$pairs" -- "$gouache" render io.json --frames "1-$frames" -q --progress none \
             --vs oiiotool --frames "1-$frames" in/in.%04d.exr -o oiio/out.%04d.exr)
log_sync=$("$pair_time" -n "$pairs" -- "$gouache" render io.json --frames "1-$frames" -q --progress none \
             --vs "$gouache" render io.json --frames "1-$frames" -q --progress none --no-io-threads --set w.path=sync/out.####.exr)
# The half working format: the files' half bits uploaded as they are and read back as half for the
# half EXRs written (half the bytes each way), against the float default.
mkdir -p half
log_half=$("$pair_time" -n "$pairs" -- "$gouache" render io.json --frames "1-$frames" -q --progress none --format half \
             --set w.path=half/out.####.exr --vs "$gouache" render io.json --frames "1-$frames" -q --progress none)
cd - >/dev/null
echo "$log_oiio"; echo "$log_sync"; echo "$log_half"
# The files must be byte-identical with and without I/O threads (the header's DateTime too:
# Gouache stamps $SOURCE_DATE_EPOCH or 1970:01:01 00:00:00, never the wall clock).
for f in 1 "$frames"; do
  n=$(printf %04d "$f")
  cmp -s "$work/async/out.$n.exr" "$work/sync/out.$n.exr" ||
    { echo "io_bench: frame $f differs between I/O modes" >&2; exit 1; }
done
wall() { echo "$1" | sed -n "$2"'p' | sed 's/.*wall \([0-9.]*\) s.*/\1/'; }
rss() { echo "$1" | sed -n "$2"'p' | sed 's/.*peak RSS \([0-9.]*\) MiB.*/\1/'; }
ratio() { echo "$1" | sed -n 's/^A\/B wall, median of [0-9]* pairs: \([0-9.]*\).*/\1/p'; }
g_wall=$(wall "$log_oiio" 2); o_wall=$(wall "$log_oiio" 4); r_oiio=$(ratio "$log_oiio")
g_rss=$(rss "$log_oiio" 2); o_rss=$(rss "$log_oiio" 4)
a_wall=$(wall "$log_sync" 2); s_wall=$(wall "$log_sync" 4); r_sync=$(ratio "$log_sync"); s_rss=$(rss "$log_sync" 4)
h_wall=$(wall "$log_half" 2); f_wall=$(wall "$log_half" 4); r_half=$(ratio "$log_half"); h_rss=$(rss "$log_half" 2)
f_rss=$(rss "$log_half" 4)
machine="$(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg) at the end, $("$gouache" info 2>/dev/null | sed -n 's/^GL renderer: *//p')"
stamp=$(date -u +%Y-%m-%dT%H:%MZ)
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
mkdir -p bench/results/logs
{ echo "$log_oiio"; echo; echo "$log_sync"; echo; echo "$log_half"; } > bench/results/logs/io_bench.log
csv=bench/results/io.csv
echo "date,commit,machine,frames,pairs,gouache_s,oiiotool_s,gouache_over_oiiotool,gouache_io_threads_s,gouache_one_thread_s,io_threads_over_one_thread,gouache_rss_mib,oiiotool_rss_mib,one_thread_rss_mib,half_s,float_s,half_over_float,half_rss_mib" > "$csv"
echo "$stamp,$commit,\"$machine\",$frames,$pairs,$g_wall,$o_wall,$r_oiio,$a_wall,$s_wall,$r_sync,$g_rss,$o_rss,$s_rss,$h_wall,$f_wall,$r_half,$h_rss" >> "$csv"
{
  echo "# I/O: $frames-frame 1080p EXR sequence"
  echo
  echo "Generated by \`bash bench/io_bench.sh\` at $commit ($stamp, $machine). Half-float RGBA EXR, zip"
  echo "(OpenEXR's default level 4 on both sides), in and out; gouache runs read -> gamma -> write over"
  echo "\`--frames 1-$frames\` in one process; oiiotool reads and writes the same frames in one process"
  echo "(\`oiiotool --frames 1-$frames in.%04d.exr -o out.%04d.exr\`). Whole process, paired: the two commands"
  echo "of a row run in turn, $pairs pairs after a warm-up (shared/tools/pair-time); medians. Targets (issue 12):"
  echo "gouache ≤ 0.5 × oiiotool; the I/O threads measurably faster than \`--no-io-threads\`."
  echo
  echo "| comparison | A wall s | B wall s | A/B (median of pairs) | A peak RSS MiB | B peak RSS MiB |"
  echo "|---|---:|---:|---:|---:|---:|"
  echo "| gouache (A) vs oiiotool (B) | $g_wall | $o_wall | $r_oiio | $g_rss | $o_rss |"
  echo "| gouache, I/O threads (A) vs --no-io-threads (B) | $a_wall | $s_wall | $r_sync | $g_rss | $s_rss |"
  echo "| gouache --format half (A) vs float, the default (B) | $h_wall | $f_wall | $r_half | $h_rss | $f_rss |"
  echo
  echo "Outputs with and without I/O threads are compared byte for byte (frames 1 and $frames). The raw"
  echo "pair-time output of this run: [logs/io_bench.log](logs/io_bench.log)."
} > bench/results/io.md
cat bench/results/io.md
