#include "nodes/imageio/SrgbToBytes.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define GOUACHE_SRGB_AVX2 1
#endif

#include "core/ColorMath.h"
#include "core/ImageFile.h"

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
        const double start = fromBits((firstBucketBits_ + i) << shift),
                     end = fromBits((firstBucketBits_ + i + 1) << shift);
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

void SrgbToBytes::straightRgbaPixel(const float* in, std::uint8_t* out) const {
    const float a = in[3];
    // a = 0 (or below) stores black; NaN alpha divides to NaN, which stores 0; a = 1 divides exactly.
    const double da = a > 0.0f || a != a ? double(a) : std::numeric_limits<double>::infinity();
    for (int c = 0; c < 3; ++c) out[c] = std::uint8_t(byteOf(double(in[c]) / da));
    out[3] = imagefile::storedInteger<std::uint8_t>(a);
}

void SrgbToBytes::straightRgbaRow(const float* in, std::uint8_t* out, int pixels) const {
    int done = 0;
#ifdef GOUACHE_SRGB_AVX2
    static const bool avx2 = __builtin_cpu_supports("avx2");
    if (avx2) done = straightRgbaRowAvx2(in, out, pixels);
#endif
    for (int x = done; x < pixels; ++x) straightRgbaPixel(in + std::size_t(x) * 4, out + std::size_t(x) * 4);
}

#ifdef GOUACHE_SRGB_AVX2
// Four pixels a step: the divisions in double lanes (the IEEE quotient, as divsd gives), the
// bucket and its threshold gathered, the same comparisons as byteOf. A bucket with more than one
// threshold (none on the sRGB curve, but the table allows it) sends its four pixels to
// straightRgbaPixel.
__attribute__((target("avx2"))) int SrgbToBytes::straightRgbaRowAvx2(const float* in, std::uint8_t* out,
                                                                     int pixels) const {
    const __m256d smallest = _mm256_set1_pd(kSmallest), one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
    const __m256d infinity = _mm256_set1_pd(std::numeric_limits<double>::infinity());
    const __m256i first = _mm256_set1_epi64x(std::int64_t(firstBucketBits_));
    const double* thresholds = &buckets_[0].threshold;
    const int* lows = &buckets_[0].low;
    static_assert(sizeof(Bucket) == 16, "gathers step 2 doubles / 4 ints a bucket");
    int x = 0;
    for (; x + 4 <= pixels; x += 4) {
        const float* p = in + std::size_t(x) * 4;
        // Pixels as columns: c[0..3] hold R, G, B, A of the four pixels.
        __m128 r0 = _mm_loadu_ps(p), r1 = _mm_loadu_ps(p + 4), r2 = _mm_loadu_ps(p + 8), r3 = _mm_loadu_ps(p + 12);
        _MM_TRANSPOSE4_PS(r0, r1, r2, r3);
        const __m256d a = _mm256_cvtps_pd(r3);
        // da = a where a > 0 or a is NaN, else +inf (a colour over +inf is 0, which stores 0).
        const __m256d keep = _mm256_or_pd(_mm256_cmp_pd(a, zero, _CMP_GT_OQ), _mm256_cmp_pd(a, a, _CMP_UNORD_Q));
        const __m256d da = _mm256_blendv_pd(infinity, a, keep);
        const __m128 cols[3] = {r0, r1, r2};
        alignas(16) std::int32_t bytes[3][4];
        bool searchedBucket = false;
        for (int c = 0; c < 3; ++c) {
            const __m256d s = _mm256_div_pd(_mm256_cvtps_pd(cols[c]), da);
            const __m256d inRange =
                _mm256_and_pd(_mm256_cmp_pd(s, smallest, _CMP_GE_OQ), _mm256_cmp_pd(s, one, _CMP_LT_OQ));
            const __m256d top = _mm256_cmp_pd(s, one, _CMP_GE_OQ);
            __m256i bucket = _mm256_sub_epi64(_mm256_srli_epi64(_mm256_castpd_si256(s), 52 - kBucketBits), first);
            bucket = _mm256_and_si256(bucket, _mm256_castpd_si256(inRange));  // 0 where not looked up
            const __m256d threshold = _mm256_i64gather_pd(thresholds, _mm256_slli_epi64(bucket, 1), 8);
            const __m128i low = _mm256_i64gather_epi32(lows, _mm256_slli_epi64(bucket, 2), 4);
            if (_mm256_movemask_pd(_mm256_and_pd(_mm256_cmp_pd(threshold, threshold, _CMP_UNORD_Q), inRange)))
                searchedBucket = true;
            // low + (s >= threshold): a true compare is all ones (−1) in each 64-bit lane.
            const __m256d above = _mm256_cmp_pd(s, threshold, _CMP_GE_OQ);
            const __m128i aboveLanes = _mm256_castsi256_si128(
                _mm256_permutevar8x32_epi32(_mm256_castpd_si256(above), _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6)));
            __m128i byte = _mm_sub_epi32(low, aboveLanes);
            const __m128i inLanes = _mm256_castsi256_si128(
                _mm256_permutevar8x32_epi32(_mm256_castpd_si256(inRange), _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6)));
            const __m128i topLanes = _mm256_castsi256_si128(
                _mm256_permutevar8x32_epi32(_mm256_castpd_si256(top), _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6)));
            byte = _mm_and_si128(byte, inLanes);                                      // 0 below range, NaN
            byte = _mm_or_si128(byte, _mm_and_si128(topLanes, _mm_set1_epi32(255)));  // 255 from 1 up
            _mm_store_si128(reinterpret_cast<__m128i*>(bytes[c]), byte);
        }
        std::uint8_t* o = out + std::size_t(x) * 4;
        if (searchedBucket) {
            for (int i = 0; i < 4; ++i) straightRgbaPixel(p + i * 4, o + i * 4);
            continue;
        }
        alignas(16) float alphas[4];
        _mm_store_ps(alphas, r3);
        for (int i = 0; i < 4; ++i) {
            o[i * 4 + 0] = std::uint8_t(bytes[0][i]);
            o[i * 4 + 1] = std::uint8_t(bytes[1][i]);
            o[i * 4 + 2] = std::uint8_t(bytes[2][i]);
            o[i * 4 + 3] = imagefile::storedInteger<std::uint8_t>(alphas[i]);
        }
    }
    return x;
}
#endif

int SrgbToBytes::searched(double s) const {
    return int(std::upper_bound(thresholds_.begin(), thresholds_.end(), s) - thresholds_.begin());
}

}  // namespace gouache::imageio
