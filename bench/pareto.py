#!/usr/bin/env python3
"""The Pareto plot: run time against max error, log axes, one point per algorithm × format.

Reads every CSV under --results that has the columns node, variant, format, size, gpu_ms and max_abs
(gouache_bench's nodes.csv; any other bench that writes the same columns joins in; blur_bench's
blur.csv joins with its σ = 8 rows as blur's algorithm points), takes each point at the smallest size that has an error, and plots GPU ms (or, for CPU rows
such as OCIO's CPU processor, their wall ms) against max abs error. Colours: node family (the
`family` column, else the node); shapes: working format. The Pareto front (no other point of the
same format is both faster and more accurate) is drawn and its points labelled. Errors of 0 are
drawn at 1e-10. Uses gnuplot (Debian: gnuplot-nox), else matplotlib; standard library otherwise.

  bench/pareto.py [--results bench/results] [--out bench/results/pareto.png]
"""
import argparse
import csv
import glob
import math
import os
import shutil
import subprocess
import sys

FLOOR = 1e-10


def num(s):
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def load(results):
    points = {}
    for path in sorted(glob.glob(os.path.join(results, "*.csv"))):
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        if rows and {"algorithm", "sigma", "format", "gpu_ms", "max_abs"} <= set(rows[0]) and "node" not in rows[0]:
            # blur_bench's sweep: one σ of it (8 px where it has that), as blur's algorithm points.
            sigmas = sorted({num(r["sigma"]) for r in rows if num(r["sigma"]) is not None})
            pick = 8.0 if 8.0 in sigmas else (sigmas[len(sigmas) // 2] if sigmas else None)
            rows = [dict(r, node="blur", variant=f"{r['algorithm']} s={r['sigma']}", family="filter")
                    for r in rows if num(r["sigma"]) == pick]
        if not rows or not {"node", "variant", "format", "size", "gpu_ms", "max_abs"} <= set(rows[0]):
            continue
        for r in rows:
            err = num(r["max_abs"])
            t = num(r["gpu_ms"])
            if t is None:
                t = num(r.get("wall_ms"))
            size = num(r["size"])
            if err is None or t is None or size is None:
                continue
            key = (r["node"], r["variant"], r["format"])
            if key not in points or size < points[key]["size"]:
                points[key] = {"node": r["node"], "variant": r["variant"], "format": r["format"],
                               "family": r.get("family") or r["node"], "size": int(size), "ms": max(t, 1e-3),
                               "err": max(err, FLOOR), "src": os.path.basename(path)}
    return list(points.values())


def pareto(points):
    """Points on their own node type's front (no point of the same node is both faster and more
    accurate), for node types whose variants are alternatives for one job (algorithms, filters,
    point/dab/octave counts, GPU vs CPU): blend modes are different operations, so not those."""
    front = set()
    by_node = {}
    for p in points:
        by_node.setdefault(p["node"], []).append(p)
    for node, pts in by_node.items():
        if pts[0]["family"] in ("blend", "generator"):
            continue
        pts = sorted(pts, key=lambda p: (p["ms"], p["err"]))
        best = math.inf
        for p in pts:
            if p["err"] < best:
                front.add(id(p))
                best = p["err"]
    return front


def label(p):
    return p["node"] + (" " + p["variant"] if p["variant"] else "")


def place_labels(sel, xr, yr):
    """gnuplot `set label` lines for the front's points, each placed at the first of eight spots
    around its point (right or left, above or below, near or farther) whose box overlaps no label
    placed before it, else at the spot with the least overlap. Boxes are estimated in pixels of the
    1600x1100 canvas (plot area about 1280x1000, font 7: about 5.2 x 10 pixels a character)."""
    W, H, CW, CH = 1280.0, 1000.0, 5.2, 10.0
    def px(p):
        return ((math.log10(max(p["ms"], 1e-12)) - xr[0]) / (xr[1] - xr[0]) * W,
                (math.log10(max(p["err"], 1e-12)) - yr[0]) / (yr[1] - yr[0]) * H)
    spots = [(6, 3, "left"), (6, -12, "left"), (-6, 3, "right"), (-6, -12, "right"),
             (6, 14, "left"), (6, -23, "left"), (-6, 14, "right"), (-6, -23, "right")]
    def overlap(a, b):
        return max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    placed, lines = [], []
    for p in sorted(sel, key=lambda p: (p["err"], p["ms"])):
        text = (label(p) + " " + p["format"]).replace('"', "'")
        x, y = px(p)
        w = len(text) * CW
        best = None
        for dx, dy, align in spots:
            x0 = x + dx if align == "left" else x + dx - w
            box = (x0, y + dy, x0 + w, y + dy + CH)
            cost = sum(overlap(box, b) for b in placed)
            if box[0] < 0 or box[2] > W:
                cost += w * CH  # leaving the plot area counts as a full overlap
            if best is None or cost < best[0]:
                best = (cost, dx, dy, align, box)
            if cost == 0:
                break
        _, dx, dy, align, box = best
        placed.append(box)
        lines.append(f'set label "{text}" at {p["ms"]:.6g},{p["err"]:.6g} {align} '
                     f"offset screen {dx / 1600:.4f},{dy / 1100:.4f} font ',7' front")
    return lines


def plot_gnuplot(points, front, out, title):
    work = out + ".d"
    os.makedirs(work, exist_ok=True)
    families = sorted({p["family"] for p in points})
    formats = sorted({p["format"] for p in points})
    shapes = {"float": 7, "half": 5, "cpu-f32": 9}
    palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
               "#bcbd22", "#17becf", "#000000", "#aec7e8"]
    plots = []
    for fi, fam in enumerate(families):
        for fmt in formats:
            sel = [p for p in points if p["family"] == fam and p["format"] == fmt]
            if not sel:
                continue
            dat = os.path.join(work, f"{fi}-{fmt}.dat")
            with open(dat, "w") as f:
                for p in sel:
                    f.write(f"{p['ms']:.6g}\t{p['err']:.6g}\n")
            title_txt = f"{fam} ({fmt})"
            plots.append(f"'{dat}' using 1:2 with points pt {shapes.get(fmt, 1)} ps 1.3 lc rgb '{palette[fi % len(palette)]}' "
                         f"title \"{title_txt}\"")
    sel = [p for p in points if id(p) in front]
    # Fixed axis ranges (whole decades), so that label boxes can be laid out in pixels.
    pos = lambda v: max(v, 1e-12)  # log axes: a 0 would have no place
    lx0 = math.floor(math.log10(pos(min(p["ms"] for p in points))))
    lx1 = max(lx0 + 1, math.ceil(math.log10(pos(max(p["ms"] for p in points)))))
    ly0 = math.floor(math.log10(pos(min(p["err"] for p in points))))
    ly1 = max(ly0 + 1, math.ceil(math.log10(pos(max(p["err"] for p in points)))))
    labels = "\n".join(place_labels(sel, (lx0, lx1), (ly0, ly1)))
    script = f"""
set terminal pngcairo size 1600,1100 font ',10' noenhanced
set output '{out}'
set logscale xy
set format x '10^{{%L}}'
set format y '10^{{%L}}'
set xlabel 'run time (ms): GPU timer queries for Gouache passes; wall time for cpu-f32 rows'
set ylabel 'max abs error against the fp64 CPU reference'
set title "{title}"
set grid
set key outside right top
set xrange [1e{lx0}:1e{lx1}]
set yrange [1e{ly0}:1e{ly1}]
{labels}
plot {', '.join(plots)}
"""
    script = script if _has_cairo() else script.replace(
        "set terminal pngcairo size 1600,1100 font ',10' noenhanced", "set terminal png size 1600,1100")
    with open(os.path.join(work, "pareto.gp"), "w") as f:
        f.write(script)
    p = subprocess.run(["gnuplot", os.path.join(work, "pareto.gp")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True)
    if p.returncode != 0:
        print(p.stdout, file=sys.stderr)
        return False
    shutil.rmtree(work, ignore_errors=True)
    return True


def _has_cairo():
    p = subprocess.run(["gnuplot", "-e", "set terminal"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return "pngcairo" in p.stdout


def plot_matplotlib(points, front, out, title):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, ax = plt.subplots(figsize=(16, 11))
    families = sorted({p["family"] for p in points})
    markers = {"float": "o", "half": "^", "cpu-f32": "s"}
    for fi, fam in enumerate(families):
        for fmt in sorted({p["format"] for p in points}):
            sel = [p for p in points if p["family"] == fam and p["format"] == fmt]
            if sel:
                ax.scatter([p["ms"] for p in sel], [p["err"] for p in sel], marker=markers.get(fmt, "x"),
                           color=f"C{fi % 10}", label=f"{fam} ({fmt})")
    for p in points:
        if id(p) in front:
            ax.annotate(label(p), (p["ms"], p["err"]), fontsize=7, xytext=(4, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("run time (ms)")
    ax.set_ylabel("max abs error against the fp64 CPU reference")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1, 0.5))
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    return True


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--results", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    out = os.path.abspath(args.out or os.path.join(args.results, "pareto.png"))
    points = load(args.results)
    if not points:
        print("pareto: no rows with both a time and an error under " + args.results, file=sys.stderr)
        return 1
    front = pareto(points)
    sizes = sorted({p["size"] for p in points})
    title = (f"Run time vs error, one point per algorithm x format ({', '.join(str(s) + 'x' + str(s) for s in sizes)}); "
             "errors of 0 drawn at 1e-10")
    ok = shutil.which("gnuplot") and plot_gnuplot(points, front, out, title)
    if not ok:
        ok = plot_matplotlib(points, front, out, title)
    if not ok:
        print("pareto: neither gnuplot nor matplotlib is available (scripts/bench-setup.sh installs gnuplot-nox)",
              file=sys.stderr)
        return 1
    print(f"pareto: {len(points)} points ({len(front)} on the fronts) -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
