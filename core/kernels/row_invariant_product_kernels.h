// Internal (not installed): the kernels of the row-invariant product (core/row_invariant_product.h,
// whose op checks the operands and calls them) and of its weight gradient.
//
// The kernels work on reals: a complex row is its interleaved (re, im) pairs, and the complex
// product is acc <- acc + a w_k, then acc + b w_k' on every lane, with w_k' = (-v, u) per
// element formed once per product (pad_weights; no shuffles in the inner loop). Tiles of
// kTileRows rows share each loaded row of w; w's rows are padded with zeros to whole wide
// vectors, so every lane of every tile (the last columns too) runs the same vector instructions.
// Every element is summed from zero over k in order, a multiply then an add, never fused:
// wherever these kernels are instantiated they are compiled with -ffp-contract=off
// (core/CMakeLists.txt, tests/kernels/CMakeLists.txt), so every build, every lane and every
// layout rounds the same way (kernels::reference::row_invariant_product is that sum).
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <utility>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/kernels/dispatch.h"
#include "cvgnn/core/kernels/simd.h"

namespace cvgnn::core::kernels {
CVGNN_KERNELS_BEGIN
namespace row_invariant {

// The row-invariant kernels' vectors: the width policy's, but at least 32 bytes. At 16 bytes
// there is no half vector for the weight gradient's narrow columns, which would then be summed
// in an order that depends on how many columns there are.
inline constexpr int kRowBytes = kWideBytes < 32 ? 32 : kWideBytes;

template <class R, std::size_t Bytes = kRowBytes>
constexpr int64_t kLanes = kLanesOf<Vector<R, Bytes>>;
// Half a wide vector: the block of a narrow last column range (a width-8 float layer fills half
// an AVX-512 vector). Below 16 bytes (16-byte wide vectors) the product uses whole vectors.
constexpr std::size_t kHalfBytes = std::size_t(kRowBytes) / 2;
// Rows per tile: enough independent accumulator chains to hide the multiply-add latency, few
// enough to stay in registers (12 accumulators for tiles two vectors wide or one).
// (Four vectors wide, for the weight gradient: three k of 4 vectors each.)
template <int64_t Vecs>
constexpr int64_t kTileRows = Vecs == 4   ? 3
                              : Vecs == 2 ? 6
                                          : 12;
// The widest g (columns) the weight gradient's across-k kernel takes (adjoint_across).
constexpr int64_t kMaxAcrossColumns = 7;
// Operands of one product, at most.
constexpr int kMaxTerms = 4;

// f.template operator()<N>() for the N in [1, Max) equal to n (none if there is none).
template <int64_t Max, class F>
CVGNN_KERNEL_INLINE inline void with_count(int64_t n, F&& f) {
  [&]<int64_t... I>(std::integer_sequence<int64_t, I...>) CVGNN_KERNEL_INLINE {
    dispatch_value<(I + 1)...>(n, f);
  }
  (std::make_integer_sequence<int64_t, Max - 1>{});
}

// The padded row length (reals) of w for rows of `lanes` reals: whole wide vectors.
template <class R>
inline int64_t padded_stride(int64_t lanes) {
  constexpr int64_t L = kLanes<R>;
  return (lanes + L - 1) / L * L;
}

template <class T>
inline T conj_of(T v) {
  if constexpr (is_complex_v<T>)
    return std::conj(v);
  else
    return v;
}

// w [depth, cols] as reals into `w`, each row padded with zeros to padded_stride, and for
// complex T the turned copy into `turned` (the lanes (-v, u) of each element u + i v). w is
// `source` (row-major [depth, cols], leading dimension ld) or, with `adjoint`, the adjoint of a
// row-major [cols, depth] source. Returns the stride.
template <class T, class R = real_t<T>>
int64_t pad_weights(const T* source, int64_t ld, int64_t depth, int64_t cols, bool adjoint,
                    std::vector<R>& w, std::vector<R>& turned) {
  constexpr bool kComplex = is_complex_v<T>;
  const int64_t stride = padded_stride<R>(kComplex ? 2 * cols : cols);
  w.assign(size_t(depth * stride), R(0));
  if (kComplex) turned.assign(size_t(depth * stride), R(0));
  for (int64_t k = 0; k < depth; ++k)
    for (int64_t j = 0; j < cols; ++j) {
      const T e = adjoint ? conj_of(source[j * ld + k]) : source[k * ld + j];
      if constexpr (kComplex) {
        R* at = w.data() + k * stride + 2 * j;
        R* turned_at = turned.data() + k * stride + 2 * j;
        at[0] = e.real();
        at[1] = e.imag();
        turned_at[0] = -e.imag();
        turned_at[1] = e.real();
      } else {
        w[size_t(k * stride + j)] = e;
      }
    }
  return stride;
}

// c + a b on every lane: a multiply, then an add, never fused. It is also the faster form on AMD
// Zen, whose adders and multipliers are separate pipes (explicit FMA intrinsics run this kernel
// clearly slower than separate multiplies and adds).
template <class R, class V>
inline V multiply_add(R a, V b, V c) {
  const V product = a * b;  // its own statement: not fused even where contraction is "on"
  return c + product;
}

// One term of the product: rows of x (reals, leading dimension ldx) against padded w (and, for
// complex, its turned copy), from w's column 0; `depth` rows of w, `ldw` reals apart.
template <class R>
struct Operand {
  const R* x;
  int64_t ldx;
  const R* w;
  const R* turned;  // complex only
  int64_t ldw, depth;
};

// acc[r][v] <- acc[r][v] + sum over k in order of x[r, k] w[k, v] (complex: two terms per k).
template <class R, size_t Bytes, bool Complex, int64_t Rows, int64_t Vecs, class V>
inline void accumulate(V (&acc)[Rows][Vecs], const Operand<R>& p) {
  constexpr int64_t L = kLanes<R, Bytes>;
  for (int64_t k = 0; k < p.depth; ++k) {
    V wk[Vecs], tk[Vecs];
    for (int64_t v = 0; v < Vecs; ++v) {
      wk[v] = load<V>(p.w + k * p.ldw + v * L);
      if constexpr (Complex) tk[v] = load<V>(p.turned + k * p.ldw + v * L);
    }
    for (int64_t r = 0; r < Rows; ++r) {
      if constexpr (Complex) {
        const R a = p.x[r * p.ldx + 2 * k], b = p.x[r * p.ldx + 2 * k + 1];
        for (int64_t v = 0; v < Vecs; ++v) {
          acc[r][v] = multiply_add(a, wk[v], acc[r][v]);
          acc[r][v] = multiply_add(b, tk[v], acc[r][v]);
        }
      } else {
        const R a = p.x[r * p.ldx + k];
        for (int64_t v = 0; v < Vecs; ++v) acc[r][v] = multiply_add(a, wk[v], acc[r][v]);
      }
    }
  }
}

// The first n (< lanes) lanes of v to p: fixed-size copies of a half, a quarter and an eighth of
// the vector (plain vector and scalar stores). A copy of a run-time size compiles to `rep movs`,
// whose start-up cost would dominate a narrow product's time (the 2-complex-wide
// neighbour-and-self product of a narrowing layer stores 4 of 8 or 16 lanes per row).
template <int64_t L, class R>
inline void copy_lanes(R* dst, const R* src, int64_t n) {
  int64_t done = 0;
  const auto copy = [&](auto width) {
    constexpr int64_t w = decltype(width)::value;
    if constexpr (w >= 1) {
      if (n - done >= w) {
        std::memcpy(dst + done, src + done, size_t(w) * sizeof(R));
        done += w;
      }
    }
  };
  copy(std::integral_constant<int64_t, L / 2>{});
  copy(std::integral_constant<int64_t, L / 4>{});
  copy(std::integral_constant<int64_t, L / 8>{});
  copy(std::integral_constant<int64_t, L / 16>{});
}
template <class R, class V>
inline void store_lanes(R* p, const V& v, int64_t n) {
  copy_lanes<kLanesOf<V>>(p, reinterpret_cast<const R*>(&v), n);
}
// Lanes [0, n) of a vector from p and the rest zero (store_lanes' mirror).
template <class R, class V>
inline V load_lanes(const R* p, int64_t n) {
  V v{};
  copy_lanes<kLanesOf<V>>(reinterpret_cast<R*>(&v), p, n);
  return v;
}

// Rows x (Vecs vectors) of out, `lanes` of them real (the rest of the last vector not stored):
// out = sum of the operands' products (from zero: nothing is read from out).
template <class R, size_t Bytes, bool Complex, int64_t Rows, int64_t Vecs>
inline void product_tile(const Operand<R>* ops, int count, int64_t row, R* out, int64_t ldo,
                         int64_t lanes) {
  using V = Vector<R, Bytes>;
  constexpr int64_t L = kLanes<R, Bytes>;
  V acc[Rows][Vecs];
  for (int64_t r = 0; r < Rows; ++r)
    for (int64_t v = 0; v < Vecs; ++v) acc[r][v] = V{};
  for (int i = 0; i < count; ++i) {
    Operand<R> p = ops[i];
    p.x += row * p.ldx;
    accumulate<R, Bytes, Complex, Rows, Vecs>(acc, p);
  }
  const bool full = lanes == Vecs * L;  // whole vectors: fixed-size stores
  for (int64_t r = 0; r < Rows; ++r)
    for (int64_t v = 0; v < Vecs; ++v) {
      if (full) {
        store(out + r * ldo + v * L, acc[r][v]);
      } else {
        const int64_t n = std::clamp<int64_t>(lanes - v * L, 0, L);
        if (n == L)
          store(out + r * ldo + v * L, acc[r][v]);
        else
          store_lanes(out + r * ldo + v * L, acc[r][v], n);
      }
    }
}

// Every row of one column block of Vecs vectors: tiles of kTileRows rows, then the last `left`
// (< a full tile) rows as one tile of that many rows: one row at a time would leave the adders
// waiting on a single chain, which in a short product takes a visible share of its time.
template <class R, size_t Bytes, bool Complex, int64_t Vecs>
void product_columns(const Operand<R>* ops, int count, int64_t rows, R* out, int64_t ldo,
                     int64_t lanes) {
  constexpr int64_t tile = kTileRows<Vecs>;
  int64_t i = 0;
  for (; i + tile <= rows; i += tile)
    product_tile<R, Bytes, Complex, tile, Vecs>(ops, count, i, out + i * ldo, ldo, lanes);
  with_count<tile>(rows - i, [&]<int64_t Rows>() CVGNN_KERNEL_INLINE {
    product_tile<R, Bytes, Complex, Rows, Vecs>(ops, count, i, out + i * ldo, ldo, lanes);
  });
}

// ---- narrow float rows at 64-byte vectors --------------------------------------------------
// Narrow float and complex<float> products (at most four reals a row: a narrowing layer's
// self-and-neighbour product of one or two complex channels, or up to four real ones), where a
// tile along the columns (above) fills a quarter or half of each vector: here each 16-byte
// quarter of a vector holds one row's output reals, so a vector runs four rows. One load a row
// brings four of x's reals (complex: (a_k, b_k, a_k+1, b_k+1)), and in-quarter shuffles spread
// each over its row's quarter; every element gets acc + a w_k over k in order from zero
// (complex: acc + a u, then acc + b (-v), and + a v, + b u on the imaginary lane): the
// product_tile sums, so the same bits.
namespace packed {
using Quarter = Vector<float, 16>;
using Whole = Vector<float, 64>;

inline Whole join_quarters(Quarter q0, Quarter q1, Quarter q2, Quarter q3) {
  using Half = Vector<float, 32>;
  const Half h0 = shuffle<Half, 0, 1, 2, 3, 4, 5, 6, 7>(q0, q1);
  const Half h1 = shuffle<Half, 0, 1, 2, 3, 4, 5, 6, 7>(q2, q3);
  return shuffle<Whole, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15>(h0, h1);
}
// Lane I of every quarter on the whole quarter.
template <int I>
inline Whole spread_in_quarters(Whole v) {
  return permute<I, I, I, I, 4 + I, 4 + I, 4 + I, 4 + I, 8 + I, 8 + I, 8 + I, 8 + I, 12 + I, 12 + I,
                 12 + I, 12 + I>(v);
}
// Four reals from each of p, p + ld, p + 2 ld, p + 3 ld, one quarter each. With AVX-512 a load
// and three inserts from memory (GCC builds join_quarters of four loads with twice the
// shuffles).
inline Whole load_quarters(const float* p, int64_t ld) {
#if defined(__AVX512F__)
  __m512 v = _mm512_castps128_ps512(_mm_loadu_ps(p));
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + ld), 1);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + 2 * ld), 2);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + 3 * ld), 3);
  return Whole(v);
