// The input blur's algorithms are measured on (tests/BlurAlgorithmsTest.cpp and
// bench/blur_bench.cpp): hard edges at several scales, where approximate Gaussians err most, plus
// pixel noise. Premultiplied RGBA in [0, 1]:
//   r: a checkerboard of 8-px cells (0 / 1)          g: stripes of widths 1..6 px (0 / 1)
//   b: hashed per-pixel noise                         a: 1, 0.5 in a centred square, 0 in a corner
// (colour scaled by alpha, so it stays a valid premultiplied picture).
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/Image.h"
#include "gpu/Backend.h"
#include "graph/NodeType.h"

namespace gouache::test {

inline ImageF blurTestImage(Size size) {
    ImageF img(size.width, size.height);
    for (int y = 0; y < size.height; ++y)
        for (int x = 0; x < size.width; ++x) {
            std::uint32_t h = std::uint32_t(x) * 374761393u + std::uint32_t(y) * 668265263u;
            h = (h ^ (h >> 13)) * 1274126177u;
            h ^= h >> 16;
            int stripe = 0, pos = x, w = 1;
            while (pos >= w) pos -= w, w = w % 6 + 1, ++stripe;
            float r = float(((x / 8) + (y / 8)) % 2);
            float g = float(stripe % 2);
            float b = float(h & 0xffff) / 65535.0f;
            bool inSquare =
                x > size.width / 4 && x < 3 * size.width / 4 && y > size.height / 4 && y < 3 * size.height / 4;
            bool inCorner = x < size.width / 8 && y < size.height / 8;
            float a = inCorner ? 0.0f : inSquare ? 0.5f : 1.0f;
            float* p = img.at(x, y);
            p[0] = r * a, p[1] = g * a, p[2] = b * a, p[3] = a;
        }
    return img;
}

// Runs one `blur` (of `registry`) on `in` in working format `format` with these params, straight
// through its gpu() (no graph, so any input picture will do). The input is rounded to the format
// on upload, as a graph's would be.
inline Result<ImageF> runBlurNode(const NodeRegistry& registry, gpu::Backend& backend, const ImageF& in,
                                  gpu::Format format, const ParamSet::Explicit& params) {
    const NodeType* t = registry.find("blur");
    if (!t) return Error(ErrorKind::Internal, "no blur node type");
    GraphSettings settings;
    settings.format = format;
    settings.size = in.size();
    auto src = backend.acquireTexture(in.size(), format);
    if (!src.ok()) return src.error();
    auto dst = backend.acquireTexture(in.size(), format);
    if (!dst.ok()) return dst.error();
    Status st = backend.upload(*src, in);
    if (st.ok()) {
        ParamSet ps(*t, params);
        NodeGpuContext ctx("blur", ps, {*src}, {*dst}, backend, settings, "");
        st = t->gpu(ctx);
    }
    Result<ImageF> out = st.ok() ? backend.download(*dst) : Result<ImageF>(st.error());
    backend.releaseTexture(*src);
    backend.releaseTexture(*dst);
    return out;
}

}  // namespace gouache::test
