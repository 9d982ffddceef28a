#!/usr/bin/env python3
"""Every bench row's error within its node's stated tolerance (issue 13: a bench row over the
tolerance is a failing check). Reads bench/results/nodes.csv, written by gouache_bench: each row
with an error (the fp64 reference computed) carries max_rel, max |GPU - reference| /
max(1, |reference|), and tolerance, the node's bound for that row's params and working format
(NodeType::tolerance, `gouache nodes`). Exit 1, listing them, when a row is over or lacks either.

  bench/check_tolerances.py [bench/results/nodes.csv]
"""
import csv
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "bench", "results", "nodes.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "max_rel" not in rows[0] or "tolerance" not in rows[0]:
        print(f"check_tolerances: {path} has no max_rel and tolerance columns: rerun gouache_bench")
        return 1
    checked, bad = 0, []
    for r in rows:
        if r["format"] not in ("float", "half") or not r["max_abs"]:
            continue  # timing-only rows (no reference at this size) and the OCIO CPU rows
        name = f'{r["node"]} {r["variant"] or "-"} {r["format"]} {r["size"]}²'
        try:
            rel, tol = float(r["max_rel"]), float(r["tolerance"])
        except ValueError:
            bad.append(f"{name}: no max_rel or tolerance")
            continue
        checked += 1
        if not (rel <= tol) or math.isnan(rel):
            bad.append(f"{name}: max rel error {rel:.3g} over the stated tolerance {tol:.3g}")
    for b in bad:
        print("check_tolerances: " + b)
    print(f"check_tolerances: {checked} rows checked, {len(bad)} over or incomplete ({path})")
    return 1 if bad or checked == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
