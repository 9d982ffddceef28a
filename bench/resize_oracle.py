#!/usr/bin/env python3
"""The resize node against oiiotool, an independent oracle, for every filter the two share.

For each filter (box, triangle, gaussian, catmull-rom, mitchell, lanczos3) and each case (3x down,
1.5x up, a non-integer ratio), the same float TIFF is resized by `gouache render` (the resize node)
and by `oiiotool --resize:filter=NAME`, and compared by `oiiotool --diff`: with `edge: clamp`
(oiiotool's edge rule) over the whole image; with the default `edge: renormalize` over the
interior — the pixels whose filter footprint lies inside the input, where the edge rules cannot
differ — and over the whole image (where they do). Writes bench/results/resize-oracle.{csv,md};
exits 1 when a difference that should be rounding only is above its bound.

    python3 bench/resize_oracle.py --gouache build/gouache [--size 512] [--out bench/results]
"""
import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time

# Filter support in input pixels at scale 1 (its radius); widened by 1/scale when shrinking.
RADIUS = {"box": 0.5, "triangle": 1.0, "gaussian": 1.5, "catmull-rom": 2.0, "mitchell": 2.0, "lanczos3": 3.0}
# A difference above this fails the run: both tools sum up to a few hundred taps in fp32 (ours
# in GLSL, at positions formed in double; OIIO's in C++ at float positions); ours is within
# 4.1e-7 of the fp64 reference (tests/ResizeTest.cpp), so what is left is mostly OIIO's rounding.
BOUND = 5e-5


