// The GPU side of blur's box3, recursive and pyramid algorithms (maths and GLSL: Gauss.h).
// Scratch and compute work covers the whole frame (a region of interest, where the evaluator
// sets one, only scissors passes into the node's output).
#pragma once

#include <string>

#include "graph/NodeType.h"
#include "nodes/filter/Gauss.h"

namespace gouache::filter {

inline const char* imageFormatQualifier(gpu::Format f) { return f == gpu::Format::RGBA16F ? "rgba16f" : "rgba32f"; }

inline std::string computeDefines(int axis, Boundary b, gpu::Format out) {
    return "#define AXIS " + std::to_string(axis) + "\n#define BOUNDARY " + std::to_string(int(b)) +
           "\n#define OUT_FORMAT " + imageFormatQualifier(out) + "\n" + kMapIndexGlsl;
}

inline std::array<int, 3> lineGroups(int lines) { return {(lines + 63) / 64, 1, 1}; }

// box3 on both axes: two dispatches through two padded RGBA32F scratch textures. An axis with
// σ 0 gets three width-1 boxes (a copy) so the two dispatches stay the same.
inline Status box3Passes(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, double sigmaX, double sigmaY,
                         Boundary b) {
    const Box3 bx = box3Widths(sigmaX), by = box3Widths(sigmaY);
    const Size s = to.size;
    const int px = bx.padding(), py = by.padding();
    Size padded{s.width + 2 * px, s.height + 2 * py};
    auto ta = c.scratch(padded, gpu::Format::RGBA32F);
    if (!ta.ok()) return ta.error();
    auto tb = c.scratch(padded, gpu::Format::RGBA32F);
    if (!tb.ok()) return tb.error();
    for (int axis = 0; axis < 2; ++axis) {
        const Box3& bb = axis == 0 ? bx : by;
        gpu::ComputeDesc d;
        d.label = axis == 0 ? "box3-horizontal" : "box3-vertical";
        d.computeSource = computeDefines(axis, b, to.format) + kBox3Glsl;
        d.images = {{"u_a", *ta, gpu::ImageBinding::Access::ReadWrite},
                    {"u_b", *tb, gpu::ImageBinding::Access::ReadWrite}};
        if (axis == 0) d.samplers = {{"u_src", from}};
        else d.images.push_back({"u_dst", to, gpu::ImageBinding::Access::Write});
        const int lines = axis == 0 ? s.height : s.width;
        d.uniforms = {gpu::Uniform::integer("u_n", axis == 0 ? s.width : s.height),
                      gpu::Uniform::integer("u_lines", lines),
                      gpu::Uniform::integer("u_padX", px),
                      gpu::Uniform::integer("u_padY", py),
                      gpu::Uniform::integer("u_r0", bb.radius[0]),
                      gpu::Uniform::integer("u_r1", bb.radius[1]),
                      gpu::Uniform::integer("u_r2", bb.radius[2])};
        d.groups = lineGroups(lines);
        GOUACHE_TRY(c.runCompute(std::move(d)));
    }
    return {};
}

// recursive on both axes: two dispatches through one RGBA32F scratch (W×H). An axis with σ 0
// runs the identity filter (B = 1, a = 0) so the dispatches stay the same.
inline Status recursivePasses(NodeGpuContext& c, gpu::TextureRef from, gpu::TextureRef to, double sigmaX, double sigmaY,
                              Boundary b) {
    const Size s = to.size;
    auto ta = c.scratch(s, gpu::Format::RGBA32F);
    if (!ta.ok()) return ta.error();
    for (int axis = 0; axis < 2; ++axis) {
        const double sigma = axis == 0 ? sigmaX : sigmaY;
        Recursive r;  // identity
        r.M = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        if (sigma > 0) r = recursiveCoefficients(sigma);
        // Column-major for GLSL: column c, row k holds M[k][c].
        std::array<double, 9> cm{};
        for (int k = 0; k < 3; ++k)
            for (int col = 0; col < 3; ++col) cm[col * 3 + k] = r.M[k * 3 + col];
        gpu::ComputeDesc d;
        d.label = axis == 0 ? "recursive-horizontal" : "recursive-vertical";
        d.computeSource = computeDefines(axis, b, to.format) + kRecursiveGlsl;
        d.images = {{"u_a", *ta, gpu::ImageBinding::Access::ReadWrite}};
        if (axis == 0) d.samplers = {{"u_src", from}};
        else d.images.push_back({"u_dst", to, gpu::ImageBinding::Access::Write});
        const int lines = axis == 0 ? s.height : s.width;
        d.uniforms = {gpu::Uniform::integer("u_n", axis == 0 ? s.width : s.height),
                      gpu::Uniform::integer("u_lines", lines),
                      gpu::Uniform::scalar("u_B", r.B),
                      gpu::Uniform::vec3("u_coef", r.a1, r.a2, r.a3),
                      gpu::Uniform::mat3("u_M", cm),
                      gpu::Uniform::integer("u_warmup", r.warmup)};
        d.groups = lineGroups(lines);
        GOUACHE_TRY(c.runCompute(std::move(d)));
    }
    return {};
}

}  // namespace gouache::filter
