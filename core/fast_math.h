// Internal: elementwise functions written so that loops over them vectorise. Not installed.
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <complex>
#include <cstdint>
#include <limits>
#include <type_traits>

namespace cvgnn::core::detail {

// tanh for float: the rational approximation behind Eigen's vectorised tanh (accurate to a few
// ulp), written out so the compiler can vectorise the calling loop. libm's tanhf is a call per
// element and dominated the activation-heavy parts of a training step.
inline float fast_tanh(float a) {
  const float x = std::clamp(a, -7.90531110763549805f, 7.90531110763549805f);
  const float x2 = x * x;
  float p = x2 * -2.76076847742355e-16f + 2.00018790482477e-13f;
  p = x2 * p + -8.60467152213735e-11f;
  p = x2 * p + 5.12229709037114e-08f;
  p = x2 * p + 1.48572235717979e-05f;
  p = x2 * p + 6.37261928875436e-04f;
  p = x2 * p + 4.89352455891786e-03f;
  p = x * p;
  float q = x2 * 1.19825839466702e-06f + 1.18534705686654e-04f;
  q = x2 * q + 2.26843463243900e-03f;
  q = x2 * q + 4.89352518554385e-03f;
  return std::abs(a) < 0.0004f ? a : p / q;
}

// tanh of a real number in the precision of T (double keeps std::tanh's accuracy).
template <class T>
inline T real_tanh(T x) {
  if constexpr (std::is_same_v<T, float>)
    return fast_tanh(x);
  else
    return std::tanh(x);
}

// exp for float: Cephes' expf (Cody-Waite reduction x = n ln2 + r, |r| <= ln2 / 2, a degree-6
// polynomial for exp(r), then 2^n as two exact powers of two from exponent bits, so that n from
// -150 to 128 needs no special case), accurate to ~1 ulp and branch-free so the calling loop
// vectorises (libm's expf is a call per element, a visible cost in the fused activations and the
// attention softmax). Below -104 it gives 0, above 88.73 +inf; NaN stays NaN.
inline float fast_exp(float x) {
  // Clamped with comparisons that send NaN to the lower bound, so the integer conversion below
  // is always defined; NaN is restored at the end.
  float xc = x > -104.0f ? x : -104.0f;
  xc = xc < 88.7228394f ? xc : 88.7228394f;
  // n = round(x / ln2) by adding and subtracting 1.5 * 2^23 (rounds to nearest in the FPU;
  // floor and float(int(.)) keep GCC from vectorising the loop).
  constexpr float kRound = 12582912.0f;
  const float n = (xc * 1.44269504088896341f + kRound) - kRound;
  const int32_t k = static_cast<int32_t>(n);
  float r = xc - n * 0.693359375f;
  r = r - n * -2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float y = p * (r * r) + r + 1.0f;
  const int32_t half = k / 2;
  const float lo = std::bit_cast<float>((half + 127) << 23);
  const float hi = std::bit_cast<float>((k - half + 127) << 23);
  float result = (y * lo) * hi;
  result = x > 88.7228394f ? std::numeric_limits<float>::infinity() : result;
  return x == x ? result : x;
}

// exp in the precision of T (double keeps std::exp).
template <class T>
inline T real_exp(T x) {
  if constexpr (std::is_same_v<T, float>)
    return fast_exp(x);
  else
    return std::exp(x);
}

// |z| without libm's hypot call per element. For complex<float> the squares are summed in
// double, which cannot overflow or underflow for any float input, and the rounded square root
// is |z| to within half an ulp of float; the loop vectorises. complex<double> keeps std::abs
// (hypot), whose scaling guards against overflow.
template <class T>
inline auto modulus(const std::complex<T>& z) -> T {
  if constexpr (std::is_same_v<T, float>) {
    const double x = z.real(), y = z.imag();
    return static_cast<float>(std::sqrt(x * x + y * y));
  } else {
    return std::abs(z);
  }
}

}  // namespace cvgnn::core::detail
