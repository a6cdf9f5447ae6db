// Internal: index arithmetic for broadcasting elementwise kernels and their backward reductions.
// Not part of the installed API.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <type_traits>

#include "cvgnn/core/tensor.h"
#include "cvgnn/core/thread_pool.h"

// A loop whose iterations are independent (no store aliases a later load): GCC's ivdep. Clang
// has no plain equivalent (its vectorize(assume_safety) warns wherever it cannot vectorise) and
// checks the aliasing at run time instead.
#if defined(__GNUC__) && !defined(__clang__)
#define CVGNN_IVDEP _Pragma("GCC ivdep")
#else
#define CVGNN_IVDEP
#endif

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

// True when s, without its leading 1s, is out's trailing axes: an element of s pairs with the same
// position in every row of out (a bias).
inline bool is_trailing_block(const Shape& s, const Shape& out) {
  int lead = 0;
  while (lead < s.rank() && s[lead] == 1) ++lead;
  const int kept = s.rank() - lead;
  if (out.rank() < kept) return false;
  for (int i = 0; i < kept; ++i)
    if (s[s.rank() - 1 - i] != out[out.rank() - 1 - i]) return false;
  return true;
}

// The offsets into broadcast operands a and b of the rows (innermost axis) of `out`, one row
// after another: a multi-index over the outer axes, advanced like an odometer.
class BroadcastRows {
 public:
  BroadcastRows(const Shape& out, const Shape& a, const Shape& b)
      : out_(out), sa_(broadcast_strides(a, out)), sb_(broadcast_strides(b, out)) {}
  // Positions the odometer at row `row` of out.
  void seek(int64_t row) {
    a_ = b_ = 0;
    for (int axis = out_.rank() - 2; axis >= 0; --axis) {
      counter_[axis] = row % out_[axis];
      row /= out_[axis];
      a_ += counter_[axis] * sa_[axis];
      b_ += counter_[axis] * sb_[axis];
    }
  }
  void next() {
    for (int axis = out_.rank() - 2; axis >= 0; --axis) {
      a_ += sa_[axis];
      b_ += sb_[axis];
      if (++counter_[axis] < out_[axis]) return;
      a_ -= sa_[axis] * out_[axis];
      b_ -= sb_[axis] * out_[axis];
      counter_[axis] = 0;
    }
  }
  int64_t a() const { return a_; }  // the row's first element in a and b
  int64_t b() const { return b_; }
  int64_t inner_a() const { return sa_[out_.rank() - 1]; }  // strides along the row
  int64_t inner_b() const { return sb_[out_.rank() - 1]; }

 private:
  const Shape& out_;
  std::array<int64_t, kMaxRank> sa_, sb_, counter_{};
  int64_t a_ = 0, b_ = 0;
};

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
  // out's rank is >= 1 here: a rank-0 `out` forces a == b == out.
  BroadcastRows rows(out, a, b);
  const int64_t inner = out[out.rank() - 1], ia = rows.inner_a(), ib = rows.inner_b();
  for (int64_t o = 0; o < n; o += inner, rows.next()) {
    const int64_t oa = rows.a(), ob = rows.b();
    for (int64_t k = 0; k < inner; ++k) f(o + k, oa + k * ia, ob + k * ib);
  }
}

// As for_each_broadcast, for an f that writes only element i of its output (an output no input
// aliases, hence the loops' ivdep): on the pool, in blocks of whole innermost rows (about
// kElementsPerBlock elements each). Each element is computed alone, so the result does not depend
// on the thread count.
template <class F>
void parallel_for_each_broadcast(const Shape& out, const Shape& a, const Shape& b, F&& f) {
  const int64_t n = out.numel();
  if (n == 0) return;
  if (a == out && b == out) {
    parallel_elementwise(n, [&](int64_t i) { f(i, i, i); });
    return;
  }
  if (a == out && b.numel() == 1) {
    parallel_elementwise(n, [&](int64_t i) { f(i, i, int64_t(0)); });
    return;
  }
  if (b == out && a.numel() == 1) {
    parallel_elementwise(n, [&](int64_t i) { f(i, int64_t(0), i); });
    return;
  }
  // A bias on either side: rows of out against the whole of the other operand.
  if ((a == out && is_trailing_block(b, out)) || (b == out && is_trailing_block(a, out))) {
    const bool bias_b = a == out;
    const int64_t block = bias_b ? b.numel() : a.numel();
    parallel_for(n / block, std::max<int64_t>(1, kElementsPerBlock / block),
                 [&](int64_t begin, int64_t end) {
                   for (int64_t row = begin; row < end; ++row) {
                     const int64_t o = row * block;
                     if (bias_b) {
                       CVGNN_IVDEP
                       for (int64_t k = 0; k < block; ++k) f(o + k, o + k, k);
                     } else {
                       CVGNN_IVDEP
                       for (int64_t k = 0; k < block; ++k) f(o + k, k, o + k);
                     }
                   }
                 });
    return;
  }
  const int64_t inner = out[out.rank() - 1];
  if (inner == 0) return;
  parallel_for(n / inner, std::max<int64_t>(1, kElementsPerBlock / inner),
               [&](int64_t begin, int64_t end) {
                 BroadcastRows rows(out, a, b);
                 const int64_t ia = rows.inner_a(), ib = rows.inner_b();
                 rows.seek(begin);
                 for (int64_t row = begin; row < end; ++row, rows.next()) {
                   const int64_t o = row * inner, oa = rows.a(), ob = rows.b();
                   // Inner strides of 0 or 1 as constants, so the loop vectorises (a column
                   // times a row, a row over a batch axis).
                   if (ia == 1 && ib == 1) {
                     CVGNN_IVDEP
                     for (int64_t k = 0; k < inner; ++k) f(o + k, oa + k, ob + k);
                   } else if (ia == 1 && ib == 0) {
                     CVGNN_IVDEP
                     for (int64_t k = 0; k < inner; ++k) f(o + k, oa + k, ob);
                   } else if (ia == 0 && ib == 1) {
                     CVGNN_IVDEP
                     for (int64_t k = 0; k < inner; ++k) f(o + k, oa, ob + k);
                   } else {
                     for (int64_t k = 0; k < inner; ++k) f(o + k, oa + k * ia, ob + k * ib);
                   }
                 }
               });
}

