// The row-invariant product (row_invariant_product.h). The kernel works on reals: a complex row
// is its interleaved (re, im) pairs, and the complex product is acc <- acc + a w_k, then
// acc + b w_k' on every lane, with w_k' = (-v, u) per element formed once per product (no
// shuffles in the inner loop). Tiles of kTileRows rows share each loaded row of w; w's rows are
// padded with zeros to whole vectors, so every lane of every tile (the last columns too) runs
// the same vector instructions. Compiled, like the rest of the library, without contraction.
#include "row_invariant_product.h"

#include <algorithm>
#include <complex>
#include <cstdint>
#include <cstring>
#ifdef __AVX512F__
#include <immintrin.h>
#endif
#include <string>
#include <type_traits>
#include <utility>

#include "cvgnn/core/error.h"

// The vector helpers below take and return GCC vectors by value. Without AVX enabled (a build
// without CVGNN_NATIVE) the compiler notes that this ABI differs from an AVX build's; they are
// file-local and never cross a library boundary, so the note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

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
// (Four vectors wide, for the weight gradient: three k of 4 vectors each.)
template <int64_t Vecs>
constexpr int64_t kTileRows = Vecs == 4   ? 3
                              : Vecs == 2 ? 6
                                          : 12;
// The widest g (columns) the weight gradient's across-k kernel takes (adjoint_across).
constexpr int64_t kMaxAcrossColumns = 7;

// c + a b on every lane: a multiply, then an add, never fused (this file is compiled without
// contraction: -ffp-contract=off, core/CMakeLists.txt), so every build and every lane rounds the
// same way. It is also the faster form on AMD Zen, whose adders and multipliers are separate pipes
// (explicit FMA intrinsics run this kernel clearly slower than separate multiplies and adds).
template <class R, class V>
inline V multiply_add(R a, V b, V c) {
  const V product = a * b;  // its own statement: not fused even where contraction is "on"
  return c + product;
}

// One operand of the tile loop: rows of x (reals, leading dimension ldx) against padded w.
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
      std::memcpy(&wk[v], p.w + k * p.ldw + v * L, sizeof(V));
      if constexpr (Complex) std::memcpy(&tk[v], p.turned + k * p.ldw + v * L, sizeof(V));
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
  copy_lanes<int64_t(sizeof(V) / sizeof(R))>(p, reinterpret_cast<const R*>(&v), n);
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
        std::memcpy(out + r * ldo + v * L, &acc[r][v], sizeof(V));
      } else {
        const int64_t n = std::clamp<int64_t>(lanes - v * L, 0, L);
        if (n == L)
          std::memcpy(out + r * ldo + v * L, &acc[r][v], sizeof(V));
        else
          store_lanes(out + r * ldo + v * L, acc[r][v], n);
      }
    }
}

// The last `left` (< a full tile) rows as one tile of that many rows: one row at a time would
// leave the adders waiting on a single chain, which in a short product takes a visible share of
// its time.
template <class R, size_t Bytes, bool Complex, int64_t Vecs, int64_t Rows = 1>
inline void product_rest(int64_t left, const Operand<R>* ops, int count, int64_t row, R* out,
                         int64_t ldo, int64_t lanes) {
  if constexpr (Rows < kTileRows<Vecs>) {
    if (left == Rows)
      return product_tile<R, Bytes, Complex, Rows, Vecs>(ops, count, row, out, ldo, lanes);
    product_rest<R, Bytes, Complex, Vecs, Rows + 1>(left, ops, count, row, out, ldo, lanes);
  }
}

template <class R, size_t Bytes, bool Complex, int64_t Vecs>
void product_columns(const Operand<R>* ops, int count, int64_t rows, R* out, int64_t ldo,
                     int64_t lanes) {
  constexpr int64_t tile = kTileRows<Vecs>;
  int64_t i = 0;
  for (; i + tile <= rows; i += tile)
    product_tile<R, Bytes, Complex, tile, Vecs>(ops, count, i, out + i * ldo, ldo, lanes);
  if (i < rows)
    product_rest<R, Bytes, Complex, Vecs>(rows - i, ops, count, i, out + i * ldo, ldo, lanes);
}

