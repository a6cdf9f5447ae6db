// Internal (not installed): the one SIMD vocabulary of cvgnn's fused kernels (core/kernels/,
// graph/detail/): vector types and the one width policy, loads and stores, lane shuffles and
// horizontal sums, with the compiler fallbacks in this file alone.
//
// Kernels are written on GCC/Clang vector extensions, so one source serves SSE2, AVX, AVX-512
// and NEON, and a vector wider than the target's registers still compiles (as several
// registers). That is what lets the kernel-reference test (tests/kernels/) build every layout at
// every width on any machine: it compiles the kernels with CVGNN_KERNEL_WIDE_BYTES set to 16, 32
// and 64, and each width's instances live in their own inline namespace (CVGNN_KERNELS_BEGIN),
// so they never collide with the library's.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <utility>

#if defined(__AVX__)
#include <immintrin.h>
#endif

#if !defined(__GNUC__) && !defined(__clang__)
#error "cvgnn's kernels are written on GCC/Clang vector extensions"
#endif

// Kernel helpers take and return vectors (up to 64 bytes) by value. Without AVX enabled (a
// build without CVGNN_NATIVE) the compiler notes that this ABI differs from an AVX build's; the
// helpers are internal and never cross a library boundary, so the note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

// The width policy: vectors as wide as the target's registers (64 bytes with AVX-512, 32 with
// AVX, else 16: SSE2/NEON), unless the including file chooses a width.
#ifndef CVGNN_KERNEL_WIDE_BYTES
#if defined(__AVX512F__)
#define CVGNN_KERNEL_WIDE_BYTES 64
#elif defined(__AVX__)
#define CVGNN_KERNEL_WIDE_BYTES 32
#else
#define CVGNN_KERNEL_WIDE_BYTES 16
#endif
#endif
static_assert(CVGNN_KERNEL_WIDE_BYTES == 16 || CVGNN_KERNEL_WIDE_BYTES == 32 ||
                  CVGNN_KERNEL_WIDE_BYTES == 64,
              "CVGNN_KERNEL_WIDE_BYTES is 16, 32 or 64");

// Code that depends on the width (every kernel with external linkage) goes between these two,
// in an inline namespace named after the width (wide64 ...).
#define CVGNN_KERNEL_CONCAT_(a, b) a##b
#define CVGNN_KERNEL_CONCAT(a, b) CVGNN_KERNEL_CONCAT_(a, b)
#define CVGNN_KERNELS_BEGIN inline namespace CVGNN_KERNEL_CONCAT(wide, CVGNN_KERNEL_WIDE_BYTES) {
#define CVGNN_KERNELS_END }

