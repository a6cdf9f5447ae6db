// Internal: elementwise functions written so that loops over them vectorise. Not installed.
#pragma once

#include <algorithm>
#include <cmath>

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

}  // namespace cvgnn::core::detail