#else
  return join_quarters(load<Quarter>(p), load<Quarter>(p + ld), load<Quarter>(p + 2 * ld),
                       load<Quarter>(p + 3 * ld));
#endif
}
inline Whole quarter_on_all(const float* p) {
  const Quarter q = load<Quarter>(p);
  return join_quarters(q, q, q, q);
}

// The multiplier of real lane j (0-3) of x's reals [at, at + 4) on every quarter: w's row k for
// a real product; for a complex one, lane pairs are (a, b) of one k, against w's row k and the
// turned row (the a u, then b (-v) of the same element).
template <bool Complex>
inline Whole lane_multiplier(const Operand<float>& p, int64_t at, int j) {
  if constexpr (Complex)
    return quarter_on_all((j % 2 == 0 ? p.w : p.turned) + (at + j) / 2 * p.ldw);
  else
    return quarter_on_all(p.w + (at + j) * p.ldw);
}

// Rows [row, row + 4 Groups) of a narrow product (`lanes` <= 4 reals a row): four of x's reals
// per step, one quarter a row, spread lane by lane over the row's quarter.
template <bool Complex, int64_t Groups>
inline void rows_tile(const Operand<float>* ops, int count, int64_t row, float* out, int64_t ldo,
                      int64_t lanes, int64_t ahead, int64_t prefetch_rows) {
  Whole acc[Groups];
  for (int64_t g = 0; g < Groups; ++g) acc[g] = Whole{};
  for (int i = 0; i < count; ++i) {
    const Operand<float>& p = ops[i];
    const float* x = p.x + row * p.ldx;
    const int64_t reals = Complex ? 2 * p.depth : p.depth;
    // The rows of a tile `ahead` rows on, a cache line at a time (from memory, the tile's
    // column-wise walk over rows `ldx` apart defeats the hardware prefetcher, and the product
    // then falls short of the memory bandwidth).
    for (int64_t r = 0; r < prefetch_rows; ++r)
      for (int64_t at = 0; at < reals; at += 16) __builtin_prefetch(x + (ahead + r) * p.ldx + at);
    int64_t at = 0;
    for (; at + 4 <= reals; at += 4) {
      const Whole m0 = lane_multiplier<Complex>(p, at, 0), m1 = lane_multiplier<Complex>(p, at, 1);
      const Whole m2 = lane_multiplier<Complex>(p, at, 2), m3 = lane_multiplier<Complex>(p, at, 3);
      for (int64_t g = 0; g < Groups; ++g) {
        const Whole v = load_quarters(x + 4 * g * p.ldx + at, p.ldx);
        acc[g] = multiply_add(spread_in_quarters<0>(v), m0, acc[g]);
        acc[g] = multiply_add(spread_in_quarters<1>(v), m1, acc[g]);
        acc[g] = multiply_add(spread_in_quarters<2>(v), m2, acc[g]);
        acc[g] = multiply_add(spread_in_quarters<3>(v), m3, acc[g]);
      }
    }
    if (const int64_t rest = reals - at; rest > 0) {  // 1 to 3 reals (complex: 2, one k)
      Whole m[3];
      for (int j = 0; j < rest; ++j) m[j] = lane_multiplier<Complex>(p, at, j);
      for (int64_t g = 0; g < Groups; ++g) {
        const float* xg = x + 4 * g * p.ldx + at;
        Quarter q[4] = {};
        for (int r = 0; r < 4; ++r)
          std::memcpy(&q[r], xg + r * p.ldx, size_t(rest) * sizeof(float));
        const Whole v = join_quarters(q[0], q[1], q[2], q[3]);
        acc[g] = multiply_add(spread_in_quarters<0>(v), m[0], acc[g]);
        if (rest > 1) acc[g] = multiply_add(spread_in_quarters<1>(v), m[1], acc[g]);
        if (rest > 2) acc[g] = multiply_add(spread_in_quarters<2>(v), m[2], acc[g]);
      }
    }
  }
  for (int64_t g = 0; g < Groups; ++g)
    for (int r = 0; r < 4; ++r) {
      float* o = out + (4 * g + r) * ldo;
      const float* a = reinterpret_cast<const float*>(&acc[g]) + 4 * r;
      switch (lanes) {  // fixed-size copies (copy_lanes says why)
        case 4:
          std::memcpy(o, a, 4 * sizeof(float));
          break;
        case 3:
          std::memcpy(o, a, 3 * sizeof(float));
          break;
        case 2:
          std::memcpy(o, a, 2 * sizeof(float));
          break;
        default:
          std::memcpy(o, a, sizeof(float));
          break;
      }
    }
}

