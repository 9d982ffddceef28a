#!/usr/bin/env python3
"""The accuracy/time trade-offs, drawn where there is one (gnuplot, Debian: gnuplot-nox).

Three panels, log axes, max abs error against the fp64 reference versus GPU time:
  1, 2. blur's algorithms (exact, linear, box3, recursive, pyramid) at each sigma of blur_bench's
        sweep (bench/results/blur.csv, 512x512, the size every sigma was measured at), float and
        half: per sigma the Pareto front (no other algorithm of that sigma is both faster and more
        accurate) is drawn as a line through filled points, dominated algorithms hollow; the dashed
        line is blur's stated tolerance in that format (`gouache nodes blur`), what the exact
        algorithm is held to.
  3.    float against half per node type (bench/results/nodes.csv, 512x512, each type's first
        variant): an arrow from the float point to the half point. Half is the faster choice only
        where the arrow points left; its error is the price.
Every number comes from the CSVs; the title names their commits.

  bench/pareto.py [--results bench/results] [--out bench/results/pareto.png] [--gouache build/gouache]
"""
import argparse
import csv
import math
import os
import shutil
import subprocess
import sys
import tempfile

FLOOR = 1e-9  # errors of 0 are drawn here


def num(s):
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def rows_of(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def blur_points(rows, fmt):
    """{sigma: [(algorithm, ms, err)]} at 512^2 for one format."""
    out = {}
    for r in rows:
        if r["format"] != fmt or r["size"] != "512":
            continue
        s, t, e = num(r["sigma"]), num(r["gpu_ms"]), num(r["max_abs"])
        if s is None or t is None or e is None:
            continue
        pts = out.setdefault(s, [])
        if all(p[0] != r["algorithm"] for p in pts):
            pts.append((r["algorithm"], t, max(e, FLOOR)))
    return out


def front(points):
    """The points no other point beats in both time and error."""
    keep = []
    for p in points:
        if not any(q is not p and q[1] <= p[1] and q[2] <= p[2] and (q[1] < p[1] or q[2] < p[2]) for q in points):
            keep.append(p)
    return sorted(keep, key=lambda p: p[1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", default="bench/results")
    ap.add_argument("--out", default=None)
    ap.add_argument("--gouache", default="build/gouache", help="for blur's stated tolerance (gouache nodes --json blur)")
    a = ap.parse_args()
    out = a.out or os.path.join(a.results, "pareto.png")
    gnuplot = shutil.which("gnuplot")
    if not gnuplot:
        print("pareto.py: gnuplot not found (Debian: gnuplot-nox)", file=sys.stderr)
        return 1
    blur = rows_of(os.path.join(a.results, "blur.csv"))
    nodes = rows_of(os.path.join(a.results, "nodes.csv"))
    if not blur or not nodes:
        print("pareto.py: needs blur.csv and nodes.csv under " + a.results, file=sys.stderr)
        return 1
    # blur's stated tolerance per format, as `gouache nodes` states it.
    tol = {}
    try:
        import json
        info = json.loads(subprocess.run([a.gouache, "nodes", "--json", "blur"], capture_output=True, text=True,
                                         check=True).stdout)
        tol = {k: float(v) for k, v in info[0]["tolerance"].items() if k in ("float", "half")}
    except (OSError, ValueError, KeyError, IndexError, subprocess.CalledProcessError):
        print(f"pareto.py: no stated tolerance from {a.gouache} (the line is left out)", file=sys.stderr)
    tmp = tempfile.mkdtemp(prefix="gouache-pareto-")
    script = []
    script.append(f'set terminal pngcairo enhanced size 1800,650 font ",10"\nset output "{out}"')
    script.append('set multiplot layout 1,3 title "Accuracy against GPU time (llvmpipe, 512x512; '
                  'bench/results/blur.csv and nodes.csv)" font ",12"')
    script.append('set logscale xy\nset format x "10^{%L}"\nset format y "10^{%L}"\nset grid xtics ytics lc rgb "#dddddd"')
    script.append('set key top right box opaque font ",9"')
    sigma_colors = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d"]
    printed = []
    for fmt in ("float", "half"):
        pts = blur_points(blur, fmt)
        files = []
        for i, (s, p) in enumerate(sorted(pts.items())):
            f_all = os.path.join(tmp, f"blur-{fmt}-{s:g}-all.dat")
            f_front = os.path.join(tmp, f"blur-{fmt}-{s:g}-front.dat")
            with open(f_all, "w") as fa:
                for alg, t, e in p:
                    fa.write(f"{t} {e} {alg}\n")
            fr = front(p)
            with open(f_front, "w") as ff:
                for alg, t, e in fr:
                    ff.write(f"{t} {e} {alg}\n")
            color = sigma_colors[i % len(sigma_colors)]
            files.append((s, f_all, f_front, color))
            printed.append(f"blur {fmt} sigma {s:g}: front " + ", ".join(f"{alg} ({t:.2f} ms, {e:.2g})" for alg, t, e in fr) +
                           "; dominated " + (", ".join(alg for alg, t, e in p if (alg, t, e) not in fr) or "none"))
        script.append(f'set title "blur: algorithms per sigma, {fmt} working format\\n'
                      f'filled = on the front of its sigma, hollow = dominated"')
        script.append('set xlabel "GPU ms (timer queries)"\nset ylabel "max abs error vs the fp64 exact Gaussian"')
        script.append("set yrange [1e-9:1]")
        plots = []
        for s, f_all, f_front, color in files:
            plots.append(f'"{f_front}" using 1:2 with linespoints pt 7 ps 1.3 lw 2 lc rgb "{color}" title "sigma {s:g}"')
            plots.append(f'"{f_all}" using 1:2 with points pt 6 ps 1.3 lc rgb "{color}" notitle')
            plots.append(f'"{f_all}" using 1:2:3 with labels offset 0.8,0.5 left font ",8" noenhanced tc rgb "{color}" notitle')
        if tol.get(fmt):
            plots.append(f'{tol[fmt]} with lines dt 2 lw 2 lc rgb "black" title "stated tolerance ({tol[fmt]:g})"')
        script.append("plot " + ", \\\n     ".join(plots))
    # Panel 3: float -> half per node type, the first variant of each.
    arrows = []
    first = {}
    for r in nodes:
        if r["size"] != "512" or r["format"] not in ("float", "half"):
            continue
        key = (r["node"], r["variant"])
        if r["node"] not in first:
            first[r["node"]] = r["variant"]
        if first[r["node"]] != r["variant"]:
            continue
        t, e = num(r["gpu_ms"]), num(r["max_abs"])
        if t is None or e is None:
            continue
        arrows.append((r["node"], r["format"], t, max(e, FLOOR)))
    pairs = {}
    for node, fmt, t, e in arrows:
        pairs.setdefault(node, {})[fmt] = (t, e)
    f_vec = os.path.join(tmp, "nodes-vec.dat")
    f_pts = os.path.join(tmp, "nodes-float.dat")
    with open(f_vec, "w") as fv, open(f_pts, "w") as fp:
        for node, p in sorted(pairs.items()):
            if "float" in p and "half" in p:
                (t0, e0), (t1, e1) = p["float"], p["half"]
                fv.write(f"{t0} {e0} {t1 - t0} {e1 - e0}\n")
                fp.write(f"{t0} {e0} {node}\n")
                printed.append(f"{node}: float {t0:.2f} ms / {e0:.2g}, half {t1:.2f} ms / {e1:.2g}")
    script.append('set title "float -> half per node type (first variant)\\nthe arrow points to the half result"')
    script.append('set xlabel "GPU ms (timer queries)"\nset ylabel "max abs error vs the fp64 reference"\nset yrange [1e-9:1]')
    script.append(f'plot "{f_vec}" using 1:2:3:4 with vectors head filled size screen 0.008,20 lw 1.2 lc rgb "#377eb8" '
                  f'title "float -> half", "{f_pts}" using 1:2 with points pt 7 ps 0.9 lc rgb "#e41a1c" title "float", '
                  f'"{f_pts}" using 1:2:3 with labels offset 0.6,-0.6 left font ",7" noenhanced notitle')
    script.append("unset multiplot")
    sp = os.path.join(tmp, "plot.gp")
    with open(sp, "w") as f:
        f.write("\n".join(script) + "\n")
    r = subprocess.run([gnuplot, sp], capture_output=True, text=True)
    if r.returncode != 0:
        print(r.stderr, file=sys.stderr)
        return 1
    for line in printed:
        print(line)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
