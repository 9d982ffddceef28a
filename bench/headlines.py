#!/usr/bin/env python3
"""The README's whole-process speed headlines, generated from the committed result files
(bench/results/peers.csv, peers-phases.csv, io.csv, startup.csv; nodes.csv for the in-process
node headlines, a second block; tiled.csv and tiled.md for the tiled-evaluation one), so that every number there
comes from a result file through this script. Prints the block; with --update README.md replaces
the text between <!-- speed-headlines:begin --> and <!-- speed-headlines:end -->; with --check
README.md exits 1 (printing both) when the README's block is not what the result files give (a
test runs it: tests/CMakeLists.txt, Bench.ReadmeHeadlinesComeFromResults). The block's last line
says, for each result file, whether the code it measures has changed since its commit (git); that
line is written by --update and left out of --check, which must not fail on a later commit.

  bench/headlines.py [--results bench/results] [--update README.md | --check README.md]
"""
import argparse
import csv
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BEGIN, END = "<!-- speed-headlines:begin -->", "<!-- speed-headlines:end -->"
# The in-process node headlines, from bench/results/nodes.csv (gouache_bench).
NODE_BEGIN, NODE_END = "<!-- node-headlines:begin -->", "<!-- node-headlines:end -->"
# The tiled-evaluation headline, from bench/results/tiled.csv and tiled.md (tiled_bench.py).
TILED_BEGIN, TILED_END = "<!-- tiled-headlines:begin -->", "<!-- tiled-headlines:end -->"


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def block(results):
    peers = rows(os.path.join(results, "peers.csv"))
    phases = {r["operation"]: r for r in rows(os.path.join(results, "peers-phases.csv")) if r.get("build", "this") == "this"}
    io = rows(os.path.join(results, "io.csv"))[-1]
    startup = rows(os.path.join(results, "startup.csv"))
    ours = {r["operation"]: r for r in peers if r["tool"] == "gouache"}
    out = []
    # Targets of issue 12, as ratios of our time to the peer's: gouache / peer = 1 / (peer/gouache).
    targets = {("over", "vips"): 1.0, ("gaussian blur", "vips"): 1.0, ("resize 1/2 (box)", "vips"): 1.0,
               ("perlin noise", "vips"): 2.5}
    lines = []
    seen = {}
    for r in peers:
        seen[(r["operation"], r["tool"])] = seen.get((r["operation"], r["tool"]), 0) + 1
    for r in peers:
        if r["tool"] in ("gouache",):
            continue
        ratio = num(r["peer_over_gouache"])
        if ratio is None or ratio <= 0:
            continue
        ours_over_peer = 1.0 / ratio
        tool = r["tool"]
        target = targets.get((r["operation"], tool))
        if tool == "oiiotool":
            target = 0.5
        if tool == "ocioconvert":
            target = 0.7
        if tool == "gouache (before)":
            before = r["note"].split(", same rounds")[0] or "the build before"
            lines.append(f"{r['operation']}: this build takes {ours_over_peer:.2f}× the time of {before} "
                         f"({num(r['gouache_wall_ms']):.0f} vs {num(r['wall_ms']):.0f} ms)")
            continue
        if "timed only" in r["note"]:
            # Not the same result (issue 13: a peer that computes something else is left out of
            # the ratios and their targets): its time is shown, beside ours, and why.
            why = r["note"].split(":")[0].split(";")[-1].strip()  # the reason before the verdict
            lines.append(f"{r['operation']} vs {tool}: not compared, the peer computes another result ({why}); "
                         f"timed only: {num(r['gouache_wall_ms']):.0f} vs {num(r['wall_ms']):.0f} ms, peak RSS "
                         f"{num(ours[r['operation']]['peak_rss_mib']):.0f} vs {num(r['peak_rss_mib']):.0f} MiB")
            continue
        verdict = ""
        if target is not None:
            verdict = f" (target ≤ {target:g}×: {'met' if ours_over_peer <= target else 'not met'})"
        label = tool + (f" ({r['note'].split(',')[0]})" if seen[(r["operation"], tool)] > 1 else "")
        lines.append(f"{r['operation']} vs {label}: {ours_over_peer:.2f}× its time "
                     f"({num(r['gouache_wall_ms']):.0f} vs {num(r['wall_ms']):.0f} ms; peak RSS "
                     f"{num(ours[r['operation']]['peak_rss_mib']):.0f} vs {num(r['peak_rss_mib']):.0f} MiB){verdict}")
    first = next(iter(ours.values()), {}) if ours else {}
    out.append("- **Whole process against the peers** (2048² TIFFs, float unless the row says 8-bit; paired medians of "
               f"{first.get('runs', '?')} rounds; [peers.md](bench/results/peers.md)"
               + (f"; {measured(first)}" if measured(first) else "") + "), "
               "gouache's wall time as a multiple of the peer's:")
    for l in lines:
        out.append("  - " + l)
    if "over" in phases:
        p = phases["over"]
        keys = ["startup", "gpu_init", "prefault", "load_plan", "decode", "upload", "passes", "readback",
                "encode_write", "unaccounted"]
        parts = ", ".join(f"{k} {num(p[k + '_ms']):.0f}" for k in keys if num(p.get(k + "_ms")) is not None)
        out.append(f"- **Where `over`'s {num(p['wall_ms']):.0f} ms go** (ms, from the same runs; the process exit "
                   f"after them is in the wall time above): {parts}.")
    g, o, r = num(io["gouache_s"]), num(io["oiiotool_s"]), num(io["gouache_over_oiiotool"])
    a, s, rs = num(io["gouache_io_threads_s"]), num(io["gouache_one_thread_s"]), num(io["io_threads_over_one_thread"])
    out.append(f"- **{io['frames']}-frame 1080p half EXR sequence** (read → gamma → write, zip; "
               f"[io.md](bench/results/io.md)): {g:.1f} s against oiiotool's {o:.1f} s, {r:.2f}× "
               f"(target ≤ 0.5×: {'met' if r <= 0.5 else 'not met'}); the I/O threads {a:.1f} s against "
               f"{s:.1f} s without them ({rs:.2f}×)" +
               (f"; in the half working format {num(io['half_s']):.1f} s ({num(io['half_over_float']):.2f}× the "
                f"float default, peak RSS {num(io['half_rss_mib']):.0f} MiB)" if num(io.get("half_s")) else "") + ".")
    mine = [x for x in startup if not x["binary"].startswith("before")]
    before = {x["command"]: x for x in startup if x["binary"].startswith("before")}
    parts = []
    for x in mine:
        b = before.get(x["command"])
        parts.append(f"`{x['command']}` {num(x['median_ms']):.0f} ms" +
                     (f" (before: {num(b['median_ms']):.0f})" if b else ""))
    loads = any(x["loads_openimageio"] == "yes" for x in mine)
    out.append(f"- **Start-up** (median of {mine[0]['runs'] if mine else '?'} runs; "
               f"[startup.md](bench/results/startup.md); target ≤ 40 ms): " + ", ".join(parts) +
               ("; OpenImageIO is not loaded by any of them." if not loads else "; OpenImageIO is still loaded."))
    out.extend(skipping_and_fusion(results))
    out.extend(agreement(results))
    out.append(freshness(results))
    return "\n".join(out) + "\n"


