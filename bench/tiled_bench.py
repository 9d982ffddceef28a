#!/usr/bin/python3
"""Tiled evaluation (issue #18): cost against pixels, and the 32768² frame in 2 GiB.

noise → blur σ 8 → over → grade → write (tiled half EXR, no compression) rendered with
`gouache render --tile auto --memory-limit 2GiB` at 1k², 4k², 16k² and 32k² (the noise keeps one
lattice cell per 256 pixels at every size, so each row computes the same picture per pixel).
Each row: wall time and peak RSS of the whole process (os.wait4's ru_maxrss), ms per megapixel,
its ratio to the 4k² row, the tiles and the halo overhead the render printed. Then the 32k² frame
against the same graph rendered untiled at 4096² (where it fits): a crop that keeps clear of the
small frame's right and bottom edges (the blur sees the edge there) must agree within the half
EXR's rounding.

    /usr/bin/python3 bench/tiled_bench.py [--gouache build/gouache] [--sizes 1024,4096,16384,32768]
        [--runs 3] [--work /tmp/gouache-tiled-bench]

Writes bench/results/tiled.csv, tiled.md and logs/tiled_bench.log (the render's own lines).
Needs python3-openimageio for the crop (Debian's, hence /usr/bin/python3).
"""
import argparse
import json
import os
import platform
import re
import subprocess
import sys
import time

from run_stamp import start_run  # bench/run_stamp.py

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def graph(size, path):
    cells = size / 256.0
    return {
        "format": "gouache-graph",
        "version": 1,
        "settings": {"width": size, "height": size},
        "nodes": {
            "n": {"type": "noise", "params": {"scale": [cells, cells]}},
            "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 8}},
            "c": {"type": "constant", "params": {"color": [0.2, 0.1, 0, 0.3]}},
            "o": {"type": "over", "inputs": {"fg": "c", "bg": "b"}},
            "g": {"type": "grade", "inputs": {"in": "o"}, "params": {"gain": [1.5, 1.2, 0.8]}},
            "w": {"type": "write", "inputs": {"in": "g"},
                  "params": {"path": path, "datatype": "half", "compression": "none"}},
        },
        "outputs": ["w"],
    }


def run(cmd, log):
    """Wall seconds, peak RSS in MiB, and the output of one whole process."""
    t0 = time.monotonic()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out = p.stdout.read().decode()
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.monotonic() - t0
    log.write("$ " + " ".join(cmd) + "\n" + out + "\n")
    log.flush()
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit("tiled_bench: failed: " + " ".join(cmd) + "\n" + out)
    return wall, usage.ru_maxrss / 1024.0, out


