#!/usr/bin/env python3
"""Gouache against its peers, in the same run, on the same input files.

For each operation, times whole processes (median of --runs after one untimed warm-up run, which
also fills the page cache): `gouache render` of an equivalent graph and each peer's command line
(libvips `vips`, OpenImageIO `oiiotool`, GEGL `gegl`, OpenColorIO `ocioconvert`), reads our pure
GPU time from `gouache render --stats`, and reports peer / gouache ratios. Then checks agreement
with peers used as independent oracles (max abs and RMS difference, measured by `oiiotool --diff`).

Inputs: two float RGBA TIFFs (uncompressed) of premultiplied uniform noise made by oiiotool, so no
tool gets its input from Gouache (and two 8-bit straight RGBA TIFFs for the 8-bit row). Every output is an uncompressed float TIFF, the one float format
that all of vips, oiiotool, GEGL and ocioconvert both read and write here.

Peers are optional: a missing tool is reported and its rows are left out; only oiiotool (which
makes the inputs and measures the differences) is needed, and without it nothing is compared.
Standard library only.

  bench/peers.py --gouache build/gouache [--size 2048] [--runs 3] [--out bench/results] [--note TEXT]
"""
import argparse
import csv
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OCIO_CONFIG = os.path.join(ROOT, "tests", "data", "ocio", "config.ocio")
TIMEOUT_S = 600
# libvips 8.14 loads a float RGB(A) TIFF as scRGB and does not hand its RGB back as it came (a plain
# `vips copy a.tif b.tif` writes R, G, B times 255; alpha is kept), and its compositing takes float
# alpha as 0..255. So vips is timed on the RGBA files like every tool, and checked as an oracle on a
# one-band float TIFF (interpreted as b-w, where it is exact): ours gets the same band as grey.


def log(msg):
    print("peers: " + msg, flush=True)


def run(cmd, cwd, env=None):
    """Runs cmd; returns (ok, seconds, combined output)."""
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           timeout=TIMEOUT_S, text=True)
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, time.perf_counter() - t0, str(e)
    return p.returncode == 0, time.perf_counter() - t0, p.stdout


def timed_pid(cmd, cwd, env=None):
    """One run: (ok, wall ms, output, peak RSS MiB), the RSS from wait4 of this very child."""
    t0 = time.monotonic()
    try:
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT)
    except OSError as e:
        return False, None, str(e), None
    out = p.stdout.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = (time.monotonic() - t0) * 1000.0
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode == 0, wall, out.decode(errors="replace"), ru.ru_maxrss / 1024.0


def diff(a, b, cwd):
    """(max abs, RMS) difference of two images by oiiotool, or (None, why)."""
    ok, _, out = run(["oiiotool", "--fail", "0", "--warn", "0", a, b, "--diff"], cwd)
    if "PASS" in out and "Max error" not in out:
        return 0.0, 0.0
    m = re.search(r"Max error\s*=\s*([0-9.eE+-]+|inf|nan)", out)
    r = re.search(r"RMS error\s*=\s*([0-9.eE+-]+|inf|nan)", out)
    if not m:
        return None, out.strip().splitlines()[-1] if out.strip() else "oiiotool --diff failed"
    return float(m.group(1)), float(r.group(1)) if r else None


def graph(size, nodes, settings_extra=None):
    s = {"width": size, "height": size, "working_format": "float"}
    if settings_extra:
        s.update(settings_extra)
    return {"format": "gouache-graph", "version": 1, "settings": s, "nodes": nodes}


def write_node(src, path):
    return {"type": "write", "inputs": {"in": src},
            "params": {"path": path, "datatype": "float", "compression": "none"}}


def read_node(path):
    return {"type": "read", "params": {"path": path}}