namespace cvgnn::core::kernels {

inline constexpr int kWideBytes = CVGNN_KERNEL_WIDE_BYTES;

// Vector<R, Bytes>: Bytes / sizeof(R) lanes of R.
template <class R, std::size_t Bytes>
struct VectorOf {
  typedef R type __attribute__((vector_size(Bytes)));
};
template <class R, std::size_t Bytes>
using Vector = typename VectorOf<R, Bytes>::type;

template <class V>
constexpr int kLanesOf = int(sizeof(V) / sizeof(decltype(V{}[0])));

// The vector types a kernel uses for rows of R: full width, 16 bytes (for the columns a wide
// vector leaves over), and one complex pair (8-byte float pair, 16-byte double pair).
template <class R>
struct VectorTypes {
  static constexpr bool single = std::is_same_v<R, float>;
  using Wide = Vector<R, kWideBytes>;
  using Narrow = Vector<R, 16>;
  using Pair = Vector<R, 2 * sizeof(R)>;
};

// H values of R side by side: a vector of H lanes, or R itself for H = 1 (so that kernels over
// H heads serve one head too).
template <class R, int H>
struct HeadVector {
  typedef R type __attribute__((vector_size(sizeof(R) * H)));
};
template <class R>
struct HeadVector<R, 1> {
  using type = R;
};

// ---- shuffles: every one goes through shuffle<Out, I...>(a, b) -----------------------------

template <int I, class In>
inline auto lane_of(In a, In b) {
  if constexpr (I < kLanesOf<In>)
    return a[I];
  else
    return b[I - kLanesOf<In>];
}

// Lanes I... of a followed by b (index i < lanes: a[i], else b[i - lanes]), as a vector Out of
// sizeof...(I) lanes. In registers: assembling vectors through memory makes each load wait for
// stores it cannot forward from. (GCC before 12 has no __builtin_shufflevector.)
template <class Out, int... I, class In>
inline Out shuffle(In a, In b) {
#if defined(__clang__) || __GNUC__ >= 12
  return __builtin_shufflevector(a, b, I...);
#else
  return Out{lane_of<I>(a, b)...};
#endif
}
// Lanes I... of one vector.
template <int... I, class V>
inline V permute(V v) {
  return shuffle<V, I...>(v, v);
}

// The lane permutation Map(i) for i < lanes, as a function of the lane index.
template <class V, class Map, std::size_t... I>
inline V permute_by(V v, Map, std::index_sequence<I...>) {
  return shuffle<V, Map::at(int(I))...>(v, v);
}
template <class V, class Map>
inline V permute_by(V v, Map map) {
  return permute_by(v, map, std::make_index_sequence<kLanesOf<V>>{});
}

// (re, im) pairs -> (im, re) pairs.
struct SwapPairs {
  static constexpr int at(int i) { return i ^ 1; }
};
template <class V>
inline V swap_pairs(V v) {
  return permute_by(v, SwapPairs{});
}

// Lane i <- lane (i + Step) mod lanes.
template <int Step, int L>
struct RotateLanes {
  static constexpr int at(int i) { return (i + Step) % L; }
};
template <int Step, class V>
inline V rotate_lanes(V v) {
  return permute_by(v, RotateLanes<Step, kLanesOf<V>>{});
}

// Lane i <- lane i ^ Step (Step a power of two): swaps neighbouring groups of Step lanes.
template <int Step>
struct FlipLanes {
  static constexpr int at(int i) { return i ^ Step; }
};
template <int Step, class V>
inline V flip_lanes(V v) {
  return permute_by(v, FlipLanes<Step>{});
}

// Every lane of a group of N lanes (N a power of two) gets the group's sum.
template <int N, class V>
inline V group_sums(V v) {
  if constexpr (N >= 2) v += flip_lanes<1>(v);
  if constexpr (N >= 4) v += flip_lanes<2>(v);
  if constexpr (N >= 8) v += flip_lanes<4>(v);
  if constexpr (N >= 16) v += flip_lanes<8>(v);
  return v;
}

// Within each half: lane i <- lane (i + Step) mod (lanes / 2) of the same half.
template <int Step, int L>
struct RotateWithinHalves {
  static constexpr int at(int i) {
    return (i / (L / 2)) * (L / 2) + (i % (L / 2) + Step) % (L / 2);
  }
};
template <int Step, class V>
inline V rotate_within_halves(V v) {
  return permute_by(v, RotateWithinHalves<Step, kLanesOf<V>>{});
}

// Four lanes (I0, I1, I2, I3) of a four-lane vector.
template <int I0, int I1, int I2, int I3, class V>
inline V permute4(V v) {
  return shuffle<V, I0, I1, I2, I3>(v, v);
}
// Two vectors of two lanes as one of four, and its halves.
template <class V4, class V2>
inline V4 join_pairs(V2 a, V2 b) {
  return shuffle<V4, 0, 1, 2, 3>(a, b);
}
template <class V2, int Half, class V4>
inline V2 half_of(V4 v) {
  return shuffle<V2, 2 * Half, 2 * Half + 1>(v, v);
}
// Two four-lane vectors as one of eight, its halves, and a two-row coefficient of four lanes
// (row r on lanes 0-1, row r + 1 on lanes 2-3) spread over eight (row r on lanes 0-3).
template <class V8, class V4>
inline V8 join_quads(V4 a, V4 b) {
  return shuffle<V8, 0, 1, 2, 3, 4, 5, 6, 7>(a, b);
}
template <class V4, int Half, class V8>
inline V4 quad_of(V8 v) {
  return shuffle<V4, 4 * Half, 4 * Half + 1, 4 * Half + 2, 4 * Half + 3>(v, v);
}
template <class V8, class V4>
inline V8 spread_pairs(V4 v) {
  return shuffle<V8, 0, 1, 0, 1, 2, 3, 2, 3>(v, v);
}
template <class V8, class V4>
inline std::pair<V8, V8> spread_pairs(const std::pair<V4, V4>& ab) {
  return {spread_pairs<V8>(ab.first), spread_pairs<V8>(ab.second)};
}

// ---- horizontal sums ------------------------------------------------------------------------

// The sum of a vector's lanes, by halving (log2(lanes) shuffles and adds, not lanes - 1 adds).
template <class V>
inline auto horizontal_sum(V v) {
  constexpr int L = kLanesOf<V>;
  static_assert(L <= 16, "vectors of up to 16 lanes");
  if constexpr (L >= 16) v += rotate_lanes<8>(v);
  if constexpr (L >= 8) v += rotate_lanes<4>(v);
  if constexpr (L >= 4) v += rotate_lanes<2>(v);
  if constexpr (L >= 2) v += rotate_lanes<1>(v);
  return v[0];
}

// Half of a's lanes and half of b's in one vector each way, summed: a's partial sums in the low
// half, b's in the high half.
template <int L>
struct FoldLow {
  static constexpr int at(int i) { return i < L / 2 ? i : i - L / 2 + L; }
};
template <int L>
struct FoldHigh {
  static constexpr int at(int i) { return i < L / 2 ? i + L / 2 : i + L; }
};
template <class V, std::size_t... I>
inline V fold_two(V a, V b, std::index_sequence<I...>) {
  constexpr int L = int(sizeof...(I));
  return shuffle<V, FoldLow<L>::at(int(I))...>(a, b) + shuffle<V, FoldHigh<L>::at(int(I))...>(a, b);
}
template <class V>
inline V fold_two(V a, V b) {
  return fold_two(a, b, std::make_index_sequence<kLanesOf<V>>{});
}

// The lane sums of two vectors at once: fold_two, then halving within each half.
template <class V>
inline auto horizontal_sum_two(V a, V b) {
  constexpr int L = kLanesOf<V>;
  static_assert(L >= 2 && L <= 16, "vectors of 2 to 16 lanes");
  V v = fold_two(a, b);
  if constexpr (L >= 16) v += rotate_within_halves<4>(v);
  if constexpr (L >= 8) v += rotate_within_halves<2>(v);
  if constexpr (L >= 4) v += rotate_within_halves<1>(v);
  // Copies first: clang does not bind a vector element to the pair's reference parameters.
  const auto first = v[0], second = v[L / 2];
  return std::pair{first, second};
}

// ---- loads, stores, constants ---------------------------------------------------------------

template <class V, class R>
inline V load(const R* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}
template <class V, class R>
inline void store(R* p, V v) {
  std::memcpy(p, &v, sizeof(V));
}

// H reals into the first lanes of a vector V (the other lanes unspecified). Through registers:
// a narrow store and a wide reload of it stall on store forwarding, which would make a
// permutation from a narrow vector slower than the multiply-adds it feeds.
template <class V, int H, class R>
inline V load_first_lanes(const R* p) {
  constexpr std::size_t bytes = sizeof(R) * H;
  if constexpr (bytes == sizeof(V)) {
    return load<V>(p);
#if defined(__AVX__)
  } else if constexpr (sizeof(V) == 32 && bytes == 16) {
    return V(_mm256_castps128_ps256(_mm_loadu_ps(reinterpret_cast<const float*>(p))));
  } else if constexpr (sizeof(V) == 32 && bytes == 8) {
    return V(
        _mm256_castps128_ps256(_mm_castpd_ps(_mm_load_sd(reinterpret_cast<const double*>(p)))));
#endif
#if defined(__AVX512F__)
  } else if constexpr (sizeof(V) == 64 && bytes == 32) {
    return V(_mm512_castps256_ps512(_mm256_loadu_ps(reinterpret_cast<const float*>(p))));
  } else if constexpr (sizeof(V) == 64 && bytes == 16) {
    return V(_mm512_castps128_ps512(_mm_loadu_ps(reinterpret_cast<const float*>(p))));
  } else if constexpr (sizeof(V) == 64 && bytes == 8) {
    return V(
        _mm512_castps128_ps512(_mm_castpd_ps(_mm_load_sd(reinterpret_cast<const double*>(p)))));
#endif
  } else {
    V v{};
    std::memcpy(&v, p, bytes);
    return v;
  }
}

// -1 on real lanes, +1 on imaginary lanes.
template <class V>
inline V imaginary_sign() {
  V sign;
  for (int i = 0; i < kLanesOf<V>; ++i) sign[i] = i % 2 ? 1 : -1;
  return sign;
}

}  // namespace cvgnn::core::kernels