constexpr int64_t kGroups = 6, kTile = 4 * kGroups;

// Tiles of 24 rows (six accumulator chains, each two dependent adds a k), then of 4; returns the
// rows done (the last rows, fewer than 4, are left to product_columns, whose bits are the same).
// With `from_memory`, each tile fetches the rows of a tile about 8 KiB of operand rows ahead,
// for complex products of at least 256 bytes a row only: such rows, walked down a tile, defeat
// the hardware prefetcher, which keeps up with narrower complex rows and with every real shape
// (there the extra loads only cost time, as they do in cache).
template <bool Complex>
inline int64_t rows_product(const Operand<float>* ops, int count, int64_t rows, float* out,
                            int64_t ldo, int64_t lanes, bool from_memory) {
  int64_t row_bytes = 0;
  for (int i = 0; i < count; ++i)
    row_bytes += (Complex ? 2 : 1) * ops[i].depth * int64_t(sizeof(float));
  const bool prefetch = Complex && from_memory && row_bytes >= 256;
  const int64_t ahead =
      std::max<int64_t>(1, (8192 / std::max<int64_t>(row_bytes, 1)) / kTile) * kTile;
  int64_t i = 0;
  for (; i + kTile <= rows; i += kTile) {
    const int64_t next = prefetch ? std::clamp<int64_t>(rows - i - ahead, 0, kTile) : 0;
    rows_tile<Complex, kGroups>(ops, count, i, out + i * ldo, ldo, lanes, ahead, next);
  }
  for (; i + 4 <= rows; i += 4)
    rows_tile<Complex, 1>(ops, count, i, out + i * ldo, ldo, lanes, 0, 0);
  return i;
}
}  // namespace packed