def crop_difference(tiled, small, crop):
    import OpenImageIO as oiio  # Debian's python3-openimageio

    def read(path):
        inp = oiio.ImageInput.open(path)
        if not inp:
            sys.exit("tiled_bench: cannot open " + path + ": " + oiio.geterror())
        spec = inp.spec()
        if spec.tile_width:
            px = inp.read_tiles(0, 0, 0, crop, 0, crop, 0, 1, 0, 4, oiio.FLOAT)
        else:
            px = inp.read_scanlines(0, 0, 0, crop, 0, 0, 4, oiio.FLOAT)
            px = px[:, :crop, :]
        inp.close()
        return px

    a, b = read(tiled), read(small)
    import numpy
    return float(numpy.max(numpy.abs(a.astype(numpy.float64) - b.astype(numpy.float64))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--gouache", default=os.path.join(ROOT, "build", "gouache"))
    ap.add_argument("--sizes", default="1024,4096,16384,32768")
    ap.add_argument("--runs", type=int, default=3, help="runs per row up to 4096² (larger rows run once)")
    ap.add_argument("--work", default="/tmp/gouache-tiled-bench")
    ap.add_argument("--limit", default="2GiB")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    os.makedirs(args.work, exist_ok=True)
    results, commit, dirty, started = start_run()
    rows = []
    gpu = ""
    with open(os.path.join(results, "logs", "tiled_bench.log"), "w") as log:
        for size in sizes:
            out_path = os.path.join(args.work, "tiled-%d.exr" % size)
            gpath = os.path.join(args.work, "tiled-%d.json" % size)
            with open(gpath, "w") as f:
                json.dump(graph(size, out_path), f)
            runs = args.runs if size <= 4096 else 1
            walls, rss, text = [], [], ""
            for _ in range(runs):
                w, r, text = run([args.gouache, "render", gpath, "--tile", "auto", "--memory-limit", args.limit],
                                 log)
                walls.append(w)
                rss.append(r)
            m = re.search(r"tiles: (\d+)x(\d+) of (\d+)x(\d+) over \d+x\d+, halo overhead ([0-9.]+)%", text)
            g = re.search(r"gpu: (.*)", text)
            gpu = g.group(1) if g else gpu
            walls.sort()
            wall = walls[len(walls) // 2]
            rows.append({"size": size, "wall_s": wall, "peak_rss_mib": max(rss), "runs": runs,
                         "tiles": "%sx%s of %sx%s" % m.groups()[:4] if m else "?",
                         "halo_overhead_pct": float(m.group(5)) if m else float("nan"),
                         "ms_per_mpx": 1000.0 * wall / (size * size / 1e6)})
            if size != sizes[-1] or size < 8192:
                os.remove(out_path)
        crop_row = None
        if sizes[-1] >= 8192:
            small = 4096
            spath = os.path.join(args.work, "untiled-%d.exr" % small)
            gpath = os.path.join(args.work, "untiled-%d.json" % small)
            with open(gpath, "w") as f:
                json.dump(graph(small, spath), f)
            # The same per-pixel picture: the noise has one cell per 256 pixels at both sizes.
            run([args.gouache, "render", gpath], log)
            crop = small - 256  # whole EXR tiles, clear of the small frame's edge by more than the blur's reach (3σ = 24)
            diff = crop_difference(os.path.join(args.work, "tiled-%d.exr" % sizes[-1]), spath, crop)
            crop_row = {"crop": crop, "max_abs_difference": diff}
            os.remove(spath)
            os.remove(os.path.join(args.work, "tiled-%d.exr" % sizes[-1]))
    ref = next((r for r in rows if r["size"] == 4096), rows[0])
    for r in rows:
        r["ratio_to_4k"] = r["ms_per_mpx"] / ref["ms_per_mpx"]
    with open(os.path.join(results, "tiled.csv"), "w") as f:
        f.write("size,wall_s,runs,ms_per_mpx,ratio_to_4k,peak_rss_mib,tiles,halo_overhead_pct\n")
        for r in rows:
            f.write("%d,%.3f,%d,%.3f,%.3f,%.1f,%s,%.3f\n" % (r["size"], r["wall_s"], r["runs"], r["ms_per_mpx"],
                                                            r["ratio_to_4k"], r["peak_rss_mib"], r["tiles"],
                                                            r["halo_overhead_pct"]))
    with open(os.path.join(results, "tiled.md"), "w") as f:
        f.write("# Tiled evaluation: cost against pixels (tiled_bench.py)\n\n")
        f.write("- Run: %s UTC, commit %s%s\n" % (started.strftime("%Y-%m-%d %H:%M"), commit,
                                                  " (with uncommitted changes)" if dirty else ""))
        f.write("- Machine: %d CPU cores, %s; %s\n" % (os.cpu_count(), platform.machine(), gpu))
        f.write("- Graph: noise → blur σ 8 → over → grade → write (tiled half EXR, no compression), "
                "`render --tile auto --memory-limit %s`; whole process, median of %d runs up to 4096², "
                "one run above\n\n" % (args.limit, args.runs))
        f.write("| frame | tiles | halo overhead | wall s | ms / Mpx | vs 4096² | peak RSS MiB |\n")
        f.write("|---|---|---|---|---|---|---|\n")
        for r in rows:
            f.write("| %d² | %s | %.2f%% | %.2f | %.2f | %.2f× | %.0f |\n" % (
                r["size"], r["tiles"], r["halo_overhead_pct"], r["wall_s"], r["ms_per_mpx"], r["ratio_to_4k"],
                r["peak_rss_mib"]))
        if crop_row:
            f.write("\n%d² tiled against the same graph untiled at 4096²: crop [0, %d)², max abs difference %.3g "
                    "(both written as half)\n" % (sizes[-1], crop_row["crop"], crop_row["max_abs_difference"]))
    print(open(os.path.join(results, "tiled.md")).read())


if __name__ == "__main__":
    main()