def operations(size):
    """Each operation: our graph (and the node whose passes are ours), the peers, the oracles."""
    half = size // 2
    cells = max(1, size // 256)  # vips perlin's default cell size is 256 px
    ops = []
    ops.append({
        "name": "gaussian blur",
        "what": "σ = 8 px, radius 24 = ceil(3σ), clamp-to-edge, all four channels (premultiplied) blurred alike",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"),
                              "op": {"type": "blur", "inputs": {"in": "a"},
                                     "params": {"sigma": 8.0, "algorithm": "exact", "boundary": "clamp"}},
                              "w": write_node("op", "blur.gouache.tif")}),
        "ours": "blur.gouache.tif",
        "peers": [
            ("vips", ["vips", "gaussblur", "a.tif", "blur.vips.tif", "8", "--precision", "float",
                      "--min-ampl", "0.01"], "blur.vips.tif",
             "--precision float; --min-ampl 0.01 keeps taps down to exp(-24²/128) = 0.011: radius 24 like ours"),
            ("gegl", ["gegl", "a.tif", "-o", "blur.gegl.tif", "--", "gaussian-blur", "std-dev-x=8", "std-dev-y=8",
                      "abyss-policy=clamp"], "blur.gegl.tif", "gaussian-blur, filter auto (IIR or FIR by σ)"),
        ],
        "grey": {"ours": ("op", {"type": "blur", "inputs": {"in": "a"},
                                 "params": {"sigma": 8.0, "algorithm": "exact", "boundary": "clamp"}}),
                 "vips": ["vips", "gaussblur", "g.tif", "OUT", "8", "--precision", "float", "--min-ampl", "0.01"],
                 "what": "our float Gaussian vs vips gaussblur --precision float, one band (same σ, radius, clamp)"},
        "oracles": [
                    ("gegl", "vs GEGL gaussian-blur (its own filter choice: not the same kernel)")],
    })
    ops.append({
        "name": "over",
        "what": "premultiplied a over b",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"), "b": read_node("b.tif"),
                              "op": {"type": "over", "inputs": {"fg": "a", "bg": "b"}},
                              "w": write_node("op", "over.gouache.tif")}),
        "ours": "over.gouache.tif",
        "peers": [
            ("oiiotool", ["oiiotool", "a.tif", "b.tif", "--over", "--compression", "none", "-o", "over.oiio.tif"],
             "over.oiio.tif", "--over (premultiplied)"),
            ("vips", ["vips", "composite2", "b.tif", "a.tif", "over.vips.tif", "over", "--premultiplied",
                      "--compositing-space", "scrgb"], "over.vips.tif",
             "composite2 … over --premultiplied; vips 8.14 takes float alpha as 0..255, so its values differ: timed only"),
            ("gegl", ["gegl", "b.tif", "-o", "over.gegl.tif", "--", "over", "aux=[", "load", "path=a.tif", "]"],
             "over.gegl.tif", "svg:src-over via `over aux=[ load ]`; GEGL reads TIFF alpha as straight"),
        ],
        "oracles": [("oiiotool", "our over vs oiiotool --over"),
                    ("gegl", "vs GEGL over (straight-alpha reading of the files: expected to differ)")],
    })
    ops.append({
        "name": "over (8-bit)",
        "what": "a over b from 8-bit sRGB RGBA TIFFs (straight alpha, uncompressed) to the same; gouache decodes "
                "to linear premultiplied, composites, encodes back",
        "node": "op",
        "graph": graph(size, {"a": read_node("a8.tif"), "b": read_node("b8.tif"),
                              "op": {"type": "over", "inputs": {"fg": "a", "bg": "b"}},
                              "w": {"type": "write", "inputs": {"in": "op"},
                                    "params": {"path": "over8.gouache.tif", "datatype": "uint8",
                                               "compression": "none"}}}),
        "ours": "over8.gouache.tif",
        "peers": [
            # The same maths as ours, step by step: read straight, linearise, premultiply, over,
            # unpremultiply, encode, store straight.
            ("oiiotool", ["oiiotool", "--iconfig", "oiio:UnassociatedAlpha", "1", "a8.tif",
                          "--colorconvert:unpremult=0", "sRGB", "linear", "--premult",
                          "--iconfig", "oiio:UnassociatedAlpha", "1", "b8.tif",
                          "--colorconvert:unpremult=0", "sRGB", "linear", "--premult", "--over", "--unpremult",
                          "--colorconvert:unpremult=0", "linear", "sRGB", "-d", "uint8",
                          "--attrib", "oiio:UnassociatedAlpha", "1", "--compression", "none", "-o", "over8.oiio.tif"],
             "over8.oiio.tif",
             "the same maths: read straight, --colorconvert sRGB linear, --premult, --over, --unpremult, back to sRGB"),
            ("oiiotool", ["oiiotool", "a8.tif", "b8.tif", "--over", "-d", "uint8", "--compression", "none",
                          "-o", "over8.oiio-stored.tif"], "over8.oiio-stored.tif",
             "--over alone, on the stored (sRGB) values premultiplied on reading: other maths, timed only"),
            ("vips", ["vips", "composite2", "b8.tif", "a8.tif", "over8.vips.tif", "over"], "over8.vips.tif",
             "composite2 over, in its default compositing space: other maths, timed only"),
        ],
        "oracles": [("oiiotool", "our 8-bit over vs oiiotool's same steps (within one 8-bit code)")],
    })
    ops.append({
        "name": "perlin noise",
        "what": f"{size}² Perlin noise, one octave, {cells} cells across (vips' 256 px cells); "
                "every tool writes one float band",
        "node": "op",
        "graph": graph(size, {"op": {"type": "noise",
                                     "params": {"octaves": 1, "scale": [cells, cells], "range": "raw"}},
                              "w": dict(write_node("op", "perlin.gouache.tif"),
                                        params={"path": "perlin.gouache.tif", "datatype": "float",
                                                "compression": "none", "channels": "y"})}),
        "ours": "perlin.gouache.tif",
        "peers": [
            ("vips", ["vips", "perlin", "perlin.vips.tif", str(size), str(size), "--cell-size", "256"],
             "perlin.vips.tif", "vips perlin, 1 band"),
            ("gegl", ["gegl", "-o", "perlin.gegl.tif", "--", "perlin-noise", "n=1", "crop",
                      f"width={size}", f"height={size}"], "perlin.gegl.tif", "perlin-noise n=1, cropped"),
        ],
        "oracles": [],  # different noise functions: nothing to agree on
    })
    ops.append({
        "name": "colour convert (matrix)",
        "what": "OCIO linear -> ACEScg with tests/data/ocio/config.ocio (a 3x3 matrix: premultiplication commutes)",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"),
                              "op": {"type": "ocio", "inputs": {"in": "a"},
                                     "params": {"config": OCIO_CONFIG, "src": "linear", "dst": "ACEScg"}},
                              "w": write_node("op", "acescg.gouache.tif")}),
        "ours": "acescg.gouache.tif",
        "peers": [
            ("oiiotool", ["oiiotool", "--colorconfig", OCIO_CONFIG, "a.tif", "--colorconvert", "linear", "ACEScg",
                          "--compression", "none", "-o", "acescg.oiio.tif"], "acescg.oiio.tif", "--colorconvert"),
            ("ocioconvert", ["ocioconvert", "a.tif", "linear", "acescg.ocio.tif", "ACEScg"], "acescg.ocio.tif",
             "OCIO's CPU processor, $OCIO = the same config"),
        ],
        "oracles": [("ocioconvert", "our OCIO GPU path vs ocioconvert (CPU)"),
                    ("oiiotool", "vs oiiotool --colorconvert")],
    })
    ops.append({
        "name": "colour convert (3-D LUT)",
        "what": "OCIO linear -> film-sRGB (sRGB curve + 17³ LUT, tetrahedral) on the stored RGB "
                "(ocio premultiplied=false, as ocioconvert does it)",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"),
                              "op": {"type": "ocio", "inputs": {"in": "a"},
                                     "params": {"config": OCIO_CONFIG, "src": "linear", "dst": "film-sRGB",
                                                "premultiplied": False}},
                              "w": write_node("op", "film.gouache.tif")}),
        "ours": "film.gouache.tif",
        "peers": [
            ("ocioconvert", ["ocioconvert", "a.tif", "linear", "film.ocio.tif", "film-sRGB"], "film.ocio.tif",
             "OCIO's CPU processor"),
            ("oiiotool", ["oiiotool", "--colorconfig", OCIO_CONFIG, "a.tif", "--colorconvert:unpremult=0", "linear",
                          "film-sRGB", "--compression", "none", "-o", "film.oiio.tif"], "film.oiio.tif",
             "--colorconvert:unpremult=0"),
        ],
        "oracles": [("ocioconvert", "our OCIO GPU path (3-D LUT in a texture) vs ocioconvert (CPU)"),
                    ("oiiotool", "vs oiiotool --colorconvert:unpremult=0")],
    })
    ops.append({
        "name": "resize 1/2 (box)",
        "what": f"{size}² -> {half}², 2x2 box average (our mipmap filter at LOD 1)",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"),
                              "op": {"type": "transform", "inputs": {"in": "a"},
                                     "params": {"scale": [0.5, 0.5], "pivot_from": "top-left", "filter": "mipmap",
                                                "width": half, "height": half}},
                              "w": write_node("op", "resize.gouache.tif")}),
        "ours": "resize.gouache.tif",
        "peers": [
            ("oiiotool", ["oiiotool", "a.tif", "--resize:filter=box", f"{half}x{half}", "--compression", "none",
                          "-o", "resize.oiio.tif"], "resize.oiio.tif", "--resize:filter=box"),
            ("oiiotool", ["oiiotool", "a.tif", "--resize", f"{half}x{half}", "--compression", "none",
                          "-o", "resize.oiio-default.tif"], "resize.oiio-default.tif",
             "--resize, its default filter (a wider, costlier kernel)"),
            ("vips", ["vips", "shrink", "a.tif", "resize.vips.tif", "2", "2"], "resize.vips.tif", "shrink 2 2 (box)"),
            ("gegl", ["gegl", "a.tif", "-o", "resize.gegl.tif", "--", "scale-ratio", "x=0.5", "y=0.5",
                      "sampler=linear"], "resize.gegl.tif", "scale-ratio 0.5, linear sampler"),
        ],
        "grey": {"ours": ("op", {"type": "transform", "inputs": {"in": "a"},
                                 "params": {"scale": [0.5, 0.5], "pivot_from": "top-left", "filter": "mipmap",
                                            "width": half, "height": half}}),
                 "vips": ["vips", "shrink", "g.tif", "OUT", "2", "2"],
                 "what": "our mipmap (2x2 box) vs vips shrink 2 2, one band"},
        "oracles": [("oiiotool", "our mipmap (2x2 box) vs oiiotool --resize:filter=box")],
    })
    third = size // 3
    ops.append({
        "name": "resize lanczos3",
        "what": f"{size}² -> {third}², lanczos3 widened by the factor (the resize node)",
        "node": "op",
        "graph": graph(size, {"a": read_node("a.tif"),
                              "op": {"type": "resize", "inputs": {"in": "a"},
                                     "params": {"width": third, "height": third, "filter": "lanczos3"}},
                              "w": write_node("op", "lanczos.gouache.tif")}),
        "ours": "lanczos.gouache.tif",
        "peers": [
            ("oiiotool", ["oiiotool", "a.tif", "--resize:filter=lanczos3", f"{third}x{third}", "--compression", "none",
                          "-o", "lanczos.oiio.tif"], "lanczos.oiio.tif", "--resize:filter=lanczos3"),
            ("vips", ["vips", "resize", "a.tif", "lanczos.vips.tif", str(third / size), "--kernel", "lanczos3"],
             "lanczos.vips.tif", "resize --kernel lanczos3"),
        ],
        "oracles": [("oiiotool", "our resize lanczos3 vs oiiotool --resize:filter=lanczos3 (an independent oracle)")],
    })
    return ops