// Whether the product of rows of `total` reals takes the packed kernel above: float rows of at
// most four reals, at 64-byte vectors (a quarter is then a 16-byte vector).
template <class R>
constexpr bool takes_packed(int64_t total) {
  return kRowBytes == 64 && std::is_same_v<R, float> && total <= 4;
}

// Rows [0, rows) of out (reals, leading dimension ldo) = the sum over the operands (x at row 0)
// of x w, on `total` reals a row. Column blocks two vectors wide, then one, then half a vector
// for a narrow rest; narrow float rows at 64 bytes take the packed kernel. The padded stride
// covers every block's reads.
template <class R, bool Complex>
void product(const Operand<R>* operands, int count, int64_t rows, R* out, int64_t ldo,
             int64_t total, bool from_memory) {
  constexpr int64_t L = kLanes<R>;
  if (rows == 0) return;  // nothing to write (and `out` may be null)
  for (int64_t j = 0; j < total;) {
    const int64_t left = total - j;
    Operand<R> ops[kMaxTerms] = {};
    for (int i = 0; i < count; ++i) {
      ops[i] = operands[i];
      // A term with K = 0 adds nothing and has no rows of w to point into.
      if (ops[i].depth == 0) ops[i].w = ops[i].turned = nullptr;
      if (ops[i].w) ops[i].w += j;
      if (ops[i].turned) ops[i].turned += j;
    }
    if constexpr (std::is_same_v<R, float> && kRowBytes == 64) {
      if (takes_packed<R>(total)) {
        const int64_t done =
            packed::rows_product<Complex>(ops, count, rows, out, ldo, total, from_memory);
        for (int i = 0; i < count; ++i) ops[i].x += done * ops[i].ldx;
        product_columns<R, kHalfBytes, Complex, 1>(ops, count, rows - done, out + done * ldo, ldo,
                                                   total);
        break;
      }
    }
    if (left > L) {
      const int64_t lanes = std::min(2 * L, left);
      product_columns<R, kRowBytes, Complex, 2>(ops, count, rows, out + j, ldo, lanes);
      j += lanes;
      continue;
    }
    if constexpr (kHalfBytes >= 16) {
      if (left <= L / 2) {
        product_columns<R, kHalfBytes, Complex, 1>(ops, count, rows, out + j, ldo, left);
        j += left;
        continue;
      }
    }
    product_columns<R, kRowBytes, Complex, 1>(ops, count, rows, out + j, ldo, left);
    j += left;
  }
}

