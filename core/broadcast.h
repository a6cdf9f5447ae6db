// Internal: index arithmetic for broadcasting elementwise kernels and their backward reductions.
// Not part of the installed API.
#pragma once

#include <array>
#include <cstdint>

#include "cvgnn/core/tensor.h"

namespace cvgnn::core::detail {

// Strides of `s` viewed as a tensor of shape `out` (right-aligned; 0 on broadcast axes).
inline std::array<int64_t, kMaxRank> broadcast_strides(const Shape& s, const Shape& out) {
  std::array<int64_t, kMaxRank> strides{};
  int64_t stride = 1;
  for (int i = s.rank() - 1; i >= 0; --i) {
    int o = out.rank() - s.rank() + i;
    strides[o] = s[i] == 1 ? 0 : stride;
    stride *= s[i];
  }
  return strides;
}

// Calls f(out_flat, a_flat, b_flat) for every element of `out`, where a and b are broadcast
// operands. The innermost axis runs as a plain loop.
template <class F>
void for_each_broadcast(const Shape& out, const Shape& a, const Shape& b, F&& f) {
  const int64_t n = out.numel();
  if (n == 0) return;
  if (a == out && b == out) {
    for (int64_t i = 0; i < n; ++i) f(i, i, i);
    return;
  }
  if (a == out && b.numel() == 1) {
    for (int64_t i = 0; i < n; ++i) f(i, i, int64_t(0));
    return;
  }
  if (b == out && a.numel() == 1) {
    for (int64_t i = 0; i < n; ++i) f(i, int64_t(0), i);
    return;
  }
  const int r = out.rank();  // >= 1 here: a rank-0 `out` forces a == b == out
  const auto sa = broadcast_strides(a, out), sb = broadcast_strides(b, out);
  const int64_t inner = out[r - 1], ia = sa[r - 1], ib = sb[r - 1];
  std::array<int64_t, kMaxRank> counter{};
  int64_t oa = 0, ob = 0;
  for (int64_t o = 0; o < n; o += inner) {
    for (int64_t k = 0; k < inner; ++k) f(o + k, oa + k * ia, ob + k * ib);
    // Advance the multi-index over the outer axes (odometer).
    for (int axis = r - 2; axis >= 0; --axis) {
      oa += sa[axis];
      ob += sb[axis];
      if (++counter[axis] < out[axis]) break;
      oa -= sa[axis] * out[axis];
      ob -= sb[axis] * out[axis];
      counter[axis] = 0;
    }
  }
}

// Sums a gradient of the broadcast shape back down to an operand's shape.
template <class T>
Tensor<T> sum_to(Tensor<T>&& g, const Shape& target) {
  if (g.shape() == target) return std::move(g);
  Tensor<T> out(target);
  T* dst = out.data();
  const T* src = g.data();
  // The common case, a bias: target = g's trailing axes, so g is a stack of target-sized blocks
  // to add up.
  const int64_t block = target.numel();
  bool trailing = block > 0 && g.rank() >= target.rank();
  for (int i = 0; trailing && i < target.rank(); ++i)
    trailing = target[target.rank() - 1 - i] == g.shape()[g.rank() - 1 - i];
  if (trailing) {
    for (int64_t start = 0, n = g.numel(); start < n; start += block)
      for (int64_t j = 0; j < block; ++j) dst[j] += src[start + j];
    return out;
  }
  for_each_broadcast(g.shape(), target, g.shape(),
                     [&](int64_t i, int64_t t, int64_t) { dst[t] += src[i]; });
  return out;
}

}  // namespace cvgnn::core::detail