def gpu_ms_from_stats(text, node):
    total, seen = 0.0, False
    for m in re.finditer(r"^pass\s+(.+?)\s+([0-9.]+) ms GPU$", text, re.M):  # labels may hold spaces
        label = m.group(1)
        if label == node or label.startswith(node + "/"):
            total += float(m.group(2))
            seen = True
    return total if seen else None


def run_stamp():
    """(commit, date): the source tree's commit ("+changes" where it differs, bench/results aside), UTC now."""
    ok, _, out = run(["git", "describe", "--always"], ROOT)
    commit = out.strip() if ok and out.strip() else "unknown"
    clean, _, _ = run(["git", "diff", "--quiet", "HEAD", "--", ".", ":(exclude)bench/results"], ROOT)
    if ok and not clean:
        commit += "+changes"
    return commit, time.strftime("%Y-%m-%dT%H:%MZ", time.gmtime())


def fmt(v, spec="{:.0f}"):
    return "" if v is None else spec.format(v)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gouache", required=True, help="the gouache executable")
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "results"))
    ap.add_argument("--work", default=None, help="scratch folder for inputs and outputs (default: <out>/../peers-work)")
    ap.add_argument("--note", default="", help="a line about the machine's state, written into peers.md")
    ap.add_argument("--only", default="", help="run only operations whose name contains this")
    ap.add_argument("--gouache-before", default="",
                    help="an earlier build of gouache, timed in the same rounds as `gouache (before)`")
    ap.add_argument("--before-label", default="the build before this work",
                    help="what the earlier build is, for its rows' note (e.g. `c7ce6ab, before the transfer work`)")
    args = ap.parse_args()

    gouache = os.path.abspath(args.gouache)
    work = os.path.abspath(args.work or os.path.join(ROOT, "build-bench-peers"))
    os.makedirs(work, exist_ok=True)
    os.makedirs(args.out, exist_ok=True)
    env = dict(os.environ, OCIO=OCIO_CONFIG)

    have = {t: shutil.which(t) is not None for t in ("vips", "oiiotool", "gegl", "ocioconvert")}
    have["gouache"] = os.access(gouache, os.X_OK)
    for t, ok in have.items():
        log(f"{t}: {'found' if ok else 'MISSING (its rows are left out)'}")
    missing = [t for t, ok in have.items() if not ok]
    if not have["oiiotool"] or not have["gouache"]:
        log("oiiotool and gouache are needed to make inputs and compare; writing an empty report")
        with open(os.path.join(args.out, "peers.md"), "w") as f:
            f.write("# Peers\n\nNot run: missing " + ", ".join(missing) + " (install with scripts/bench-setup.sh).\n")
        return 0

    size = args.size
    for name, seed in (("a.tif", 1), ("b.tif", 2)):
        ok, _, out = run(["oiiotool", "--pattern", f"noise:type=uniform:min=0:max=1:seed={seed}", f"{size}x{size}", "4",
                          "-d", "float", "--premult", "--compression", "none", "-o", name], work)
        if not ok:
            log("could not make the inputs: " + out)
            return 1
    for name, seed in (("a8.tif", 3), ("b8.tif", 4)):  # 8-bit straight RGBA, as a renderer's preview or a scan
        # oiio:UnassociatedAlpha: stored as they are and marked straight (ExtraSamples = unassociated);
        # without it the TIFF says associated, and noise with colour above alpha is not a valid
        # premultiplied image (every reader then unpremultiplies to values far above 1).
        ok, _, out = run(["oiiotool", "--pattern", f"noise:type=uniform:min=0:max=1:seed={seed}", f"{size}x{size}", "4",
                          "-d", "uint8", "--attrib", "oiio:UnassociatedAlpha", "1", "--compression", "none", "-o", name],
                         work)
        if not ok:
            log("could not make the 8-bit inputs: " + out)
            return 1
    ok, _, out = run(["oiiotool", "a.tif", "--ch", "R", "-d", "float", "--compression", "none", "-o", "g.tif"], work)
    if not ok:
        log("could not make the one-band input: " + out)
        return 1
    ok, _, out = run([gouache, "info"], work)
    lines = out.strip().splitlines()
    info = {l.split(":", 1)[0].strip(): l.split(":", 1)[1].strip() for l in lines if ":" in l}
    device = " / ".join(v for v in (info.get("EGL platform"), info.get("GL renderer"), info.get("GL version")) if v)
    device = device or "unknown"
    timing_rows, agree_rows = measure(args, size, gouache, work, env, have)
    report(args, size, device, missing, timing_rows, agree_rows)
    return 0


