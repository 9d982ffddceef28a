// CPU-side RGBA images. Row 0 is the top of the picture everywhere in Gouache (files, textures,
// shaders), so nothing is ever flipped. Pixels are premultiplied RGBA unless a node says otherwise.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/PixelAllocator.h"

namespace gouache {

struct Size {
    int width = 0;
    int height = 0;
    bool empty() const { return width <= 0 || height <= 0; }
    bool operator==(const Size&) const = default;
};

template <class T>
struct Image {
    int width = 0;
    int height = 0;
    std::vector<T, PixelAllocator<T>> pixels;  // width * height * 4, interleaved RGBA

    Image() = default;
    Image(int w, int h, T fill = T(0)) : width(w), height(h), pixels(std::size_t(w) * h * 4, fill) {}
    // Pixels left uninitialised, for a buffer that is about to be overwritten whole (a readback).
    struct NoInit {};
    Image(int w, int h, NoInit) : width(w), height(h) { pixels.resize(std::size_t(w) * h * 4); }

    Size size() const { return {width, height}; }
    std::size_t index(int x, int y) const { return (std::size_t(y) * width + x) * 4; }
    T* at(int x, int y) { return &pixels[index(x, y)]; }
    const T* at(int x, int y) const { return &pixels[index(x, y)]; }

    template <class U>
    Image<U> cast() const {
        Image<U> out;
        out.width = width;
        out.height = height;
        out.pixels.assign(pixels.begin(), pixels.end());
        return out;
    }
};

using ImageF = Image<float>;          // what the GPU hands back
using ImageD = Image<double>;         // the fp64 CPU reference works in these
using ImageU8 = Image<std::uint8_t>;  // 8-bit samples as a file stores them
using ImageH = Image<std::uint16_t>;  // half floats as their IEEE binary16 bit patterns (core/HalfFloat.h)

}  // namespace gouache
