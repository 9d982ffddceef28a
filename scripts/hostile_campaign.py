#!/usr/bin/env python3
"""Hostile-input campaign against the gouache command line (python3 standard library only).

Generates seeded hostile cases (mutated graphs, random schema-driven graphs, hostile command
lines, mutated input images, special paths, manifests, farm options, signals), runs each with a
wall-clock timeout and flags breaches of the bad-input contract:

  signal        killed by a signal (rc < 0) or rc >= 128
  timeout       ran past --timeout
  rc1           exit 1 (reserved for internal bugs)
  bad-rc        an exit code outside the table (0, 2..9)
  internal-msg  "unexpected" or "internal" in stderr
  silent        non-zero exit with an empty stderr
  tmp-left      a *gouache-tmp* file left anywhere in the scratch folder
  bad-output    a file written (new or changed) on a non-zero exit that does not decode
  bad-output-ok a file written on exit 0 that does not decode
  stdout-lost   exit 0 although stdout could not be written (stdout is /dev/full)
  multiline     (low) more than one line on stderr on a failure; split into multiline-usage (a
                CLI11 error plus its help hint) and multiline-problems (one pointer line per problem
                of a graph with several, by design) which are counted and only sampled
  gpu-failure   (info) exit 7 (GL error in a pass) on a graph that was planned and accepted
  validate-disagrees (low) render exits 3 (invalid graph) on a graph validate calls fine
  skip-kept-bad --skip-existing skipped a frame whose existing output does not decode
  sigpipe       (low) killed by SIGPIPE when stdout was closed early

Each flagged case is saved under --out/KIND/NNNN-HASH/ as a self-contained reproducer
(files, setup.sh, run.sh, cmd.txt, stderr.txt, rc.txt), deduplicated by
(kind, first stderr line with numbers and quoted strings stripped).

  python3 scripts/hostile_campaign.py --gouache build/gouache --seed 1 --seconds 600 --out /tmp/hc/findings
"""

import argparse
import atexit
import copy
import hashlib
import json
import os
import random
import re
import resource
import shlex
import shutil
import signal
import stat
import struct
import subprocess
import sys
import time
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.dirname(HERE)
GRAPHS = os.path.join(SOURCE, "graphs")
VALID_RC = {0, 2, 3, 4, 5, 6, 7, 8, 9}


# ----------------------------------------------------------------------------------------------
# A JSON writer that can emit things json.dumps cannot: raw tokens, duplicate keys, raw bytes.

class Raw:
    """Raw text (bytes) put into the document as it is: 1e999, NaN, invalid UTF-8..."""

    def __init__(self, data):
        self.data = data if isinstance(data, bytes) else data.encode("utf-8", "surrogateescape")

    def __repr__(self):
        return "Raw(%r)" % self.data[:40]


class Pairs(list):
    """An object as a list of (key, value) pairs: keys may repeat."""


def dump(v, out, rng=None, indent=0, pretty=True):
    nl = ("\n" + "  " * indent) if pretty else ""
    nl2 = ("\n" + "  " * (indent + 1)) if pretty else ""
    if isinstance(v, Raw):
        out.append(v.data)
    elif v is None:
        out.append(b"null")
    elif v is True:
        out.append(b"true")
    elif v is False:
        out.append(b"false")
    elif isinstance(v, int):
        out.append(str(v).encode())
    elif isinstance(v, float):
        if v != v:
            out.append(b"NaN")
        elif v in (float("inf"), float("-inf")):
            out.append(b"Infinity" if v > 0 else b"-Infinity")
        else:
            out.append(repr(v).encode())
    elif isinstance(v, str):
        out.append(json.dumps(v, ensure_ascii=False).encode("utf-8", "surrogatepass"))
    elif isinstance(v, (dict, Pairs)):
        items = list(v.items()) if isinstance(v, dict) else list(v)
        if not items:
            out.append(b"{}")
            return
        out.append(b"{")
        for i, (k, x) in enumerate(items):
            if i:
                out.append(b",")
            out.append(nl2.encode())
            if isinstance(k, Raw):
                out.append(k.data)
            else:
                out.append(json.dumps(k, ensure_ascii=False).encode("utf-8", "surrogatepass"))
            out.append(b": ")
            dump(x, out, rng, indent + 1, pretty)
        out.append(nl.encode())
        out.append(b"}")
    elif isinstance(v, (list, tuple)):
        if not v:
            out.append(b"[]")
            return
        out.append(b"[")
        short = all(not isinstance(x, (dict, list, tuple, Pairs)) for x in v)
        for i, x in enumerate(v):
            if i:
                out.append(b", " if short or not pretty else b",")
            if not short:
                out.append(nl2.encode())
            dump(x, out, rng, indent + 1, pretty)
        if not short:
            out.append(nl.encode())
        out.append(b"]")
    else:
        out.append(json.dumps(str(v)).encode())


def to_bytes(v, pretty=True):
    out = []
    dump(v, out, pretty=pretty)
    return b"".join(out) + b"\n"


# ----------------------------------------------------------------------------------------------
# Hostile value pools.

HUGE_STR = "x" * 100000


def hostile_scalars(rng):
    return [
        Raw("1e308"), Raw("-1e308"), Raw("1e-310"), Raw("-0"), Raw("-0.0"), Raw("1e30"),
        Raw("1000000000000000000000000000000"), Raw("9223372036854775807"), Raw("9223372036854775808"),
        Raw("-9223372036854775809"), Raw("18446744073709551616"), Raw("2147483648"), Raw("-2147483649"),
        Raw("4294967296"), Raw("65536"), Raw("65537"), Raw("-1"), Raw("0"), Raw("1"), Raw("0.5"), Raw("3.0000000000000001"),
        Raw("1e999"), Raw("-1e999"), Raw("1E400"), Raw("NaN"), Raw("Infinity"), Raw("-Infinity"), Raw("nan"),
        Raw("0x10"), Raw("01"), Raw("+1"), Raw(".5"), Raw("1."), Raw("1e"), Raw("--1"), Raw("1e-400"),
        Raw("4.9e-324"), Raw("2.2250738585072014e-308"), Raw("1.7976931348623157e308"), Raw("1.7976931348623159e308"),
        Raw("123456789012345678901234567890123456789012345678901234567890"),
        Raw("0." + "0" * 400 + "1"), Raw("1" + "0" * 400), Raw("-" + "9" * 1000),
        "NaN", "nan", "inf", "-inf", "Infinity", "1e308", "", " ", HUGE_STR[: rng.choice([256, 5000, 100000])],
        True, False, None, [], {}, [[]], [None], [Raw("1e308")] * 4, [Raw("NaN")] * 3, [1, 2], [1, 2, 3, 4, 5],
        {"a": 1}, {"keys": []}, {"expr": ""}, {"keys": None}, {"expr": None},
        "\u0000", "a\u0000b", Raw(b'"\xff\xfe"'), Raw(b'"\xc3\x28"'), Raw(b'"\xed\xa0\x80"'), Raw(b'"\xf4\x90\x80\x80"'),
        Raw('"\\ud800"'), Raw('"\\udfff\\ud800"'), Raw('"\\u0000"'), "\u202e\u202d", "\U0001F600" * 50, "é" * 1000,
        "../../../../../../etc/passwd", "/etc/shadow", "%n%n%s%s%d", "####", "%99999999d", "%.0f", "{}", "[", "\\",
        "\n\r\t", "a" * 4097, "CON", ".", "..", "/", "//", "~",
    ]


def extreme_numbers():
    return [Raw("1e308"), Raw("-1e308"), Raw("1e-310"), Raw("-0"), Raw("1e30"), Raw("-1e30"),
            Raw("1000000000000000000000000000000"), Raw("2147483648"), Raw("-2147483649"), Raw("9223372036854775808"),
            Raw("1e999"), Raw("4.9e-324"), Raw("65536"), Raw("65537"), Raw("16384"), Raw("32768"), Raw("0"), Raw("-1"),
            Raw("1e-7"), Raw("0.9999999999999999"), Raw("1.0000000000000002"), Raw("3.5"), Raw("1e15"), Raw("1e16")]


def deep(n, kind="array"):
    if kind == "array":
        return Raw("[" * n + "1" + "]" * n)
    return Raw('{"a":' * n + "1" + "}" * n)


EXPRS = [
    "1/0", "frame/0", "mod(1,0)", "mod(frame, 0)", "1e308*1e308", "1e308*10", "-1e308*1e308", "0/0", "sin(1e308)",
    "floor(1e308)", "round(1e300*1e300)", "1e999", "frame*1e308*1e308", "frame-frame", "(((((((((1)))))))))",
    "(" * 64 + "1" + ")" * 64, "(" * 65 + "1" + ")" * 65, "-" * 999 + "1", "-" * 2000 + "1", "1+" * 499 + "1",
    "1+" * 600 + "1", "", " ", "frame", "frame *", "* frame", "foo(1)", "sin()", "sin(1,2)", "min(1)", "max(1,2,3)",
    "min()", "mod(1)", "pi()", "pi pi", "frame frame", "1e", "1e+", ".", "..1", "1..2", "0x10", "1_000",
    "\u0000", "frame\u0000", "é", "\U0001F600", "sin(cos(tan(1)))", "abs(-0)", "ceil(-0.5)", "1/(frame-1)",
    "1/(frame-frame)", "mod(-1, 4)", "mod(1e308, 1e-308)", "mod(1e-308, 1e308)", "1e-320/1e308", "1/1e-320",
    "frame^2", "frame**2", "frame%2", "2 3", ")", "(", "sin(", "a" * 1001, "1" * 1001, "1" * 400,
    "9" * 400 + "/" + "9" * 400, "frame > 1", "frame ? 1 : 2", "-(-(-(-(1))))", "+1", "1-", "--1", "- -1",
]

FRAMES = ["", "1", "0", "-0", "1-3", "3-1", "1-3x0", "1-3x-1", "1x", "x", "1--3", "--1", "1-1000000", "1-1000001",
          "999999999999999999999", "-2147483648", "2147483647", "2147483648", "1e3", "1.5", "1,,2", ",", " ",
          "1 2 3", "1-3x2,1-3", "nan", "0x10", "1-2147483647x1000000000", "-2147483648--2147483647",
          "1-3x99999999999", "\u0661", "1\n2", "-3-3", "-10--5", "2147483647-2147483646", "-2147483648-2147483647x2147483647",
          "1-3x2147483647", "1-3x-2147483648", "2147483646-2147483647", "9223372036854775807", "1;2", "1-", "-",
          "x2", "1-3x", "1-3xx2", "1,2," * 100, "1-5x1.5", "+1", "1-+3", "\t1", "1\u00a02"]

SIZES = ["", "0x0", "1x1", "x", "10", "10x", "x10", "-1x-1", "65536x1", "65537x1", "1x65537", "99999999999x1",
         "2147483648x2", "10X10", "10x10x10", "1e3x1e3", "0x10", " 10x10", "10 x10", "\u0661\u0660x10", "3x5",
         "+8x+8", "8x-0", "0010x0010", "32769x1", "32768x1", "16385x1", "1x16385", "40000x8", "20000x64",
         "4294967297x1", "18446744073709551617x1", "8x8", "64x64", "0.5x0.5", "8x8 ", "ｘ"]

ROIS = ["", "0,0,0,0", "0,0,1,1", "-1,-1,2,2", "0,0,-1,-1", "1,2,3", "1,2,3,4,5", "a,b,c,d", "2147483647,2147483647,1,1",
        "0,0,2147483647,2147483647", "0,0,99999999999,1", "1e3,0,1,1", "0.5,0,1,1", "nan,0,1,1", " 0, 0, 1, 1",
        "0,0,1,1,", "-0,0,1,1", "-2147483648,-2147483648,2147483647,2147483647", "0,0,65536,65536", "5,5,1000,1000",
        "-5,-5,10,10", "0,0,8,8", "1,1,1,1", "0x0,0,1,1", "+1,+1,+1,+1", ",,,", "0;0;1;1", "0 0 1 1",
        "2147483646,0,2,1", "0,2147483646,1,2", "9223372036854775807,0,1,1"]

GPUS = ["", "auto", "surfaceless", "device", "device:", "device:0", "device:1", "device:65535", "device:65536",
        "device:-0", "device:0x1", "Device", "surfaceless:0", "x" * 1000, "device:+1", "device: 1", "device:1e2",
        "device:00000000000000000000001", "auto:", "egl", "device:99999999999999999999", "device:-1", "SURFACELESS"]

CACHE_SIZES = ["", "0", "-0", "1e308", "1e-310", "1e30", "0x10", "nan", "-1", "99999999999999999999", "1e400",
               "4294967296", "0.000001", "18446744073709551616", "17592186044416", "1e15", "1e19", "8", "512",
               "inf", "-inf", " 1", "1 ", "1,5", "0x1p3", "1e-320"]

MEMORY_LIMITS = ["", "1", "1B", "1K", "1KiB", "1T", "16777215T", "16777216T", "18446744073709551615",
                 "18446744073709551616", "0", "1kib", "1 G", "1GB", "-1", "1e9", "0x10", "64MiB", "1G", "9999999T",
                 "17179869184T", "1P", "1MIB", "1mB", "4G", "100"]

CLI_JUNK = ["--threads", "--threads=0", "--threads=-1", "--bogus", "-", "--", "-oo", "-qq", "--stats=1", "--set",
            "--frames=", "--size=", "--roi=", "-o=", "--help=1", "--version", "-h", "--json", "--markdown",
            "\u0000x"[1:], "x" * 10000, "--" + "a" * 5000, "--set=a", "--set==", "@file", "--allow-read=", "--allow-write="]


# ----------------------------------------------------------------------------------------------