PHASES = ["startup", "gpu_init", "prefault", "load_plan", "decode", "upload", "passes", "readback", "encode_write",
          "unaccounted", "wall"]


def end_event(out):
    """The `end` event of `--progress json` (its phases), or None."""
    for line in reversed(out.splitlines()):
        if line.startswith('{"event":"end"'):
            try:
                return json.loads(line)
            except ValueError:
                return None
    return None


def phases_of(outs):
    """Median per phase (ms) over the `end` events of these runs' output."""
    events = [end_event(o) for o in outs]
    phases = {ph: median_or_none([e["phases"][ph] * 1000.0 for e in events if e and "phases" in e]) for ph in PHASES}
    phases["io_decode"] = median_or_none([e.get("io_thread_phases", {}).get("decode", 0.0) * 1000.0
                                          for e in events if e])
    return phases


def median_or_none(values):
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def rounds(tools, runs, work, env):
    """Paired timing: one warm-up round, then `runs` rounds, each running every tool once in turn
    (so drift on a shared machine hits every tool alike). tools: [(key, cmd)]. Returns per key
    {"wall": [ms], "rss": [MiB], "out": [text], "failed": text or None}."""
    res = {k: {"wall": [], "rss": [], "out": [], "failed": None} for k, _ in tools}
    for r in range(runs + 1):
        for key, cmd in tools:
            if res[key]["failed"]:
                continue
            ok, wall, out, rss = timed_pid(cmd, work, env)
            if not ok:
                res[key]["failed"] = out.strip()[-300:] or "failed"
                continue
            if r == 0:
                continue  # warm-up: page cache, shader cache
            res[key]["wall"].append(wall)
            res[key]["rss"].append(rss)
            res[key]["out"].append(out)
    return res


