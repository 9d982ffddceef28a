// PNG files written with libpng itself, of any layout (tests/PngCodecTest.cpp reads every one;
// tests/TiledRenderTest.cpp reads an interlaced one in tiles).
#pragma once

#include <png.h>

#include <csetjmp>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace gouache::test {

// A PNG written with libpng itself, any layout: `colour` a PNG_COLOR_TYPE_*, `depth` its bits;
// samples are random at that depth (palette indices for palette files).
struct Layout {
    const char* name;
    int colour, depth;
    bool interlaced = false, trns = false;
};

inline bool writeLibpng(const std::string& file, const Layout& l, int w, int h, unsigned seed) {
    std::FILE* f = std::fopen(file.c_str(), "wb");
    if (!f) return false;
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
    png_infop info = png_create_info_struct(png);
    const int channels = l.colour == PNG_COLOR_TYPE_GRAY         ? 1
                         : l.colour == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
                         : l.colour == PNG_COLOR_TYPE_RGB        ? 3
                         : l.colour == PNG_COLOR_TYPE_RGB_ALPHA  ? 4
                                                                 : 1;
    const std::size_t rowBytes = (std::size_t(w) * std::size_t(channels) * std::size_t(l.depth) + 7) / 8;
    std::vector<unsigned char> data(rowBytes * std::size_t(h));
    std::mt19937 rng(seed);
    for (auto& b : data) b = (unsigned char)(rng() & 0xff);
    std::vector<png_bytep> rows(static_cast<std::size_t>(h));
    for (int y = 0; y < h; ++y) rows[std::size_t(y)] = data.data() + std::size_t(y) * rowBytes;
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        std::fclose(f);
        return false;
    }
    png_init_io(png, f);
    png_set_IHDR(png, info, png_uint_32(w), png_uint_32(h), l.depth, l.colour,
                 l.interlaced ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    png_color palette[256];
    png_byte alphas[256];
    png_color_16 key{};
    if (l.colour == PNG_COLOR_TYPE_PALETTE) {
        for (int i = 0; i < 256; ++i) {
            palette[i] = {png_byte(rng()), png_byte(rng()), png_byte(rng())};
            alphas[i] = png_byte(rng());
        }
        png_set_PLTE(png, info, palette, 1 << l.depth);
        if (l.trns) png_set_tRNS(png, info, alphas, 1 << l.depth, nullptr);
    } else if (l.trns) {
        key.gray = key.red = 3, key.green = 5, key.blue = 7;  // the colour taken as transparent
        png_set_tRNS(png, info, nullptr, 0, &key);
    }
    png_text t{};
    t.compression = PNG_TEXT_COMPRESSION_NONE;
    t.key = const_cast<char*>("Software");
    t.text = const_cast<char*>("a test");
    png_set_text(png, info, &t, 1);
    png_write_info(png, info);
    png_write_image(png, rows.data());
    png_write_end(png, info);
    png_destroy_write_struct(&png, &info);
    return std::fclose(f) == 0;
}

}  // namespace gouache::test
