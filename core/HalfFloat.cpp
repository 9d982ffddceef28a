// Half <-> float rows (core/HalfFloat.h): F16C where the CPU has it, Imath otherwise.
#include "core/HalfFloat.h"

#include <Imath/half.h>
#include <cpuid.h>
#include <immintrin.h>

namespace gouache {

static __attribute__((target("avx,f16c"))) bool floatsToHalvesF16c(const float* src, std::uint16_t* dst,
                                                                   std::size_t n) {
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        const __m256 v = _mm256_loadu_ps(src + i);
        if (_mm256_movemask_ps(_mm256_cmp_ps(v, v, _CMP_UNORD_Q))) return false;
        _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + i), _mm256_cvtps_ph(v, _MM_FROUND_TO_NEAREST_INT));
    }
    for (; i < n; ++i) dst[i] = Imath::half(src[i]).bits();
    return true;
}
static __attribute__((target("avx,f16c"))) void halvesToFloatsF16c(const std::uint16_t* src, float* dst,
                                                                   std::size_t n) {
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8)
        _mm256_storeu_ps(dst + i, _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i))));
    for (; i < n; ++i) {
        Imath::half h;
        h.setBits(src[i]);
        dst[i] = float(h);
    }
}
static bool hasF16c() {
    // CPUID leaf 1, ECX bit 29 (clang's __builtin_cpu_supports knows no "f16c").
    static const bool yes = [] {
        unsigned a = 0, b = 0, c = 0, d = 0;
        return __builtin_cpu_supports("avx") && __get_cpuid(1, &a, &b, &c, &d) && (c & (1u << 29)) != 0;
    }();
    return yes;
}
void floatsToHalves(const float* src, std::uint16_t* dst, std::size_t n) {
    if (hasF16c() && floatsToHalvesF16c(src, dst, n)) return;
    for (std::size_t i = 0; i < n; ++i) dst[i] = Imath::half(src[i]).bits();
}
void halvesToFloats(const std::uint16_t* src, float* dst, std::size_t n) {
    if (hasF16c()) return halvesToFloatsF16c(src, dst, n);
    for (std::size_t i = 0; i < n; ++i) {
        Imath::half h;
        h.setBits(src[i]);
        dst[i] = float(h);
    }
}

}  // namespace gouache