def measure(args, size, gouache, work, env, have):
    timing_rows, agree_rows = [], []
    before = os.path.abspath(args.gouache_before) if args.gouache_before else ""
    for op in operations(size):
        if args.only and args.only not in op["name"]:
            continue
        log(f"{op['name']}: {op['what']}")
        base = re.sub(r"[^a-z0-9]+", "-", op["name"].lower()).strip("-")
        gpath = os.path.join(work, base + ".json")
        with open(gpath, "w") as f:
            json.dump(op["graph"], f, indent=1)
        tools = [("gouache", [gouache, "render", gpath, "--progress", "json"])]
        if before:
            # An earlier build may not know newer params (write's channels): it gets them left out.
            old = json.loads(json.dumps(op["graph"]))
            for n in old["nodes"].values():
                n.get("params", {}).pop("channels", None)
            bpath = os.path.join(work, base + ".before.json")
            with open(bpath, "w") as f:
                json.dump(old, f, indent=1)
            tools.append(("gouache (before)", [before, "render", bpath, "--progress", "json"]))
        peers = []
        for tool, cmd, outfile, note in op["peers"]:
            key = f"{tool}#{len(peers)}"
            peers.append((key, tool, cmd, outfile, note))
            if have.get(tool):
                tools.append((key, cmd))
        res = rounds(tools, args.runs, work, env)
        ours = res["gouache"]
        ours_ms = median_or_none(ours["wall"]) if not ours["failed"] else None
        if ours["failed"]:
            log("  gouache render failed: " + ours["failed"])
        phases = phases_of(ours["out"])
        gpu = None
        if ours_ms is not None:
            ok, _, stats = run([gouache, "render", gpath, "--stats"], work)
            gpu = gpu_ms_from_stats(stats, op["node"]) if ok else None

        def paired(key):
            a, b = res[key]["wall"], ours["wall"]
            if res[key]["failed"] or not a or len(a) != len(b):
                return None
            return statistics.median(x / y for x, y in zip(a, b))

        timing_rows.append({"operation": op["name"], "tool": "gouache", "size": size, "runs": args.runs,
                            "wall_ms": ours_ms, "rss_mib": median_or_none(ours["rss"]), "gouache_wall_ms": ours_ms,
                            "ratio": 1.0 if ours_ms else None, "gouache_gpu_ms": gpu, "phases": phases,
                            "command": "gouache render " + os.path.basename(gpath),
                            "note": "whole process: start-up, EGL, read, GPU passes, readback, write"})
        log(f"  gouache render: {fmt(ours_ms)} ms (GPU {fmt(gpu, '{:.1f}')} ms) phases " +
            " ".join(f"{k}={fmt(v)}" for k, v in phases.items()))
        if before:
            r = res["gouache (before)"]
            ms = median_or_none(r["wall"]) if not r["failed"] else None
            timing_rows.append({"operation": op["name"], "tool": "gouache (before)", "size": size, "runs": args.runs,
                                "wall_ms": ms, "rss_mib": median_or_none(r["rss"]), "gouache_wall_ms": ours_ms,
                                "ratio": paired("gouache (before)"), "gouache_gpu_ms": gpu,
                                "phases": phases_of(r["out"]) if not r["failed"] else None,
                                "command": "gouache-before render " + os.path.basename(gpath).replace(".json", ".before.json"),
                                "note": args.before_label + ", same rounds" +
                                        (": " + r["failed"][-120:] if r["failed"] else "")})
        produced = {}
        for key, tool, cmd, outfile, note in peers:
            shown = " ".join(c if c != OCIO_CONFIG else "tests/data/ocio/config.ocio" for c in cmd)
            if not have.get(tool):
                timing_rows.append({"operation": op["name"], "tool": tool, "size": size, "runs": 0, "wall_ms": None,
                                    "rss_mib": None, "gouache_wall_ms": ours_ms, "ratio": None, "gouache_gpu_ms": gpu,
                                    "command": shown, "note": "not installed"})
                continue
            r = res[key]
            ms = median_or_none(r["wall"]) if not r["failed"] else None
            if ms is None:
                log(f"  {tool} failed: {r['failed']}")
                note = "failed: " + (r["failed"].splitlines() or ["?"])[-1][:120]
            else:
                produced.setdefault(tool, outfile)
            ratio = paired(key)
            timing_rows.append({"operation": op["name"], "tool": tool, "size": size, "runs": args.runs, "wall_ms": ms,
                                "rss_mib": median_or_none(r["rss"]), "gouache_wall_ms": ours_ms, "ratio": ratio,
                                "gouache_gpu_ms": gpu, "command": shown, "note": note})
            log(f"  {tool}: {fmt(ms)} ms (peer/gouache {fmt(ratio, '{:.2f}')})")
        for tool, what in op["oracles"]:
            if ours_ms is None or tool not in produced:
                agree_rows.append({"operation": op["name"], "oracle": tool, "max_abs": None, "rms": None,
                                   "what": what + (" — not run" if ours_ms is not None else " — our render failed")})
                continue
            theirs = produced[tool]
            mx, rms = diff(op["ours"], theirs, work)
            if mx is None:
                agree_rows.append({"operation": op["name"], "oracle": tool, "max_abs": None, "rms": None,
                                   "what": what + " — " + str(rms)})
            else:
                agree_rows.append({"operation": op["name"], "oracle": tool, "max_abs": mx, "rms": rms, "what": what})
            log(f"  agreement with {tool}: max {mx} rms {rms}")

        if "grey" in op and ours_ms is not None:
            agree_rows.append(grey_oracle(op, size, gouache, work, have))
    return timing_rows, agree_rows