# What the speed tables measure: a commit to any of these after a table's stamp makes it stale.
MEASURED_CODE = ["core", "gpu", "graph", "nodes", "serialization", "cli", "bench/peers.py", "bench/io_bench.sh",
                 "bench/startup_bench.sh", "bench/gouache_bench.cpp", "bench/roi_bench.cpp", "bench/fusion_bench.cpp",
                 "bench/sequence_bench.cpp"]
FRESHNESS = "- **Freshness**"


def changes_since(commit):
    """How many commits to the measured code came after `commit` ("+changes" ignored), or None
    when git cannot say (no history: an export, a shallow clone)."""
    import subprocess
    base = (commit or "").replace("+changes", "")
    if not base or base == "unknown":
        return None
    paths = [p for p in MEASURED_CODE if os.path.exists(os.path.join(ROOT, p))]
    r = subprocess.run(["git", "rev-list", "--count", f"{base}..HEAD", "--", *paths], cwd=ROOT,
                       capture_output=True, text=True)
    return int(r.stdout.strip()) if r.returncode == 0 and r.stdout.strip().isdigit() else None


def freshness(results):
    """One line: each result file's commit, and whether the code it measures changed since."""
    parts = []
    for name in ("peers.csv", "io.csv", "startup.csv", "roi.csv", "fusion.csv", "sequence.csv", "nodes.csv"):
        path = os.path.join(results, name)
        if not os.path.exists(path):
            continue
        rs = rows(path)
        commit = next((r.get("commit") for r in rs if r.get("commit")), None)
        if not commit and name == "startup.csv" and rs:  # "this build (b412ca8)"
            m = re.search(r"\(([0-9a-f]{7,}[^)]*)\)", rs[0].get("binary", ""))
            commit = m.group(1) if m else None
        if not commit:
            parts.append(f"{name}: no commit recorded")
            continue
        n = changes_since(commit)
        state = ("current" if n == 0 else f"stale: {n} commit(s) to the measured code since" if n
                 else "git cannot say whether the code changed since")
        parts.append(f"{name} at {commit} ({state})")
    return f"{FRESHNESS}, as of this block's last generation (git, over {', '.join(MEASURED_CODE[:6])} and the bench sources): " + "; ".join(parts) + "."