// Sums a gradient of the broadcast shape back down to an operand's shape. Every element of the
// result is summed over g's elements in flat order; the two common layouts run on the pool:
//  - a bias (target = g's trailing axes, after dropping target's leading 1s): g is a stack of
//    target-sized blocks. The stack is cut into chunks of a fixed number of blocks (set by the
//    sizes alone, never by the thread count), each chunk summed from zero, then the chunks'
//    sums added in order: the same bits at any thread count, and the serial loop's bits when
//    there is one chunk.
//  - per-row sums (target = g's leading axes followed by 1s, such as [N, 1] from [N, C]): each
//    element sums one contiguous run of g, in order.
template <class T>
Tensor<T> sum_to(const Tensor<T>& g, const Shape& target) {
  if (g.shape() == target) return Tensor<T>(g);
  Tensor<T> out(target);
  T* dst = out.data();
  const T* src = g.data();
  const int64_t block = target.numel(), n = g.numel();
  if (block == 0 || n == 0) return out;
  if (is_trailing_block(target, g.shape())) {
    const int64_t stack = n / block;
    const int64_t chunk = std::max<int64_t>(1, kElementsPerBlock / block);  // blocks per chunk
    // sum[j] += from[s * block + j] for s in [first, last), in order. In strips of at most
    // kStrip elements whose sums stay in a local array (registers) and are stored once: a
    // narrow bias's chunks share a cache line of `partial`, and a store per block from two
    // threads into one line would make the reduction slower at 2 threads than at 1.
    const auto add_blocks = [block](T* sum, const T* from, int64_t first, int64_t last) {
      constexpr int64_t kStrip = 64 / sizeof(T);  // one cache line
      const auto add_strip = [&](int64_t j0, auto width) {
        T strip[kStrip];
        for (int64_t j = 0; j < width; ++j) strip[j] = sum[j0 + j];
        for (int64_t s = first; s < last; ++s) {
          const T* row = from + s * block + j0;
          for (int64_t j = 0; j < width; ++j) strip[j] += row[j];
        }
        for (int64_t j = 0; j < width; ++j) sum[j0 + j] = strip[j];
      };
      int64_t j0 = 0;
      for (; j0 + kStrip <= block; j0 += kStrip)
        add_strip(j0, std::integral_constant<int64_t, kStrip>{});
      if (j0 < block) add_strip(j0, block - j0);
    };
    if (stack <= chunk) {
      add_blocks(dst, src, 0, stack);
      return out;
    }
    Tensor<T> partial(Shape{block_count(stack, chunk), block});
    parallel_for_blocks(stack, chunk, [&](int64_t c, int64_t first, int64_t last) {
      add_blocks(partial.data() + c * block, src, first, last);
    });
    add_blocks(dst, partial.data(), 0, partial.dim(0));
    return out;
  }
  // Per-row sums: the same rank, target's axes g's up to some axis and 1 from there on.
  bool rows = target.rank() == g.rank();
  int kept = 0;
  while (rows && kept < target.rank() && target[kept] == g.shape()[kept]) ++kept;
  for (int i = kept; rows && i < target.rank(); ++i) rows = target[i] == 1;
  if (rows) {
    const int64_t run = n / block;
    parallel_for(block, std::max<int64_t>(1, kElementsPerBlock / run), [&](int64_t b, int64_t e) {
      for (int64_t t = b; t < e; ++t) {
        T sum = T(0);
        for (int64_t k = 0; k < run; ++k) sum += src[t * run + k];
        dst[t] = sum;
      }
    });
    return out;
  }
  for_each_broadcast(g.shape(), target, g.shape(),
                     [&](int64_t i, int64_t t, int64_t) { dst[t] += src[i]; });
  return out;
}

template <class T>
Tensor<T> sum_to(Tensor<T>&& g, const Shape& target) {
  if (g.shape() == target) return std::move(g);
  return sum_to(static_cast<const Tensor<T>&>(g), target);
}

}  // namespace cvgnn::core::detail