#ifdef __AVX512F__
// Narrow float and complex<float> products (at most four reals a row: a narrowing layer's
// self-and-neighbour product of one or two complex channels, or up to four real ones), where a
// tile along the columns (above) fills a quarter or half of each vector: here each 128-bit
// quarter of a vector holds one row's output reals, so a vector runs four rows. One load a row
// brings four of x's reals (complex: (a_k, b_k, a_k+1, b_k+1)), and in-quarter shuffles spread
// each over its row's quarter; every element gets acc + a w_k over k in order from zero
// (complex: acc + a u, then acc + b (-v), and + a v, + b u on the imaginary lane): the
// product_tile sums, so the same bits.
using Quarter = Vector<float, 16>;
using Whole = Vector<float, 64>;

inline Whole join_quarters(Quarter q0, Quarter q1, Quarter q2, Quarter q3) {
  typedef float Half __attribute__((vector_size(32)));
  const Half h0 = __builtin_shufflevector(q0, q1, 0, 1, 2, 3, 4, 5, 6, 7);
  const Half h1 = __builtin_shufflevector(q2, q3, 0, 1, 2, 3, 4, 5, 6, 7);
  return __builtin_shufflevector(h0, h1, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
}
// Lane I of every quarter on the whole quarter.
template <int I>
inline Whole spread_in_quarters(Whole v) {
  return __builtin_shufflevector(v, v, I, I, I, I, 4 + I, 4 + I, 4 + I, 4 + I, 8 + I, 8 + I, 8 + I,
                                 8 + I, 12 + I, 12 + I, 12 + I, 12 + I);
}
// Four reals from each of p, p + ld, p + 2 ld, p + 3 ld, one quarter each (a load and three
// inserts from memory: GCC builds join_quarters of four loads with twice the shuffles).
inline Whole load_quarters(const float* p, int64_t ld) {
  __m512 v = _mm512_castps128_ps512(_mm_loadu_ps(p));
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + ld), 1);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + 2 * ld), 2);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(p + 3 * ld), 3);
  return Whole(v);
}
inline Whole quarter_on_all(const float* p) {
  Quarter q;
  std::memcpy(&q, p, sizeof(q));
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
inline void packed_rows_tile(const Operand<float>* ops, int count, int64_t row, float* out,
                             int64_t ldo, int64_t lanes, int64_t ahead, int64_t prefetch_rows) {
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
      switch (lanes) {  // fixed-size copies (copy_lanes above says why)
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

// Tiles of 24 rows (six accumulator chains, each two dependent adds a k), then of 4; the last
// rows (fewer than 4) go to product_columns, whose bits are the same.
// With `from_memory`, each tile fetches the rows of a tile about 8 KiB of operand rows ahead,
// for complex products of at least 256 bytes a row only: such rows, walked down a tile, defeat
// the hardware prefetcher, which keeps up with narrower complex rows and with every real shape
// (there the extra loads only cost time, as they do in cache).
template <bool Complex>
inline int64_t packed_rows_product(const Operand<float>* ops, int count, int64_t rows, float* out,
                                   int64_t ldo, int64_t lanes, bool from_memory) {
  constexpr int64_t kGroups = 6, kTile = 4 * kGroups;
  int64_t row_bytes = 0;
  for (int i = 0; i < count; ++i)
    row_bytes += (Complex ? 2 : 1) * ops[i].depth * int64_t(sizeof(float));
  const bool prefetch = Complex && from_memory && row_bytes >= 256;
  const int64_t ahead =
      std::max<int64_t>(1, (8192 / std::max<int64_t>(row_bytes, 1)) / kTile) * kTile;
  int64_t i = 0;
  for (; i + kTile <= rows; i += kTile) {
    const int64_t next = prefetch ? std::clamp<int64_t>(rows - i - ahead, 0, kTile) : 0;
    packed_rows_tile<Complex, kGroups>(ops, count, i, out + i * ldo, ldo, lanes, ahead, next);
  }
  for (; i + 4 <= rows; i += 4)
    packed_rows_tile<Complex, 1>(ops, count, i, out + i * ldo, ldo, lanes, 0, 0);
  return i;
}
#endif

template <class T>
inline T conj_of(T v) {
  if constexpr (is_complex_v<T>)
    return std::conj(v);
  else
    return v;
}

// (u, v) pairs -> (v, -u) pairs: g's lanes for the b term of conj(a + i b) (u + i v).
template <class V, std::size_t... I>
inline V turned_conjugate(V g, std::index_sequence<I...>) {
  using R = std::remove_reference_t<decltype(g[0])>;
  const V sign = {(I % 2 == 0 ? R(1) : R(-1))...};
  return __builtin_shufflevector(g, g, (I ^ 1)...) * sign;
}

// A tile of the weight gradient: Rows consecutive k (x's columns from `x`) against Vecs
// vectors of g's columns (from `g`): out[i, :] += sum over r of conj(x[r, i]) g[r, :].
template <class R, size_t Bytes, bool Complex, int64_t Rows, int64_t Vecs>
inline void adjoint_tile(const R* x, int64_t ldx, const R* g, int64_t ldg, int64_t rows, R* out,
                         int64_t ldo) {
  using V = Vector<R, Bytes>;
  constexpr int64_t L = kLanes<R, Bytes>;
  constexpr auto lanes = std::make_index_sequence<size_t(L)>{};
  V acc[Rows][Vecs];
  for (int64_t i = 0; i < Rows; ++i)
    for (int64_t v = 0; v < Vecs; ++v) acc[i][v] = V{};
  for (int64_t r = 0; r < rows; ++r) {
    V gv[Vecs], tv[Vecs];
    for (int64_t v = 0; v < Vecs; ++v) {
      std::memcpy(&gv[v], g + r * ldg + v * L, sizeof(V));
      if constexpr (Complex) tv[v] = turned_conjugate(gv[v], lanes);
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
    for (int64_t v = 0; v < Vecs; ++v) {
      V o;
      std::memcpy(&o, out + i * ldo + v * L, sizeof(V));
      o += acc[i][v];
      std::memcpy(out + i * ldo + v * L, &o, sizeof(V));
    }
}

// The last `count` (< a full tile) k of a column block, as one tile of that many rows.
template <class R, size_t Bytes, bool Complex, int64_t Vecs, int64_t Rows = 1>
inline void adjoint_rest(int64_t count, const R* x, int64_t ldx, const R* g, int64_t ldg,
                         int64_t rows, R* out, int64_t ldo) {
  if constexpr (Rows < kTileRows<Vecs>) {
    if (count == Rows)
      return adjoint_tile<R, Bytes, Complex, Rows, Vecs>(x, ldx, g, ldg, rows, out, ldo);
    adjoint_rest<R, Bytes, Complex, Vecs, Rows + 1>(count, x, ldx, g, ldg, rows, out, ldo);
  }
}

// Every k of one column block of Vecs vectors: tiles of kTileRows k, then the rest.
template <class R, size_t Bytes, bool Complex, int64_t Vecs>
void adjoint_columns(const R* x, int64_t ldx, int64_t depth, const R* g, int64_t ldg, int64_t rows,
                     R* out, int64_t ldo) {
  constexpr int64_t tile = kTileRows<Vecs>, scale = Complex ? 2 : 1;
  int64_t k = 0;
  for (; k + tile <= depth; k += tile)
    adjoint_tile<R, Bytes, Complex, tile, Vecs>(x + scale * k, ldx, g, ldg, rows, out + k * ldo,
                                                ldo);
  if (k < depth)
    adjoint_rest<R, Bytes, Complex, Vecs>(depth - k, x + scale * k, ldx, g, ldg, rows,
                                          out + k * ldo, ldo);
}

// Lanes [0, n) of v from p and the rest zero (store_lanes' mirror).
template <class R, class V>
inline V load_lanes(const R* p, int64_t n) {
  V v{};
  copy_lanes<int64_t(sizeof(V) / sizeof(R))>(reinterpret_cast<R*>(&v), p, n);
  return v;
}

// The complex value at p, (re, im), on every pair of lanes.
template <class V, class R, std::size_t... I>
inline V broadcast_pair(const R* p, std::index_sequence<I...>) {
  if constexpr (sizeof(R) == 4) {
    // A float pair as one 64-bit integer, broadcast (an 8-byte vector shuffled up went
    // through the stack, and each load then waited on a store it could not forward from).
    typedef std::uint64_t Bits __attribute__((vector_size(sizeof(V))));
    std::uint64_t pair;
    std::memcpy(&pair, p, sizeof(pair));
    const Bits bits = pair - Bits{};
    V v;
    std::memcpy(&v, &bits, sizeof(V));
    return v;
  } else {
    typedef R Pair __attribute__((vector_size(2 * sizeof(R))));
    Pair pair;
    std::memcpy(&pair, p, sizeof(Pair));
    return __builtin_shufflevector(pair, pair, (I % 2)...);
  }
}

// Lanes of v at I & ~1 (complex: the real part on both lanes of a pair) or I | 1 (the
// imaginary part).
template <bool Imaginary, class V, std::size_t... I>
inline V duplicate_parts(V v, std::index_sequence<I...>) {
  return __builtin_shufflevector(v, v, (Imaginary ? (I | 1) : (I & ~std::size_t(1)))...);
}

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
  constexpr auto sequence = std::make_index_sequence<size_t(L)>{};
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
        std::memcpy(&xv[v], xr + v * L, sizeof(V));
      else
        xv[v] = load_lanes<R, V>(xr + v * L, std::max<int64_t>(lanes - v * L, 0));
    }
    if constexpr (Complex) {
      V re[Vecs], im[Vecs];
      for (int64_t v = 0; v < Vecs; ++v) {
        re[v] = duplicate_parts<false>(xv[v], sequence);
        im[v] = duplicate_parts<true>(xv[v], sequence);
      }
      for (int64_t j = 0; j < Cols; ++j) {
        // (u, w) and (w, -u) on every pair of lanes: one broadcast of the pair, one shuffle
        // (filled lane by lane, they would take 32 masked broadcasts a row).
        const V gv = broadcast_pair<V>(gr + 2 * j, sequence);
        const V tv = turned_conjugate(gv, sequence);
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

// Every k of the narrow-g weight gradient: tiles of Vecs vectors along x's row, the last one
// partial when the row's reals are not whole vectors.
template <class R, bool Complex, int64_t Cols>
void adjoint_across(const R* x, int64_t ldx, int64_t depth, const R* g, int64_t ldg, int64_t rows,
                    R* out, int64_t ldo) {
  constexpr int64_t L = kLanes<R>, per = Complex ? 2 : 1;
  constexpr int64_t Vecs = Cols <= 3 ? 4 : 2;
  const int64_t total = per * depth;
  int64_t c = 0;
  for (; c + Vecs * L <= total; c += Vecs * L)
    adjoint_across_tile<R, kVectorBytes, Complex, Vecs, Cols>(x + c, ldx, g, ldg, rows,
                                                              out + c * ldo, ldo, Vecs * L);
  for (; c < total; c += L)
    adjoint_across_tile<R, kVectorBytes, Complex, 1, Cols>(x + c, ldx, g, ldg, rows, out + c * ldo,
                                                           ldo, std::min<int64_t>(L, total - c));
}

template <class R, bool Complex, int64_t Cols = 1>
void adjoint_across_columns(int64_t cols, const R* x, int64_t ldx, int64_t depth, const R* g,
                            int64_t ldg, int64_t rows, R* out, int64_t ldo) {
  if constexpr (Cols <= kMaxAcrossColumns) {
    if (cols == Cols)
      return adjoint_across<R, Complex, Cols>(x, ldx, depth, g, ldg, rows, out, ldo);
    adjoint_across_columns<R, Complex, Cols + 1>(cols, x, ldx, depth, g, ldg, rows, out, ldo);
  }
}
}  // namespace

template <class T>
PaddedWeights<T>::PaddedWeights(const T* source, int64_t ld, int64_t rows, int64_t cols,
                                bool adjoint)
    : depth(rows), lanes(is_complex_v<T> ? 2 * cols : cols) {
  constexpr bool kComplex = is_complex_v<T>;
  stride = (lanes + kLanes<R> - 1) / kLanes<R> * kLanes<R>;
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
}

template <class T>
void row_invariant_product(T* out, int64_t ldo, int64_t begin, int64_t end,
                           const RowOperand<T>* operands, int count,
                           [[maybe_unused]] bool from_memory) {
  using R = real_t<T>;
  constexpr bool C = is_complex_v<T>;
  constexpr int64_t L = kLanes<R>, scale = C ? 2 : 1;
  constexpr size_t kHalf = kVectorBytes / 2;
  if (count < 1 || count > kMaxOperands)
    throw Error("row_invariant_product: 1 to " + std::to_string(kMaxOperands) + " operands");
  const int64_t total = operands[0].w->lanes;
  const int64_t rows = end - begin;
  R* o = reinterpret_cast<R*>(out) + scale * begin * ldo;
  // Column blocks two vectors wide, then one, then half a vector for a narrow rest (a width-8
  // float layer fills half an AVX-512 vector). The padded stride covers every block's reads.
  for (int64_t j = 0; j < total;) {
    const int64_t left = total - j;
    Operand<R> ops[kMaxOperands];
    for (int i = 0; i < count; ++i) {
      const PaddedWeights<T>& w = *operands[i].w;
      // A term with K = 0 adds nothing and has no rows of w to point into.
      const bool empty = w.depth == 0;
      ops[i] = {reinterpret_cast<const R*>(operands[i].x) + scale * begin * operands[i].ldx,
                scale * operands[i].ldx,
                empty ? nullptr : w.w.data() + j,
                C && !empty ? w.turned.data() + j : nullptr,
                w.stride,
                w.depth};
    }
#ifdef __AVX512F__
    if constexpr (std::is_same_v<R, float>) {
      if (j == 0 && total <= 4) {
        const int64_t done =
            packed_rows_product<C>(ops, count, rows, o, scale * ldo, total, from_memory);
        for (int i = 0; i < count; ++i) ops[i].x += done * ops[i].ldx;
        product_columns<R, kHalf, C, 1>(ops, count, rows - done, o + done * scale * ldo,
                                        scale * ldo, total);
        break;
      }
    }
#endif
    if (left > L) {
      const int64_t lanes = std::min(2 * L, left);
      product_columns<R, kVectorBytes, C, 2>(ops, count, rows, o + j, scale * ldo, lanes);
      j += lanes;
    } else if (left > L / 2 || kHalf < 16) {
      product_columns<R, kVectorBytes, C, 1>(ops, count, rows, o + j, scale * ldo, left);
      j += left;
    } else {
      product_columns<R, kHalf, C, 1>(ops, count, rows, o + j, scale * ldo, left);
      j += left;
    }
  }
}

template <class T>
bool add_adjoint_row_product(T* out, int64_t ldo, const T* x, int64_t ldx, int64_t depth,
                             const T* g, int64_t ldg, int64_t cols, int64_t rows) {
  using R = real_t<T>;
  constexpr bool C = is_complex_v<T>;
  constexpr int64_t L = kLanes<R>, scale = C ? 2 : 1;
  constexpr size_t kHalf = kVectorBytes / 2;
  constexpr int64_t H = kLanes<R, kHalf>;
  const int64_t total = scale * cols;
  if (total % H != 0 && !(total < H && cols <= kMaxAcrossColumns)) return false;
  // Nothing to add (and an empty operand may have no storage to point into).
  if (rows == 0 || depth == 0 || cols == 0) return true;
  const R* xr = reinterpret_cast<const R*>(x);
  const R* gr = reinterpret_cast<const R*>(g);
  R* o = reinterpret_cast<R*>(out);
  if (total < H && cols <= kMaxAcrossColumns) {
    adjoint_across_columns<R, C>(cols, xr, scale * ldx, depth, gr, scale * ldg, rows, o, ldo);
    return true;
  }
  // Column blocks four vectors wide (a block of rows of g is then read in whole cache lines,
  // row after row, once per tile of k: two blocks of two vectors each read every other pair of
  // lines, which is slow when g comes from memory), then two, one, and half a
  // vector (a row of g is whole halves).
  for (int64_t j = 0; j < total;) {
    const int64_t left = total - j;
    if (left >= 4 * L) {
      adjoint_columns<R, kVectorBytes, C, 4>(xr, scale * ldx, depth, gr + j, scale * ldg, rows,
                                             o + j, scale * ldo);
      j += 4 * L;
    } else if (left >= 2 * L) {
      adjoint_columns<R, kVectorBytes, C, 2>(xr, scale * ldx, depth, gr + j, scale * ldg, rows,
                                             o + j, scale * ldo);
      j += 2 * L;
    } else if (left >= L) {
      adjoint_columns<R, kVectorBytes, C, 1>(xr, scale * ldx, depth, gr + j, scale * ldg, rows,
                                             o + j, scale * ldo);
      j += L;
    } else {
      adjoint_columns<R, kHalf, C, 1>(xr, scale * ldx, depth, gr + j, scale * ldg, rows, o + j,
                                      scale * ldo);
      j += H;
    }
  }
  return true;
}

#define CVGNN_INSTANTIATE(T)                                                                    \
  template struct PaddedWeights<T>;                                                             \
  template void row_invariant_product(T*, int64_t, int64_t, int64_t, const RowOperand<T>*, int, \
                                      bool);                                                    \
  template bool add_adjoint_row_product(T*, int64_t, const T*, int64_t, int64_t, const T*,      \
                                        int64_t, int64_t, int64_t);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core::detail
