#!/usr/bin/env python3
"""Builds a watercolor graph over the example scene (graphs/assets/scene.exr) in Python, renders 4
frames of it with the paper's noise drifting, writes them as PNGs and prints the plan.

    PYTHONPATH=build/python python3 examples/python/watercolor_frames.py [OUT_DIR]
"""
import os
import sys

import gouache

here = os.path.dirname(os.path.abspath(__file__))
scene = os.path.join(here, "..", "..", "graphs", "assets", "scene.exr")
out = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else "watercolor-frames")
os.makedirs(out, exist_ok=True)

g = gouache.Graph(256, 160)
g.add_node("read", "diffuse")
g.set("diffuse", "path", scene)
g.set("diffuse", "layer", "diffuse")
g.add_node("read", "Z")
g.set("Z", "path", scene)
g.set("Z", "layer", "Z")
# The volume the layers render: the diffuse light with the geometry's coverage as its alpha.
g.add_node("expression", "volume")
g.connect("Z", "volume", "in0")
g.connect("diffuse", "volume", "in1")
for c in "rgb":
    g.set("volume", c, f"in1.{c} * clamp(999 - in0.r, 0, 1)")
g.set("volume", "a", "clamp(999 - in0.r, 0, 1)")
g.add_node("srgb", "tone")  # paint by perceived value, not linear light
g.set("tone", "direction", "to-srgb")
g.connect("volume", "tone", "in")
# Sokol's perlin volume, drifting along z from frame to frame; smoothed into a broad brush.
g.add_node("noise", "perlin")
g.set("perlin", "mode", "seed_remap")
g.set("perlin", "scale", [10, 6, 1])
g.set("perlin", "octaves", 4)
g.set("perlin", "z", {"keys": [[1, 0.0], [4, 0.6]]})
g.add_node("smooth", "brush")
g.set("brush", "iterations", 4)
g.connect("perlin", "brush", "in")
g.add_node("watercolor", "paint")
g.connect("tone", "paint", "shading")
g.connect("brush", "paint", "noise")
g.set("paint", "unlit_distortions", 4)
g.add_node("write", "png")
g.connect("paint", "png", "in")
g.set("png", "path", os.path.join(out, "watercolor.####.png"))
g.add_output("png")

r = gouache.Renderer()
print("gpu:", r.gpu)


def progress(frame, done, total):
    s = r.stats()
    print(f"frame {frame} ({done}/{total}): ran {', '.join(s['executed'])} "
          f"({s['passes']} passes, {s['cache_hits']} cache hits)")


r.render(g, range(1, 5), progress=progress)

plan = gouache.plan(g)
print("plan:")
for step in plan.steps:
    print(f"  {step.node:8} {step.type:12} {step.outputs}")
for skip in plan.skipped:
    print(f"  skip {skip.node}: {skip.reason}")
print(f"  peak {plan.peak_textures} textures, {plan.peak_bytes / 2**20:.2f} MiB")
print("wrote", ", ".join(sorted(f for f in os.listdir(out) if f.endswith(".png"))), "in", os.path.relpath(out))
