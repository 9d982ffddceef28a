// A tiny deterministic CPU ray caster that makes the multi-layer render graphs/assets/scene.exr:
// the input of the render-mix example (nodes/rendermix/RenderMix.cpp), which composites renderings of a
// scene by the distance of each pixel's world position to key points.
//
// Scene: six analytic spheres (matte, glossy, mirror materials) on a checkered ground plane y = 0,
// one directional light with hard shadows plus a constant ambient term, a pinhole camera, a sky
// gradient behind. World space is right-handed, y up, units are "metres"; the camera sits at
// (0, 1.8, 7) looking at (0, 0.6, 0).
//
// Layers (OpenEXR, half, zip; OIIO "layer.channel" names, so `read` with
// channels="diffuse.R,diffuse.G,diffuse.B" picks a layer):
//   beauty.R/G/B/A  the shaded image: albedo·(ambient + light·max(N·L,0)·shadow) + Blinn-Phong
//                   specular·shadow, mirror spheres mix in one reflected ray. Sky pixels hold the
//                   sky gradient. A = 1 everywhere. Supersampled 4×4 (regular grid).
//   diffuse.R/G/B   the direct diffuse term alone: albedo·light·max(N·L,0)·shadow (no ambient,
//                   specular or reflection; the "material" look). 0 on the sky. Supersampled 4×4
//                   like beauty.
//   N.X/Y/Z         world-space unit normal of the centre sample; 0 on the sky.
//   P.X/Y/Z         world-space position of the centre sample. On the sky: the point of the
//                   centre ray at camera depth kFar (1000), i.e. "very far away".
//   Z               camera depth of the centre sample: (P − eye)·forward (not the ray length);
//                   kFar on the sky.
//   motion.X/Y      screen-space motion of the centre sample's surface point over one frame, in
//                   pixels, x rightwards and y up (Nuke's, Arnold's and RenderMan's convention):
//                   projection of (P + velocity) minus projection of P. Five spheres move (each at
//                   its own velocity in metres per frame); the ground, the purple sphere, the
//                   camera and the sky stand still (0). For vector_blur.
// Everything is computed with plain double arithmetic, no randomness: the file is reproducible
// (tests/RenderMixTest.cpp regenerates it and compares with the committed asset).
#pragma once

#include <string>
#include <vector>

namespace gouache::scene {

constexpr int kWidth = 256;
constexpr int kHeight = 160;
constexpr double kFar = 1000.0;

struct SceneLayers {
    int width = 0;
    int height = 0;
    std::vector<std::string> channels;  // beauty.R ... Z, in the order of `data`
    std::vector<float> data;            // width·height·channels.size(), interleaved, row 0 = top
};

// Renders the scene at the given size (the camera's vertical field of view is fixed; the aspect
// follows the size).
SceneLayers renderScene(int width = kWidth, int height = kHeight);

// Renders and writes an EXR (half, zip). Returns "" on success, else the problem.
std::string writeSceneExr(const std::string& path, int width = kWidth, int height = kHeight);

}  // namespace gouache::scene