def without_freshness(text):
    """The block as --check compares it: the freshness line depends on the commits made since."""
    return "\n".join(l for l in text.split("\n") if not l.startswith(FRESHNESS))


def measured(r):
    """ "measured at <commit>, <date>" from a row's commit and date columns, or "" for older files."""
    c, d = r.get("commit"), r.get("date")
    return f"measured at {c}, {d}" if c and d else ""


def skipping_and_fusion(results):
    """The ROI, dead-branch, fusion and sequence-cache numbers (roi.csv, fusion.csv, sequence.csv)."""
    out = []
    roi = {r["case"]: r for r in rows(os.path.join(results, "roi.csv"))}
    fusion = rows(os.path.join(results, "fusion.csv"))
    seq = {r["cache"]: r for r in rows(os.path.join(results, "sequence.csv"))}
    crop, dead, full = roi.get("crop 1/16 (roi)"), roi.get("full frame + dead branches"), roi.get("full frame")
    parts = []
    if crop and full:
        parts.append(f"a 1/16 `--roi` crop costs {num(crop['gpu_ratio_to_full']):.3f} of the full frame's GPU time "
                     f"(target ≤ 1/8: {'met' if num(crop['gpu_ratio_to_full']) <= 0.125 else 'not met'})")
    if dead and full:
        same = dead["passes"] == full["passes"]
        parts.append(f"two heavy branches the output does not need (one unreachable, one behind an `over` at opacity 0) "
                     f"add {'no pass' if same else str(int(dead['passes']) - int(full['passes'])) + ' passes'} and "
                     f"{num(dead['gpu_ratio_to_full']):.3f}× the GPU time")

    def by(chain, case):
        return {int(r["size"]): r for r in fusion if r["chain"] == chain and r["case"] == case}

    fused, unfused = by("compositing", "8 nodes fused"), by("compositing", "8 nodes unfused")
    sizes = sorted(fused)
    if sizes:
        ratios = [num(fused[n]["ratio_to_one_pass"]) for n in sizes]
        speed = [num(unfused[n]["gpu_ms"]) / num(fused[n]["gpu_ms"]) for n in sizes if n in unfused]
        parts.append(f"8 compositing nodes (blend modes, over, Porter–Duff) fused into one pass cost "
                     + " / ".join(f"{x:.2f}" for x in ratios) + f"× one blend pass at "
                     + " / ".join(f"{n}²" for n in sizes)
                     + f" (target ≤ 1.5×: {'met' if max(ratios) <= 1.5 else 'not met'}) and run "
                     + " / ".join(f"{x:.1f}" for x in speed) + "× faster than unfused")
    curves = by("curves", "8 nodes fused")
    raw = {int(r["size"]): num(r["gpu_ms"]) for r in fusion if r["case"] == "fetch + write only"}
    one = by("curves", "one pass (gamma)")
    if curves:
        n = max(curves)
        parts.append(f"the chain with four pow() curves costs " + " / ".join(
            f"{num(curves[k]['ratio_to_one_pass']):.2f}" for k in sorted(curves)) + "× one gamma pass"
            + (f" (at {n}²: {num(curves[n]['gpu_ms']) - raw[n]:.0f} ms of arithmetic against {raw[n]:.0f} ms for a "
               f"pass's fetch and write, which is all fusion removes; a CPU rasteriser pays the curves' exp2/log2)"
               if n in raw else ""))
    if "on" in seq and "off" in seq and num(seq["on"]["frames2toN_mean_ms"]):
        parts.append(f"frames 2..N of a sequence with a static noise branch run "
                     f"{num(seq['off']['frames2toN_mean_ms']) / num(seq['on']['frames2toN_mean_ms']):.1f}× faster with "
                     f"the cache ({seq['on']['static_executions']} static-branch runs in {seq['on']['frames']} frames "
                     f"against {seq['off']['static_executions']})")
    stamps = sorted({m for m in (measured(next(iter(roi.values()), {})), measured(fusion[0] if fusion else {}),
                                 measured(seq.get("on", {}))) if m})
    if parts:
        out.append("- **Skipping and fusion** (GPU time, timer queries; [roi](bench/results/roi.md), "
                   "[fusion](bench/results/fusion.md), [sequence](bench/results/sequence.md)"
                   + ("; " + "; ".join(stamps) if stamps else "") + "): " + "; ".join(parts) + ".")
    return out