// ---- the weight gradient -------------------------------------------------------------------

// (u, v) pairs -> (v, -u) pairs: g's lanes for the b term of conj(a + i b) (u + i v).
template <class V>
inline V turned_conjugate(V g) {
  return swap_pairs(g) * -imaginary_sign<V>();
}

// A tile of the weight gradient: Rows consecutive k (x's columns from `x`) against Vecs
// vectors of g's columns (from `g`): out[i, :] += sum over r of conj(x[r, i]) g[r, :].
template <class R, size_t Bytes, bool Complex, int64_t Rows, int64_t Vecs>
inline void adjoint_tile(const R* x, int64_t ldx, const R* g, int64_t ldg, int64_t rows, R* out,
                         int64_t ldo) {
  using V = Vector<R, Bytes>;
  constexpr int64_t L = kLanes<R, Bytes>;
  V acc[Rows][Vecs];
  for (int64_t i = 0; i < Rows; ++i)
    for (int64_t v = 0; v < Vecs; ++v) acc[i][v] = V{};
  for (int64_t r = 0; r < rows; ++r) {
    V gv[Vecs], tv[Vecs];
    for (int64_t v = 0; v < Vecs; ++v) {
      gv[v] = load<V>(g + r * ldg + v * L);
      if constexpr (Complex) tv[v] = turned_conjugate(gv[v]);
    }
    const R* xr = x + r * ldx;
    for (int64_t i = 0; i < Rows; ++i) {
      if constexpr (Complex) {
        const R a = xr[2 * i], b = xr[2 * i + 1];
        for (int64_t v = 0; v < Vecs; ++v) {
          acc[i][v] = multiply_add(a, gv[v], acc[i][v]);
          acc[i][v] = multiply_add(b, tv[v], acc[i][v]);
        }
      } else {
        const R a = xr[i];
        for (int64_t v = 0; v < Vecs; ++v) acc[i][v] = multiply_add(a, gv[v], acc[i][v]);
      }
    }
  }
  for (int64_t i = 0; i < Rows; ++i)
    for (int64_t v = 0; v < Vecs; ++v)
      store(out + i * ldo + v * L, load<V>(out + i * ldo + v * L) + acc[i][v]);
}