def grey_oracle(op, size, gouache, work, have):
    """The vips oracle on one band: both tools on g.tif, band 0 compared."""
    g = op["grey"]
    base = re.sub(r"[^a-z0-9]+", "-", op["name"].lower()).strip("-")
    theirs, ours = f"{base}.grey.vips.tif", f"{base}.grey.gouache.tif"
    if not have.get("vips"):
        return {"operation": op["name"], "oracle": "vips (1 band)", "max_abs": None, "rms": None,
                "what": g["what"] + " — vips not installed"}
    node_id, node = g["ours"]
    gpath = os.path.join(work, base + "-grey.json")
    with open(gpath, "w") as f:
        json.dump(graph(size, {"a": read_node("g.tif"), node_id: node, "w": write_node(node_id, ours)}), f)
    ok1, _, o1 = run([gouache, "render", gpath, "-q"], work)
    ok2, _, o2 = run([c if c != "OUT" else theirs for c in g["vips"]], work)
    if ok1 and ok2:
        ok3, _, _ = run(["oiiotool", ours, "--ch", "R", "-o", "ours-R.tif"], work)
        mx, rms = diff("ours-R.tif", theirs, work) if ok3 else (None, "oiiotool --ch failed")
    else:
        mx, rms = None, (o1 if not ok1 else o2).strip()[-200:]
    if mx is None:
        return {"operation": op["name"], "oracle": "vips (1 band)", "max_abs": None, "rms": None,
                "what": g["what"] + " — " + str(rms)}
    log(f"  agreement with vips (1 band): max {mx} rms {rms}")
    return {"operation": op["name"], "oracle": "vips (1 band)", "max_abs": mx, "rms": rms, "what": g["what"]}