def run(cmd, cwd):
    p = subprocess.run(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    return p.returncode == 0, p.stdout.decode(errors="replace")


def diff(a, b, cwd):
    ok, out = run(["oiiotool", "--fail", "0", "--warn", "0", a, b, "--diff"], cwd)
    if "Max error" not in out:
        return (0.0, 0.0) if "PASS" in out else (None, None)
    m = re.search(r"Max error\s*=\s*([0-9.eE+-]+|inf|nan)", out)
    r = re.search(r"RMS error\s*=\s*([0-9.eE+-]+|inf|nan)", out)
    return float(m.group(1)), float(r.group(1)) if r else None


def interior(out_size, in_size, radius):
    """The output pixel range [lo, hi) whose filter footprint stays inside the input (one axis)."""
    scale = out_size / in_size
    support = radius / min(1.0, scale)  # in input pixels
    lo = 0
    while lo < out_size and (lo + 0.5) / scale - support < 0:
        lo += 1
    hi = out_size
    while hi > lo and (hi - 0.5) / scale + support > in_size:
        hi -= 1
    return lo, hi


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gouache", required=True)
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--out", default="bench/results")
    args = ap.parse_args()
    gouache = os.path.abspath(args.gouache)
    n = args.size
    cases = [("3x down", n // 3, n // 3), ("1.5x up", n * 3 // 2, n * 3 // 2), ("non-integer", n * 7 // 10, n * 13 // 10)]
    work = tempfile.mkdtemp(prefix="gouache-resize-oracle-")
    # Detail at every scale: uniform noise (pixel contrast) over a checker (edges) over a ramp.
    ok, out = run(["oiiotool", "--pattern", "noise:type=uniform:min=0:max=0.5:seed=7", f"{n}x{n}", "4",
                   "--pattern", "checker:width=24:height=24:color1=0.5,0.5,0.5,0.5:color2=0,0,0,0", f"{n}x{n}", "4",
                   "--add", "-d", "float", "--compression", "none", "-o", "a.tif"], work)
    if not ok:
        print("resize_oracle: could not make the input: " + out, file=sys.stderr)
        return 1
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    stamp = time.strftime("%Y-%m-%dT%H:%MZ", time.gmtime())
    _, oiio_version = run(["oiiotool", "--version"], work)
    rows, failed = [], False
    for filt in RADIUS:
        for case, w, h in cases:
            g = {"format": "gouache-graph", "version": 1,
                 "settings": {"width": n, "height": n, "working_format": "float"},
                 "nodes": {"a": {"type": "read", "params": {"path": "a.tif"}},
                           "r": {"type": "resize", "inputs": {"in": "a"},
                                 "params": {"width": w, "height": h, "filter": filt}},
                           "c": {"type": "resize", "inputs": {"in": "a"},
                                 "params": {"width": w, "height": h, "filter": filt, "edge": "clamp"}},
                           "w": {"type": "write", "inputs": {"in": "r"},
                                 "params": {"path": "ours.tif", "datatype": "float", "compression": "none"}},
                           "wc": {"type": "write", "inputs": {"in": "c"},
                                  "params": {"path": "ours_clamp.tif", "datatype": "float", "compression": "none"}}},
                 "outputs": ["w", "wc"]}
            with open(os.path.join(work, "g.json"), "w") as f:
                json.dump(g, f)
            ok1, o1 = run([gouache, "render", "g.json", "-q", "--progress", "none"], work)
            ok2, o2 = run(["oiiotool", "a.tif", f"--resize:filter={filt}", f"{w}x{h}", "-d", "float",
                           "--compression", "none", "-o", "oiio.tif"], work)
            if not (ok1 and ok2):
                print(f"resize_oracle: {filt} {case}: " + (o1 if not ok1 else o2), file=sys.stderr)
                return 1
            whole = diff("ours.tif", "oiio.tif", work)
            clamped = diff("ours_clamp.tif", "oiio.tif", work)
            x0, x1 = interior(w, n, RADIUS[filt])
            y0, y1 = interior(h, n, RADIUS[filt])
            cut = f"{x1 - x0}x{y1 - y0}+{x0}+{y0}"
            for src, dst in (("ours.tif", "ours_in.tif"), ("oiio.tif", "oiio_in.tif")):
                run(["oiiotool", src, "--cut", cut, "-o", dst], work)
            inner = diff("ours_in.tif", "oiio_in.tif", work)
            bad = inner[0] is None or inner[0] > BOUND or clamped[0] is None or clamped[0] > BOUND
            failed |= bad
            rows.append({"filter": filt, "case": case, "in": f"{n}x{n}", "out": f"{w}x{h}",
                         "interior": f"{x1 - x0}x{y1 - y0}", "interior_max": inner[0], "interior_rms": inner[1],
                         "whole_max": whole[0], "whole_rms": whole[1],
                         "clamp_whole_max": clamped[0], "clamp_whole_rms": clamped[1], "bound": BOUND,
                         "ok": "yes" if not bad else "NO", "commit": commit, "when": stamp})
            print(f"{filt:12} {case:12} {w}x{h}: clamp, whole: max {clamped[0]:.3g}; renormalize: interior max "
                  f"{inner[0]:.3g} rms {inner[1]:.3g}, whole max {whole[0]:.3g}" + ("  OVER" if bad else ""))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "resize-oracle.csv"), "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    with open(os.path.join(args.out, "resize-oracle.md"), "w") as f:
        f.write("# resize against oiiotool\n\n"
                f"Generated by `bench/resize_oracle.py` at {commit}, {stamp}, with {oio(oiio_version)}: "
                f"the same {n}² float TIFF (uniform noise over a checker) resized by the resize node and "
                "by `oiiotool --resize:filter=NAME`, compared by `oiiotool --diff` (max and RMS absolute "
                "difference, every channel). With `edge: clamp`, oiiotool's edge rule, over the whole image; "
                "with the default `edge: renormalize` (taps beyond the edge left out, the rest renormalised) "
                "over the interior (output pixels whose widened filter footprint lies inside the input: the "
                "resize maths alone) and over the whole image, where the edge rules differ. Bound "
                f"{BOUND:g} on the clamp and interior columns (the resize node is within 4.1e-7 of its fp64 "
                "reference in the tests: the rest is OIIO's float arithmetic).\n\n"
                "| filter | case | out | clamp: whole max | clamp: whole rms | renormalize: interior | interior max "
                "| interior rms | whole max | ok |\n"
                "|---|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            f.write(f"| {r['filter']} | {r['case']} | {r['out']} | {r['clamp_whole_max']:.3g} | "
                    f"{r['clamp_whole_rms']:.3g} | {r['interior']} | {r['interior_max']:.3g} | "
                    f"{r['interior_rms']:.3g} | {r['whole_max']:.3g} | {r['ok']} |\n")
    return 1 if failed else 0


def oio(version_text):
    line = version_text.strip().splitlines()[0] if version_text.strip() else "oiiotool"
    return line.strip()


if __name__ == "__main__":
    sys.exit(main())
