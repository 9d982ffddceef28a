#!/usr/bin/python3
"""Tiled evaluation (issue #18): what tiles cost where a frame is read from and written to files.

read → grade → write of one format, 4096² (scanline ZIP EXR → EXR, 16-bit ZIP TIFF → TIFF, 8-bit
PNG → PNG, JPEG → JPEG), rendered untiled and in 1024² tiles (`--tile 1024x1024`: 4 columns of
tiles, so a read that did not keep its rows between tiles would decode them 4 times, and a PNG
or JPEG is written through its staged TIFF). Whole process, paired (shared/tools/pair-time: the
two commands in turn, after a warm-up), median of --pairs; peak RSS is each side's median. Each
row also checks that the tiled file holds the untiled file's pixels (bit for bit: PNG, JPEG and
TIFF byte for byte after decoding, EXR sample for sample), so a row cannot time a wrong answer.

    /usr/bin/python3 bench/tiled_io_bench.py [--gouache build/gouache] [--size 4096] [--pairs 5]
        [--work /tmp/gouache-tiled-io-bench]

Writes bench/results/tiled-io.csv, tiled-io.md and logs/tiled_io_bench.log (pair-time's output).
Needs python3-openimageio and numpy (Debian's, hence /usr/bin/python3).
"""
import argparse
import json
import os
import platform
import re
import subprocess
import sys

from run_stamp import start_run  # bench/run_stamp.py

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# name, input file, its write params, output extension.
FORMATS = [
    ("EXR (half, ZIP scanlines)", "in.exr", {}, "exr"),
    ("TIFF (16-bit, ZIP strips)", "in.tif", {"compression": "zip"}, "tif"),
    ("PNG (8-bit RGBA)", "in.png", {}, "png"),
    ("JPEG (8-bit RGB, quality 90)", "in.jpg", {"channels": "rgb", "compression": "jpeg:90"}, "jpg"),
]


def pair_time():
    for t in (os.path.join(ROOT, "..", "shared", "tools", "pair-time"),
              os.path.join(ROOT, "..", "..", "shared", "tools", "pair-time")):
        if os.access(t, os.X_OK):
            return os.path.realpath(t)
    sys.exit("tiled_io_bench: shared/tools/pair-time not found")


def write_json(path, obj):
    with open(path, "w") as f:
        json.dump(obj, f)


def sources(size, work):
    """The inputs: a noise with one lattice cell per 256 pixels."""
    nodes = {"n": {"type": "noise", "params": {"scale": [size / 256.0, size / 256.0]}}}
    outputs = []
    for i, (_, name, params, _) in enumerate(FORMATS):
        p = {"path": os.path.join(work, name)}
        p.update(params)
        nodes["w%d" % i] = {"type": "write", "inputs": {"in": "n"}, "params": p}
        outputs.append("w%d" % i)
    return {"format": "gouache-graph", "version": 1, "settings": {"width": size, "height": size},
            "nodes": nodes, "outputs": outputs}


def graph(src, params, out):
    p = {"path": out}
    p.update(params)
    return {"format": "gouache-graph", "version": 1,
            "nodes": {"r": {"type": "read", "params": {"path": src}},
                      "g": {"type": "grade", "inputs": {"in": "r"}, "params": {"gain": [1.5, 1.2, 0.8]}},
                      "w": {"type": "write", "inputs": {"in": "g"}, "params": p}},
            "outputs": ["w"]}