def report(args, size, device, missing, timing_rows, agree_rows):
    with open(os.path.join(args.out, "peers.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["operation", "tool", "size", "runs", "wall_ms", "peak_rss_mib", "gouache_wall_ms",
                    "peer_over_gouache", "gouache_gpu_ms", "command", "note", "commit", "date"])
        commit, date = run_stamp()
        for r in timing_rows:
            w.writerow([r["operation"], r["tool"], r["size"], r["runs"], fmt(r["wall_ms"], "{:.1f}"),
                        fmt(r.get("rss_mib"), "{:.1f}"), fmt(r["gouache_wall_ms"], "{:.1f}"), fmt(r["ratio"], "{:.3f}"),
                        fmt(r["gouache_gpu_ms"], "{:.2f}"), r["command"], r["note"], commit, date])
    with open(os.path.join(args.out, "peers-phases.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["operation", "build"] + [p + "_ms" for p in PHASES] + ["io_thread_decode_ms"])
        for r in timing_rows:
            if r["tool"] in ("gouache", "gouache (before)") and r.get("phases"):
                w.writerow([r["operation"], "this" if r["tool"] == "gouache" else "before"] +
                           [fmt(r["phases"].get(p), "{:.1f}") for p in PHASES] + [fmt(r["phases"].get("io_decode"), "{:.1f}")])
    with open(os.path.join(args.out, "agreement.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["operation", "oracle", "max_abs", "rms", "what"])
        for r in agree_rows:
            w.writerow([r["operation"], r["oracle"], fmt(r["max_abs"], "{:.3g}"), fmt(r["rms"], "{:.3g}"), r["what"]])

    with open(os.path.join(args.out, "peers.md"), "w") as f:
        f.write("# Gouache and its peers, same run, same input\n\n")
        f.write(f"Machine: {os.cpu_count()} CPU cores; Gouache on {device}. "
                "On this machine class Gouache's \"GPU\" is Mesa's llvmpipe, a CPU rasteriser, so every tool "
                "here runs on the same CPU cores.  \n")
        if args.note:
            f.write(args.note + "  \n")
        f.write(f"Input: two {size}² float RGBA TIFFs (uncompressed) of premultiplied uniform noise made by oiiotool "
                "(the 8-bit row: two 8-bit straight RGBA TIFFs of the same kind). "
                f"Wall ms: the whole process, median of {args.runs} paired rounds after a warm-up round (each round "
                "runs every tool of the operation once, in turn); every tool reads the TIFFs and writes an "
                "uncompressed float TIFF (the 8-bit row: an 8-bit one). peer/gouache: the median over rounds of the peer's time over gouache's "
                "in the same round; > 1: the peer takes longer than `gouache render`, < 1: the peer is faster. "
                "Peak RSS: the process's maximum resident memory (wait4), median. Our GPU ms: the operation's "
                "passes alone (timer queries, `gouache render --stats`), never to be set beside a wall time.\n\n")
        f.write("| operation | tool | wall ms | peak RSS MiB | peer/gouache | our GPU ms | note |\n"
                "|---|---|---:|---:|---:|---:|---|\n")
        for r in timing_rows:
            ratio = fmt(r["ratio"], "{:.2f}") if r["tool"] != "gouache" else "1"
            f.write(f"| {r['operation']} | {r['tool']} | {fmt(r['wall_ms']) or '—'} | {fmt(r.get('rss_mib')) or '—'} | "
                    f"{ratio or '—'} | {fmt(r['gouache_gpu_ms'], '{:.1f}') or '—'} | {r['note']} |\n")
        f.write("\n## Where gouache's time goes (phases, ms)\n\n"
                "From the `end` event of `gouache render --progress json` in the very runs timed above (median per "
                "phase; core/Phases.h). The main thread's phases and `unaccounted` add up to `wall` (process start "
                "to the end event; the exit after it is in the table above only). `decode on I/O threads` runs "
                "while EGL starts, overlapping the main thread. passes includes waiting for the GPU. Rows marked "
                "before: the earlier build, in the same rounds.\n\n")
        f.write("| operation | build | " + " | ".join(PHASES) + " | decode on I/O threads |\n|---|---|" +
                "---:|" * (len(PHASES) + 1) + "\n")
        for r in timing_rows:
            if r["tool"] in ("gouache", "gouache (before)") and r.get("phases"):
                build = "this" if r["tool"] == "gouache" else "before"
                f.write(f"| {r['operation']} | {build} | " + " | ".join(fmt(r["phases"].get(p)) or "—" for p in PHASES) +
                        f" | {fmt(r['phases'].get('io_decode')) or '—'} |\n")
        f.write("\nCommands (run in the scratch folder, $OCIO = tests/data/ocio/config.ocio):\n\n")
        for r in timing_rows:
            f.write(f"- {r['operation']}, {r['tool']}: `{r['command']}`\n")
        f.write("\n## Agreement (peers as independent oracles)\n\n"
                "Max abs and RMS difference over every pixel and channel, by `oiiotool --diff`.\n\n"
                "| operation | oracle | max abs | RMS | what was compared |\n|---|---|---:|---:|---|\n")
        for r in agree_rows:
            f.write(f"| {r['operation']} | {r['oracle']} | {fmt(r['max_abs'], '{:.3g}') or '—'} | "
                    f"{fmt(r['rms'], '{:.3g}') or '—'} | {r['what']} |\n")
        if missing:
            f.write("\nNot installed (rows left out): " + ", ".join(missing) + ". `scripts/bench-setup.sh` installs them.\n")
    log(f"wrote {args.out}/peers.csv, peers.md, agreement.csv")


if __name__ == "__main__":
    sys.exit(main())