def agreement(results):
    """Peers as independent oracles (agreement.csv): max abs difference per comparison, every row."""
    rows_ = [r for r in rows(os.path.join(results, "agreement.csv")) if num(r["max_abs"]) is not None]
    if not rows_:
        return []
    parts = []
    for r in rows_:
        differ = "expected to differ" in r["what"] or "not the same" in r["what"]
        parts.append(f"{r['operation']} vs {r['oracle']}: max {num(r['max_abs']):.2g}" +
                     (" (not the same maths: " + r["what"].split("(", 1)[-1].rstrip(")") + ")" if differ else ""))
    return ["- **Agreement with peers as independent oracles** (max abs difference over every pixel and channel, "
            "`oiiotool --diff`, in the runs timed above; [peers.md](bench/results/peers.md)): " + "; ".join(parts) +
            ". vips 8.14 mishandles float RGBA TIFFs (scRGB) in `composite2` and on write, so it is timed on them "
            "but compared on one band."]


def node_block(results):
    nodes = rows(os.path.join(results, "nodes.csv"))
    at = {(r["node"], r["variant"], r["format"], int(r["size"])): r for r in nodes}
    big = max(int(r["size"]) for r in nodes)
    out = []
    ocio = []
    for r in nodes:
        if r["node"] == "ocio" and r["format"] == "float" and int(r["size"]) == big:
            cpu = at.get(("ocio", r["variant"] + " [OCIO CPU]", "cpu-f32", big))
            if cpu:
                ocio.append(f"{r['variant']} {num(r['gpu_ms']):.1f} vs {num(cpu['wall_ms']):.1f} ms")
    stamp = measured(nodes[0]) if nodes else ""
    where = "[nodes.md](bench/results/nodes.md)" + (f"; {stamp}" if stamp else "")
    if ocio:
        out.append(f"- **In process, OCIO on the GPU path vs OCIO's CPU processor** ({big}², float, one CPU thread, "
                   f"the same image; {where}): " + ", ".join(ocio) +
                   " — on llvmpipe that is a CPU rasteriser on 2 cores against one CPU thread.")
    mix = []
    for label, few, many in (("image space", "4 points", "64 points"),
                             ("world space along a path on the ground", "world, 4 points", "world, 64 points"),
                             ("a non-planar world path", "world 3-D, 4 points", "world 3-D, 64 points")):
        ratios = []
        for fmt in ("float", "half"):
            a, b = at.get(("render_mix", few, fmt, big)), at.get(("render_mix", many, fmt, big))
            if a and b and num(a["gpu_ms"]) and num(b["gpu_ms"]):
                ratios.append(f"{num(b['gpu_ms']) / num(a['gpu_ms']):.2f}")
        if len(ratios) == 2:
            mix.append(f"{label} {ratios[0]} / {ratios[1]}")
    if mix:
        out.append(f"- **render_mix: the GPU time of 64 key points over that of 4** ({big}², float / half; "
                   f"{where}): " + ", ".join(mix) + ".")
    small = min(int(r["size"]) for r in nodes)
    dabs = [(d, at.get(("brush", f"{d} dabs", "float", small))) for d in (10, 100, 1000)]
    if all(r for _, r in dabs):
        out.append(f"- **Brush cost by dab count** ({small}², float, GPU; {where}): " +
                   " / ".join(f"{d}" for d, _ in dabs) + " dabs: " +
                   " / ".join(f"{num(r['gpu_ms']):.1f}" for _, r in dabs) + " ms.")
    return "\n".join(out) + "\n"


