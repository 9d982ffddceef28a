// Two readers of one file (a native codec and the OpenImageIO module it replaces) agree: the
// same part 0 (channels, types, size, alpha, straight or not) and the same values, bit for bit, in
// float and double, as bytes where the part is 8-bit, and for a channel span that does not start
// at 0. Used by the PNG and JPEG codec tests, with opensAndReadsWhole for their damaged files and
// expectRowsAsTheWhole for the rows a tile reads.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "core/ImageFile.h"

namespace gouache::test {

// Opens `file` with `codec` and reads part 0 whole as floats: false, with `error` set, where
// either step fails (a damaged file must fail one of them, and say why).
inline bool opensAndReadsWhole(imagefile::ImageCodec& codec, const std::string& file, std::string& error) {
    auto r = codec.open(file, error);
    if (!r) return false;
    const auto& p = r->parts().at(0);
    std::vector<float> px(std::size_t(p.width) * std::size_t(p.height) * p.channels.size());
    if (r->read(0, 0, int(p.channels.size()), imagefile::PixelType::Float, px.data())) return true;
    error = r->error();
    return false;
}

inline void expectReadsAlike(imagefile::ImageReader& ours, imagefile::ImageReader& theirs) {
    using imagefile::PixelType;
    const auto& a = ours.parts().at(0);
    const auto& b = theirs.parts().at(0);
    EXPECT_EQ(a.channels, b.channels);
    EXPECT_EQ(a.channelTypes, b.channelTypes);
    EXPECT_EQ(a.width, b.width);
    EXPECT_EQ(a.height, b.height);
    EXPECT_EQ(a.alpha, b.alpha);
    EXPECT_EQ(a.unassociated, b.unassociated);
    if (a.channels != b.channels || a.width != b.width || a.height != b.height) return;
    const int n = int(a.channels.size());
    const std::size_t values = std::size_t(a.width) * std::size_t(a.height) * std::size_t(n);
    auto same = [&](PixelType as, int begin, auto sample, const char* what) {
        std::vector<decltype(sample)> x(values), y(values);
        ASSERT_TRUE(ours.read(0, begin, n, as, x.data())) << what << ": " << ours.error();
        ASSERT_TRUE(theirs.read(0, begin, n, as, y.data())) << what << ": " << theirs.error();
        x.resize(values / std::size_t(n) * std::size_t(n - begin)), y.resize(x.size());
        std::size_t differ = 0;
        for (std::size_t i = 0; i < x.size(); ++i) differ += !(x[i] == y[i]);
        EXPECT_EQ(differ, 0u) << what;
    };
    same(PixelType::Float, 0, 0.0f, "float");
    same(PixelType::Double, 0, 0.0, "double");
    if (a.type == PixelType::UInt8) same(PixelType::UInt8, 0, (unsigned char)0, "bytes");
    if (n > 1) same(PixelType::Float, 1, 0.0f, "a channel span from 1");
}

// A reader that reads rows only in order (PNG, JPEG: core/RowWindow.h) asked for rows as tiles
// ask (the same band for each tile of a row of tiles, the next band overlapping it by a halo, a
// band above the kept rows, a span of channels not starting at 0), then for the whole image: every
// row the values of the whole read of a fresh reader. `interlaced`: readRows declines (false, no
// error), and the whole read still works.
inline void expectRowsAsTheWhole(imagefile::ImageCodec& codec, const std::string& file, bool interlaced = false) {
    std::string error;
    auto whole = codec.open(file, error), rows = codec.open(file, error);
    ASSERT_TRUE(whole && rows) << error;
    const auto& p = whole->parts().at(0);
    const int n = int(p.channels.size()), h = p.height, w = p.width;
    std::vector<float> all(std::size_t(w) * std::size_t(h) * std::size_t(n));
    ASSERT_TRUE(whole->read(0, 0, n, imagefile::PixelType::Float, all.data())) << whole->error();
    const std::vector<std::pair<int, int>> asks = {{0, 9},  {0, 9}, {5, 17}, {5, 17},    {6, 12},
                                                   {15, h}, {2, 6}, {0, 1},  {h - 1, h}, {0, h}};
    for (const auto& [y0, y1] : asks)
        for (int begin : {0, n > 1 ? 1 : 0}) {
            const int span = n - begin;
            std::vector<float> band(std::size_t(w) * std::size_t(y1 - y0) * std::size_t(span));
            const bool read = rows->readRows(0, begin, n, y0, y1, band.data());
            if (interlaced) {
                EXPECT_FALSE(read) << file;
                EXPECT_EQ(rows->error(), "") << file << ": declines without an error";
                continue;
            }
            ASSERT_TRUE(read) << file << " rows " << y0 << "-" << y1 << ": " << rows->error();
            for (int y = y0; y < y1; ++y)
                for (int x = 0; x < w; ++x)
                    for (int c = begin; c < n; ++c)
                        ASSERT_EQ(
                            band[(std::size_t(y - y0) * std::size_t(w) + std::size_t(x)) * std::size_t(span) +
                                 std::size_t(c - begin)],
                            all[(std::size_t(y) * std::size_t(w) + std::size_t(x)) * std::size_t(n) + std::size_t(c)])
                            << file << " row " << y << " x " << x << " channel " << c;
        }
    std::vector<float> again(all.size());
    ASSERT_TRUE(rows->read(0, 0, n, imagefile::PixelType::Float, again.data())) << rows->error();
    EXPECT_EQ(again, all) << file << ": the whole read after rows";
    std::vector<float> one(std::size_t(w) * std::size_t(n));
    if (!interlaced) {
        ASSERT_TRUE(rows->readRows(0, 0, n, h - 1, h, one.data())) << "rows after the whole read";
        EXPECT_TRUE(std::equal(one.begin(), one.end(), all.end() - std::ptrdiff_t(one.size())));
    }
    EXPECT_FALSE(rows->readRows(0, 0, n, 5, 5, one.data())) << "an empty range is refused";
    EXPECT_FALSE(rows->readRows(0, 0, n, 0, h + 1, one.data())) << "rows past the end are refused";
}

}  // namespace gouache::test
