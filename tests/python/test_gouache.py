"""The gouache Python module (python/GouacheModule.cpp): building, loading and saving graphs with
the C++ API's checks and messages, evaluation on the GPU, values as numpy arrays, the schema and
the plan. Run by CTest (Python.Pytest) with PYTHONPATH at build/python; the GPU tests skip where no
EGL context can be made, as the C++ GPU_TESTs do."""
import json
import os
import threading

import numpy as np
import pytest

import gouache

SOURCE = os.environ.get("GOUACHE_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))


def renderer():
    try:
        return gouache.Renderer()
    except gouache.Error as e:
        if e.kind == "gpu":
            pytest.skip("no GPU context: " + str(e))
        raise


def square_over_slate():
    """The C++ example's graph (examples/build_graph_in_code.cpp), built in Python."""
    g = gouache.Graph(64, 48)
    g.add_node("constant", "bg")
    g.set("bg", "color", [0.2, 0.3, 0.4, 1.0])
    g.add_node("constant", "square")
    g.set("square", "color", [1.0, 0.5, 0.0, 0.5])
    g.set("square", "width", 32)
    g.set("square", "height", 24)
    g.add_node("over", "comp")
    g.connect("square", "comp", "fg")
    g.connect("bg", "comp", "bg")
    g.add_output("comp")
    return g


def test_the_schema_lists_every_type_with_its_params():
    types = {t["name"]: t for t in gouache.nodes()}
    assert {"over", "blur", "noise", "watercolor", "render_mix", "expression", "resize"} <= set(types)
    blur = {p["name"]: p for p in types["blur"]["params"]}
    assert blur["sigma"]["type"] == "float" and blur["sigma"]["default"] == pytest.approx(2.0)
    assert "clamp" in blur["boundary"]["values"]
    assert [i["name"] for i in types["over"]["inputs"]][:2] == ["fg", "bg"]
    assert types["over"]["tolerance"][0] > 0


def test_a_graph_built_in_python_saves_what_the_cpp_loader_makes_of_the_same_file():
    g = square_over_slate()
    text = g.to_json()
    # The same graph built by the C++ API (examples/build_graph_in_code.cpp) saves the same file.
    example = os.environ.get("GOUACHE_EXAMPLE_BIN")
    if example:
        import subprocess
        built = subprocess.run([example, "--json"], capture_output=True, text=True, timeout=60)
        assert built.returncode == 0, built.stderr
        assert built.stdout == text
    again = gouache.loads(text)  # parsed and rebuilt by the C++ loader
    assert again.to_json() == text
    doc = json.loads(text)
    assert doc["nodes"]["square"]["params"] == {"color": [1.0, 0.5, 0.0, 0.5], "width": 32, "height": 24}
    assert doc["nodes"]["comp"]["inputs"] == {"fg": "square", "bg": "bg"}
    assert g.nodes == ["bg", "square", "comp"] and g.type_of("comp") == "over"
    assert g.get("square", "width") == 32 and g.get("comp", "opacity") == pytest.approx(1.0)


def test_save_and_load_round_trip(tmp_path):
    g = square_over_slate()
    path = str(tmp_path / "g.json")
    g.save(path)
    assert gouache.load(path).to_json() == g.to_json()
    shipped = gouache.load(os.path.join(SOURCE, "graphs", "watercolor.json"))
    assert "yellow" in shipped.nodes and shipped.size == (256, 160)


def test_errors_raise_with_the_json_pointer_and_the_kind():
    g = square_over_slate()
    with pytest.raises(gouache.Error) as e:
        g.set("square", "width", 100000)
    assert str(e.value).startswith("/nodes/square/params/width: ") and "65536" in str(e.value)
    assert e.value.kind == "invalid graph"
    with pytest.raises(gouache.Error, match="unknown node type 'blurr'"):
        g.add_node("blurr", "b")
    with pytest.raises(gouache.Error, match="no param 'sigma'"):
        g.set("comp", "sigma", 1)
    g.add_node("blend", "mix")
    with pytest.raises(gouache.Error, match="/nodes/mix/params/mode: .*one of"):
        g.set("mix", "mode", "dissolve")
    g.connect("nowhere", "comp", "fg")  # links are checked by validate, as in C++
    with pytest.raises(gouache.Error, match="/nodes/comp.*nowhere"):
        g.validate()
    with pytest.raises(gouache.Error, match="cannot be read|No such file|missing"):
        gouache.load("/nonexistent/graph.json")
    with pytest.raises(gouache.Error) as bad:
        gouache.loads('{"format": "gouache-graph", "version": 1, "nodes": {"c": {"type": "constant", '
                      '"params": {"width": -3}}}}')
    assert "/nodes/c/params/width" in str(bad.value)


def test_values_come_back_as_numpy_row_0_on_top():
    r = renderer()
    g = square_over_slate()
    r.evaluate(g)
    img = r.read("comp")
    assert img.dtype == np.float32 and img.shape == (48, 64, 4)
    # The square covers the top-left 32x24: premultiplied (0.5, 0.25, 0, 0.5) over the slate.
    np.testing.assert_allclose(img[10, 10], [0.6, 0.4, 0.2, 1.0], atol=1e-6)
    np.testing.assert_allclose(img[40, 50], [0.2, 0.3, 0.4, 1.0], atol=1e-6)
    np.testing.assert_allclose(img[0, 0], img[23, 31])
    assert not np.allclose(img[24, 0], img[23, 0]), "row 24 is below the square"
    assert r.stats()["passes"] >= 1


def test_keyframes_and_expressions_animate_over_frames():
    r = renderer()
    g = gouache.Graph(8, 8)
    g.add_node("constant", "c")
    g.set("c", "color", [0.0, 0.0, 0.0, 1.0])
    g.add_node("gamma", "k")
    g.connect("c", "k", "in")
    g.add_node("constant", "ramp")
    g.set("ramp", "color", {"keys": [[1, [0, 0, 0, 1]], [11, [1, 0.5, 0.25, 1]]]})
    g.add_output("ramp")
    for frame, want in ((1, 0.0), (6, 0.5), (11, 1.0)):
        r.evaluate(g, ["ramp"], frame=frame)
        assert r.read("ramp")[4, 4, 0] == pytest.approx(want, abs=1e-6)
    g.set("ramp", "color", {"expr": ["frame / 10", "0", "0", "1"]})
    r.evaluate(g, ["ramp"], frame=5)
    assert r.read("ramp")[0, 0, 0] == pytest.approx(0.5, abs=1e-6)


def test_the_plan_as_python_objects():
    g = square_over_slate()
    g.add_node("blur", "unused")
    g.connect("bg", "unused", "in")
    p = gouache.plan(g)
    assert isinstance(p, gouache.Plan) and all(isinstance(s, gouache.Step) for s in p.steps)
    assert p.steps[-1].node == "comp" and p.steps[-1].type == "over" and p.steps[-1].outputs == [(64, 48)]
    skipped = {(s.node, s.reason) for s in p.skipped}
    assert ("unused", "unreachable from the requested outputs") in skipped
    assert ("bg", "folded to constant") in skipped
    assert p.peak_bytes == 64 * 48 * 16 * p.peak_textures
    assert "comp" in repr(p.steps[-1]) and "steps" in repr(p)
    dot = p.dot()
    assert dot.startswith("digraph") and '"comp"' in dot and "folded to constant" in dot


def test_a_frame_range_renders_with_progress_and_writes_each_frame(tmp_path):
    r = renderer()
    g = gouache.Graph(16, 8)
    g.add_node("constant", "c")
    g.set("c", "color", {"expr": ["frame / 10", "0", "0", "1"]})
    g.add_node("write", "out")
    g.connect("c", "out", "in")
    g.set("out", "path", str(tmp_path / "f.####.exr"))
    g.add_output("out")
    seen = []
    assert r.render(g, range(1, 6), progress=lambda f, done, total: seen.append((f, done, total))) == [1, 2, 3, 4, 5]
    assert seen == [(f, f, 5) for f in range(1, 6)]
    assert sorted(os.listdir(tmp_path)) == [f"f.000{f}.exr" for f in range(1, 6)]
    # A progress that answers False stops the range; one that raises stops it and propagates.
    assert r.render(g, [7, 8, 9], progress=lambda f, done, total: f < 8) == [7, 8]
    assert not (tmp_path / "f.0009.exr").exists()

    def fail(f, done, total):
        raise KeyError("stop here")

    with pytest.raises(KeyError, match="stop here"):
        r.render(g, [10, 11], progress=fail)
    assert (tmp_path / "f.0010.exr").exists() and not (tmp_path / "f.0011.exr").exists()
    # Each frame's file holds that frame's value.
    c = gouache.Graph(16, 8)
    c.add_node("read", "back")
    c.set("back", "path", str(tmp_path / "f.0004.exr"))
    r.evaluate(c, ["back"])
    assert r.read("back")[0, 0, 0] == pytest.approx(0.4, abs=1e-3)


def test_ten_frames_with_a_static_branch_run_it_once():
    r = renderer()
    g = gouache.Graph(64, 64)
    g.add_node("noise", "plate")
    g.add_node("blur", "soft")
    g.connect("plate", "soft", "in")
    g.add_node("constant", "tint")
    g.set("tint", "color", {"keys": [[1, [0, 0, 0, 0.2]], [10, [0.5, 0, 0, 0.6]]]})
    g.add_node("over", "comp")
    g.connect("tint", "comp", "fg")
    g.connect("soft", "comp", "bg")
    assert r.render(g, range(1, 11), ["comp"]) == list(range(1, 11))
    counts = r.execution_counts()
    assert counts["soft"] == 1 and counts["plate"] == 1
    assert counts["comp"] == 10


def test_the_gil_is_released_while_the_gpu_works():
    r = renderer()
    g = gouache.Graph(512, 512)
    g.add_node("noise", "n")
    g.set("n", "octaves", 8)
    g.add_node("blur", "b")
    g.set("b", "sigma", 6.0)
    g.connect("n", "b", "in")
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(1)

    t = threading.Thread(target=count)
    t.start()
    try:
        r.evaluate(g, ["b"])
        r.read("b")
    finally:
        done.set()
        t.join()
    assert len(ticks) > 100, "another Python thread ran during the evaluation"


def test_the_example_script_renders_four_frames(tmp_path):
    renderer()  # skips without a GPU
    import subprocess
    import sys
    script = os.path.join(SOURCE, "examples", "python", "watercolor_frames.py")
    p = subprocess.run([sys.executable, script, str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert sorted(os.listdir(tmp_path)) == [f"watercolor.000{i}.png" for i in range(1, 5)]
    assert "frame 2 (2/4): ran perlin, brush, paint, png (" in p.stdout, "the static branch comes from the cache"
    assert "peak" in p.stdout and p.stdout.startswith("gpu: EGL ")


def test_numpy_images_go_in_and_come_back_exactly():
    r = renderer()
    rng = np.random.default_rng(5)
    pixels = rng.random((37, 53, 4), dtype=np.float32)
    pixels[..., :3] *= pixels[..., 3:]  # premultiplied
    g = gouache.Graph(53, 37)
    key = g.set_image("src", pixels)
    assert key.endswith("-53x37") and g.type_of("src") == "image"
    g.add_node("gamma", "g1")
    g.connect("src", "g1", "in")
    r.evaluate(g, ["src"])
    np.testing.assert_array_equal(r.read("src"), pixels)
    # Equal pixels are one content key: the second graph's value comes from the cache.
    assert gouache.Graph(53, 37).set_image("again", pixels.copy()) == key
    r.evaluate(g, ["src"])
    assert r.stats()["cache_hits"] >= 1 or r.execution_counts()["src"] == 1
    # RGB (H, W, 3) is opaque; uint8 is converted to float.
    rgb = gouache.Graph(4, 2)
    rgb.set_image("c", np.full((2, 4, 3), 0.5))
    r.evaluate(rgb, ["c"])
    np.testing.assert_array_equal(r.read("c")[1, 3], [0.5, 0.5, 0.5, 1.0])
    with pytest.raises(gouache.Error, match="shape"):
        rgb.set_image("bad", np.zeros((4, 4)))
    # A graph file cannot carry the pixels: another process's key is refused at its pointer.
    g.add_output("src")
    text = g.to_json().replace(key, "0000000000000000-53x37")
    with pytest.raises(gouache.Error, match="/nodes/src/params/key: no image"):
        gouache.plan(gouache.loads(text), ["src"])


def test_openimageio_imagebufs_go_in_and_come_back():
    import OpenImageIO as oiio  # python3-openimageio (scripts/setup.sh --tests)
    r = renderer()
    rng = np.random.default_rng(11)
    rgba = rng.random((24, 40, 4), dtype=np.float32)
    buf = oiio.ImageBuf(oiio.ImageSpec(40, 24, 4, "float"))
    buf.set_pixels(buf.roi, rgba)
    g = gouache.Graph(40, 24)
    key = g.set_image("src", buf)
    assert key == gouache.Graph(40, 24).set_image("same", rgba), "the same pixels are the same content key"
    r.evaluate(g, ["src"])
    out = r.read_imagebuf("src")
    assert isinstance(out, oiio.ImageBuf)
    assert (out.spec().width, out.spec().height, out.spec().nchannels) == (40, 24, 4)
    assert out.spec().format == oiio.FLOAT and out.spec().alpha_channel == 3
    np.testing.assert_array_equal(out.get_pixels(oiio.FLOAT), rgba)
    # OpenImageIO converts other types and channel counts: uint8 RGB is opaque, one channel is grey.
    rgb8 = oiio.ImageBuf(oiio.ImageSpec(5, 3, 3, "uint8"))
    rgb8.set_pixels(rgb8.roi, np.arange(45, dtype=np.uint8).reshape(3, 5, 3))
    small = gouache.Graph(5, 3)
    small.set_image("c", rgb8)
    r.evaluate(small, ["c"])
    got = r.read("c")
    np.testing.assert_allclose(got[..., :3], np.arange(45).reshape(3, 5, 3) / 255.0, atol=1e-7)
    assert (got[..., 3] == 1).all()
    grey = oiio.ImageBuf(oiio.ImageSpec(5, 3, 1, "half"))
    grey.set_pixels(grey.roi, np.full((3, 5, 1), 0.25, dtype=np.float16))
    small.set_image("c", grey)
    r.evaluate(small, ["c"])
    np.testing.assert_array_equal(r.read("c")[2, 4], [0.25, 0.25, 0.25, 1.0])
    # A file's ImageBuf is read lazily; a missing file is an error naming the node.
    with pytest.raises(gouache.Error, match="/nodes/c: set_image"):
        small.set_image("c", oiio.ImageBuf("/nonexistent/plate.exr"))


def test_cmake_install_puts_an_importable_module_in_the_prefix(tmp_path):
    import subprocess
    import sys
    build = os.environ.get("GOUACHE_BUILD_DIR")
    if not build:
        pytest.skip("GOUACHE_BUILD_DIR is not set (ctest sets it)")
    renderer()  # skips without a GPU
    cmake = os.environ.get("GOUACHE_CMAKE", "cmake")
    p = subprocess.run([cmake, "--install", build, "--prefix", str(tmp_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    site = tmp_path / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    site = next(d for d in (site / "dist-packages", site / "site-packages") if d.is_dir())
    assert sorted(f.name.split(".")[0] for f in site.iterdir()) == ["_gouache_oiio", "gouache"]
    code = ("import gouache, OpenImageIO as oiio; g = gouache.Graph(4, 4); g.set_image('i', oiio.ImageBuf("
            "oiio.ImageSpec(4, 4, 4, 'float'))); r = gouache.Renderer(); r.evaluate(g, ['i']); "
            "print(gouache.__file__, r.read_imagebuf('i').spec().width)")
    env = dict(os.environ, PYTHONPATH=str(site))
    q = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert q.returncode == 0, q.stderr
    assert q.stdout.startswith(str(site)) and q.stdout.split()[-1] == "4"


def test_the_imagebuf_bridge_is_gouaches_own_and_checks_its_buffers(tmp_path):
    import subprocess
    import sys
    renderer()  # skips without a GPU
    # A module of the same name in the working folder is not the one gouache loads.
    (tmp_path / "_gouache_oiio.py").write_text("raise SystemExit('the stray module was imported')\n")
    code = ("import sys; sys.path.insert(0, ''); import gouache, OpenImageIO as oiio; g = gouache.Graph(4, 4); "
            "g.set_image('i', oiio.ImageBuf(oiio.ImageSpec(4, 4, 4, 'float'))); print('ok')")
    env = dict(os.environ, PYTHONPATH=os.path.dirname(os.path.abspath(gouache.__file__)))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stdout + p.stderr
    # The bridge takes C-contiguous (height, width, 4) float buffers only.
    import OpenImageIO as oiio
    import _gouache_oiio
    buf = oiio.ImageBuf(oiio.ImageSpec(4, 3, 4, "float"))
    with pytest.raises(ValueError, match="C-contiguous"):
        _gouache_oiio.read_rgba(buf, np.zeros((6, 4, 4), np.float32)[::2])
    with pytest.raises(ValueError, match="C-contiguous"):
        _gouache_oiio.imagebuf_from_rgba(np.zeros((3, 8, 4), np.float32)[:, ::2])


def test_a_false_like_progress_answer_stops_the_range():
    r = renderer()
    g = gouache.Graph(8, 8)
    g.add_node("constant", "c")
    g.add_output("c")
    assert r.render(g, range(1, 6), progress=lambda f, done, total: np.False_ if f == 2 else None) == [1, 2]
    assert r.render(g, range(1, 4), progress=lambda f, done, total: None) == [1, 2, 3]