// Every k of one column block of Vecs vectors: tiles of kTileRows k, then the last ones (fewer
// than a tile) as one tile of that many k.
template <class R, size_t Bytes, bool Complex, int64_t Vecs>
void adjoint_columns(const R* x, int64_t ldx, int64_t depth, const R* g, int64_t ldg, int64_t rows,
                     R* out, int64_t ldo) {
  constexpr int64_t tile = kTileRows<Vecs>, scale = Complex ? 2 : 1;
  int64_t k = 0;
  for (; k + tile <= depth; k += tile)
    adjoint_tile<R, Bytes, Complex, tile, Vecs>(x + scale * k, ldx, g, ldg, rows, out + k * ldo,
                                                ldo);
  with_count<tile>(depth - k, [&]<int64_t Rows>() CVGNN_KERNEL_INLINE {
    adjoint_tile<R, Bytes, Complex, Rows, Vecs>(x + scale * k, ldx, g, ldg, rows, out + k * ldo,
                                                ldo);
  });
}

// The complex value at p, (re, im), on every pair of lanes.
template <class V, class R>
inline V broadcast_pair(const R* p) {
  if constexpr (sizeof(R) == 4) {
    // A float pair as one 64-bit integer, broadcast (an 8-byte vector shuffled up went
    // through the stack, and each load then waited on a store it could not forward from).
    using Bits = Vector<std::uint64_t, sizeof(V)>;
    std::uint64_t pair;
    std::memcpy(&pair, p, sizeof(pair));
    const Bits bits = pair - Bits{};
    V v;
    std::memcpy(&v, &bits, sizeof(V));
    return v;
  } else {
    using Pair = typename VectorTypes<R>::Pair;
    const Pair pair = load<Pair>(p);
    return [&]<std::size_t... I>(std::index_sequence<I...>) {
      return shuffle<V, int(I % 2)...>(pair, pair);
    }
    (std::make_index_sequence<size_t(kLanesOf<V>)>{});
  }
}