def tiled_block(results):
    """The tiled-evaluation headline, from tiled.csv and the run, commit and crop lines of tiled.md
    (both written by bench/tiled_bench.py)."""
    table = rows(os.path.join(results, "tiled.csv"))
    with open(os.path.join(results, "tiled.md")) as f:
        md = f.read()
    run = re.search(r"- Run: (.*?) UTC, commit (\w+)( \(with uncommitted changes\))?", md)
    crop = re.search(r"crop \[0, (\d+)\)², max abs difference ([0-9.e+-]+)", md)
    limit = re.search(r"--memory-limit (\w+)", md)
    big = max(table, key=lambda r: int(r["size"]))
    size = int(big["size"])
    limit_text = limit.group(1) if limit else "?"
    limit_mib = {"2GiB": 2048.0}.get(limit_text)
    over = ""
    if limit_mib:
        extra = num(big["peak_rss_mib"]) - limit_mib
        over = (f", {-extra:.0f} MiB under the {limit_text} limit" if extra < 0 else
                f", the {limit_text} limit + {extra:.0f} MiB")
    grid = re.match(r"(\d+)x(\d+) of (\d+)x(\d+)", big["tiles"])
    tiles = f"{grid.group(1)}×{grid.group(2)} tiles of {grid.group(3)}×{grid.group(4)}" if grid else big["tiles"]
    per = " / ".join(f"{num(r['ms_per_mpx']):.0f}" for r in table)
    sizes = " / ".join(f"{int(int(r['size']) / 1024)}k²" for r in table)
    ref = next((r for r in table if int(r["size"]) == 4096), table[0])
    worst = max(num(r["ms_per_mpx"]) / num(ref["ms_per_mpx"]) for r in table)
    stamp = f"run {run.group(1)} UTC, commit {run.group(2)}" if run else "run unknown"
    text = (f"- **A frame larger than the GPU: {size}² float RGBA ({size * size * 16 / 2**30:.0f} GiB of pixels)** "
            f"through noise → blur σ 8 → over → grade → tiled half EXR, `render --tile auto --memory-limit "
            f"{limit_text}`, whole process on llvmpipe: {num(big['wall_s']):.0f} s in {tiles}, "
            f"halo overhead {num(big['halo_overhead_pct']):.2f}%, peak RSS {num(big['peak_rss_mib']):.0f} MiB{over}")
    if crop:
        d = float(crop.group(2))
        text += (f"; a {crop.group(1)}² crop against the same graph rendered untiled at 4096² " +
                 ("has the same half values" if d == 0 else f"differs by at most {d:.3g}"))
    text += (f". Time per megapixel at {sizes}: {per} ms, at most {worst:.2f}× the 4k² row "
             f"([tiled.md](bench/results/tiled.md); {stamp}).\n")
    return text


def blocks(results):
    made = [(BEGIN, END, block(results)), (NODE_BEGIN, NODE_END, node_block(results))]
    if os.path.exists(os.path.join(results, "tiled.csv")):
        made.append((TILED_BEGIN, TILED_END, tiled_block(results)))
    return made


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default=os.path.join(ROOT, "bench", "results"))
    ap.add_argument("--update", default="")
    ap.add_argument("--check", default="")
    args = ap.parse_args()
    made = blocks(args.results)
    if args.check:
        with open(args.check) as f:
            doc = f.read()
        bad = 0
        for begin, end, text in made:
            m = re.search(re.escape(begin) + "\n(.*?)" + re.escape(end), doc, flags=re.S)
            if not m:
                print(f"headlines: {args.check} has no {begin} ... {end} block")
                bad += 1
            elif without_freshness(m.group(1)) != without_freshness(text):
                print(f"headlines: {args.check}'s {begin} block differs from what {args.results} gives; "
                      f"run bench/headlines.py --update {args.check}\n--- in the README:\n{m.group(1)}"
                      f"--- generated:\n{text}")
                bad += 1
        if not bad:
            print(f"headlines: {args.check} matches {args.results}")
        return 1 if bad else 0
    if not args.update:
        for _, _, text in made:
            sys.stdout.write(text)
        return 0
    with open(args.update) as f:
        doc = f.read()
    for begin, end, text in made:
        if begin not in doc or end not in doc:
            sys.exit(f"headlines: {args.update} has no {begin} ... {end} block")
        doc = re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: begin + "\n" + text + end, doc, flags=re.S)
    with open(args.update, "w") as f:
        f.write(doc)
    print(f"headlines: updated {args.update}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
