// The row-invariant product (row_invariant_product.h). The kernel works on reals: a complex row
// is its interleaved (re, im) pairs, and the complex product is acc <- acc + a w_k, then
// acc + b w_k' on every lane, with w_k' = (-v, u) per element formed once per product (no
// shuffles in the inner loop). Tiles of kTileRows rows share each loaded row of w; w's rows are
// padded with zeros to whole vectors, so every lane of every tile (the last columns too) runs
// the same vector instructions. Compiled, like the rest of the library, without contraction.
#include "row_invariant_product.h"

#include <algorithm>
#include <cstring>

namespace cvgnn::core::detail {

namespace {
#ifdef __AVX512F__
constexpr size_t kVectorBytes = 64;
#else
constexpr size_t kVectorBytes = 32;
#endif
template <class R, size_t Bytes>
struct VectorOf {
  typedef R type __attribute__((vector_size(Bytes)));
};
template <class R, size_t Bytes = kVectorBytes>
using Vector = typename VectorOf<R, Bytes>::type;
template <class R, size_t Bytes = kVectorBytes>
constexpr int64_t kLanes = int64_t(Bytes / sizeof(R));
// Rows per tile: enough independent accumulator chains to hide the multiply-add latency, few
// enough to stay in registers (12 accumulators for tiles two vectors wide or one).
template <int64_t Vecs>
constexpr int64_t kTileRows = Vecs == 2 ? 6 : 12;

// c + a b on every lane: a multiply, then an add, never fused (this file is compiled without
// contraction: -ffp-contract=off, core/CMakeLists.txt), so every build and every lane rounds the same way. It is also
// the faster form on AMD Zen, whose adders and multipliers are separate pipes (measured:
// explicit FMA intrinsics ran this kernel at 55-70% of the speed of multiply + add).
template <class R, class V>
inline V multiply_add(R a, V b, V c) {
  const V product = a * b;  // its own statement: not fused even where contraction is "on"
  return c + product;
}

// Rows x (Vecs vectors) of out, `lanes` of them real (the rest of the last vector not stored).
template <class R, size_t Bytes, bool Complex, int64_t Rows, int64_t Vecs>
inline void product_tile(const R* x, int64_t ldx, const R* w, const R* turned, int64_t ldw, R* out,
                         int64_t ldo, int64_t depth, int64_t lanes) {
  using V = Vector<R, Bytes>;
  constexpr int64_t L = kLanes<R, Bytes>;
  V acc[Rows][Vecs];
  const bool full = lanes == Vecs * L;  // whole vectors: fixed-size loads and stores
  for (int64_t r = 0; r < Rows; ++r)
    for (int64_t v = 0; v < Vecs; ++v) {
      if (full) {
        std::memcpy(&acc[r][v], out + r * ldo + v * L, sizeof(V));
      } else {
        acc[r][v] = V{};
        const int64_t n = std::clamp<int64_t>(lanes - v * L, 0, L);
        std::memcpy(&acc[r][v], out + r * ldo + v * L, sizeof(R) * size_t(n));
      }
    }
  for (int64_t k = 0; k < depth; ++k) {
    V wk[Vecs], tk[Vecs];
    for (int64_t v = 0; v < Vecs; ++v) {
      std::memcpy(&wk[v], w + k * ldw + v * L, sizeof(V));
      if constexpr (Complex) std::memcpy(&tk[v], turned + k * ldw + v * L, sizeof(V));
    }
    for (int64_t r = 0; r < Rows; ++r) {
      if constexpr (Complex) {
        const R a = x[r * ldx + 2 * k], b = x[r * ldx + 2 * k + 1];
        for (int64_t v = 0; v < Vecs; ++v) {
          acc[r][v] = multiply_add(a, wk[v], acc[r][v]);
          acc[r][v] = multiply_add(b, tk[v], acc[r][v]);
        }
      } else {
        const R a = x[r * ldx + k];
        for (int64_t v = 0; v < Vecs; ++v) acc[r][v] = multiply_add(a, wk[v], acc[r][v]);
      }
    }
  }
  for (int64_t r = 0; r < Rows; ++r)
    for (int64_t v = 0; v < Vecs; ++v) {
      if (full) {
        std::memcpy(out + r * ldo + v * L, &acc[r][v], sizeof(V));
      } else {
        const int64_t n = std::clamp<int64_t>(lanes - v * L, 0, L);
        std::memcpy(out + r * ldo + v * L, &acc[r][v], sizeof(R) * size_t(n));
      }
    }
}

template <class R, size_t Bytes, bool Complex, int64_t Vecs>
void product_columns(const R* x, int64_t ldx, const R* w, const R* turned, int64_t ldw, R* out,
                     int64_t ldo, int64_t rows, int64_t depth, int64_t lanes) {
  constexpr int64_t tile = kTileRows<Vecs>;
  int64_t i = 0;
  for (; i + tile <= rows; i += tile)
    product_tile<R, Bytes, Complex, tile, Vecs>(x + i * ldx, ldx, w, turned, ldw, out + i * ldo,
                                                ldo, depth, lanes);
  for (; i < rows; ++i)
    product_tile<R, Bytes, Complex, 1, Vecs>(x + i * ldx, ldx, w, turned, ldw, out + i * ldo, ldo,
                                             depth, lanes);
}

}  // namespace

template <class T>
PaddedWeights<T>::PaddedWeights(const T* source, int64_t ld, int64_t rows, int64_t cols)
    : depth(rows), lanes(is_complex_v<T> ? 2 * cols : cols) {
  constexpr bool kComplex = is_complex_v<T>;
  stride = (lanes + kLanes<R> - 1) / kLanes<R> * kLanes<R>;
  w.assign(size_t(depth * stride), R(0));
  if (kComplex) turned.assign(size_t(depth * stride), R(0));
  const R* s = reinterpret_cast<const R*>(source);
  const int64_t lds = kComplex ? 2 * ld : ld;
  for (int64_t k = 0; k < depth; ++k)
    for (int64_t c = 0; c < lanes; ++c) {
      w[size_t(k * stride + c)] = s[k * lds + c];
      if (kComplex)
        turned[size_t(k * stride + c)] = c % 2 == 0 ? -s[k * lds + c + 1] : s[k * lds + c - 1];
    }
}

template <class T>
void add_row_invariant_product(T* out, int64_t ldo, const T* x, int64_t ldx, int64_t rows,
                               const PaddedWeights<T>& w) {
  using R = real_t<T>;
  constexpr bool C = is_complex_v<T>;
  constexpr int64_t L = kLanes<R>, scale = C ? 2 : 1;
  constexpr size_t kHalf = kVectorBytes / 2;
  R* o = reinterpret_cast<R*>(out);
  const R* xr = reinterpret_cast<const R*>(x);
  const R* turned = C ? w.turned.data() : nullptr;
  // Column blocks two vectors wide, then one, then half a vector for a narrow rest (a width-8
  // float layer fills half an AVX-512 vector). The padded stride covers every block's reads.
  for (int64_t j = 0; j < w.lanes;) {
    const int64_t left = w.lanes - j;
    const R* wj = w.w.data() + j;
    const R* tj = turned ? turned + j : nullptr;
    if (left > L) {
      const int64_t lanes = std::min(2 * L, left);
      product_columns<R, kVectorBytes, C, 2>(xr, scale * ldx, wj, tj, w.stride, o + j, scale * ldo,
                                             rows, w.depth, lanes);
      j += lanes;
    } else if (left > L / 2 || kHalf < 16) {
      product_columns<R, kVectorBytes, C, 1>(xr, scale * ldx, wj, tj, w.stride, o + j, scale * ldo,
                                             rows, w.depth, left);
      j += left;
    } else {
      product_columns<R, kHalf, C, 1>(xr, scale * ldx, wj, tj, w.stride, o + j, scale * ldo, rows,
                                      w.depth, left);
      j += left;
    }
  }
}

#define CVGNN_INSTANTIATE(T)                                                       \
  template struct PaddedWeights<T>;                                                \
  template void add_row_invariant_product(T*, int64_t, const T*, int64_t, int64_t, \
                                          const PaddedWeights<T>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core::detail