// Lane i <- lane i & ~1 (complex: the real part on both lanes of a pair) or i | 1 (the
// imaginary part).
struct RealParts {
  static constexpr int at(int i) { return i & ~1; }
};
struct ImaginaryParts {
  static constexpr int at(int i) { return i | 1; }
};

// The weight gradient when a row of g is narrower than half a vector (a narrowing layer's one or
// two complex output columns, where a tile along g's columns would leave most lanes idle): here
// the lanes run along k, x's columns, and each of g's Cols columns has its own accumulators.
// acc[j][v] holds out[k, j] for the k of vector v (complex: a (re, im) pair a k). Every element
// is the sum adjoint_tile forms, term for term: over r in order, from zero, a u then b v on the
// real lane and a v then b (-u) on the imaginary one, so the bits do not depend on the kernel.
// `lanes`: the reals of x's row this tile covers (the last vector may be partial).
template <class R, size_t Bytes, bool Complex, int64_t Vecs, int64_t Cols>
void adjoint_across_tile(const R* x, int64_t ldx, const R* g, int64_t ldg, int64_t rows, R* out,
                         int64_t ldo, int64_t lanes) {
  using V = Vector<R, Bytes>;
  constexpr int64_t L = kLanes<R, Bytes>;
  const bool full = lanes == Vecs * L;
  V acc[Cols][Vecs];
  for (int64_t j = 0; j < Cols; ++j)
    for (int64_t v = 0; v < Vecs; ++v) acc[j][v] = V{};
  for (int64_t r = 0; r < rows; ++r) {
    const R* xr = x + r * ldx;
    const R* gr = g + r * ldg;
    V xv[Vecs];
    for (int64_t v = 0; v < Vecs; ++v) {
      if (full || (v + 1) * L <= lanes)
        xv[v] = load<V>(xr + v * L);
      else
        xv[v] = load_lanes<R, V>(xr + v * L, std::max<int64_t>(lanes - v * L, 0));
    }
    if constexpr (Complex) {
      V re[Vecs], im[Vecs];
      for (int64_t v = 0; v < Vecs; ++v) {
        re[v] = permute_by(xv[v], RealParts{});
        im[v] = permute_by(xv[v], ImaginaryParts{});
      }
      for (int64_t j = 0; j < Cols; ++j) {
        // (u, w) and (w, -u) on every pair of lanes: one broadcast of the pair, one shuffle
        // (filled lane by lane, they would take 32 masked broadcasts a row).
        const V gv = broadcast_pair<V>(gr + 2 * j);
        const V tv = turned_conjugate(gv);
        for (int64_t v = 0; v < Vecs; ++v) {
          const V first = re[v] * gv;  // own statements: never fused
          acc[j][v] = acc[j][v] + first;
          const V second = im[v] * tv;
          acc[j][v] = acc[j][v] + second;
        }
      }
    } else {
      for (int64_t j = 0; j < Cols; ++j) {
        const V gj = gr[j] - V{};  // broadcast (exact: x - 0 = x)
        for (int64_t v = 0; v < Vecs; ++v) {
          const V product = xv[v] * gj;
          acc[j][v] = acc[j][v] + product;
        }
      }
    }
  }
  constexpr int64_t per = Complex ? 2 : 1;  // reals a k
  for (int64_t v = 0; v < Vecs; ++v)
    for (int64_t i = 0; i < L && v * L + i < lanes; i += per) {
      const int64_t k = (v * L + i) / per;
      for (int64_t j = 0; j < Cols; ++j)
        for (int64_t c = 0; c < per; ++c) out[per * (k * ldo + j) + c] += acc[j][v][i + c];
    }
}

