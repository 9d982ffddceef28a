#include "nodes/imageio/SrgbToBytes.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/ColorMath.h"

namespace gouache::imageio {

namespace {
std::uint64_t bitsOf(double d) {
    std::uint64_t b;
    std::memcpy(&b, &d, sizeof b);
    return b;
}
double fromBits(std::uint64_t b) {
    double d;
    std::memcpy(&d, &b, sizeof d);
    return d;
}
}  // namespace

// The byte an 8-bit sRGB file stores for linear value s: srgbEncode in double, rounded to float,
// then as every codec stores floats (scaled by 255, rounded half away from zero, clamped).
int SrgbToBytes::stored(double s) {
    const float f = float(srgbEncode(s));
    if (!(f == f)) return 0;
    float x = f * 255.0f;
    x += x < 0 ? -0.5f : 0.5f;
    return int(std::clamp(x, 0.0f, 255.0f));
}

SrgbToBytes::SrgbToBytes() {
    // The lowest s that stores k or more, by bisection down to adjacent doubles, for k = 1..255.
    for (int k = 1; k <= 255; ++k) {
        double lo = -1.0, hi = 2.0;  // stored(lo) < k <= stored(hi)
        for (;;) {
            const double mid = lo + (hi - lo) / 2;
            if (mid <= lo || mid >= hi) break;
            (stored(mid) >= k ? hi : lo) = mid;
        }
        thresholds_[std::size_t(k - 1)] = hi;
    }
    // Positive doubles order as their bits: bucket i spans bits [(first + i) << shift, (first + i + 1) << shift).
    constexpr int shift = 52 - kBucketBits;
    firstBucketBits_ = bitsOf(std::ldexp(1.0, -kBinades)) >> shift;
    const std::size_t count = std::size_t(kBinades) << kBucketBits;
    buckets_.resize(count);
    for (std::size_t i = 0; i < count; ++i) {
        const double start = fromBits((firstBucketBits_ + i) << shift), end = fromBits((firstBucketBits_ + i + 1) << shift);
        const auto first = std::upper_bound(thresholds_.begin(), thresholds_.end(), start);
        const auto last = std::lower_bound(thresholds_.begin(), thresholds_.end(), end);
        Bucket& b = buckets_[i];
        b.low = int(first - thresholds_.begin());
        b.threshold = first < last ? *first : std::numeric_limits<double>::infinity();
        // A byte is wider than a bucket everywhere on the curve, so one threshold at most; were
        // there more, the bucket would search them all (NaN marks it).
        if (last - first > 1) b.threshold = std::numeric_limits<double>::quiet_NaN();
    }
}

int SrgbToBytes::searched(double s) const {
    return int(std::upper_bound(thresholds_.begin(), thresholds_.end(), s) - thresholds_.begin());
}

}  // namespace gouache::imageio
