// 8-bit sRGB output without a pow per sample (the write node's straight and alpha-less files).
#pragma once

#include <array>
#include <cstdint>
#include <cstring>
#include <vector>

namespace gouache::imageio {

// Linear values into the bytes of an 8-bit sRGB file, exactly as srgbEncode and the codecs'
// rounding store them (stored()), without a pow per sample. The byte never decreases as the value
// grows, so 255 thresholds decide it; a table over the top bits of the value's double (16
// binades below 1, 1024 buckets each, at most one threshold in a bucket) finds the byte with
// one comparison. encode(s) gives the byte's own k/255, which every codec stores as k.
class SrgbToBytes {
public:
    SrgbToBytes();
    double encode(double s) const { return double(float(byteOf(s)) / 255.0f); }
    int byteOf(double s) const { return lookup()(s); }
    // byteOf over raw pointers, for inner loops: a copy held in registers, so that stores through
    // an 8-bit output pointer (which may alias anything) do not reload the table's fields.
    struct Lookup {
        const void* buckets;
        std::uint64_t firstBucketBits;
        const SrgbToBytes* owner;
        int operator()(double s) const {
            if (!(s >= kSmallest)) return 0;  // NaN, negatives and tiny values store 0 (as stored() does)
            if (s >= 1.0) return 255;
            std::uint64_t bits;
            std::memcpy(&bits, &s, sizeof bits);
            const Bucket& b = static_cast<const Bucket*>(buckets)[(bits >> (52 - kBucketBits)) - firstBucketBits];
            if (b.threshold != b.threshold) return owner->searched(s);  // more than one threshold in the bucket
            return b.low + (s >= b.threshold);
        }
    };
    Lookup lookup() const { return {buckets_.data(), firstBucketBits_, this}; }

    // A row of premultiplied linear RGBA floats into the bytes of a straight 8-bit sRGB RGBA file:
    // colour byteOf(c / a) (0 where a is 0 or negative; a NaN alpha gives NaN, stored 0), alpha
    // as the codecs round it (imagefile::storedInteger). Four pixels at a time where the CPU has
    // AVX2 (the same IEEE division and comparisons, so the same bytes), one at a time otherwise.
    void straightRgbaRow(const float* in, std::uint8_t* out, int pixels) const;
    // One pixel of the same (the reference for the row, and its tail).
    void straightRgbaPixel(const float* in, std::uint8_t* out) const;
    static int stored(double s);  // the chain itself: srgbEncode, float, ×255, rounded, clamped

private:
    static constexpr int kBinades = 16, kBucketBits = 10;
    static constexpr double kSmallest = 1.0 / 65536.0;  // 2^-kBinades
    static_assert(kBinades == 16, "kSmallest is 2^-kBinades");
    int searched(double s) const;
    int straightRgbaRowAvx2(const float* in, std::uint8_t* out, int pixels) const;  // pixels done
    std::array<double, 255> thresholds_{};  // [k − 1]: the lowest value stored as k or more
    struct Bucket {
        double threshold;  // the one threshold inside the bucket, else +inf
        int low;           // the byte at the bucket's start
    };
    std::vector<Bucket> buckets_;
    std::uint64_t firstBucketBits_ = 0;  // the bits of 2^-16 >> (52 − kBucketBits)
};

}  // namespace gouache::imageio
