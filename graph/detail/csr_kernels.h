// Internal (not installed): the CSR streaming kernels behind the fused graph ops of graph/
// (scatter.cpp, rotated_aggregation.cpp, attention.cpp, ...), and their row checks.
//
// A kernel computes, for one output row and a column range of `len` reals,
//   out[c] = s * sum_{k in [begin, end)} term(k, in_row(other[k])[c]),
// where input rows are `stride` reals apart and `in` / `o` point at the first column of the
// range, so a caller can run a kernel on one block of channels (one rotation order, one head) at
// a time. Complex rows are handled as interleaved real arrays; the complex multiply-add runs on
// GCC/Clang vector extensions as wide as the target allows (16 bytes, so SSE2 or NEON, without
// -march flags; 64 with AVX-512), which is faster than the loop GCC vectorises itself at the
// same width and gives bit-identical results. Every lane adds the same terms in edge order, so
// results do not depend on the vector width, nor on whether a narrow row shares its vectors
// with the next row (csr_two_rows, for the paper's rows of 1 and 3 channels).
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/index.h"
#include "cvgnn/core/shape.h"
#include "cvgnn/core/thread_pool.h"

#include "cvgnn/core/kernels/dispatch.h"
#include "cvgnn/core/kernels/simd.h"

namespace cvgnn::graph::detail {

// The kernels' vocabulary (core/kernels/simd.h) and dispatcher (core/kernels/dispatch.h).
using namespace core::kernels;
using Float2 = Vector<float, 8>;   // one complex<float>
using Float4 = Vector<float, 16>;  // 16 bytes
using Float8 = Vector<float, 32>;  // two rows of 16 bytes side by side

CVGNN_KERNELS_BEGIN

// Elements per row along the first axis (1 for a rank-1 tensor).
inline int64_t row_size(const core::Shape& s) {
  int64_t n = 1;
  for (int i = 1; i < s.rank(); ++i) n *= s[i];
  return n;
}

inline void check_rows(const core::Shape& s, int64_t rows, const char* op, const char* what) {
  if (s.rank() < 1 || s[0] != rows)
    throw core::Error(std::string(op) + ": " + what + " of shape " + s.to_string() + " must have " +
                      std::to_string(rows) + " rows");
}

inline void check_index(const core::Index& index, int64_t num_nodes, const char* op) {
  if (num_nodes < 0)
    throw core::Error(std::string(op) + ": num_nodes = " + std::to_string(num_nodes) +
                      " is negative");
  const int64_t* p = index.data();
  for (int64_t k = 0, n = index.size(); k < n; ++k)
    if (p[k] < 0 || p[k] >= num_nodes)
      throw core::Error(std::string(op) + ": index[" + std::to_string(k) +
                        "] = " + std::to_string(p[k]) + " is out of range for " +
                        std::to_string(num_nodes) + " nodes");
}

// Rows per parallel block of a kernel over rows of `len` reals: about 16k reals and at least 64
// rows a block. The split depends only on the problem, and each output row belongs to one block,
// so a row kernel gives the same bits at any thread count; a graph of a few hundred nodes is one
// block and runs inline.
inline int64_t rows_per_block(int64_t len) {
  const int64_t reals = int64_t(1) << 14;
  return std::max<int64_t>(64, reals / std::max<int64_t>(len, 1));
}

// f(begin, end) over blocks of rows [0, rows) of `len` reals each, on the library's pool.
template <class F>
void for_row_blocks(int64_t rows, int64_t len, F&& f) {
  core::parallel_for(rows, rows_per_block(len), std::forward<F>(f));
}

// The output row of CSR position i: rows[i] for a CSR stored in another order than its rows'
// (OrderedCsr, graph/rotated_aggregation.cpp), i itself otherwise.
struct RowOrder {
  const int64_t* rows = nullptr;
  int64_t operator()(int64_t i) const { return rows ? rows[i] : i; }
};

// Real view of a row-major tensor: complex rows become 2x as many interleaved reals.
template <class T>
constexpr int64_t kLanes = core::is_complex_v<T> ? 2 : 1;
template <class T>
core::real_t<T>* reals(T* p) {
  return reinterpret_cast<core::real_t<T>*>(p);
}
template <class T>
const core::real_t<T>* reals(const T* p) {
  return reinterpret_cast<const core::real_t<T>*>(p);
}

// Columns [c, c + K lanes) of one output row: the sum over the row's edges k of term(k, x_k)
// (x_k: the same columns of input row other[k]), built in K registers and stored once, scaled.
// Accumulating in memory instead makes every edge wait for the previous edge's store.
template <int K, class V, class R, class Term>
inline void row_tile(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                     int64_t stride, int64_t c, R s, R* __restrict o, const Term& term) {
  constexpr int L = kLanesOf<V>;
  V acc[K] = {};
  for (int64_t k = begin; k < end; ++k) {
    const R* x = in + other[k] * stride + c;
    const auto coeff = term.coefficients(k);
#pragma GCC unroll 4
    for (int j = 0; j < K; ++j) acc[j] += term.apply(coeff, load<V>(x + j * L));
  }
#pragma GCC unroll 4
  for (int j = 0; j < K; ++j) store(o + c + j * L, acc[j] * s);
}

// A row narrower than one wide vector in a single pass over its edges: K1 vectors V1 and K2
// vectors V2 side by side (walking the edge list once per tier instead costs a pass each).
template <int K1, int K2, class V1, class V2, class R, class Term1, class Term2>
inline void row_tile_mixed(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                           int64_t stride, R s, R* __restrict o, const Term1& t1, const Term2& t2) {
  constexpr int L1 = kLanesOf<V1>, L2 = kLanesOf<V2>;
  V1 a[K1 > 0 ? K1 : 1] = {};
  V2 b[K2 > 0 ? K2 : 1] = {};
  for (int64_t k = begin; k < end; ++k) {
    const R* x = in + other[k] * stride;
    if constexpr (K1 > 0) {
      const auto c1 = t1.coefficients(k);
#pragma GCC unroll 4
      for (int j = 0; j < K1; ++j) a[j] += t1.apply(c1, load<V1>(x + j * L1));
    }
    if constexpr (K2 > 0) {
      const auto c2 = t2.coefficients(k);
#pragma GCC unroll 4
      for (int j = 0; j < K2; ++j) b[j] += t2.apply(c2, load<V2>(x + K1 * L1 + j * L2));
    }
  }
#pragma GCC unroll 4
  for (int j = 0; j < K1; ++j) store(o + j * L1, a[j] * s);
#pragma GCC unroll 4
  for (int j = 0; j < K2; ++j) store(o + K1 * L1 + j * L2, b[j] * s);
}

// The layouts of a row narrower than one wide vector: K1 narrow vectors and K2 (0 or 1) pairs.
using NarrowRowLayouts = LayoutList<Layout<0, 1>, Layout<1, 0>, Layout<1, 1>, Layout<2, 0>,
                                    Layout<2, 1>, Layout<3, 0>, Layout<3, 1>>;

// One output row over `len` columns: tiles of four, two and one wide vectors, then 16-byte
// vectors, then (float) one 8-byte pair, then scalars for what is left. The narrower tiers matter
// for the paper's odd widths: 3 input features and 1 output are complex rows of 6 and 2 floats.
template <class R, class WideTerm, class NarrowTerm, class PairTerm>
inline void csr_row(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                    int64_t stride, int64_t len, R s, R* __restrict o, const WideTerm& wide,
                    const NarrowTerm& narrow, const PairTerm& pair) {
  using Wide = typename VectorTypes<R>::Wide;
  using Narrow = typename VectorTypes<R>::Narrow;
  using Pair = typename VectorTypes<R>::Pair;
  constexpr int64_t L = kLanesOf<Wide>, N = kLanesOf<Narrow>, P = kLanesOf<Pair>;
  if constexpr (N < L && P < N && 4 * N >= L) {
    if (len < L) {  // up to three narrow vectors and a pair, in one pass
      const int64_t narrow_count = len / N;
      const bool with_pair = len % N >= P;
      const int64_t done = narrow_count * N + (with_pair ? P : 0);
      dispatch(NarrowRowLayouts{}, [&]<int K1, int K2>() {
        if (narrow_count != K1 || int(with_pair) != K2) return false;
        row_tile_mixed<K1, K2, Narrow, Pair>(begin, end, other, in, stride, s, o, narrow, pair);
        return true;
      });
      for (int64_t c = done; c < len; c += WideTerm::scalar_step)
        wide.scalar(begin, end, other, in, stride, c, s, o);
      return;
    }
  }
  int64_t c = 0;
  for (; c + 4 * L <= len; c += 4 * L)
    row_tile<4, Wide>(begin, end, other, in, stride, c, s, o, wide);
  if (c + 2 * L <= len) {
    row_tile<2, Wide>(begin, end, other, in, stride, c, s, o, wide);
    c += 2 * L;
  }
  if (c + L <= len) {
    row_tile<1, Wide>(begin, end, other, in, stride, c, s, o, wide);
    c += L;
  }
  if constexpr (N < L) {
    if (c + 2 * N <= len) {
      row_tile<2, Narrow>(begin, end, other, in, stride, c, s, o, narrow);
      c += 2 * N;
    }
    if (c + N <= len) {
      row_tile<1, Narrow>(begin, end, other, in, stride, c, s, o, narrow);
      c += N;
    }
  }
  if constexpr (P < N) {
    if (c + P <= len) {
      row_tile<1, Pair>(begin, end, other, in, stride, c, s, o, pair);
      c += P;
    }
  }
  for (; c < len; c += WideTerm::scalar_step) wide.scalar(begin, end, other, in, stride, c, s, o);
}

// ---- terms: what one slot k contributes ------------------------------------------------------

// A real coefficient weight(k) per slot, on real lanes (or on both lanes of complex rows).
template <class R, class Weight>
struct RealTerm {
  Weight weight;
  static constexpr int64_t scalar_step = 1;
  R coefficients(int64_t k) const { return weight(k); }
  template <class V>
  V apply(R w, V x) const {
    return w * x;
  }
  // Two narrow rows side by side (csr_two_rows): slot k0's weight on lanes 0-1, k1's on
  // lanes 2-3.
  typename VectorTypes<R>::Narrow coefficients_two(int64_t k0, int64_t k1) const {
    const R w0 = weight(k0), w1 = weight(k1);
    return typename VectorTypes<R>::Narrow{w0, w0, w1, w1};
  }
  template <class V>
  V apply(V w, V x) const {
    return w * x;
  }
  void scalar(int64_t begin, int64_t end, const int64_t* other, const R* in, int64_t stride,
              int64_t c, R s, R* o) const {
    R a = 0;
    for (int64_t k = begin; k < end; ++k) a += weight(k) * in[other[k] * stride + c];
    o[c] = a * s;
  }
};

// A complex coefficient coefficient(k) (complex<double> or complex<R>, cast to R) per slot on
// complex rows of interleaved reals. Per pair, for w = a + i b:
//   Re o += a Re x - b Im x,  Im o += a Im x + b Re x,
// i.e. o += a x + b (-Im x, Re x): a broadcast, and b times the pair-swapped x with a sign.
template <class R, class Coefficient>
inline void complex_pair(const Coefficient& coefficient, int64_t begin, int64_t end,
                         const int64_t* other, const R* in, int64_t stride, int64_t c, R s, R* o) {
  R re = 0, im = 0;
  for (int64_t k = begin; k < end; ++k) {
    const auto w = coefficient(k);
    const R a = R(w.real()), b = R(w.imag());
    const R* x = in + other[k] * stride + c;
    // a Re x + (-b) Im x: the same bits as a Re x - b Im x, and no subtract beside an add for
    // GCC 12 to pair into a fused multiply-add-subtract (which it does even with
    // -ffp-contract=off).
    re += a * x[0] + (-b) * x[1];
    im += a * x[1] + b * x[0];
  }
  o[c] = re * s;
  o[c + 1] = im * s;
}

template <class R, class V, class Coefficient>
struct ComplexTerm {
  Coefficient coefficient;
  V sign = imaginary_sign<V>();
  std::pair<V, V> coefficients(int64_t k) const {
    const auto w = coefficient(k);
    // `x - V{}` broadcasts x exactly (x - 0 = x, -0 included) and compiles to a broadcast;
    // `V{} + x` must keep an add, as 0 + -0 is +0.
    return {R(w.real()) - V{}, R(w.imag()) * sign};
  }
  V apply(const std::pair<V, V>& ab, V x) const { return ab.first * x + ab.second * swap_pairs(x); }
  // Two narrow rows side by side (csr_two_rows, V of four lanes): slot k0's coefficient on
  // lanes 0-1, k1's on lanes 2-3, each lane the value coefficients() gives it.
  std::pair<V, V> coefficients_two(int64_t k0, int64_t k1) const {
    static_assert(kLanesOf<V> == 4, "two pairs of lanes");
    using Pair = typename VectorTypes<R>::Pair;
    const auto w0 = coefficient(k0), w1 = coefficient(k1);
    const V w = join_pairs<V>(Pair{R(w0.real()), R(w0.imag())}, Pair{R(w1.real()), R(w1.imag())});
    return {permute4<0, 0, 2, 2>(w), permute4<1, 1, 3, 3>(w) * sign};
  }
  static constexpr int64_t scalar_step = 2;
  void scalar(int64_t begin, int64_t end, const int64_t* other, const R* in, int64_t stride,
              int64_t c, R s, R* o) const {
    complex_pair(coefficient, begin, end, other, in, stride, c, s, o);
  }
};

// csr_row where vector extensions exist, the terms' scalar loops elsewhere.
template <class R, class WideTerm, class NarrowTerm, class PairTerm>
inline void csr_row_any(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                        int64_t stride, int64_t len, R s, R* __restrict o, const WideTerm& wide,
                        [[maybe_unused]] const NarrowTerm& narrow,
                        [[maybe_unused]] const PairTerm& pair) {
  csr_row<R>(begin, end, other, in, stride, len, s, o, wide, narrow, pair);
}

// One row with a real term (RealTerm) or a complex coefficient (ComplexTerm at every width).
template <class R, class Weight>
inline void csr_row_real(int64_t begin, int64_t end, const int64_t* other, const R* __restrict in,
                         int64_t stride, int64_t len, R s, R* __restrict o, const Weight& weight) {
  const RealTerm<R, Weight> term{weight};
  csr_row_any<R>(begin, end, other, in, stride, len, s, o, term, term, term);
}
template <class R, class Coefficient>
inline void csr_row_complex(int64_t begin, int64_t end, const int64_t* other,
                            const R* __restrict in, int64_t stride, int64_t channels, R s,
                            R* __restrict o, const Coefficient& coefficient) {
  const ComplexTerm<R, typename VectorTypes<R>::Wide, Coefficient> wide{coefficient};
  const ComplexTerm<R, typename VectorTypes<R>::Narrow, Coefficient> narrow{coefficient};
  const ComplexTerm<R, typename VectorTypes<R>::Pair, Coefficient> pair{coefficient};
  csr_row_any<R>(begin, end, other, in, stride, 2 * channels, s, o, wide, narrow, pair);
}

// ---- narrow rows: two at a time ---------------------------------------------------------------

// Rows r and r + 1 of float rows of 2 or 6 reals (1 or 3 complex channels; 2 or 6 real lanes),
// side by side: the pairs of both rows in one four-lane vector (row r on lanes 0-1), and with
// kSix their first four reals in one eight-lane vector (row r on lanes 0-3), over their common
// number of slots; then each row's remaining slots on its own. A narrow row alone is a chain of
// dependent adds, one per slot, with a few instructions beside each; two side by side share
// the instructions and run two chains at once. Every lane does what csr_row does for it, in the
// same slot order, so the bits are csr_row's.
template <bool kSix, class Pair, class Narrow, class Eight>
inline void csr_two_rows(const int64_t* ptr, int64_t r, const int64_t* other,
                         const float* __restrict in, int64_t stride, float s0, float s1,
                         float* __restrict o0, float* __restrict o1, const Pair& pair,
                         const Narrow& narrow, const Eight& eight) {
  constexpr int64_t kPairAt = kSix ? 4 : 0;
  const int64_t b0 = ptr[r], e0 = ptr[r + 1], b1 = e0, e1 = ptr[r + 2];
  const int64_t common = std::min(e0 - b0, e1 - b1);
  Float4 acc_pairs = {};
  std::conditional_t<kSix, Float8, Float4> acc_quads = {};
  for (int64_t j = 0; j < common; ++j) {
    const float* x0 = in + other[b0 + j] * stride;
    const float* x1 = in + other[b1 + j] * stride;
    const auto c = narrow.coefficients_two(b0 + j, b1 + j);
    if constexpr (kSix)
      acc_quads += eight.apply(spread_pairs<Float8>(c),
                               join_quads<Float8>(load<Float4>(x0), load<Float4>(x1)));
    acc_pairs +=
        narrow.apply(c, join_pairs<Float4>(load<Float2>(x0 + kPairAt), load<Float2>(x1 + kPairAt)));
  }
  // Row r's and row r + 1's sums so far, finished on their own.
  Float2 p0 = half_of<Float2, 0>(acc_pairs), p1 = half_of<Float2, 1>(acc_pairs);
  Float4 q0 = {}, q1 = {};
  if constexpr (kSix) {
    q0 = quad_of<Float4, 0>(acc_quads);
    q1 = quad_of<Float4, 1>(acc_quads);
  }
  const auto finish = [&](int64_t k, int64_t end, Float2& p, Float4& q) {
    for (; k < end; ++k) {
      const float* x = in + other[k] * stride;
      if constexpr (kSix) q += narrow.apply(narrow.coefficients(k), load<Float4>(x));
      p += pair.apply(pair.coefficients(k), load<Float2>(x + kPairAt));
    }
  };
  finish(b0 + common, e0, p0, q0);
  finish(b1 + common, e1, p1, q1);
  if constexpr (kSix) {
    store(o0, q0 * s0);
    store(o1, q1 * s1);
  }
  store(o0 + kPairAt, p0 * s0);
  store(o1 + kPairAt, p1 * s1);
}

// Rows of 6 reals go two at a time only where 32-byte vectors are native: elsewhere an
// eight-lane vector is two registers, and passing one by value changes the ABI (-Wpsabi). The
// eight-lane term is then a placeholder that nothing calls.
constexpr bool kTwoRowsOfSix = kWideBytes >= 32;
using TwoRowQuads = std::conditional_t<kTwoRowsOfSix, Float8, Float4>;

// Pairs of rows from `first` on, for float rows of 2 or 6 reals (6 only where 32-byte vectors
// are native); returns the first row left for the one-row kernel (the last of an odd count, or
// every row of another width).
template <class Pair, class Narrow, class Eight, class Scale>
inline int64_t csr_two_rows_from(int64_t first, int64_t last, const int64_t* ptr,
                                 const int64_t* other, const Scale& scale,
                                 const float* __restrict in, float* __restrict out, int64_t len,
                                 int64_t stride, const Pair& pair, const Narrow& narrow,
                                 const Eight& eight, const RowOrder& row) {
  int64_t r = first;
  const auto two = [&]<bool kSix>() {
    for (; r + 1 < last; r += 2) {
      const int64_t o0 = row(r), o1 = row(r + 1);
      csr_two_rows<kSix>(ptr, r, other, in, stride, float(scale(o0)), float(scale(o1)),
                         out + o0 * stride, out + o1 * stride, pair, narrow, eight);
    }
  };
  if (len == 2) two.template operator()<false>();
  if constexpr (kTwoRowsOfSix) {
    if (len == 6) two.template operator()<true>();
  }
  return r;
}

// Rows r and r + 1 of rows of exactly K wide vectors (K = 1 or 2: 8 or 16 complex float
// channels at AVX-512), side by side over their common number of slots, then each row's
// remaining slots on its own. Such a row adds into K accumulators per slot, chains whose add
// latency, not the work per slot, bounded it; two rows run twice the chains at once. Every lane
// does what row_tile does for it, in the same slot order, so the bits are row_tile's.
template <int K, class V, class R, class Term>
inline void row_tile_two(const int64_t* ptr, int64_t r, const int64_t* other,
                         const R* __restrict in, int64_t stride, R s0, R s1, R* __restrict o0,
                         R* __restrict o1, const Term& term) {
  constexpr int L = kLanesOf<V>;
  const int64_t b0 = ptr[r], e0 = ptr[r + 1], b1 = e0, e1 = ptr[r + 2];
  const int64_t common = std::min(e0 - b0, e1 - b1);
  V acc0[K] = {}, acc1[K] = {};
  for (int64_t j = 0; j < common; ++j) {
    const R* x0 = in + other[b0 + j] * stride;
    const R* x1 = in + other[b1 + j] * stride;
    const auto c0 = term.coefficients(b0 + j);
    const auto c1 = term.coefficients(b1 + j);
#pragma GCC unroll 2
    for (int i = 0; i < K; ++i) {
      acc0[i] += term.apply(c0, load<V>(x0 + i * L));
      acc1[i] += term.apply(c1, load<V>(x1 + i * L));
    }
  }
  const auto finish = [&](int64_t k, int64_t end, V* acc) {
    for (; k < end; ++k) {
      const R* x = in + other[k] * stride;
      const auto c = term.coefficients(k);
#pragma GCC unroll 2
      for (int i = 0; i < K; ++i) acc[i] += term.apply(c, load<V>(x + i * L));
    }
  };
  finish(b0 + common, e0, acc0);
  finish(b1 + common, e1, acc1);
#pragma GCC unroll 2
  for (int i = 0; i < K; ++i) {
    store(o0 + i * L, acc0[i] * s0);
    store(o1 + i * L, acc1[i] * s1);
  }
}

// Pairs of rows from `first` on for rows of exactly one or two wide vectors (what csr_row runs
// as one row_tile<1> or row_tile<2>); returns the first row left for the one-row kernel.
template <class R, class Term, class Scale>
inline int64_t csr_two_wide_rows_from(int64_t first, int64_t last, const int64_t* ptr,
                                      const int64_t* other, const Scale& scale,
                                      const R* __restrict in, R* __restrict out, int64_t len,
                                      int64_t stride, const Term& term, const RowOrder& row) {
  using Wide = typename VectorTypes<R>::Wide;
  constexpr int64_t L = kLanesOf<Wide>;
  int64_t r = first;
  const auto two = [&]<int K>() {
    for (; r + 1 < last; r += 2) {
      const int64_t o0 = row(r), o1 = row(r + 1);
      row_tile_two<K, Wide>(ptr, r, other, in, stride, R(scale(o0)), R(scale(o1)),
                            out + o0 * stride, out + o1 * stride, term);
    }
  };
  // Two plain tests rather than dispatch_value: GCC keeps this loop's state in registers only
  // when the lambda is called from here directly.
  if (len == L) two.template operator()<1>();
  if (len == 2 * L) two.template operator()<2>();
  return r;
}

// Rows [first, last) of csr_real_weighted / csr_complex_weighted (out rows `stride` reals
// apart, like the input's); float rows of 2 or 6 reals go two at a time (csr_two_rows).
template <class R, class Weight, class Scale>
inline void csr_rows_real(int64_t first, int64_t last, const int64_t* ptr, const int64_t* other,
                          const Weight& weight, const Scale& scale, const R* __restrict in,
                          R* __restrict out, int64_t len, int64_t stride,
                          const RowOrder& row = {}) {
  const RealTerm<R, Weight> term{weight};
  if constexpr (std::is_same_v<R, float>)
    first = csr_two_rows_from(first, last, ptr, other, scale, in, out, len, stride, term, term,
                              term, row);
  first =
      csr_two_wide_rows_from<R>(first, last, ptr, other, scale, in, out, len, stride, term, row);
  for (int64_t r = first; r < last; ++r)
    csr_row_real<R>(ptr[r], ptr[r + 1], other, in, stride, len, R(scale(row(r))),
                    out + row(r) * stride, weight);
}
template <class R, class Coefficient, class Scale>
inline void csr_rows_complex(int64_t first, int64_t last, const int64_t* ptr, const int64_t* other,
                             const Coefficient& coefficient, const Scale& scale,
                             const R* __restrict in, R* __restrict out, int64_t channels,
                             int64_t stride, const RowOrder& row = {}) {
  if constexpr (std::is_same_v<R, float>) {
    if (channels == 1 || channels == 3) {
      const ComplexTerm<R, Float2, Coefficient> pair{coefficient};
      const ComplexTerm<R, Float4, Coefficient> narrow{coefficient};
      const ComplexTerm<R, TwoRowQuads, Coefficient> eight{coefficient};
      first = csr_two_rows_from(first, last, ptr, other, scale, in, out, 2 * channels, stride, pair,
                                narrow, eight, row);
    }
  }
  const ComplexTerm<R, typename VectorTypes<R>::Wide, Coefficient> wide{coefficient};
  first = csr_two_wide_rows_from<R>(first, last, ptr, other, scale, in, out, 2 * channels, stride,
                                    wide, row);
  for (int64_t r = first; r < last; ++r)
    csr_row_complex<R>(ptr[r], ptr[r + 1], other, in, stride, channels, R(scale(row(r))),
                       out + row(r) * stride, coefficient);
}

// ---- whole-CSR drivers -----------------------------------------------------------------------

// out_row(r)[0, len) = scale(r) * sum_{k in [ptr[r], ptr[r+1])} weight(k) * in_row(other[k]),
// rows `stride` reals apart (in and out alike; stride defaults to len).
template <class R, class Weight, class Scale>
void csr_real_weighted(int64_t rows, const int64_t* ptr, const int64_t* other, Weight weight,
                       Scale scale, const R* __restrict in, R* __restrict out, int64_t len,
                       int64_t stride = -1, RowOrder row = {}) {
  if (stride < 0) stride = len;
  for_row_blocks(rows, len, [&](int64_t first, int64_t last) {
    csr_rows_real<R>(first, last, ptr, other, weight, scale, in, out, len, stride, row);
  });
}

// The complex form on `channels` complex columns, with a complex coefficient(k) per slot.
template <class R, class Coefficient, class Scale>
void csr_complex_weighted(int64_t rows, const int64_t* ptr, const int64_t* other,
                          Coefficient coefficient, Scale scale, const R* __restrict in,
                          R* __restrict out, int64_t channels, int64_t stride = -1,
                          RowOrder row = {}) {
  if (stride < 0) stride = 2 * channels;
  for_row_blocks(rows, 2 * channels, [&](int64_t first, int64_t last) {
    csr_rows_complex<R>(first, last, ptr, other, coefficient, scale, in, out, channels, stride,
                        row);
  });
}

// rot^k for a unit complex rot (k < 0: conj(rot)^|k|), by repeated squaring.
inline core::cdouble unit_power(core::cdouble rot, int k) {
  if (k < 0) {
    rot = std::conj(rot);
    k = -k;
  }
  core::cdouble result(1.0, 0.0);
  while (k > 0) {
    if (k & 1) result *= rot;
    rot *= rot;
    k >>= 1;
  }
  return result;
}

CVGNN_KERNELS_END
}  // namespace cvgnn::graph::detail
