// Two readers of one file (a native codec and the OpenImageIO module it replaces) agree: the
// same part 0 (channels, types, size, alpha, straight or not) and the same values, bit for bit, in
// float and double, as bytes where the part is 8-bit, and for a channel span that does not start
// at 0. Used by the PNG and JPEG codec tests, with opensAndReadsWhole for their damaged files.
#pragma once

#include <gtest/gtest.h>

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

}  // namespace gouache::test