class Case:
    def __init__(self, kind, argv, note=""):
        self.kind = kind          # generator name
        self.argv = argv          # ["GOUACHE", ...]; paths relative to the case folder
        self.note = note
        self.files = {}           # relative path -> bytes
        self.hardlinks = {}       # relative path -> absolute source
        self.setup = []           # shell lines run in the case folder before the command
        self.env = {}
        self.fsize = None         # RLIMIT_FSIZE in bytes
        self.stdout_full = False  # stdout -> /dev/full
        self.stdout_closed = False
        self.stdout_close_after = 0  # lines read from stdout before it is closed
        self.kill_after = None    # (seconds, signal) sent to the process
        self.check_outputs = []   # relative paths expected to decode if present


def write_case_files(case, folder, link):
    """The case's files under `folder`: its own bytes, then its shared inputs, hard-linked where
    `link` (and possible, else copied)."""
    for rel, data in case.files.items():
        p = os.path.join(folder, rel)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, "wb") as f:
            f.write(data)
    for rel, src in case.hardlinks.items():
        p = os.path.join(folder, rel)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        if os.path.lexists(p):
            continue
        try:
            if not link:
                raise OSError
            os.link(src, p)
        except OSError:
            shutil.copy(src, p)


class Campaign:
    def __init__(self, args):
        self.args = args
        self.gouache = os.path.abspath(args.gouache)
        self.work = os.path.abspath(args.work)
        self.outdir = os.path.abspath(args.out)
        self.rng = random.Random(args.seed)
        self.timeout = args.timeout
        self.counts = {}
        self.flag_counts = {}
        self.kind_counts = {}
        self.rc_counts = {}
        self.seen = {}
        self.saved = 0
        self.mounts = []
        self.oiiotool = shutil.which("oiiotool")
        self.case_index = 0

    # -------------------------------------------------------------------------------- setup
    def setup(self):
        if os.path.exists(self.work):
            self._unmount_stale()
            shutil.rmtree(self.work, ignore_errors=True)
        os.makedirs(self.work)
        os.makedirs(self.outdir, exist_ok=True)
        self.base = os.path.join(self.work, "base")
        os.makedirs(self.base)
        shutil.copytree(os.path.join(GRAPHS, "assets"), os.path.join(self.base, "assets"))
        self.graphs = {}
        for name in sorted(os.listdir(GRAPHS)):
            if name.endswith(".json"):
                with open(os.path.join(GRAPHS, name), "rb") as f:
                    self.graphs[name] = f.read()
        self.schema = {n["name"]: n for n in json.loads(self._run_quick(["nodes", "--json"]))}
        self.special = os.path.join(self.work, "special")
        os.makedirs(self.special)
        self._make_special_dirs()
        self.images = os.path.join(self.work, "images")
        os.makedirs(self.images)
        self._make_images()
        self.cases_dir = os.path.join(self.work, "cases")
        os.makedirs(self.cases_dir)

    def _run_quick(self, argv):
        return subprocess.run([self.gouache] + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              timeout=60, check=True).stdout

    def _unmount_stale(self):
        try:
            with open("/proc/mounts") as f:
                for line in f:
                    mp = line.split()[1]
                    if mp.startswith(self.work + "/"):
                        subprocess.run(["umount", "-l", mp], stderr=subprocess.DEVNULL)
        except OSError:
            pass

    def _make_special_dirs(self):
        ro = os.path.join(self.special, "ro")
        full = os.path.join(self.special, "full")
        os.makedirs(ro)
        os.makedirs(full)
        with open(os.path.join(ro, "existing.png"), "wb") as f:
            f.write(b"not a png")
        self.ro_mounted = self.full_mounted = False
        if os.geteuid() == 0:
            if subprocess.run(["mount", "--bind", ro, ro], stderr=subprocess.DEVNULL).returncode == 0:
                if subprocess.run(["mount", "-o", "remount,bind,ro", ro], stderr=subprocess.DEVNULL).returncode == 0:
                    self.ro_mounted = True
                self.mounts.append(ro)
            if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=24k", "tmpfs", full],
                              stderr=subprocess.DEVNULL).returncode == 0:
                self.full_mounted = True
                self.mounts.append(full)
        if not self.ro_mounted:
            os.chmod(ro, 0o555)
        atexit.register(self.teardown)

    def teardown(self):
        for mp in reversed(self.mounts):
            subprocess.run(["umount", "-l", mp], stderr=subprocess.DEVNULL)
        self.mounts = []

    def _make_images(self):
        """Valid images of many formats, made by gouache itself (and oiiotool when present)."""
        g = {"format": "gouache-graph", "version": 1, "settings": {"width": 24, "height": 16},
             "nodes": {"n": {"type": "noise", "params": {"octaves": 2}},
                       "c": {"type": "constant", "params": {"color": [0.9, 0.3, 0.1, 0.5], "width": 12, "height": 9}},
                       "o": {"type": "over", "inputs": {"fg": "c", "bg": "n"}}},
             "outputs": []}
        writes = [("png8.png", {}), ("png16.png", {"datatype": "uint16"}), ("jpg.jpg", {}),
                  ("tif16.tif", {}), ("tif8.tif", {"datatype": "uint8"}), ("tiff_float.tiff", {"datatype": "float", "compression": "zip"}),
                  ("tif_lzw.tif", {"compression": "lzw"}), ("tif_none.tif", {"compression": "none"}),
                  ("tif_packbits.tif", {"compression": "packbits"}), ("tif_half.tif", {"datatype": "half"}),
                  ("exr_half.exr", {}), ("exr_float.exr", {"datatype": "float"}), ("exr_none.exr", {"compression": "none"}),
                  ("exr_rle.exr", {"compression": "rle"}), ("exr_zips.exr", {"compression": "zips"}),
                  ("exr_piz.exr", {"compression": "piz"}), ("exr_pxr24.exr", {"compression": "pxr24"}),
                  ("exr_b44.exr", {"compression": "b44"}), ("exr_dwaa.exr", {"compression": "dwaa"}),
                  ("exr_dwab.exr", {"compression": "dwab"}), ("exr_y.exr", {"channels": "y"}),
                  ("exr_win.exr", {"origin": [3, 2], "display_size": [40, 30]}), ("png_y.png", {"channels": "y"})]
        for i, (name, params) in enumerate(writes):
            p = dict(params)
            p["path"] = os.path.join(self.images, name)
            g["nodes"]["w%d" % i] = {"type": "write", "inputs": {"in": "o"}, "params": p}
        g["nodes"]["wl"] = {"type": "write_layers", "inputs": {"in": "o", "layer1": "n", "layer2": "o"},
                            "params": {"path": os.path.join(self.images, "layers.exr"),
                                       "layers": ["diffuse", {"name": "N", "channels": "xyz", "pixel_type": "float"}]}}
        g["nodes"]["wm"] = {"type": "write_layers", "inputs": {"in": "o", "layer1": "n"},
                            "params": {"path": os.path.join(self.images, "multipart.exr"), "multipart": True,
                                       "layers": ["diffuse"]}}
        gp = os.path.join(self.images, "make.json")
        with open(gp, "wb") as f:
            f.write(to_bytes(g))
        r = subprocess.run([self.gouache, "render", "-q", gp], stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=120)
        if r.returncode != 0:
            sys.stderr.write("warning: making images: %s\n" % r.stderr.decode(errors="replace"))
        os.remove(gp)
        shutil.copy(os.path.join(self.base, "assets", "checker.png"), os.path.join(self.images, "checker.png"))
        shutil.copy(os.path.join(self.base, "assets", "scene.exr"), os.path.join(self.images, "scene.exr"))
        if self.oiiotool:
            src = os.path.join(self.images, "png8.png")
            srcf = os.path.join(self.images, "exr_float.exr")
            extra = [("bmp.bmp", src, []), ("gif.gif", src, []), ("hdr.hdr", srcf, []), ("ppm.ppm", src, []),
                     ("pgm.pgm", src, ["--ch", "R"]), ("pfm.pfm", srcf, []), ("tga.tga", src, []), ("dpx.dpx", src, []),
                     ("sgi.sgi", src, []), ("rla.rla", src, []), ("iff.iff", src, []), ("ico.ico", src, []),
                     ("webp.webp", src, []), ("jp2.jp2", src, []), ("fits.fits", srcf, []),
                     ("tiled.exr", srcf, ["--tile", "8", "8"]), ("mip.exr", srcf, ["--tile", "8", "8", "--mip"]),
                     ("mip.tif", src, ["--tile", "16", "16", "--mip"]), ("tif_tiled.tif", src, ["--tile", "16", "16"]),
                     ("tif_planar.tif", src, ["--planarconfig", "separate"]), ("exr_deep_like.exr", srcf, ["--ch", "R,G,B,A,Z=0"]),
                     ("tif_32i.tif", src, ["-d", "uint32"]), ("tif_int8.tif", src, ["-d", "int8"]),
                     ("tif_double.tif", srcf, ["-d", "double"]), ("png_gray.png", src, ["--ch", "R"]),
                     ("png_ga.png", src, ["--ch", "R,A"]), ("exr_1ch.exr", srcf, ["--ch", "Y=R"]),
                     ("exr_6ch.exr", srcf, ["--ch", "R,G,B,A,R,G"]), ("jpg_gray.jpg", src, ["--ch", "R"]),
                     ("exr_lineorder.exr", srcf, ["--attrib", "openexr:lineOrder", "decreasingY"])]
            for name, s, opts in extra:
                subprocess.run([self.oiiotool, s] + opts + ["-o", os.path.join(self.images, name)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=60)
        self.image_names = sorted(n for n in os.listdir(self.images) if os.path.getsize(os.path.join(self.images, n)) > 0)
        with open(os.path.join(self.images, "empty.png"), "wb"):
            pass

    # -------------------------------------------------------------------------------- helpers
    def pick(self, seq):
        return self.rng.choice(seq)

    def graph_tree(self, name=None):
        name = name or self.pick(sorted(self.graphs))
        return name, json.loads(self.graphs[name])

    @staticmethod
    def small_graph():
        return {"format": "gouache-graph", "version": 1, "settings": {"width": 16, "height": 16},
                "nodes": {"c": {"type": "constant", "params": {"color": [0.5, 0.25, 0.125, 1]}},
                          "w": {"type": "write", "inputs": {"in": "c"}, "params": {"path": "out.png"}}}}

    def shrink(self, tree):
        """Keeps renders fast: graph size <= 256, write paths into the case folder."""
        if isinstance(tree, dict):
            s = tree.get("settings")
            if isinstance(s, dict):
                for k in ("width", "height"):
                    if isinstance(s.get(k), int) and s[k] > 256:
                        s[k] = 256
            nodes = tree.get("nodes")
            if isinstance(nodes, dict):
                for nid, node in nodes.items():
                    if not isinstance(node, dict):
                        continue
                    params = node.get("params")
                    if isinstance(params, dict):
                        for k in ("width", "height"):
                            if isinstance(params.get(k), int) and params[k] > 256:
                                params[k] = 256
                        if node.get("type") in ("write", "write_layers") and isinstance(params.get("path"), str):
                            params["path"] = "out/" + os.path.basename(params["path"])
        return tree

    def uses_assets(self, case, text):
        if b"assets/" in text:
            for a in os.listdir(os.path.join(self.base, "assets")):
                case.hardlinks["assets/" + a] = os.path.join(self.base, "assets", a)
        case.setup.append("mkdir -p out")

    def mutate_tree(self, tree, n):
        notes = []
        for _ in range(n):
            paths = []

            def walk(v, path):
                paths.append(path)
                if isinstance(v, dict):
                    for k, x in v.items():
                        walk(x, path + [k])
                elif isinstance(v, list):
                    for i, x in enumerate(v):
                        walk(x, path + [i])
            walk(tree, [])
            path = self.pick(paths[1:] or [[]])
            parent = tree
            for k in path[:-1]:
                parent = parent[k]
            key = path[-1] if path else None
            op = self.rng.random()
            if key is None:
                break
            if op < 0.55:
                v = self.pick(hostile_scalars(self.rng))
                parent[key] = v
                notes.append("set %s=%r" % ("/".join(map(str, path)), v if not isinstance(v, str) else v[:40]))
            elif op < 0.7 and isinstance(parent, dict):
                del parent[key]
                notes.append("del %s" % "/".join(map(str, path)))
            elif op < 0.78:
                parent[key] = deep(self.pick([100, 255, 256, 257, 1000, 100000]), self.pick(["array", "object"]))
                notes.append("deep %s" % "/".join(map(str, path)))
            elif op < 0.86:
                parent[key] = [self.pick([0, 1.5, "a", None, [1, 2]])] * self.pick([5, 1000, 100001])
                notes.append("long array %s" % "/".join(map(str, path)))
            elif op < 0.93 and isinstance(parent, dict):
                parent[self.pick(["zz", "", " ", "type", "params", "\u0000", "a.b", "x" * 300])] = self.pick(hostile_scalars(self.rng))
                notes.append("extra key at %s" % "/".join(map(str, path[:-1])))
            else:
                v = self.pick(extreme_numbers())
                parent[key] = v
                notes.append("num %s=%r" % ("/".join(map(str, path)), v))
        return notes

    def graph_mutations(self, tree):
        """Graph-aware changes: links, cycles, types, ids, keys, expressions."""
        nodes = tree.get("nodes") if isinstance(tree, dict) else None
        if not isinstance(nodes, dict) or not nodes:
            return []
        ids = list(nodes)
        nid = self.pick(ids)
        node = nodes[nid]
        if not isinstance(node, dict):
            return []
        op = self.pick(["selflink", "cycle", "missing", "badport", "sink", "retype", "unknown_type", "badid",
                        "keys", "expr", "outputs", "link_types", "param_type", "dup_node_ids", "drop_inputs",
                        "longcycle", "outputs_weird"])
        inputs = node.get("inputs") if isinstance(node.get("inputs"), dict) else None
        t = node.get("type")
        spec = self.schema.get(t) if isinstance(t, str) else None
        if op == "selflink" and inputs:
            k = self.pick(list(inputs))
            inputs[k] = self.pick([nid, nid + ".out", nid + ".wb_dist"])
        elif op == "cycle" and inputs:
            k = self.pick(list(inputs))
            src = inputs[k]
            if isinstance(src, str):
                s = src.split(".")[0]
                if s in nodes and isinstance(nodes[s], dict) and isinstance(nodes[s].get("inputs"), dict) and nodes[s]["inputs"]:
                    nodes[s]["inputs"][self.pick(list(nodes[s]["inputs"]))] = nid
        elif op == "longcycle":
            chain = [i for i in ids if isinstance(nodes[i], dict) and isinstance(nodes[i].get("inputs"), dict) and nodes[i]["inputs"]]
            for a, b in zip(chain, chain[1:] + chain[:1]):
                nodes[a]["inputs"][self.pick(list(nodes[a]["inputs"]))] = b
        elif op == "missing" and inputs:
            inputs[self.pick(list(inputs))] = self.pick(["nope", "", ".", "..", "a..b", "nope.out", " ", "x" * 5000, "\u0000"])
        elif op == "badport" and inputs:
            k = self.pick(list(inputs))
            src = inputs[k] if isinstance(inputs[k], str) else ids[0]
            inputs[k] = src.split(".")[0] + self.pick([".nope", ".", ".out.out", ".OUT", ".wb_dist", ".out ", ".in"])
        elif op == "sink" and inputs:
            sinks = [i for i in ids if isinstance(nodes[i], dict) and nodes[i].get("type") in ("write", "write_layers")]
            if sinks:
                inputs[self.pick(list(inputs))] = self.pick(sinks)
        elif op == "retype":
            node["type"] = self.pick(sorted(self.schema))
        elif op == "unknown_type":
            node["type"] = self.pick(["blurr", "", "Blur", "BLUR", " blur", "blur ", "x" * 10000, "read\u0000", 5, None, ["blur"]])
        elif op == "badid":
            new = self.pick(["", "a.b", "a b", "é", "x" * 10000, "-", "_", "0", "a/b", "a~b", "\u0000", "..", "out"])
            nodes[new] = nodes.pop(nid)
        elif op == "dup_node_ids":
            return ["dupkey"]
        elif op == "drop_inputs":
            node.pop("inputs", None)
        elif op == "keys" and spec and spec["params"]:
            p = self.pick(spec["params"])
            node.setdefault("params", {})
            if not isinstance(node["params"], dict):
                node["params"] = {}
            node["params"][p["name"]] = self.hostile_keys(p)
        elif op == "expr" and spec and spec["params"]:
            p = self.pick(spec["params"])
            if not isinstance(node.get("params"), dict):
                node["params"] = {}
            e = self.pick(EXPRS)
            if p["type"] in ("vec2", "vec3", "color") and self.rng.random() < 0.6:
                e = [self.pick(EXPRS) for _ in range(self.pick([0, 1, 2, 3, 4, 5]))]
            node["params"][p["name"]] = {"expr": e} if self.rng.random() < 0.9 else {"expr": e, "keys": [[1, 1]]}
        elif op == "param_type" and spec and spec["params"]:
            p = self.pick(spec["params"])
            if not isinstance(node.get("params"), dict):
                node["params"] = {}
            node["params"][p["name"]] = self.hostile_param_value(p)
        elif op == "outputs":
            tree["outputs"] = self.pick([[], ["nope"], [nid], [nid + ".nope"], [nid] * 1000, "x", {}, [None], [1],
                                         [nid + ".out.out"], [i for i in ids] * 3, [""]])
        elif op == "outputs_weird":
            tree["outputs"] = [nid + ".wb_dist", nid + ".out"]
        elif op == "link_types" and inputs:
            inputs[self.pick(list(inputs))] = self.pick([5, None, True, [], {}, ["a"], {"node": nid}, Raw("1e999")])
        return [op + " " + nid]

    def hostile_keys(self, p):
        return copy.deepcopy(self._hostile_keys(p))

    def _hostile_keys(self, p):
        good = p.get("default")
        kind = self.pick(["nonincreasing", "nan_frame", "huge_count", "wrong_value", "bad_interp", "empty",
                          "huge_frames", "mixed_len", "not_pairs", "out_of_range", "subframe", "one"])
        if kind == "nonincreasing":
            return {"keys": [[1, good], [1, good]]}
        if kind == "nan_frame":
            return {"keys": [[Raw("NaN"), good], [Raw("1e999"), good]]}
        if kind == "huge_count":
            n = self.pick([100000, 100001, 200000])
            return {"keys": Raw("[" + ",".join("[%d,%s]" % (i, json.dumps(good)) for i in range(n)) + "]")}
        if kind == "wrong_value":
            return {"keys": [[1, self.pick(hostile_scalars(self.rng))], [2, good]]}
        if kind == "bad_interp":
            return {"keys": [[1, good], [2, good]], "interp": self.pick(["cubic", "", 5, None, "STEP", "smooth", "linear", "step"])}
        if kind == "empty":
            return {"keys": []}
        if kind == "huge_frames":
            return {"keys": [[Raw("-1e308"), good], [Raw("1e308"), good]], "interp": self.pick(["smooth", "linear", "step"])}
        if kind == "mixed_len":
            return {"keys": [[1, [1, 2]], [2, [1, 2, 3]], [3, [0.5]]], "interp": self.pick(["smooth", "linear"])}
        if kind == "not_pairs":
            return {"keys": self.pick([[[1]], [[1, good, 3]], [1, 2], [{"1": good}], "x", [[None, good]]])}
        if kind == "out_of_range":
            mx = p.get("max")
            v = (mx * 10 + 1) if isinstance(mx, (int, float)) else Raw("1e308")
            return {"keys": [[1, good], [2, v]], "interp": "smooth"}
        if kind == "subframe":
            return {"keys": [[1, good], [Raw("1.0000000000000002"), good], [Raw("1e-310"), good]]}
        return {"keys": [[1, good]], "interp": "smooth"}

    def hostile_param_value(self, p):
        return copy.deepcopy(self._hostile_param_value(p))

    def _hostile_param_value(self, p):
        t = p["type"]
        lo, hi = p.get("min"), p.get("max")
        opts = list(extreme_numbers()) + list(hostile_scalars(self.rng))[:30]
        if isinstance(lo, (int, float)):
            opts += [lo, Raw(repr(float(lo) - 1e-9)), lo - 1]
        if isinstance(hi, (int, float)):
            opts += [hi, Raw(repr(float(hi) + 1e-9)), hi + 1, Raw(repr(float(hi) * 1.0000001))]
        if t in ("vec2", "vec3", "color", "floats"):
            n = {"vec2": 2, "vec3": 3, "color": 4}.get(t, self.pick([0, 1, 3, 4, 5, 12, 13, 256, 257, 10000]))
            return [self.pick(opts) for _ in range(self.pick([n, n, n, 0, 1, 5]))]
        if t == "enum":
            vals = p.get("values", ["x"])
            return self.pick([v.upper() for v in vals] + ["", " " + vals[0], vals[0] + "\u0000", 1, None, vals] + opts[:5])
        if t in ("string", "path"):
            return self.pick(["", " ", "x" * 100000, "\u0000", "a\u0000b", Raw(b'"\xff"'), "../" * 50 + "etc/passwd",
                              "/dev/zero", "/dev/urandom", "/proc/self/mem", "/", ".", "fifo", "dir", "nonexistent/x.png",
                              "%s%n", "####", "%0999999999d.exr", ",,,,", "R,G,B,A,R", "R," * 100, "a.b.c.d", 5, None, [], {}])
        if t == "json":
            return self.hostile_strokes() if p["name"] == "strokes" else self.hostile_layers()
        if t == "bool":
            return self.pick([0, 1, "true", None, [], Raw("tru"), "false", Raw("TRUE")])
        return self.pick(opts)

    def hostile_strokes(self):
        ptsets = [[], [[0, 0]], [[0, 0], [1e308, 1e308]], [[Raw("-1e308"), 0], [Raw("1e308"), 0]], [[0]], [[0, 0, 0, 0]],
                  [[Raw("NaN"), 0]], [["a", "b"]], [[0, 0, 1e30]], [[0, 0, -1]], [[i, i] for i in range(1000)],
                  [[0, 0], [1e9, 0]], [[0, 0], [100000, 100000]], [[5, 5], [5, 5]], None, "x"]
        strokes = []
        for _ in range(self.pick([0, 1, 2, 3, 50])):
            s = {"points": self.pick(ptsets)}
            for k, vals in (("radius", [0, -1, 1e-310, 1e308, 1e6, 100000, 0.001, "8", None, 20000]),
                            ("spacing", [0, -1, 1e-310, 1e-9, 1e308, 0.0001, 100, "x"]),
                            ("opacity", [0, 1, -1, 2, 1e308, "x"]), ("hardness", [0, 1, -1, 2, 1e308]),
                            ("pressure", ["none", "radius", "opacity", "both", "", "x", 5]),
                            ("color", [[1, 1, 1, 1], [1e308] * 4, [], [1], "red", [Raw("NaN")] * 4]),
                            ("strength", [0, 1e308, -1e308, 1]), ("comment", ["", 5, {}]), ("zzz", [1])):
                if self.rng.random() < 0.35:
                    s[k] = self.pick(vals)
            strokes.append(s)
        return self.pick([strokes, strokes, {}, "x", [1], [None], [[]], strokes * 100])

    def hostile_layers(self):
        return self.pick([[], ["diffuse"], ["", ""], ["diffuse", "diffuse"], [{"name": ""}], [{"name": "N", "channels": "x"}],
                          [{"name": "N", "pixel_type": "uint8"}], [{"channels": "xyz"}], [None], [5], "diffuse",
                          [{"name": "a.b"}], [{"name": "R"}], [{"name": "x" * 10000}], ["l%d" % i for i in range(20)],
                          [{"name": "N", "channels": "mono", "pixel_type": "float", "extra": 1}], [{"name": "\u0000"}],
                          [{"name": "rgba"}], [{"name": "A"}], ["diffuse"] * 9, {"name": "N"}])

    # -------------------------------------------------------------------------------- generators
    def gen_graph_mutation(self):
        name, tree = self.graph_tree()
        tree = self.shrink(tree)
        notes = self.mutate_tree(tree, self.pick([1, 1, 1, 2, 3]))
        if self.rng.random() < 0.5:
            notes += self.graph_mutations(tree)
        return self.graph_case("graph-mutation", name, tree, notes)

    def gen_graph_semantic(self):
        name, tree = self.graph_tree()
        tree = self.shrink(tree)
        notes = []
        for _ in range(self.pick([1, 1, 2])):
            notes += self.graph_mutations(tree)
        return self.graph_case("graph-semantic", name, tree, notes)

    def graph_case(self, kind, name, tree, notes):
        text = to_bytes(tree, pretty=self.rng.random() < 0.8)
        if "dupkey" in " ".join(notes) or self.rng.random() < 0.1:
            text = self.dup_key(text)
            notes.append("dup key")
        if self.rng.random() < 0.12:
            text, n = self.raw_mutate(text)
            notes.append(n)
        cmd = self.pick(["validate", "plan", "render", "render", "plan --json"])
        argv = ["GOUACHE"] + cmd.split() + ["g.json"]
        if cmd == "render":
            argv += ["-q", "--memory-limit", "512MiB"] if self.rng.random() < 0.8 else ["-q"]
        if cmd.startswith("plan") and self.rng.random() < 0.3:
            argv += ["--frames", self.pick(["1-5", "1-48", "-3-3", "1,5,1"])]
        c = Case(kind, argv, "%s: %s" % (name, "; ".join(notes)))
        c.files["g.json"] = text
        self.uses_assets(c, text)
        c.check_outputs = ["out"]
        return c

    def dup_key(self, text):
        # duplicate one "key": value pair in raw text
        m = list(re.finditer(rb'"([A-Za-z_0-9]+)":\s*("[^"\n]*"|[-0-9.eE]+|true|false)', text))
        if not m:
            return text
        x = self.pick(m)
        return text[:x.end()] + b", " + x.group(0) + text[x.end():]

    def raw_mutate(self, text):
        op = self.pick(["truncate", "flip", "insert", "bom", "nul", "badutf8", "trailing", "comment", "crlf", "delete",
                        "utf16", "nest"])
        b = bytearray(text)
        if op == "truncate":
            b = b[: self.rng.randrange(len(b))]
        elif op == "flip":
            for _ in range(self.pick([1, 2, 8])):
                i = self.rng.randrange(len(b))
                b[i] ^= 1 << self.rng.randrange(8)
        elif op == "insert":
            i = self.rng.randrange(len(b))
            b[i:i] = self.pick([b"{", b"[", b"]", b"}", b",", b'"', b"\\", b"\\u", b"\\ud800", b":", b"-", b"1e999", b"\x00"])
        elif op == "bom":
            b = bytearray(b"\xef\xbb\xbf") + b
        elif op == "nul":
            i = self.rng.randrange(len(b))
            b[i:i] = b"\x00"
        elif op == "badutf8":
            idx = [i for i in range(len(b)) if b[i] == ord('"')]
            if idx:
                i = self.pick(idx) + 1
                b[i:i] = self.pick([b"\xff", b"\xc3", b"\xed\xa0\x80", b"\xf8\x88\x80\x80\x80", b"\xc0\xaf", b"\x80"])
        elif op == "trailing":
            b += self.pick([b"x", b"{}", b"\x00", b"]", b" " * 1000, b"\n\n{"])
        elif op == "comment":
            b = bytearray(b"// c\n") + b
        elif op == "crlf":
            b = bytearray(bytes(b).replace(b"\n", b"\r\n"))
        elif op == "delete":
            i = self.rng.randrange(len(b))
            del b[i: i + self.rng.randrange(1, 20)]
        elif op == "utf16":
            b = bytearray(b"\xff\xfe" + bytes(b).decode("utf-8", "replace").encode("utf-16-le"))
        elif op == "nest":
            i = self.rng.randrange(len(b))
            n = self.pick([255, 256, 257, 5000])
            b[i:i] = b"[" * n
        return bytes(b), "raw " + op

    def random_param_value(self, p):
        return copy.deepcopy(self._random_param_value(p))

    def _random_param_value(self, p):
        t = p["type"]
        lo, hi = p.get("min"), p.get("max")
        if t == "bool":
            return self.rng.random() < 0.5
        if t == "enum":
            return self.pick(p["values"])
        if t == "int":
            a = int(lo) if isinstance(lo, (int, float)) else -5
            b = int(hi) if isinstance(hi, (int, float)) else 100
            if p["name"] in ("width", "height"):
                b = min(b, 64)
            if p["name"] in ("iterations", "unlit_distortions", "octaves"):
                b = min(b, 8)
            return self.pick([a, b, self.rng.randint(a, min(b, a + 100))])
        if t in ("float",):
            a = float(lo) if isinstance(lo, (int, float)) else -10.0
            b = float(hi) if isinstance(hi, (int, float)) else 10.0
            return self.pick([a, b, self.rng.uniform(a, b), 0.0])
        if t in ("vec2", "vec3", "color"):
            n = {"vec2": 2, "vec3": 3, "color": 4}[t]
            a = float(lo) if isinstance(lo, (int, float)) else -2.0
            b = float(hi) if isinstance(hi, (int, float)) else 2.0
            return [self.pick([a, b, self.rng.uniform(a, b)]) for _ in range(n)]
        if t == "floats":
            d = p.get("default")
            return d if isinstance(d, list) else []
        if t == "json":
            if p["name"] == "strokes":
                return [{"points": [[self.rng.uniform(-10, 70), self.rng.uniform(-10, 70)] for _ in range(self.pick([1, 2, 5]))],
                         "radius": self.pick([1, 8, 30])}]
            return p.get("default", [])
        if t == "path":
            return p.get("default", "")
        if t == "string":
            return p.get("default", "")
        return p.get("default")

    def gen_schema_random(self):
        """A random graph of every node type, params at and beyond their ranges."""
        nodes = {}
        order = []
        gens = ["constant", "noise"]
        nodes["src0"] = {"type": "noise", "params": {"octaves": 2}}
        nodes["src1"] = {"type": "constant", "params": {"color": [0.3, 0.6, 0.9, 0.8]}}
        order = ["src0", "src1"]
        img_name = None
        if self.rng.random() < 0.4:
            img_name = self.pick(self.image_names)
            nodes["img"] = {"type": "read", "params": {"path": "img/" + img_name}}
            order.append("img")
        notes = []
        for i in range(self.pick([1, 2, 3, 5, 8])):
            t = self.pick([n for n in sorted(self.schema) if n not in ("write", "write_layers", "read")])
            spec = self.schema[t]
            nid = "n%d" % i
            node = {"type": t, "params": {}, "inputs": {}}
            for inp in spec["inputs"]:
                if not inp["optional"] or self.rng.random() < 0.4:
                    node["inputs"][inp["name"]] = self.pick(order)
            for p in spec["params"]:
                r = self.rng.random()
                if r < 0.4:
                    node["params"][p["name"]] = self.random_param_value(p)
                elif r < 0.5:
                    node["params"][p["name"]] = self.hostile_param_value(p)
                    notes.append("%s.%s hostile" % (nid, p["name"]))
                elif r < 0.53:
                    node["params"][p["name"]] = self.hostile_keys(p) if p["type"] != "json" else self.hostile_strokes()
                    notes.append("%s.%s keys" % (nid, p["name"]))
                elif r < 0.56 and p["type"] in ("int", "float", "vec2", "vec3", "color", "floats"):
                    e = self.pick(EXPRS[:40])
                    node["params"][p["name"]] = {"expr": e if p["type"] in ("int", "float", "floats") else [e] * {"vec2": 2, "vec3": 3, "color": 4}[p["type"]]}
                    notes.append("%s.%s expr %s" % (nid, p["name"], e[:30]))
            if not node["inputs"]:
                del node["inputs"]
            nodes[nid] = node
            order.append(nid)
            notes.append(t)
        last = order[-1]
        ext = self.pick(["png", "exr", "tif", "jpg", "exr", "png"])
        wparams = {"path": "out/o." + ext}
        if self.rng.random() < 0.3:
            wp = {p["name"]: p for p in self.schema["write"]["params"]}
            for k in self.rng.sample(sorted(wp), 2):
                if k != "path":
                    wparams[k] = self.random_param_value(wp[k]) if self.rng.random() < 0.6 else self.hostile_param_value(wp[k])
        nodes["w"] = {"type": "write", "inputs": {"in": last}, "params": wparams}
        if self.rng.random() < 0.2:
            nodes["wl"] = {"type": "write_layers", "inputs": {"in": last, "layer1": order[0]},
                           "params": {"path": "out/l.exr", "layers": self.pick([["diffuse"], self.hostile_layers()]),
                                      "multipart": self.rng.random() < 0.5}}
        tree = {"format": "gouache-graph", "version": 1,
                "settings": {"width": self.pick([1, 2, 7, 16, 33, 64, 128]), "height": self.pick([1, 3, 16, 48, 64]),
                             "working_format": self.pick(["float", "half"])},
                "nodes": nodes}
        if self.rng.random() < 0.1:
            self.mutate_tree(tree, 1)
        cmd = self.pick(["render", "render", "render", "validate", "plan"])
        argv = ["GOUACHE", cmd, "g.json"]
        if cmd == "render":
            argv += ["-q", "--memory-limit", "1G"]
            if self.rng.random() < 0.35:
                argv += ["--roi", self.pick(["0,0,4,4", "1,1,5,3", "-2,-2,6,6", "10,10,100,100", "0,0,1,1", "31,15,1,1",
                                             "%d,%d,%d,%d" % (self.rng.randrange(-8, 70), self.rng.randrange(-8, 70),
                                                              self.rng.randrange(1, 80), self.rng.randrange(1, 80))])]
            if self.rng.random() < 0.15:
                argv += ["--frames", self.pick(["1-3", "-2-2", "1,10"]), "--set", "w.path=out/o.####." + ext]
        c = Case("schema-random", argv, "; ".join(notes))
        c.files["g.json"] = to_bytes(tree)
        c.setup.append("mkdir -p out")
        if img_name:
            c.hardlinks["img/" + img_name] = os.path.join(self.images, img_name)
        c.check_outputs = ["out"]
        return c

    def gen_cli(self):
        """Hostile command lines on every subcommand."""
        sub = self.pick(["render", "render", "validate", "plan", "nodes", "batch", "info", "farm", ""])
        graph_name = self.pick(["hello-over.json", "read-over.json", "animated-noise.json", "noise.json", "filter.json"])
        _, tree = self.graph_tree(graph_name)
        tree = self.shrink(tree)
        argv = ["GOUACHE"]
        if sub:
            argv.append(sub)
        if sub == "farm":
            argv.append(self.pick(["slurm", "opencue", "deadline", "pbs", ""]))
        if sub in ("render", "validate", "plan", "batch", "farm"):
            argv.append(self.pick(["g.json"] * 6 + ["", "nonexistent.json", "/dev/zero", "dir", "fifo", "g.json/x", "-",
                                                     "/dev/stdin", "link-loop", "dangling"]))
        if sub == "nodes":
            argv += self.pick([[], ["blur"], ["nope"], ["--json"], ["--markdown"], ["blur", "--json"], ["--json", "--markdown"],
                               [""], ["x" * 10000], ["blur", "over"]])
        opts = {
            "--frames": FRAMES, "--set": self.set_values(), "--roi": ROIS, "-o": self.out_paths(), "--output": self.out_paths(),
            "--gpu": GPUS, "--cache-size": CACHE_SIZES, "--memory-limit": MEMORY_LIMITS, "--size": SIZES,
            "--allow-read": self.allow_paths(), "--allow-write": self.allow_paths(), "--format": ["half", "float", "", "HALF", "double"],
            "--start": ["1", "0", "-1", "2147483647", "-2147483648", "2147483648", "99999999999", "", "x", "1.5"],
            "--end": ["1", "0", "-1", "2147483647", "-2147483648", "2147483648", "99999999999", "", "x", "3"],
            "--step": ["1", "0", "-1", "2147483647", "-2147483648", "", "x", "2"],
            "--progress": ["json", "bar", "none", "auto", "", "JSON"], "--ocio": self.special_inputs(),
            "--disk-cache": self.special_dirs(), "--disk-cache-size": CACHE_SIZES, "--manifest": self.special_inputs() + ["m.json"],
            "--chunk": ["0", "1", "-1", "1000000", "1000001", "x", "", "2147483648"],
            "--time": ["", "00:30:00", "x", "\n#SBATCH --x", "'", "$(id)"], "--job-name": ["", "x", "a b", "a\nb", "'\"$(id)`id`", "x" * 5000],
            "--partition": ["", "a\nb", "$(id)"], "--output-dir": self.special_dirs(), "--script": self.out_paths() + ["fifo"],
            "--gouache": ["", "/nonexistent", "a b", "$(id)"],
        }
        flags = ["--stats", "-q", "--no-io-threads", "--skip-existing", "--json", "--submit"]
        nopt = self.pick([1, 1, 2, 3, 4, 6])
        for _ in range(nopt):
            r = self.rng.random()
            if r < 0.85:
                k = self.pick(sorted(opts))
                v = self.pick(opts[k])
                if self.rng.random() < 0.3:
                    argv.append(k + "=" + v)
                else:
                    argv += [k, v]
                if self.rng.random() < 0.1:
                    argv += [k, self.pick(opts[k])]
            elif r < 0.93:
                argv.append(self.pick(flags))
            else:
                argv.append(self.pick(CLI_JUNK))
        if "-o" not in argv and "--output" not in argv and sub == "render" and self.rng.random() < 0.5:
            tree["nodes"] = {k: v for k, v in tree["nodes"].items() if v.get("type") != "write" or k == "png"}
            tree["outputs"] = ["png"]
        c = Case("cli", argv, "")
        c.files["g.json"] = to_bytes(tree)
        c.files["m.json"] = to_bytes(self.manifest())
        self.uses_assets(c, c.files["g.json"])
        self.add_specials(c)
        c.check_outputs = ["."]
        return c

    def set_values(self):
        return ["a.b=c", "=", ".", "a.", ".b=1", "nonode.x=1", "tint.nope=1", "exr.path=", "png.path=", "png.path={}",
                "tint.color=[1e308,1,1,1]", "tint.color=[1e999,1,1,1]", 'plate.path=', 'plate.path=/dev/zero', "plate.path=fifo",
                'flow.z={"expr":"1/0"}', 'flow.z={"expr":"frame"}', "x" * 10000, "a.b.c=1", "tint.width=65536",
                "tint.width=1e30", 'tint.color="red"', "tint.color=[", "tint.color=" + "[" * 300 + "]" * 300,
                "tint.width=-1", "tint.width=2147483648", "png.compression=zip:99", "exr.compression=dwaa:1e308",
                "png.datatype=float", "png.path=out.jpg", "png.path=out/x.####.png", "png.path=%n%s.png",
                "tint.color=[NaN,0,0,1]", "tint.width=16.5", 'comp.opacity={"keys":[[1,0],[1,1]]}',
                "tint.type=blur", "tint.inputs={}", "comp.fg=nope", "soft.sigma=1e-310", "soft.sigma=-0",
                "plate.subimage=2147483648", "plate.subimage=99", "plate.layer=nosuch", "plate.channels=R,R,R,R,R",
                "png.path=" + "a" * 300 + ".png", "png.path=" + "d/" * 3000 + "x.png", "tint.color=[\"\\u0000\"]",
                "tint.color=\u00ff", "tint=1", "tint.=1", ".color=1", "tint.color", "tint.color==1", "png.path=dir",
                "png.path=ro/x.png", "png.path=full/x.exr", "png.path=g.json", "png.path=assets/checker.png"]

    def out_paths(self):
        return ["", ".", "..", "/", "dir/", "dir", "nonexist/dir/out.png", "out", "out.", ".png", "out.xyz", "out.PNG",
                "file.txt/x.png", "a" * 300 + ".png", "d/" * 2100 + "x.png", "fifo.png", "ro/out.png", "full/out.exr",
                "full/out.tif", "full/out.png", "full/out.jpg", "out.####.png", "out.%d.png", "%n%n%n.png", "out.%99999999d.png",
                "out.%s.png", "out.%.png", "out." + "#" * 60 + ".png", "-", "/dev/stdout", "out\nname.png", "é€.png",
                "out.exr", "out.tif", "out.jpg", "out.bmp", "out.gif", "out.hdr", "g.json", "assets/checker.png",
                "dangling.png", "link-loop/x.png", "out.png ", " out.png", "out.%0d.png", "out.%-4d.png", "out.%04d%04d.png",
                "out.%1$d.png", "out.%lld.png", "%%.png", "out.#.exr", "out.exr.exr", "out.tx", "out.webp", "out.jp2",
                "out.exr/", "subdir/../out.png", "ro/existing.png", "ro/../out.png"]

    def allow_paths(self):
        return ["", "/", ".", "..", "nonexistent", "/dev/zero", "fifo", "file.txt", "dir", "x" * 5000, "link-loop",
                "dangling", "ro", "assets", "/tmp", "out", "./", "d/" * 3000]

    def special_inputs(self):
        return ["", "nonexistent", "dir", "fifo", "/dev/zero", "/dev/urandom", "file.txt", "empty", "garbage.bin",
                "link-loop", "dangling", "/proc/self/mem", "/proc/self/maps", "g.json", "x" * 5000, "/etc/passwd"]

    def special_dirs(self):
        return ["", "dir", "nonexistent/a/b", "file.txt", "fifo", "/dev/zero", "ro", "full", "link-loop", "dangling", "/",
                "x" * 5000, "cache"]

    def add_specials(self, c):
        sp = self.special
        c.setup += [
            "mkdir -p dir out cache subdir",
            "[ -e fifo ] || mkfifo fifo", "[ -e fifo.png ] || mkfifo fifo.png",
            "printf 'hello' > file.txt", ": > empty", "printf '\\x89PNG\\r\\n\\x1a\\n\\x00\\x00\\x00\\x0dIHDR\\xff\\xff\\xff\\xff' > garbage.bin",
            "ln -sfn link-loop link-loop", "ln -sfn /nonexistent/x dangling", "ln -sfn /nonexistent/x.png dangling.png",
            "ln -sfn %s ro" % shlex.quote(os.path.join(sp, "ro")),
            "ln -sfn %s full" % shlex.quote(os.path.join(sp, "full")),
        ]

    def manifest(self):
        items = []
        for _ in range(self.pick([0, 1, 2, 3])):
            it = {}
            for k, vals in (("name", ["a", "", "x" * 5000, "a/b", "\u0000", 5]),
                            ("graph", ["g.json", "", "nonexistent.json", "/dev/zero", "fifo", "dir", "m.json", 5, None]),
                            ("set", [{}, {"tint.color": [1, 0, 0, 1]}, {"nope.x": 1}, {"": 1}, [], "x", {"tint.width": 1e308}]),
                            ("output", ["out/o.png", "", "out/o.####.png", "ro/x.png", "full/x.exr", "dir", 5, "fifo.png"]),
                            ("frames", ["1", "1-3", "", "x", "1-1000001", 5, None]),
                            ("allow_read", [["."], [], "x", [5], [""], ["/"]]), ("allow_write", [["out"], [], "x", [""]]),
                            ("zzz", [1])):
                if self.rng.random() < 0.5:
                    it[k] = self.pick(vals)
            items.append(it)
        return self.pick([items, items, {"items": items}, {"items": 5}, {}, [], 5, "x", [[]], {"items": items, "allow_read": ["/"]},
                          {"items": items, "allow_write": 5}, {"items": items, "zzz": 1}])

    def gen_batch(self):
        _, tree = self.graph_tree(self.pick(["hello-over.json", "read-over.json", "filter.json"]))
        tree = self.shrink(tree)
        c = Case("batch", [], "")
        c.files["g.json"] = to_bytes(tree)
        man = self.manifest()
        text = to_bytes(man)
        if self.rng.random() < 0.2:
            text, n = self.raw_mutate(text)
            c.note = n
        c.files["m.json"] = text
        argv = ["GOUACHE", "batch"]
        r = self.rng.random()
        if r < 0.6:
            argv += ["g.json", "--manifest", "m.json"]
        elif r < 0.8:
            argv += ["--manifest", "m.json"]
        else:
            argv += [self.pick(["g.json", "m.json", "fifo", "dir", "/dev/zero", "nonexistent"]) for _ in range(self.pick([1, 2, 3]))]
        if self.rng.random() < 0.4:
            argv += self.pick([["--frames", self.pick(FRAMES)], ["--set", self.pick(self.set_values())], ["-q"],
                               ["--memory-limit", self.pick(MEMORY_LIMITS)], ["--allow-read", self.pick(self.allow_paths())],
                               ["--allow-write", self.pick(self.allow_paths())], ["--progress", "json"], ["--skip-existing"],
                               ["--cache-size", self.pick(CACHE_SIZES)]])
        c.argv = argv
        self.uses_assets(c, c.files["g.json"])
        self.add_specials(c)
        c.check_outputs = ["."]
        return c

    def gen_image(self):
        """A read node naming a mutated image."""
        name = self.pick(self.image_names)
        with open(os.path.join(self.images, name), "rb") as f:
            data = bytearray(f.read())
        op = self.pick(["truncate", "truncate", "flip", "flip", "flip_header", "zero_block", "huge_dims", "append",
                        "ext_swap", "empty", "one_byte", "repeat", "splice", "header_only", "intfield"])
        note = op
        if op == "truncate":
            cut = self.pick([1, 4, 8, 16, 33, 64, 100, 200, self.rng.randrange(1, max(2, len(data))), len(data) - 1, len(data) // 2])
            data = data[:max(0, min(cut, len(data)))]
            note += " %d" % len(data)
        elif op in ("flip", "flip_header"):
            lim = min(len(data), 512) if op == "flip_header" else len(data)
            for _ in range(self.pick([1, 2, 4, 16, 64])):
                i = self.rng.randrange(lim)
                data[i] = self.rng.randrange(256) if self.rng.random() < 0.5 else data[i] ^ (1 << self.rng.randrange(8))
        elif op == "zero_block":
            i = self.rng.randrange(len(data))
            n = self.pick([4, 16, 256, 4096])
            data[i:i + n] = b"\x00" * len(data[i:i + n])
        elif op == "huge_dims" or op == "intfield":
            # overwrite a random aligned 4-byte field in the first 1 KiB with an extreme integer
            for _ in range(self.pick([1, 2, 3])):
                i = self.rng.randrange(0, max(1, min(len(data) - 4, 1024)))
                v = self.pick([0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0, 65537, 0x10000, 1 << 20, 0xFFFF])
                data[i:i + 4] = struct.pack(self.pick(["<I", ">I"]), v)
        elif op == "append":
            data += self.pick([b"\x00" * 1000, self.rng.randbytes(100), bytes(data)])
        elif op == "ext_swap":
            pass
        elif op == "empty":
            data = bytearray()
        elif op == "one_byte":
            data = data[:1]
        elif op == "repeat":
            data = data[: len(data) // 2] + data
        elif op == "splice":
            other = self.pick(self.image_names)
            with open(os.path.join(self.images, other), "rb") as f:
                o = f.read()
            k = self.rng.randrange(1, max(2, min(len(data), 256)))
            data = data[:k] + o[k:]
            note += " with " + other
        ext = os.path.splitext(name)[1]
        if op == "ext_swap":
            ext = self.pick([".png", ".exr", ".tif", ".jpg", ".bmp", ".hdr", ".xyz", "", ".PNG", ".EXR"])
        fname = "in" + ext
        params = {"path": fname}
        if self.rng.random() < 0.3:
            k = self.pick(["layer", "channels", "part", "subimage", "window", "transfer"])
            params[k] = self.pick({"layer": ["diffuse", "N", "Z", "", "nosuch", "beauty", "rgba"],
                                   "channels": ["R,G,B,A", "Y", "R", "A,A,A,A", "diffuse.R", "Z,Z,Z,Z", "R,G,B,A,R"],
                                   "part": ["", "rgba", "diffuse", "nosuch", "0"], "subimage": [0, 1, 2, 5, 2147483647],
                                   "window": ["display", "data"], "transfer": ["auto", "linear", "srgb"]}[k])
            note += " %s=%r" % (k, params[k])
        tree = {"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 32},
                "nodes": {"r": {"type": "read", "params": params},
                          "b": {"type": "blur", "inputs": {"in": "r"}, "params": {"sigma": 1}},
                          "w": {"type": "write", "inputs": {"in": "b"},
                                "params": {"path": "out/o." + self.pick(["png", "exr", "tif", "jpg"])}}}}
        cmd = self.pick(["render", "render", "render", "validate", "plan"])
        argv = ["GOUACHE", cmd, "g.json"] + (["-q"] if cmd == "render" else [])
        if cmd == "render" and self.rng.random() < 0.2:
            argv += ["--roi", self.pick(["0,0,4,4", "2,2,8,8", "-1,-1,3,3"])]
        c = Case("image", argv, "%s: %s" % (name, note))
        c.files["g.json"] = to_bytes(tree)
        c.files[fname] = bytes(data)
        c.setup.append("mkdir -p out")
        c.check_outputs = ["out"]
        return c

    def gen_paths(self):
        """Special paths in every place a graph names a file."""
        tree = self.small_graph()
        where = self.pick(["read", "write", "write_layers", "ocio_config", "ocio_file", "graph", "disk_cache", "o_special"])
        argv = ["GOUACHE", "render", "g.json", "-q"]
        note = where
        ins = self.special_inputs() + ["img/png8.png", "img/png8.png/x", "\u0000", "dir/", "/dev/null", "/dev/stdin",
                                       "/proc/self/fd/0", "/sys/kernel/mm", "assets/../assets/checker.png", "ro/existing.png"]
        if where == "read":
            tree["nodes"]["r"] = {"type": "read", "params": {"path": self.pick(ins)}}
            tree["nodes"]["w"]["inputs"]["in"] = "r"
        elif where == "write":
            tree["nodes"]["w"]["params"]["path"] = self.pick(self.out_paths())
        elif where == "write_layers":
            tree["nodes"]["w"] = {"type": "write_layers", "inputs": {"in": "c", "layer1": "c"},
                                  "params": {"path": self.pick(self.out_paths()), "layers": ["diffuse"],
                                             "multipart": self.rng.random() < 0.5}}
        elif where == "ocio_config":
            tree["settings"]["ocio_config"] = self.pick(ins)
            tree["nodes"]["o"] = {"type": "ocio", "inputs": {"in": "c"},
                                  "params": {"mode": self.pick(["colorspace", "display"]), "dst": "linear"}}
            tree["nodes"]["w"]["inputs"]["in"] = "o"
        elif where == "ocio_file":
            tree["nodes"]["o"] = {"type": "ocio", "inputs": {"in": "c"},
                                  "params": {"mode": "file", "file": self.pick(ins + ["lut.cube", "lut.spi1d", "lut.clf", "lut.3dl"])}}
            tree["nodes"]["w"]["inputs"]["in"] = "o"
        elif where == "graph":
            argv = ["GOUACHE", self.pick(["render", "validate", "plan"]), self.pick(ins)]
        elif where == "disk_cache":
            argv += ["--disk-cache", self.pick(self.special_dirs()), "--disk-cache-size", self.pick(["0", "0.001", "1", "1e308"])]
            tree["nodes"]["b"] = {"type": "blur", "inputs": {"in": "c"}}
            tree["nodes"]["w"]["inputs"]["in"] = "b"
        elif where == "o_special":
            argv += ["-o", self.pick(self.out_paths())]
        if self.rng.random() < 0.25:
            argv += self.pick([["--allow-read", self.pick(self.allow_paths())], ["--allow-write", self.pick(self.allow_paths())],
                               ["--allow-read", ".", "--allow-write", "out"], ["--allow-write", "ro"], ["--allow-write", "full"]])
        if where in ("write", "write_layers", "o_special") and self.rng.random() < 0.3:
            tree["settings"]["width"] = tree["settings"]["height"] = 256
        c = Case("paths", argv, note)
        c.files["g.json"] = to_bytes(tree)
        c.hardlinks["img/png8.png"] = os.path.join(self.images, "png8.png")
        c.hardlinks["assets/checker.png"] = os.path.join(self.base, "assets", "checker.png")
        c.files["lut.cube"] = self.pick([b"", b"LUT_3D_SIZE 2\n0 0 0\n", b"LUT_3D_SIZE 1000000\n", b"LUT_3D_SIZE -1\n",
                                         b"LUT_1D_SIZE 2\n0 0 0\n1 1 1\n", b"LUT_3D_SIZE 2\n" + b"nan nan nan\n" * 8,
                                         b"LUT_3D_SIZE 2\n" + b"1e308 1e308 1e308\n" * 8, b"\x00" * 100, b"TITLE \"x\n",
                                         b"LUT_3D_SIZE 257\n"])
        c.files["lut.spi1d"] = self.pick([b"", b"Version 1\nFrom 0 1\nLength 99999999\nComponents 1\n{\n", b"garbage"])
        c.files["lut.clf"] = self.pick([b"", b"<ProcessList>", b"<?xml version='1.0'?><ProcessList id='x' compCLFversion='3'><LUT1D inBitDepth='32f' outBitDepth='32f'><Array dim='2 1'>0 1</Array></LUT1D></ProcessList>",
                                        b"<" * 10000])
        c.files["lut.3dl"] = b"0 512 1023\n" + b"0 0 0\n" * 3
        self.add_specials(c)
        c.check_outputs = ["."]
        return c

    def gen_ocio_config(self):
        """Hostile OCIO configs (text) named by the graph."""
        cfg = self.pick([
            b"", b"ocio_profile_version: 2\n", b"ocio_profile_version: 1\nroles:\n  scene_linear: lin\ncolorspaces:\n  - !<ColorSpace>\n    name: lin\n",
            b"ocio_profile_version: 99\n", b"\x00\x01\x02", b"ocio_profile_version: 2\n" + b"- " * 100000,
            b"ocio_profile_version: 1\nsearch_path: /dev\nroles:\n  scene_linear: lin\ncolorspaces:\n  - !<ColorSpace>\n    name: lin\n    from_reference: !<FileTransform> {src: zero}\n",
            b"ocio_profile_version: 1\nroles:\n  scene_linear: a\ncolorspaces:\n  - !<ColorSpace>\n    name: a\n    from_reference: !<ColorSpaceTransform> {src: a, dst: a}\n",
            b"ocio_profile_version: 2\nroles:\n  scene_linear: a\ncolorspaces:\n  - !<ColorSpace>\n    name: a\n    from_scene_reference: !<ExponentTransform> {value: [1e308, 1e308, 1e308, 1]}\n",
            b"[" * 10000, b"&a [*a]\n", b"a: &a\n  - *a\n" + b"b: [*a, *a, *a, *a, *a, *a, *a, *a]\n" * 10,
        ])
        tree = self.small_graph()
        tree["settings"]["ocio_config"] = "config.ocio"
        tree["nodes"]["o"] = {"type": "ocio", "inputs": {"in": "c"},
                              "params": {"mode": self.pick(["colorspace", "display", "file"]), "src": self.pick(["a", "lin", "scene_linear", ""]),
                                         "dst": self.pick(["a", "lin", "", "nosuch"])}}
        tree["nodes"]["w"]["inputs"]["in"] = "o"
        c = Case("ocio", ["GOUACHE", self.pick(["render", "validate", "plan"]), "g.json"], repr(cfg[:60]))
        c.files["g.json"] = to_bytes(tree)
        c.files["config.ocio"] = cfg
        c.setup.append("mkdir -p out")
        c.check_outputs = ["."]
        return c

    def gen_huge(self):
        """Huge sizes and counts: must be refused quickly."""
        op = self.pick(["size", "setsize", "constant", "crop", "transform", "nodes", "members", "chain", "brush", "keys",
                        "bigfile", "roi", "blur", "frames", "convolve", "noise_octaves"])
        tree = self.small_graph()
        argv = ["GOUACHE", self.pick(["render", "validate", "plan"]), "g.json", "-q"]
        if "validate" in argv or "plan" in argv:
            argv.remove("-q")
        text = None
        if op == "size":
            tree["settings"]["width"], tree["settings"]["height"] = self.pick([(65536, 65536), (32768, 32768), (16384, 16384),
                                                                               (65536, 1), (1, 65536), (20000, 20000), (16384, 1)])
        elif op == "setsize":
            argv += ["--size", self.pick(["65536x65536", "32768x32768", "16384x16384", "16385x16385", "40000x8", "8x40000"])]
        elif op == "constant":
            tree["nodes"]["c"]["params"]["width"] = self.pick([65536, 32768, 16384])
            tree["nodes"]["c"]["params"]["height"] = self.pick([65536, 32768, 16384])
        elif op == "crop":
            tree["nodes"]["k"] = {"type": "crop", "inputs": {"in": "c"},
                                  "params": {"x": self.pick([-2147483648, 2147483647, 0]), "y": self.pick([-1000000000, 0]),
                                             "width": self.pick([65536, 16384, 1]), "height": self.pick([65536, 16384, 1])}}
            tree["nodes"]["w"]["inputs"]["in"] = "k"
        elif op == "transform":
            tree["nodes"]["t"] = {"type": self.pick(["transform", "cornerpin"]), "inputs": {"in": "c"},
                                  "params": {"width": self.pick([65536, 16384]), "height": self.pick([65536, 16384])}}
            tree["nodes"]["w"]["inputs"]["in"] = "t"
        elif op == "nodes":
            n = self.pick([50000, 50001])
            nodes = {"c": {"type": "constant"}}
            for i in range(n - 2):
                nodes["g%d" % i] = {"type": "gamma", "inputs": {"in": "c" if i == 0 else "g%d" % (i - 1)}}
            nodes["w"] = {"type": "write", "inputs": {"in": "g%d" % (n - 3)}, "params": {"path": "out/o.png"}}
            tree["nodes"] = nodes
            argv = ["GOUACHE", self.pick(["validate", "plan"]), "g.json"]
        elif op == "members":
            tree["comment"] = Raw("{" + ",".join('"k%d":1' % i for i in range(self.pick([50000, 50001]))) + "}")
            argv = ["GOUACHE", "validate", "g.json"]
        elif op == "chain":
            nodes = {"c": {"type": "constant"}}
            n = self.pick([1000, 3000])
            for i in range(n):
                nodes["s%d" % i] = {"type": self.pick(["gamma", "grade", "srgb"]), "inputs": {"in": "c" if i == 0 else "s%d" % (i - 1)}}
            nodes["w"] = {"type": "write", "inputs": {"in": "s%d" % (n - 1)}, "params": {"path": "out/o.png"}}
            tree["nodes"] = nodes
            tree["settings"] = {"width": 8, "height": 8}
        elif op == "brush":
            tree["nodes"]["b"] = {"type": self.pick(["brush", "clone_brush", "liquefy"]), "inputs": {"in": "c"},
                                  "params": {"strokes": [{"points": [[0, 0], [self.pick([1e6, 1e9, 1e15]), 0]],
                                                          "radius": self.pick([1, 8]), "spacing": self.pick([0.01, 1e-6, 0.25])}]}}
            tree["nodes"]["w"]["inputs"]["in"] = "b"
        elif op == "keys":
            tree["nodes"]["c"]["params"]["color"] = {"keys": Raw("[" + ",".join("[%d,[1,1,1,1]]" % i for i in range(100001)) + "]")}
        elif op == "bigfile":
            c = Case("huge", ["GOUACHE", self.pick(["validate", "render", "plan"]), "g.json"], "sparse 65 MiB graph")
            c.setup.append("printf '{\"format\": \"gouache-graph\", \"version\": 1, \"nodes\": {}, \"comment\": \"' > g.json && truncate -s 68157440 g.json")
            return c
        elif op == "roi":
            tree["settings"]["width"] = tree["settings"]["height"] = 16384
            argv = ["GOUACHE", "render", "g.json", "-q", "--roi", self.pick(["0,0,16,16", "16380,16380,4,4", "0,0,16384,16384"])]
        elif op == "blur":
            tree["settings"]["width"] = tree["settings"]["height"] = self.pick([256, 512])
            tree["nodes"]["b"] = {"type": self.pick(["blur", "box_blur", "smooth", "sharpen", "unsharp_mask"]), "inputs": {"in": "c"},
                                  "params": {}}
            t = tree["nodes"]["b"]["type"]
            tree["nodes"]["b"]["params"] = {"blur": {"sigma": 100, "algorithm": self.pick(["exact", "linear", "box3", "recursive", "pyramid", "auto"])},
                                            "box_blur": {"radius": 300}, "smooth": {"iterations": 100000},
                                            "sharpen": {"iterations": 1000000}, "unsharp_mask": {"radius": 1e30}}[t]
            tree["nodes"]["w"]["inputs"]["in"] = "b"
        elif op == "frames":
            argv = ["GOUACHE", "plan", "g.json", "--frames", self.pick(["1-1000000", "1-999999x1", "-1000000--1"]),
                    "--set", "w.path=out/o.####.png"]
        elif op == "convolve":
            tree["nodes"]["k"] = {"type": "convolve", "inputs": {"in": "c"},
                                  "params": {"kernel": " ".join(["1"] * self.pick([225, 226, 289, 10000, 1000000]))}}
            tree["nodes"]["w"]["inputs"]["in"] = "k"
        elif op == "noise_octaves":
            tree["nodes"]["c"] = {"type": "noise", "params": {"octaves": self.pick([64, 1000, 2147483647]), "width": 64, "height": 64}}
        c = Case("huge", argv, op)
        c.files["g.json"] = text if text is not None else to_bytes(tree, pretty=False)
        c.setup.append("mkdir -p out")
        c.check_outputs = ["out"]
        return c

    def gen_fsize(self):
        """A write that runs out of room: a file-size limit, or a tiny full tmpfs."""
        tree = self.small_graph()
        tree["settings"]["width"] = tree["settings"]["height"] = self.pick([64, 128, 256])
        tree["nodes"]["c"] = {"type": "noise", "params": {"octaves": 3}}
        ext = self.pick(["png", "exr", "tif", "jpg"])
        if self.rng.random() < 0.5 and self.full_mounted:
            path = "full/o." + ext
            note = "full tmpfs"
        else:
            path = "out/o." + ext
            note = "RLIMIT_FSIZE"
        tree["nodes"]["w"]["params"]["path"] = path
        if self.rng.random() < 0.3:
            tree["nodes"]["w2"] = {"type": "write_layers", "inputs": {"in": "c", "layer1": "c"},
                                   "params": {"path": path.rsplit(".", 1)[0] + "_l.exr", "layers": ["x"]}}
        argv = ["GOUACHE", "render", "g.json", "-q"]
        if self.rng.random() < 0.3:
            argv += ["--frames", "1-3", "--set", "w.path=" + path.replace(".", ".####.")]
            if "w2" in tree["nodes"]:
                del tree["nodes"]["w2"]
        c = Case("no-room", argv, note)
        c.files["g.json"] = to_bytes(tree)
        c.setup.append("mkdir -p out")
        self.add_specials(c)
        if note == "RLIMIT_FSIZE":
            c.fsize = self.pick([0, 1, 100, 4096, 16384, 65536])
        else:
            c.setup.append("rm -f full/* full/.* 2>/dev/null; head -c %d /dev/zero > full/pad 2>/dev/null || true"
                           % self.pick([0, 8192, 16384, 20480, 23000]))
        c.check_outputs = ["out", "full"]
        return c

    def gen_stdout(self):
        """stdout that cannot be written (/dev/full), or closed early (SIGPIPE)."""
        _, tree = self.graph_tree("animated-noise.json")
        tree = self.shrink(tree)
        argv = ["GOUACHE"] + self.pick([["plan", "g.json"], ["plan", "g.json", "--json"], ["nodes"], ["nodes", "--json"],
                                        ["nodes", "--markdown"], ["farm", "opencue", "g.json"], ["farm", "deadline", "g.json", "--frames", "1-10"],
                                        ["farm", "slurm", "g.json", "--frames", "1-100"], ["--help"], ["validate", "g.json"],
                                        ["render", "g.json", "--progress", "json", "--frames", "1-2", "--set", "png.path=out/x.####.png"],
                                        ["render", "g.json", "--progress", "json", "--frames", "1-8", "--set", "png.path=out/x.####.png"],
                                        ["batch", "g.json", "g.json", "--progress", "json", "--frames", "1-3", "--set", "png.path=out/x.####.png"],
                                        ["info"], ["--version"]])
        c = Case("stdout", argv, "")
        c.files["g.json"] = to_bytes(tree)
        c.setup.append("mkdir -p out")
        if self.rng.random() < 0.5:
            c.stdout_full = True
            c.note = "stdout=/dev/full"
        else:
            c.stdout_closed = True
            c.stdout_close_after = self.pick([0, 0, 1, 2, 5])
            c.note = "stdout closed after %d line(s)" % c.stdout_close_after
        return c

    def gen_signal(self):
        _, tree = self.graph_tree(self.pick(["noise.json", "filter.json", "animated-noise.json"]))
        tree = self.shrink(tree)
        argv = ["GOUACHE", "render", "g.json", "-q"]
        if "animated" in json.dumps(tree)[:200] or self.rng.random() < 0.3:
            argv += ["--frames", "1-6", "--set", "png.path=out/x.####.png"]
            tree["nodes"] = {k: v for k, v in tree["nodes"].items() if k != "exr"}
        c = Case("signal", argv, "")
        c.files["g.json"] = to_bytes(tree)
        self.uses_assets(c, c.files["g.json"])
        c.kill_after = (self.pick([0.05, 0.1, 0.2, 0.3, 0.5]), self.pick([signal.SIGTERM, signal.SIGINT, signal.SIGHUP]))
        c.note = "signal %d after %.2fs" % (c.kill_after[1], c.kill_after[0])
        c.check_outputs = ["out"]
        return c

    def corrupt_lines(self, glob, what):
        """Shell lines that corrupt the files matching glob (seeded offsets)."""
        op = self.pick(["truncate", "flip", "zero", "empty", "replace", "dir", "fifo", "symlink", "header"])
        off = self.pick([0, 1, 4, 8, 16, 40, 100, 300, 1000, 5000])
        byte = self.rng.randrange(256)
        lines = ['for f in %s; do [ -f "$f" ] || continue' % glob]
        if op == "truncate":
            lines.append('  truncate -s %d "$f"' % off)
        elif op in ("flip", "header"):
            for _ in range(self.pick([1, 4, 16])):
                o = self.rng.randrange(0, 400 if op == "header" else 5000)
                lines.append('  printf "\\x%02x" | dd of="$f" bs=1 seek=%d conv=notrunc status=none' % (self.rng.randrange(256), o))
        elif op == "zero":
            lines.append('  dd if=/dev/zero of="$f" bs=1 seek=%d count=256 conv=notrunc status=none' % off)
        elif op == "empty":
            lines.append('  : > "$f"')
        elif op == "replace":
            lines.append('  cp img/%s "$f"' % self.pick(["png8.png", "exr_half.exr", "exr_float.exr", "tif16.tif", "jpg.jpg"]))
        elif op == "dir":
            lines.append('  rm -f "$f"; mkdir "$f"')
        elif op == "fifo":
            lines.append('  rm -f "$f"; mkfifo "$f"')
        elif op == "symlink":
            lines.append('  rm -f "$f"; ln -s %s "$f"' % self.pick(["/dev/zero", "/nonexistent", "$f", "/dev/urandom"]))
        lines.append("done")
        return lines, "%s %s %s@%d" % (what, glob, op, off)

    def copy_images(self, c):
        for n in ("png8.png", "exr_half.exr", "exr_float.exr", "tif16.tif", "jpg.jpg"):
            c.hardlinks["img/" + n] = os.path.join(self.images, n)

    def gen_disk_cache(self):
        """A second render reading a disk cache the first one filled, corrupted in between."""
        fmt = self.pick(["float", "half"])
        tree = {"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 24, "working_format": fmt},
                "nodes": {"n": {"type": "noise", "params": {"octaves": 2}},
                          "b": {"type": "blur", "inputs": {"in": "n"}, "params": {"sigma": 2}},
                          "g": {"type": "gamma", "inputs": {"in": "b"}},
                          "s": {"type": "smooth", "inputs": {"in": "g"}},
                          "w": {"type": "write", "inputs": {"in": "s"}, "params": {"path": "out/o.exr"}}}}
        c = Case("disk-cache", [], "")
        c.files["g.json"] = to_bytes(tree)
        self.copy_images(c)
        c.setup.append("mkdir -p out cache")
        c.setup.append('"$GOUACHE" render g.json -q --disk-cache cache')
        lines, note = self.corrupt_lines(self.pick(["cache/*.exr", "cache/*"]), "cache")
        c.setup += lines
        if self.rng.random() < 0.2:
            # a foreign file named like a cache file
            c.setup.append("cp img/exr_float.exr cache/0123456789abcdef-%s-v1.exr" % fmt)
        argv = ["GOUACHE", "render", "g.json", "-q", "--disk-cache", "cache"]
        if self.rng.random() < 0.3:
            argv += ["--disk-cache-size", self.pick(["0.001", "0", "1e-9", "1"])]
        if self.rng.random() < 0.3:
            argv += ["--frames", "1-3", "--set", "w.path=out/o.####.exr"]
        c.argv = argv
        c.note = note
        c.check_outputs = ["out"]
        return c

    def gen_sequence(self):
        """A frame-numbered read whose frames are missing, corrupt or special files."""
        src = self.pick(["png8.png", "exr_half.exr", "exr_float.exr", "tif16.tif", "jpg.jpg"])
        ext = os.path.splitext(src)[1]
        c = Case("sequence", [], "")
        self.copy_images(c)
        tree = {"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 24},
                "nodes": {"r": {"type": "read", "params": {"path": "seq/in.####" + ext}},
                          "b": {"type": "blur", "inputs": {"in": "r"}, "params": {"sigma": 1}},
                          "w": {"type": "write", "inputs": {"in": "b"}, "params": {"path": "out/o.####." + self.pick(["png", "exr"])}}}}
        c.files["g.json"] = to_bytes(tree)
        c.setup.append("mkdir -p out seq")
        c.setup.append("for i in 1 2 3 4 5 6; do cp img/%s seq/in.000$i%s; done" % (src, ext))
        bad = self.pick([2, 3, 5, 6])
        lines, note = self.corrupt_lines("seq/in.%04d%s" % (bad, ext), "frame %d" % bad)
        if self.rng.random() < 0.2:
            lines = ["rm -f seq/in.%04d%s" % (bad, ext)]
            note = "frame %d missing" % bad
        elif self.rng.random() < 0.15:
            lines = ["cp img/%s seq/in.%04d%s" % (self.pick(["png8.png", "exr_float.exr", "tif16.tif"]), bad, ext)]
            note = "frame %d another format" % bad
        c.setup += lines
        argv = ["GOUACHE", self.pick(["render", "render", "render", "validate", "plan"]), "g.json"]
        if argv[1] == "render":
            argv += ["-q", "--frames", self.pick(["1-6", "1-6", "6-1", "1,3,5,2,4,6", "1-6x2"])]
            if self.rng.random() < 0.3:
                argv.append("--no-io-threads")
            if self.rng.random() < 0.2:
                argv += ["--cache-size", self.pick(["0", "1", "512"])]
            if self.rng.random() < 0.15:
                argv += ["--progress", "json"]
        else:
            argv += ["--frames", "1-6"] if argv[1] == "plan" else []
        c.argv = argv
        c.note = note
        c.check_outputs = ["out"]
        return c

    def gen_skip_existing(self):
        """--skip-existing with existing outputs that are corrupt or special files."""
        ext = self.pick(["png", "exr", "tif", "jpg"])
        tree = {"format": "gouache-graph", "version": 1, "settings": {"width": 32, "height": 24},
                "nodes": {"n": {"type": "noise", "params": {"octaves": 2}},
                          "w": {"type": "write", "inputs": {"in": "n"}, "params": {"path": "out/o.####." + ext}}}}
        c = Case("skip-existing", [], "")
        c.files["g.json"] = to_bytes(tree)
        self.copy_images(c)
        c.setup.append("mkdir -p out")
        c.setup.append('"$GOUACHE" render g.json -q --frames 1-4')
        lines, note = self.corrupt_lines("out/o.000%d.%s" % (self.pick([1, 2, 3, 4]), ext), "output")
        c.setup += lines
        c.argv = ["GOUACHE", "render", "g.json", "-q", "--frames", "1-4", "--skip-existing"] + \
            self.pick([[], ["--no-io-threads"], ["--progress", "json"]])
        c.note = note
        c.check_outputs = ["out"]
        return c

    def gen_farm(self):
        """farm slurm/opencue/deadline with a valid graph and hostile farm options."""
        _, tree = self.graph_tree(self.pick(["animated-noise.json", "hello-over.json", "noise.json"]))
        tree = self.shrink(tree)
        if self.rng.random() < 0.8:
            tree["nodes"] = {k: v for k, v in tree["nodes"].items() if v.get("type") != "write" or k == "png"}
            tree["outputs"] = ["png"]
            tree["nodes"]["png"]["params"]["path"] = "out/p.####.png"
        farm = self.pick(["slurm", "slurm", "opencue", "deadline"])
        argv = ["GOUACHE", "farm", farm, "g.json"]
        if self.rng.random() < 0.8:
            argv += ["--frames", self.pick(["1-10", "1-100", "1-1000000", "-5-5", "1", "10-1", "1-3x2"] + FRAMES[:12])]
        if self.rng.random() < 0.7:
            argv += ["-o", self.pick(["out/o.####.exr", "out/o.exr", "ro/o.####.exr", "o.####.png", "'$(id)'.####.exr",
                                      "a b.####.exr", "a\nb.####.exr", "%d.png", "out/o.%04d.tif"])]
        opts = {"--chunk": ["0", "1", "3", "1000000", "1000001", "-1", "x", "2147483647"],
                "--partition": ["gpu", "", "a b", "a\nb", "$(id)", "'", "x" * 3000],
                "--time": ["00:30:00", "", "x", "\n#SBATCH --x", "99:99:99", "$(id)"],
                "--job-name": ["gouache", "", "a b", "a\nb", "'\"$(id)`id`", "x" * 5000, "../x", "-x"],
                "--output-dir": ["logs", "", "dir", "file.txt", "fifo", "ro", "full", "nonexistent/a/b", "/dev/zero", "x" * 300],
                "--script": ["s.sbatch", "", "fifo", "dir", "ro/s.sh", "full/s.sh", "file.txt/s.sh", "/dev/full", "dangling",
                             "link-loop", "g.json", "x" * 300],
                "--gouache": ["", "/nonexistent", "a b", "$(id)", "x" * 5000],
                "--set": ["png.path=out/p.####.png", "nope.x=1", "=", "flow.z=1e308"],
                "--size": SIZES[:12], "--gpu": GPUS[:8], "--allow-read": [".", "", "/"], "--allow-write": ["out", "", "ro"],
                "--format": ["half", "x"]}
        for _ in range(self.pick([0, 1, 2, 3, 4])):
            k = self.pick(sorted(opts))
            argv += [k, self.pick(opts[k]).replace("\\n", "\n")]
        if self.rng.random() < 0.15:
            argv.append("--submit")
        c = Case("farm", argv, farm)
        c.files["g.json"] = to_bytes(tree)
        self.uses_assets(c, c.files["g.json"])
        self.add_specials(c)
        c.check_outputs = ["."]
        return c

    def gen_strings(self):
        """NUL bytes, control characters and odd Unicode in every string, path and id of a small graph."""
        odd = ["\u0000", "\u0000x", "x\u0000", "a\u0000b", "\u0001", "\t", "\n", "\u007f", "\u00a0", "\u202e", "\ufeff",
               "\U0001F600", "\ud7ff", "\uffff", " ", "x" * 300]
        tree = {"format": "gouache-graph", "version": 1, "settings": {"width": 8, "height": 8},
                "nodes": {"r": {"type": "read", "params": {"path": "img/exr_float.exr"}},
                          "c": {"type": "constant"},
                          "o": {"type": "over", "inputs": {"fg": "r", "bg": "c"}},
                          "w": {"type": "write", "inputs": {"in": "o"}, "params": {"path": "out/o.exr"}},
                          "l": {"type": "write_layers", "inputs": {"in": "o", "layer1": "c", "layer2": "r"},
                                "params": {"path": "out/l.exr", "layers": ["diffuse", {"name": "N", "channels": "xyz"}],
                                           "multipart": self.rng.random() < 0.5}}}}
        where = self.pick(["read.path", "read.channels", "read.layer", "read.part", "read.colorspace", "write.path",
                           "write.compression", "write.colorspace", "layers.name", "layers.name2", "layers.channels",
                           "wl.path", "wl.compression", "id", "link", "type", "settings.ocio_config", "comment", "key"])
        v = self.pick(odd)
        pos = self.pick(["replace", "prefix", "suffix"])
        def put(old):
            return v if pos == "replace" else (v + old if pos == "prefix" else old + v)
        n = tree["nodes"]
        if where.startswith("read."):
            k = where.split(".")[1]
            n["r"]["params"][k] = put(n["r"]["params"].get(k, ""))
        elif where.startswith("write."):
            k = where.split(".")[1]
            n["w"]["params"][k] = put(n["w"]["params"].get(k, ""))
        elif where == "layers.name":
            n["l"]["params"]["layers"][0] = put("diffuse")
        elif where == "layers.name2":
            n["l"]["params"]["layers"][1]["name"] = put("N")
        elif where == "layers.channels":
            n["l"]["params"]["layers"][1]["channels"] = put("xyz")
        elif where == "wl.path":
            n["l"]["params"]["path"] = put("out/l.exr")
        elif where == "wl.compression":
            n["l"]["params"]["compression"] = put("zip")
        elif where == "id":
            new = put("c")
            n[new] = n.pop("c")
        elif where == "link":
            n["o"]["inputs"]["bg"] = put("c")
        elif where == "type":
            n["c"]["type"] = put("constant")
        elif where == "settings.ocio_config":
            tree["settings"]["ocio_config"] = put("config.ocio")
        elif where == "comment":
            tree["comment"] = put("")
        elif where == "key":
            n["c"]["params"] = {put("color"): [1, 1, 1, 1]}
        if self.rng.random() < 0.5:
            del n["l"]
        argv = ["GOUACHE", self.pick(["render", "render", "validate", "plan"]), "g.json"]
        if argv[1] == "render":
            argv.append("-q")
        if self.rng.random() < 0.2:
            argv += ["--allow-read", ".", "--allow-write", "out"]
        c = Case("strings", argv, "%s %s %r" % (where, pos, v[:10]))
        c.files["g.json"] = to_bytes(tree)
        c.hardlinks["img/exr_float.exr"] = os.path.join(self.images, "exr_float.exr")
        c.setup.append("mkdir -p out")
        c.check_outputs = ["out"]
        return c

    GENERATORS = [("graph-mutation", 22), ("graph-semantic", 10), ("schema-random", 18), ("cli", 16), ("image", 16),
                  ("paths", 8), ("batch", 4), ("huge", 3), ("no-room", 2), ("ocio", 2), ("stdout", 2), ("signal", 1),
                  ("disk-cache", 4), ("sequence", 5), ("skip-existing", 3), ("farm", 3), ("strings", 5)]

    def generate(self):
        names = [n for n, _ in self.GENERATORS]
        weights = [w for _, w in self.GENERATORS]
        kind = self.rng.choices(names, weights)[0]
        fn = {"graph-mutation": self.gen_graph_mutation, "graph-semantic": self.gen_graph_semantic,
              "schema-random": self.gen_schema_random, "cli": self.gen_cli, "image": self.gen_image, "paths": self.gen_paths,
              "batch": self.gen_batch, "huge": self.gen_huge, "no-room": self.gen_fsize, "ocio": self.gen_ocio_config,
              "stdout": self.gen_stdout, "signal": self.gen_signal,
              "disk-cache": self.gen_disk_cache, "sequence": self.gen_sequence, "skip-existing": self.gen_skip_existing, "farm": self.gen_farm, "strings": self.gen_strings}[kind]
        return fn()

    # -------------------------------------------------------------------------------- running
    def snapshot(self, roots):
        snap = {}
        for root in roots:
            for dp, dns, fns in os.walk(root):
                for fn in fns:
                    p = os.path.join(dp, fn)
                    try:
                        st = os.lstat(p)
                    except OSError:
                        continue
                    if stat.S_ISREG(st.st_mode):
                        snap[p] = (st.st_size, st.st_mtime_ns, st.st_ino)
        return snap

    def find_temporaries(self):
        found = []
        for dp, dns, fns in os.walk(self.work):
            for fn in fns + dns:
                if "gouache-tmp" in fn:
                    found.append(os.path.join(dp, fn))
        return found

    def decodes(self, path):
        """True when the image decodes fully (PNG by hand, others by oiiotool), None when unknown."""
        try:
            with open(path, "rb") as f:
                head = f.read(16)
        except OSError:
            return None
        if head.startswith(b"\x89PNG\r\n\x1a\n") and not self.oiiotool:
            return png_decodes(path)
        if self.oiiotool:
            # --wildcardoff: a name such as out.%99999999d.png is a file, not a frame pattern.
            r = subprocess.run([self.oiiotool, "--wildcardoff", path, "--printstats"], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, timeout=60)
            return r.returncode == 0
        return None

    def run_case(self, case):
        self.case_index += 1
        cdir = os.path.join(self.cases_dir, "c")
        if os.path.lexists(cdir):
            shutil.rmtree(cdir, ignore_errors=True)
        os.makedirs(cdir)
        write_case_files(case, cdir, link=True)
        if case.setup:
            senv = dict(os.environ, GOUACHE=self.gouache)
            try:
                subprocess.run(["bash", "-c", "\n".join(case.setup)], cwd=cdir, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, timeout=60, env=senv)
            except subprocess.TimeoutExpired:
                pass
        roots = [cdir, os.path.join(self.special, "full")]
        before = self.snapshot(roots)
        env = dict(os.environ)
        env.pop("GOUACHE_GPU", None)
        env.pop("GOUACHE_DISK_CACHE", None)
        env.pop("OCIO", None)
        env.update(case.env)
        argv = [self.gouache if a == "GOUACHE" else a for a in case.argv]
        fsize = case.fsize

        def pre():
            if fsize is not None:
                resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
        stdout = subprocess.PIPE
        devfull = None
        if case.stdout_full:
            devfull = open("/dev/full", "wb")
            stdout = devfull
        t0 = time.monotonic()
        timed_out = False
        try:
            p = subprocess.Popen(argv, cwd=cdir, stdin=subprocess.DEVNULL, stdout=stdout, stderr=subprocess.PIPE, env=env,
                                 start_new_session=True, preexec_fn=pre if fsize is not None else None)
        except (OSError, ValueError) as e:
            # argv the OS refuses (NUL bytes, too long): not the program's problem
            return {"rc": None, "err": str(e).encode(), "secs": 0.0, "flags": [], "skipped": True}
        if case.stdout_closed:
            for _ in range(case.stdout_close_after):
                if not p.stdout.readline():
                    break
            p.stdout.close()
        try:
            if case.kill_after:
                try:
                    out, err = p.communicate(timeout=case.kill_after[0])
                except subprocess.TimeoutExpired:
                    try:
                        os.kill(p.pid, case.kill_after[1])
                    except OSError:
                        pass
                    out, err = p.communicate(timeout=self.timeout)
            else:
                out, err = p.communicate(timeout=self.timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except OSError:
                pass
            out, err = p.communicate()
        secs = time.monotonic() - t0
        if devfull:
            devfull.close()
        rc = p.returncode
        err = err or b""
        flags = []
        text = err.decode("utf-8", "replace")
        lines = [l for l in text.split("\n") if l.strip()]
        if timed_out:
            flags.append("timeout")
        elif rc < 0 or rc >= 128:
            if case.stdout_closed and rc == -signal.SIGPIPE:
                flags.append("sigpipe")
            else:
                flags.append("signal")
        elif rc == 1:
            flags.append("rc1")
        elif rc not in VALID_RC:
            flags.append("bad-rc")
        elif rc == 7:
            flags.append("gpu-failure")  # (info) exit 7: a GL error or shader failure on a graph that planned fine
        # "unexpected" inside a JSON parser's syntax message ("unexpected '{'") is the parser's wording
        scrubbed = re.sub(r"invalid JSON: [^\n]*", "", text)
        if re.search(r"unexpected|internal", scrubbed, re.I):
            flags.append("internal-msg")
        interrupted = case.kill_after is not None and rc == 8
        if not timed_out and rc != 0 and not lines and not interrupted and not (case.stdout_closed and rc == -signal.SIGPIPE):
            flags.append("silent")
        if not timed_out and rc != 0 and len(lines) > 1:
            if len(lines) == 2 and lines[1].startswith("gouache: run `gouache --help`"):
                flags.append("multiline-usage")       # CLI11's error plus the help hint
            elif all(re.match(r"gouache: [^:]+(:[0-9:]+)?: /", l) for l in lines):
                flags.append("multiline-problems")    # one line per problem, each with its pointer (by design)
            else:
                flags.append("multiline")
        if case.stdout_full and rc == 0 and case.argv[1:2] != ["render"] and case.argv[1:2] != ["validate"]:
            flags.append("stdout-lost")
        if rc == 3 and case.argv[1:2] == ["render"] and not case.kill_after:
            # render refused the graph as invalid: validate (same graph, same options) must not call it fine
            vargv, skip, ok = [], False, True
            for a in case.argv[2:]:
                if skip:
                    skip = False
                    continue
                name = a.split("=", 1)[0]
                if name in ("--frames", "--start", "--end", "--step", "--roi", "--size"):
                    ok = False  # frames other than 1, a region, or a device-sized image: may differ by design
                elif name in ("-o", "--output", "--gpu", "--cache-size", "--disk-cache", "--disk-cache-size", "--progress"):
                    skip = "=" not in a
                elif name in ("-q", "--quiet", "--stats", "--no-io-threads", "--skip-existing"):
                    pass
                else:
                    vargv.append(a)
            if ok:
                v = subprocess.run([self.gouache, "validate"] + vargv, cwd=cdir, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, timeout=self.timeout, env=env)
                if v.returncode == 0:
                    flags.append("validate-disagrees")
        temps = self.find_temporaries()
        if temps:
            if not timed_out:
                flags.append("tmp-left")
            for t in temps:
                try:
                    if os.path.isdir(t) and not os.path.islink(t):
                        shutil.rmtree(t)
                    else:
                        os.remove(t)
                except OSError:
                    pass
        if not timed_out:
            after = self.snapshot(roots)
            changed = [q for q, v in after.items() if before.get(q) != v and not q.endswith(".json")
                       and os.path.basename(q) not in case.files and not q.endswith("/pad")]
            for q in changed:
                rel = os.path.relpath(q, cdir)
                if rel in case.files or rel.startswith("img/") or rel in ("file.txt", "garbage.bin", "empty"):
                    continue
                if os.path.splitext(q)[1].lower() not in (".png", ".exr", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp", ".gif",
                                                          ".hdr", ".webp", ".jp2", ".tx", ".xyz", ""):
                    continue
                if q.endswith((".sbatch",)) or os.path.basename(q) in ("fifo",):
                    continue
                ok = self.decodes(q)
                if ok is False:
                    flags.append("bad-output" if rc != 0 else "bad-output-ok")
                    break
            if case.kind == "skip-existing" and rc == 0:
                # a frame skipped although its existing output does not decode: the retry keeps a broken frame
                for q in sorted(after):
                    if q.startswith(os.path.join(cdir, "out") + "/") and self.decodes(q) is False:
                        flags.append("skip-kept-bad")
                        break
        return {"rc": rc, "err": err, "secs": secs, "flags": flags, "temps": temps, "cdir": cdir, "skipped": False,
                "stdout_len": len(out or b"")}

    # -------------------------------------------------------------------------------- findings
    def signature(self, flag, err, case=None):
        first = err.decode("utf-8", "replace").split("\n")[0]
        if not first.strip() and case is not None:
            # nothing on stderr (timeouts, signals): tell cases apart by what they were
            first = "[%s] %s" % (case.kind, re.sub(r"[0-9.]+", "N", case.note)[:60])
        first = first.replace(self.work, "WORK")
        first = re.sub(r'"[^"]*"', '"Q"', first)
        first = re.sub(r"'[^']*'", "'Q'", first)
        first = re.sub(r"[0-9]+", "N", first)
        first = re.sub(r"x{20,}", "X", first)
        return flag, first[:160]

    def save(self, case, res, flag):
        key = self.signature(flag, res["err"], case)
        self.seen.setdefault(key, 0)
        self.seen[key] += 1
        if self.seen[key] > 1:
            return
        per_kind = sum(1 for k in self.seen if k[0] == flag)
        if flag.startswith("multiline") and per_kind > (40 if flag == "multiline" else 5):
            return
        if per_kind > 200:
            return
        self.saved += 1
        h = hashlib.sha1(repr(key).encode()).hexdigest()[:8]
        d = os.path.join(self.outdir, flag, "%04d-%s" % (self.saved, h))
        os.makedirs(d, exist_ok=True)
        write_case_files(case, d, link=False)  # a reproducer owns copies
        argv = ["\"$GOUACHE\"" if a == "GOUACHE" else shlex.quote(a) for a in case.argv]
        lines = ["#!/bin/bash", "# reproducer: %s (%s)" % (flag, case.kind), "# %s" % case.note.replace("\n", " ")[:2000],
                 'GOUACHE=${GOUACHE:-%s}' % shlex.quote(self.gouache), 'cd "$(dirname "$0")"',
                 'W=$(mktemp -d) && cp -a . "$W"/ && cd "$W" && echo "running in $W"']
        sp = self.special
        setup = [l.replace(sp, "$SPECIAL") for l in case.setup]
        if any("$SPECIAL" in l for l in setup):
            lines += ['SPECIAL=$W/special && mkdir -p $SPECIAL/ro $SPECIAL/full && echo "not a png" > $SPECIAL/ro/existing.png',
                      "mount --bind $SPECIAL/ro $SPECIAL/ro && mount -o remount,bind,ro $SPECIAL/ro",
                      "mount -t tmpfs -o size=24k tmpfs $SPECIAL/full",
                      "trap 'umount -l $SPECIAL/ro $SPECIAL/full' EXIT"]
        lines += setup
        if case.fsize is not None:
            lines.append("ulimit -f %d  # blocks of 512 bytes (RLIMIT_FSIZE %d bytes)" % (max(0, case.fsize // 512), case.fsize))
        cmd = " ".join(argv)
        if case.stdout_full:
            cmd += " > /dev/full"
        elif case.stdout_closed:
            cmd += " | head -n %d" % case.stdout_close_after
            lines.append("set -o pipefail  # the rc below is gouache's")
        if case.kill_after:
            cmd = "%s & P=$!; sleep %s; kill -%d $P; wait $P" % (cmd, case.kill_after[0], case.kill_after[1])
        lines += [cmd, 'echo "rc=$?"; find . -name "*gouache-tmp*"']
        with open(os.path.join(d, "run.sh"), "w") as f:
            f.write("\n".join(lines) + "\n")
        os.chmod(os.path.join(d, "run.sh"), 0o755)
        with open(os.path.join(d, "cmd.txt"), "w") as f:
            f.write(" ".join(argv) + "\n")
        with open(os.path.join(d, "stderr.txt"), "wb") as f:
            f.write(res["err"][:200000])
        with open(os.path.join(d, "rc.txt"), "w") as f:
            f.write("%s\nflags: %s\nseconds: %.3f\nkind: %s\nnote: %s\ntemporaries: %s\n" %
                    (res["rc"], " ".join(res["flags"]), res["secs"], case.kind, case.note[:2000], res.get("temps")))

    def run(self):
        self.setup()
        t_start = time.monotonic()
        n = 0
        last_print = t_start
        while True:
            if self.args.cases and n >= self.args.cases:
                break
            if self.args.seconds and time.monotonic() - t_start >= self.args.seconds:
                break
            try:
                case = self.generate()
            except Exception as e:  # a generator's own bug: report it, go on
                self.gen_errors = getattr(self, "gen_errors", 0) + 1
                sys.stderr.write("generator error (not a finding): %r\n" % e)
                continue
            res = self.run_case(case)
            if res["skipped"]:
                continue
            n += 1
            self.kind_counts[case.kind] = self.kind_counts.get(case.kind, 0) + 1
            self.rc_counts[str(res["rc"])] = self.rc_counts.get(str(res["rc"]), 0) + 1
            for fl in res["flags"]:
                self.flag_counts[fl] = self.flag_counts.get(fl, 0) + 1
                self.save(case, res, fl)
            if time.monotonic() - last_print > 30:
                last_print = time.monotonic()
                sys.stderr.write("[%6.0fs] %d cases, flags %s\n" % (last_print - t_start, n, json.dumps(self.flag_counts)))
        elapsed = time.monotonic() - t_start
        self.teardown()
        distinct = {}
        for (fl, _), _c in self.seen.items():
            distinct[fl] = distinct.get(fl, 0) + 1
        summary = {"seed": self.args.seed, "cases": n, "seconds": round(elapsed, 1), "cases_per_kind": self.kind_counts,
                   "exit_codes": self.rc_counts, "flags": self.flag_counts, "distinct_signatures": distinct,
                   "saved": self.saved, "out": self.outdir}
        with open(os.path.join(self.outdir, "summary-seed%s.json" % self.args.seed), "w") as f:
            json.dump(summary, f, indent=1)
        print("cases run: %d in %.0f s (seed %s)" % (n, elapsed, self.args.seed))
        print("cases per kind: " + ", ".join("%s %d" % kv for kv in sorted(self.kind_counts.items())))
        print("exit codes: " + ", ".join("%s: %d" % kv for kv in sorted(self.rc_counts.items())))
        if not self.flag_counts:
            print("flags: none")
        for fl in sorted(self.flag_counts):
            print("flag %-14s %6d case(s), %d distinct" % (fl, self.flag_counts[fl], distinct.get(fl, 0)))
        print("reproducers: %d under %s" % (self.saved, self.outdir))
        return 0


def png_decodes(path):
    try:
        with open(path, "rb") as f:
            data = f.read()
        if not data.startswith(b"\x89PNG\r\n\x1a\n"):
            return False
        i = 8
        idat = []
        ihdr = None
        end = False
        while i + 8 <= len(data):
            (n,) = struct.unpack(">I", data[i:i + 4])
            t = data[i + 4:i + 8]
            body = data[i + 8:i + 8 + n]
            crc = data[i + 8 + n:i + 12 + n]
            if len(body) != n or len(crc) != 4:
                return False
            # a CRC error in an ancillary chunk (lower-case first letter) is ignored by libpng's defaults
            if t[:1].isupper() and struct.unpack(">I", crc)[0] != (zlib.crc32(t + body) & 0xFFFFFFFF):
                return False
            if t == b"IHDR":
                ihdr = struct.unpack(">IIBBBBB", body)
            elif t == b"IDAT":
                idat.append(body)
            elif t == b"IEND":
                end = True
                break
            i += 12 + n
        if not end or not ihdr or not idat:
            return False
        w, h, depth, ctype, _, _, interlace = ihdr
        ch = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(ctype)
        if ch is None:
            return False
        raw = zlib.decompress(b"".join(idat))
        if interlace == 0:
            return len(raw) == h * (1 + (w * ch * depth + 7) // 8)
        return True
    except Exception:
        return False


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gouache", required=True, help="the gouache binary")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cases", type=int, default=0, help="number of cases (0: use --seconds)")
    ap.add_argument("--seconds", type=float, default=0, help="run for this long")
    ap.add_argument("--out", default="/tmp/hc/findings", help="folder for flagged cases")
    ap.add_argument("--work", default="/tmp/hc/work", help="scratch folder (emptied first)")
    ap.add_argument("--timeout", type=float, default=20.0, help="wall-clock limit per case, seconds")
    args = ap.parse_args()
    if not args.cases and not args.seconds:
        args.cases = 200
    return Campaign(args).run()


if __name__ == "__main__":
    sys.exit(main())