// Every k of the narrow-g weight gradient: tiles of Vecs vectors along x's row, then single
// vectors, the last one partial when the row's reals are not whole vectors.
template <class R, bool Complex, int64_t Cols>
void adjoint_across(const R* x, int64_t ldx, int64_t depth, const R* g, int64_t ldg, int64_t rows,
                    R* out, int64_t ldo) {
  constexpr int64_t L = kLanes<R>, per = Complex ? 2 : 1;
  constexpr int64_t Vecs = Cols <= 3 ? 4 : 2;
  const int64_t total = per * depth;
  int64_t c = 0;
  for (; c + Vecs * L <= total; c += Vecs * L)
    adjoint_across_tile<R, kRowBytes, Complex, Vecs, Cols>(x + c, ldx, g, ldg, rows, out + c * ldo,
                                                           ldo, Vecs * L);
  for (; c < total; c += L)
    adjoint_across_tile<R, kRowBytes, Complex, 1, Cols>(x + c, ldx, g, ldg, rows, out + c * ldo,
                                                        ldo, std::min<int64_t>(L, total - c));
}

// Whether add_adjoint_product takes rows of g of `cols` columns (`total` reals): whole half
// vectors, or narrower than half a vector and at most kMaxAcrossColumns columns.
template <class R>
constexpr bool adjoint_takes(int64_t total, int64_t cols) {
  constexpr int64_t H = kLanes<R, kHalfBytes>;
  return total % H == 0 || (total < H && cols <= kMaxAcrossColumns);
}

// out[k, :] (reals, leading dimension ldo in elements) += sum over r in [0, rows) of
// conj(x[r, k]) g[r, :] for k < depth (x and g in reals, leading dimensions ldx and ldg in
// reals). Returns false, writing nothing, for rows of g it does not take (adjoint_takes).
template <class R, bool Complex>
bool add_adjoint_product(R* out, int64_t ldo, const R* x, int64_t ldx, int64_t depth, const R* g,
                         int64_t ldg, int64_t cols, int64_t rows) {
  constexpr int64_t L = kLanes<R>, scale = Complex ? 2 : 1;
  constexpr int64_t H = kLanes<R, kHalfBytes>;
  const int64_t total = scale * cols;
  if (!adjoint_takes<R>(total, cols)) return false;
  // Nothing to add (and an empty operand may have no storage to point into).
  if (rows == 0 || depth == 0 || cols == 0) return true;
  if (total < H) {
    dispatch_value<1, 2, 3, 4, 5, 6, 7>(cols, [&]<int Cols>() CVGNN_KERNEL_INLINE {
      adjoint_across<R, Complex, Cols>(x, ldx, depth, g, ldg, rows, out, ldo);
    });
    return true;
  }
  // Column blocks four vectors wide (a block of rows of g is then read in whole cache lines,
  // row after row, once per tile of k: two blocks of two vectors each read every other pair of
  // lines, which is slow when g comes from memory), then two, one, and half a vector (a row of g
  // is whole halves).
  for (int64_t j = 0; j < total;) {
    const int64_t left = total - j;
    if (left >= 4 * L) {
      adjoint_columns<R, kRowBytes, Complex, 4>(x, ldx, depth, g + j, ldg, rows, out + j,
                                                scale * ldo);
      j += 4 * L;
    } else if (left >= 2 * L) {
      adjoint_columns<R, kRowBytes, Complex, 2>(x, ldx, depth, g + j, ldg, rows, out + j,
                                                scale * ldo);
      j += 2 * L;
    } else if (left >= L) {
      adjoint_columns<R, kRowBytes, Complex, 1>(x, ldx, depth, g + j, ldg, rows, out + j,
                                                scale * ldo);
      j += L;
    } else {
      adjoint_columns<R, kHalfBytes, Complex, 1>(x, ldx, depth, g + j, ldg, rows, out + j,
                                                 scale * ldo);
      j += H;
    }
  }
  return true;
}

}  // namespace row_invariant
CVGNN_KERNELS_END
}  // namespace cvgnn::core::kernels