def same_pixels(a, b):
    import numpy
    import OpenImageIO as oiio

    def read(path):
        inp = oiio.ImageInput.open(path)
        if not inp:
            sys.exit("tiled_io_bench: cannot open " + path + ": " + oiio.geterror())
        px = inp.read_image(0, 0, 0, inp.spec().nchannels, oiio.FLOAT)
        inp.close()
        if px is None:
            sys.exit("tiled_io_bench: cannot read " + path + ": " + oiio.geterror())
        return px

    x, y = read(a), read(b)
    return x.shape == y.shape and bool(numpy.array_equal(x.view(numpy.uint32), y.view(numpy.uint32)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--gouache", default=os.path.join(ROOT, "build", "gouache"))
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--tile", default="1024x1024")
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--work", default="/tmp/gouache-tiled-io-bench")
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    results, commit, dirty, started = start_run()
    tool = pair_time()
    gen = os.path.join(args.work, "sources.json")
    write_json(gen, sources(args.size, args.work))
    subprocess.run([args.gouache, "render", "-q", gen], check=True)
    rows, gpu = [], ""
    with open(os.path.join(results, "logs", "tiled_io_bench.log"), "w") as log:
        for name, src, params, ext in FORMATS:
            whole_out, tiled_out = (os.path.join(args.work, "%s-%s.%s" % (kind, src.replace(".", "-"), ext))
                                    for kind in ("untiled", "tiled"))
            gw, gt = (os.path.join(args.work, "%s-%s.json" % (kind, src.replace(".", "-")))
                      for kind in ("untiled", "tiled"))
            write_json(gw, graph(os.path.join(args.work, src), params, whole_out))
            write_json(gt, graph(os.path.join(args.work, src), params, tiled_out))
            check = subprocess.run([args.gouache, "render", gt, "--tile", args.tile], capture_output=True, text=True)
            log.write("$ gouache render %s --tile %s\n%s%s\n" % (gt, args.tile, check.stdout, check.stderr))
            if check.returncode != 0:
                sys.exit("tiled_io_bench: the tiled render failed:\n" + check.stdout + check.stderr)
            g = re.search(r"gpu: (.*)", check.stdout + check.stderr)
            gpu = g.group(1) if g else gpu
            m = re.search(r"tiles: (\d+x\d+ of \d+x\d+)", check.stdout + check.stderr)
            cmd = [tool, "-n", str(args.pairs), "--", args.gouache, "render", "-q", gt, "--tile", args.tile,
                   "--vs", args.gouache, "render", "-q", gw]
            out = subprocess.run(cmd, capture_output=True, text=True)
            log.write("$ " + " ".join(cmd) + "\n" + out.stdout + out.stderr + "\n")
            log.flush()
            if out.returncode != 0:
                sys.exit("tiled_io_bench: pair-time failed:\n" + out.stdout + out.stderr)
            walls = re.findall(r"wall ([0-9.]+) s .*peak RSS ([0-9.]+) MiB", out.stdout)
            ratio = re.search(r"A/B wall, median of \d+ pairs: ([0-9.]+)", out.stdout)
            if len(walls) != 2 or not ratio:
                sys.exit("tiled_io_bench: cannot parse pair-time's output:\n" + out.stdout)
            rows.append({"format": name, "tiles": m.group(1) if m else "?",
                         "tiled_s": float(walls[0][0]), "tiled_rss": float(walls[0][1]),
                         "untiled_s": float(walls[1][0]), "untiled_rss": float(walls[1][1]),
                         "ratio": float(ratio.group(1)), "same": same_pixels(whole_out, tiled_out)})
            for p in (whole_out, tiled_out):
                os.remove(p)
    with open(os.path.join(results, "tiled-io.csv"), "w") as f:
        f.write("format,tiles,untiled_s,tiled_s,tiled_over_untiled,untiled_peak_rss_mib,tiled_peak_rss_mib,"
                "same_pixels\n")
        for r in rows:
            f.write('"%s",%s,%.3f,%.3f,%.3f,%.1f,%.1f,%s\n' % (r["format"], r["tiles"], r["untiled_s"], r["tiled_s"],
                                                             r["ratio"], r["untiled_rss"], r["tiled_rss"],
                                                             "yes" if r["same"] else "no"))
    with open(os.path.join(results, "tiled-io.md"), "w") as f:
        f.write("# Tiled evaluation through files: read → grade → write (tiled_io_bench.py)\n\n")
        f.write("- Run: %s UTC, commit %s%s\n" % (started.strftime("%Y-%m-%d %H:%M"), commit,
                                                  " (with uncommitted changes)" if dirty else ""))
        f.write("- Machine: %d CPU cores, %s; %s\n" % (os.cpu_count(), platform.machine(), gpu))
        f.write("- %d² frame; untiled against `--tile %s`; whole process, paired (shared/tools/pair-time), "
                "median of %d pairs after a warm-up; peak RSS: each side's median\n" % (args.size, args.tile,
                                                                                      args.pairs))
        f.write("- A PNG or JPEG is written through a staged TIFF under tiles (deflated at level 1); "
                "\"same pixels\": the tiled file decodes to the untiled file's values bit for bit\n\n")
        f.write("| format | tiles | untiled s | tiled s | tiled / untiled | untiled peak RSS MiB | "
                "tiled peak RSS MiB | same pixels |\n")
        f.write("|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            f.write("| %s | %s | %.2f | %.2f | %.2f× | %.0f | %.0f | %s |\n" % (
                r["format"], r["tiles"], r["untiled_s"], r["tiled_s"], r["ratio"], r["untiled_rss"], r["tiled_rss"],
                "yes" if r["same"] else "**no**"))
        f.write("\npair-time output of this run: [logs/tiled_io_bench.log](logs/tiled_io_bench.log).\n")
    print(open(os.path.join(results, "tiled-io.md")).read())
    if not all(r["same"] for r in rows):
        sys.exit("tiled_io_bench: a tiled file differs from the untiled one")


if __name__ == "__main__":
    main()
