// IEEE binary16 ("half") pixels as their 16-bit patterns, converted a row at a time. The results
// are Imath's bit for bit (round to nearest even, denormals kept); with F16C (checked at run time)
// eight at a time, NaNs excepted, whose payloads F16C and Imath shorten differently: a row with a
// NaN goes through Imath.
#pragma once

#include <cstddef>
#include <cstdint>

namespace gouache {

void floatsToHalves(const float* src, std::uint16_t* dst, std::size_t n);
void halvesToFloats(const std::uint16_t* src, float* dst, std::size_t n);

}  // namespace gouache
