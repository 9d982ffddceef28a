"""`gouache render --report` in a real headless browser (Debian's chromium): the page of the
watercolor example loads with no console message, its script runs, it shows a card for every node
of the graph, and its screenshot has the page's colours and the thumbnails' variety. A page with a
script error is checked the same way first, so that the console check is known to catch one.
Run by CTest (Report.Browser) with GOUACHE_CLI and GOUACHE_SOURCE_DIR set."""
import json
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

CLI = os.environ.get("GOUACHE_CLI", "build/gouache")
SOURCE = os.environ.get("GOUACHE_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
WIDTH, HEIGHT = 1280, 2400


def chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.fail("no chromium: scripts/setup.sh --tests installs Debian's chromium")


def browse(page, *args):
    """Chromium headless on a file: (stdout, the console lines it logged)."""
    p = subprocess.run([chromium(), "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                        "--hide-scrollbars", "--no-first-run", "--enable-logging=stderr", "--v=0",
                        f"--window-size={WIDTH},{HEIGHT}", *args, "file://" + os.path.abspath(page)],
                       capture_output=True, text=True, timeout=120)
    console = [line for line in p.stderr.splitlines() if ":CONSOLE" in line]
    return p.stdout, console


def test_the_console_check_catches_a_script_error(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><body><script>notAFunction();</script></body></html>")
    _, console = browse(bad, "--dump-dom")
    assert any("notAFunction" in line for line in console), console


def test_the_report_loads_shows_every_node_and_looks_like_a_page(tmp_path):
    import OpenImageIO as oiio  # python3-openimageio reads the screenshot

    graph_file = os.path.join(SOURCE, "graphs", "watercolor.json")
    shutil.copy(graph_file, tmp_path / "watercolor.json")
    os.symlink(os.path.join(SOURCE, "graphs", "assets"), tmp_path / "assets")
    report = tmp_path / "report.html"
    r = subprocess.run([CLI, "render", str(tmp_path / "watercolor.json"), "-q", "--report", str(report)],
                       capture_output=True, text=True, timeout=300)
    if r.returncode == 5:
        pytest.skip("no GPU context: " + r.stderr.strip())
    assert r.returncode == 0, r.stdout + r.stderr
    ids = list(json.load(open(graph_file))["nodes"])

    dom, console = browse(report, "--dump-dom")
    assert console == [], "the page logged to the console:\n" + "\n".join(console)
    cards = re.findall(r'<div class="node[^"]*" id="node-[^"]*" data-node="([^"]*)"', dom)
    assert sorted(cards) == sorted(ids), "one card per node of the graph"
    assert f'data-nodes="{len(ids)}"' in dom, "the page's script ran"
    assert "<svg" in dom and "fused pass" in dom, "the graph's picture with its costs"

    shot = tmp_path / "shot.png"
    _, console = browse(report, f"--screenshot={shot}")
    assert console == []
    buf = oiio.ImageBuf(str(shot))
    spec = buf.spec()
    assert (spec.width, spec.height) == (WIDTH, HEIGHT)
    px = buf.get_pixels(oiio.UINT8)[..., :3].reshape(-1, 3).astype(int)
    colours = {tuple(c) for c in px[:: 7]}
    background = np.all(px == (250, 250, 250), axis=1).mean()
    assert 0.2 < background < 0.9, f"the page's background covers {background:.0%}"
    assert len(colours) > 2000, f"{len(colours)} colours: the thumbnails and the picture are drawn"
    # The command line's dark band (#262b33) and the costliest node's orange in the picture.
    assert np.all(px == (0x26, 0x2B, 0x33), axis=1).sum() > 10000
    orange = (px[:, 0] > 240) & (px[:, 1] > 130) & (px[:, 1] < 190) & (px[:, 2] < 120)
    assert orange.sum() > 200, "the most expensive node is coloured by its cost"
