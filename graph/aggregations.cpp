// Kernels of the equivariant aggregations (aggregations.h). The weighted rotated sum splits a
// row into segments, runs of channels that share one rotation order and one head, so that every
// slot of the CSR contributes one coefficient w[e, h] * rot_e^k per segment, and streams each
// segment through the CSR row kernels of csr_kernels.h.
#include "cvgnn/graph/aggregations.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/core/fast_math.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/message_passing.h"

#if defined(__AVX__)
#include <immintrin.h>
#endif

// The per-head vectors below (up to 8 floats or doubles) are passed to and returned from
// file-local helpers by value. Without AVX enabled (a build without CVGNN_NATIVE) the compiler
// notes that this ABI differs from an AVX build's; they never cross a library boundary, so the
// note does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;
using detail::check_index;
using detail::check_rows;
using detail::kLanes;
using detail::reals;
using detail::row_size;

// ---- rotated_aggregate ---------------------------------------------------------------------

// Channels [begin, begin + channels) of one rotation order and one head.
struct Segment {
  int64_t begin, channels;
  int order;
  int64_t head;
  const cdouble* power;  // rot_e^|order| by edge id; null for order 0
};

// The segments of a row and the rotation powers they read. Shared by the forward pass and the
// backward closure; tables hold rot^|k| for |k| >= 2 (|k| = 1 reads the graph's rotations).
struct Plan {
  std::vector<Segment> segments;
  std::vector<std::vector<cdouble>> tables;
  int64_t heads = 1;
};

std::shared_ptr<Plan> make_plan(const RotationOrders& orders, int64_t heads, const Graph& graph) {
  auto plan = std::make_shared<Plan>();
  plan->heads = heads;
  const int64_t per_head = orders.dim() / heads;
  int64_t c = 0;
  std::vector<int> table_order;
  for (const OrderBlock& b : orders.blocks()) {
    const int magnitude = b.order < 0 ? -b.order : b.order;
    const cdouble* power = nullptr;
    if (magnitude == 1) {
      power = graph.rotations().data();
    } else if (magnitude > 1) {
      auto it = std::find(table_order.begin(), table_order.end(), magnitude);
      if (it == table_order.end()) {
        std::vector<cdouble> table(graph.rotations());
        for (cdouble& r : table) r = detail::unit_power(r, magnitude);
        table_order.push_back(magnitude);
        plan->tables.push_back(std::move(table));
        it = table_order.end() - 1;
      }
      power = plan->tables[size_t(it - table_order.begin())].data();
    }
    for (int64_t left = b.multiplicity; left > 0;) {
      const int64_t head = c / per_head, take = std::min(left, (head + 1) * per_head - c);
      plan->segments.push_back({c, take, b.order, head, power});
      c += take;
      left -= take;
    }
  }
  return plan;
}

// A CSR's arrays as plain pointers, for kernels that take them as parameters (in-CSR: in_ptr,
// in_src, in_edge; out-CSR: out_ptr, out_dst, out_edge).
struct SlotArrays {
  const int64_t *ptr, *other, *edge;
};
SlotArrays in_slots(const Topology& t) {
  return {t.in_ptr.data(), t.in_src.data(), t.in_edge.data()};
}
SlotArrays out_slots(const Topology& t) {
  return {t.out_ptr.data(), t.out_dst.data(), t.out_edge.data()};
}

struct UnitScale {
  double operator()(int64_t) const { return 1.0; }
};

// The real coefficient of slot k in an order-0 segment: w[e, h] times a per-slot scale.
template <bool kWeighted, class R, class SlotScale>
struct SlotWeight {
  const int64_t* edge;
  const R* weight;
  int64_t heads, head;
  SlotScale slot_scale;
  R operator()(int64_t k) const {
    R s = R(slot_scale(k));
    if constexpr (kWeighted) s *= weight[edge[k] * heads + head];
    return s;
  }
};

// The complex coefficient of slot k: w[e, h] * rot_e^|k| (conjugated when kConj), times a
// per-slot scale.
template <bool kWeighted, bool kConj, class R, class SlotScale>
struct SlotCoefficient {
  const int64_t* edge;
  const cdouble* power;
  const R* weight;
  int64_t heads, head;
  SlotScale slot_scale;
  cdouble operator()(int64_t k) const {
    const int64_t e = edge[k];
    const cdouble a = kConj ? std::conj(power[e]) : power[e];
    double s = slot_scale(k);
    if constexpr (kWeighted) s *= double(weight[e * heads + head]);
    return a * s;
  }
};

// In an out-CSR pass (`scattered` below) the slots' edge ids jump around, so a slot's rotation
// and weights, in edge order and written long before, are cache misses the hardware prefetcher
// cannot foresee: ask for those of the slot kPrefetchSlots ahead. (In the in-CSR order edge ids
// mostly ascend, the prefetcher keeps up, and the extra loads would only cost.)
constexpr int64_t kPrefetchSlots = 16;
// Row e = edge[k + kPrefetchSlots] of `rows` (`width` elements each), for slot k of `slots`.
// The index is clamped rather than tested, so the loop stays free of branches.
// On x86 an asm statement: GCC 12 drops some __builtin_prefetch calls in these loops (all of
// them in multi_head_csr under a runtime condition).
template <class X>
inline void prefetch_slot_row(const int64_t* edge, int64_t slots, int64_t k, const X* rows,
                              int64_t width) {
  const X* p = rows + edge[std::min(k + kPrefetchSlots, slots - 1)] * width;
#if defined(__x86_64__) || defined(__i386__)
  asm volatile("prefetcht0 %0" : : "m"(*reinterpret_cast<const char*>(p)));
#else
  __builtin_prefetch(p);
#endif
}
// A weighted rotated sum's slot data: the edge's rotation and its `heads` weights.
template <class R>
inline void prefetch_edge(const int64_t* edge, int64_t slots, int64_t k, const cdouble* power,
                          const R* weight, int64_t heads) {
  prefetch_slot_row(edge, slots, k, power, 1);
  prefetch_slot_row(edge, slots, k, weight, heads);
}

#if CVGNN_GRAPH_VECTORS
// The H heads of one slot (or one node) side by side in one vector.
template <class R, int H>
struct HeadVector {
  typedef R type __attribute__((vector_size(sizeof(R) * H)));
};
template <class R>
struct HeadVector<R, 1> {  // one head: the scalar, so the per-head kernels below serve H = 1 too
  using type = R;
};

#if defined(__clang__) || __GNUC__ >= 12
#define CVGNN_PACKED_HEADS 1
// Rows whose heads are narrower than one vector (the 2 x 8 model's 4 heads of 2 complex
// channels: one 16-lane vector) hold G = H / M heads in each of their M vectors. Lane l of vector
// m belongs to head m G + l / (L / G).

// H reals into the first lanes of a vector V (the other lanes unspecified). Through registers:
// a narrow store and a wide reload of it stall on store forwarding, which made a permutation
// from a narrow vector four times slower than the multiply-adds it fed.
template <class V, int H, class R>
inline V load_first_lanes(const R* p) {
  constexpr std::size_t bytes = sizeof(R) * H;
  if constexpr (bytes == sizeof(V)) {
    return detail::load<V>(p);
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
template <class V, int G, int M, std::size_t... I>
inline V spread_heads(V w, std::index_sequence<I...>) {
  constexpr int n = int(sizeof...(I)) / G;
  return __builtin_shufflevector(w, w, (M * G + int(I) / n)...);
}
// Lane l of the result: head M G + l / (L / G) of w's first lanes.
template <class V, int G, int M>
inline V spread_heads(V w) {
  return spread_heads<V, G, M>(w, std::make_index_sequence<detail::kVecLanes<V>>{});
}
// Every lane of a group of n lanes (n a power of two) gets the group's sum.
template <int Step, class V, std::size_t... I>
inline V flip_lanes(V v, std::index_sequence<I...>) {
  return __builtin_shufflevector(v, v, int(I ^ Step)...);
}
template <int N, class V>
inline V group_sums(V v) {
  constexpr auto lanes = std::make_index_sequence<detail::kVecLanes<V>>{};
  if constexpr (N >= 2) v += flip_lanes<1>(v, lanes);
  if constexpr (N >= 4) v += flip_lanes<2>(v, lanes);
  if constexpr (N >= 8) v += flip_lanes<4>(v, lanes);
  if constexpr (N >= 16) v += flip_lanes<8>(v, lanes);
  return v;
}
// The first lane of each group of n, from one or two vectors: the H = M G head sums in order.
template <class HV, int n, class V, std::size_t... J>
inline HV first_of_groups(V a, V b, std::index_sequence<J...>) {
  return __builtin_shufflevector(a, b, int(J * n)...);
}
// The lane sums of four vectors a, b, c, d as one vector of four, in a reduction tree over all
// four at once: fold_two pairs them up (a | b, c | d), quarters() brings the four halves' halves
// together (a | b | c | d, L / 4 lanes each), and group_sums finishes within each quarter. Two
// horizontal_sum_two took twice the shuffles, then rebuilt the four sums from scalars.
template <int Second, class V, std::size_t... I>
inline V quarters(V ab, V cd, std::index_sequence<I...>) {
  constexpr int L = int(sizeof...(I)), Q = L / 4;
  return __builtin_shufflevector(
      ab, cd, (int(I) / Q % 2 * (L / 2) + int(I) / Q / 2 * L + int(I) % Q + Second * Q)...);
}
template <class HV, class V>
inline HV horizontal_sums_four(V a, V b, V c, V d) {
  constexpr int L = detail::kVecLanes<V>, Q = L / 4;
  static_assert(L >= 8, "vectors of at least 8 lanes");
  constexpr auto lanes = std::make_index_sequence<L>{};
  const V ab = detail::fold_two(a, b, lanes), cd = detail::fold_two(c, d, lanes);
  const V v = group_sums<Q>(quarters<0>(ab, cd, lanes) + quarters<1>(ab, cd, lanes));
  return first_of_groups<HV, Q>(v, v, std::make_index_sequence<4>{});
}
// f.template operator()<m>() for m = 0 .. M - 1.
template <int M, class F>
inline void for_each_vector(F&& f) {
  [&]<int... m>(std::integer_sequence<int, m...>) {
    (f.template operator()<m>(), ...);
  }
  (std::make_integer_sequence<int, M>{});
}

// f.template operator()<M, H>() for each layout of H heads in M wide vectors per row (M = 1 or
// 2, H = 2, 4 or 8) that gives every head a whole number of complex channels within a vector.
template <class R, class F>
void for_each_packed_layout(F&& f) {
  constexpr int L = detail::kVecLanes<typename detail::VectorTypes<R>::Wide>;
  const auto layout = [&]<int M, int H>() {
    if constexpr (L % (H / M) == 0 && L / (H / M) >= 2) f.template operator()<M, H>();
  };
  layout.template operator()<1, 2>();
  layout.template operator()<1, 4>();
  layout.template operator()<1, 8>();
  layout.template operator()<2, 4>();
  layout.template operator()<2, 8>();
}

// What the multi-head row kernels below add up beside their rows. NoRowSum: nothing.
// OutgoingSum (attention_aggregate's input gradient, a pass over the out-CSR): each row's sum of
// the H values per slot of `slot_values` (graw, in edge order) into `sums` (rows ld apart), so
// that the sum over outgoing edges of the attention scores' gradient needs no pass of its own.
struct NoRowSum {
  static constexpr bool active = false;
};
template <class R, int H>
struct OutgoingSum {
  static constexpr bool active = true;
  using HV = typename HeadVector<R, H>::type;
  const R* slot_values;
  R* sums;
  int64_t ld;
  void prefetch(const int64_t* edge, int64_t slots, int64_t k) const {
    prefetch_slot_row(edge, slots, k, slot_values, H);
  }
  HV slot(int64_t e) const { return detail::load<HV>(slot_values + e * H); }
  void store(int64_t r, HV sum) const { detail::store(sums + r * ld, sum); }
};

// multi_head_csr for such rows: per slot one load of the H weights, spread over the lanes of
// each vector. Lane by lane the arithmetic of multi_head_csr (a_re w_h and a_im w_h rounded as
// scalars, then the same products and sums), so the same bits, with M wide multiply-adds per
// slot instead of H narrow ones.
template <class R, class V, int M, int H, bool kConj, class SlotScale, class RowScale,
          class RowSum = NoRowSum>
void packed_head_csr(int64_t rows, const int64_t* ptr, const int64_t* other, const int64_t* edge,
                     bool scattered, const cdouble* power, const R* weight, SlotScale slot_scale,
                     RowScale row_scale, const R* __restrict in, R* __restrict out, int64_t stride,
                     RowSum row_sum = {}) {
  using C = std::complex<R>;
  using HV = typename HeadVector<R, H>::type;
  constexpr int L = detail::kVecLanes<V>, G = H / M;
  const V sign = detail::imaginary_sign<V>();
  const int64_t slots = ptr[rows];
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      V acc[M] = {};
      HV sum{};
      for (int64_t k = ptr[r], end = ptr[r + 1]; k < end; ++k) {
        const int64_t e = edge[k];
        if (scattered) prefetch_edge(edge, slots, k, power, weight, H);
        const cdouble p = kConj ? std::conj(power[e]) : power[e];
        const C a = C(p * slot_scale(k));
        const R* x = in + other[k] * stride;
        const V w = load_first_lanes<V, H>(weight + e * H);
        for_each_vector<M>([&]<int m>() {
          const V wm = spread_heads<V, G, m>(w), xv = detail::load<V>(x + m * L);
          acc[m] += (a.real() * wm) * xv + ((a.imag() * wm) * sign) * detail::swap_pairs(xv);
        });
        if constexpr (RowSum::active) {
          row_sum.prefetch(edge, slots, k);
          sum += row_sum.slot(e);
        }
      }
      const R s = R(row_scale(r));
      for (int m = 0; m < M; ++m) detail::store(out + r * stride + m * L, acc[m] * s);
      if constexpr (RowSum::active) row_sum.store(r, sum);
    }
  });
}
#endif

// The multi-head case of one rotation order (an attention layer's aggregation): S heads of K
// vectors V each, in one pass over every row's slots with the whole row in S * K registers. Per
// slot the rotation is loaded and scaled once and multiplied by each head's weight in R, where
// the per-segment path would walk the slots once per head and rebuild the coefficient each time.
template <class R, class V, int K, int S, bool kConj, class SlotScale, class RowScale,
          class RowSum = NoRowSum>
void multi_head_csr(int64_t rows, const int64_t* ptr, const int64_t* other, const int64_t* edge,
                    bool scattered, const cdouble* power, const R* weight, SlotScale slot_scale,
                    RowScale row_scale, const R* __restrict in, R* __restrict out, int64_t stride,
                    RowSum row_sum = {}) {
  using C = std::complex<R>;
  using HV = typename HeadVector<R, S>::type;
  constexpr int L = detail::kVecLanes<V>;
  const V sign = detail::imaginary_sign<V>();
  const int64_t slots = ptr[rows];
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      V acc[S][K] = {};
      HV sum{};
      for (int64_t k = ptr[r], end = ptr[r + 1]; k < end; ++k) {
        const int64_t e = edge[k];
        if (scattered) prefetch_edge(edge, slots, k, power, weight, S);
        const cdouble p = kConj ? std::conj(power[e]) : power[e];
        const C a = C(p * slot_scale(k));
        const R* x = in + other[k] * stride;
        const R* w = weight + e * S;
#pragma GCC unroll 8
        for (int h = 0; h < S; ++h) {
          const V re = a.real() * w[h] - V{}, im = (a.imag() * w[h]) * sign;  // as ComplexTerm
#pragma GCC unroll 4
          for (int j = 0; j < K; ++j) {
            const V xv = detail::load<V>(x + (h * K + j) * L);
            acc[h][j] += re * xv + im * detail::swap_pairs(xv);
          }
        }
        if constexpr (RowSum::active) {
          row_sum.prefetch(edge, slots, k);
          sum += row_sum.slot(e);
        }
      }
      const R s = R(row_scale(r));
      R* o = out + r * stride;
      for (int h = 0; h < S; ++h)
        for (int j = 0; j < K; ++j) detail::store(o + (h * K + j) * L, acc[h][j] * s);
      if constexpr (RowSum::active) row_sum.store(r, sum);
    }
  });
}

// Runs multi_head_csr if the plan is one order != 0 split into 2, 4 or 8 heads whose width is a
// whole number of vectors, at most 8 in all; false otherwise.
// A RowSum other than NoRowSum (one of H heads) runs only with kernels of H heads.
template <class T, bool kConj, class SlotScale, class RowScale, class RowSum = NoRowSum>
bool try_multi_head(const Plan& plan, int64_t rows, const int64_t* ptr, const int64_t* other,
                    const int64_t* edge, bool scattered, const core::real_t<T>* weight,
                    SlotScale slot_scale, RowScale row_scale, const T* in, T* out, int64_t channels,
                    RowSum row_sum = {}) {
  using R = core::real_t<T>;
  if constexpr (!core::is_complex_v<T>) {
    return false;
  } else {
    const int64_t heads = plan.heads;
    if (heads < 2 || int64_t(plan.segments.size()) != heads || plan.segments[0].order == 0)
      return false;
    for (const Segment& seg : plan.segments)
      if (seg.order != plan.segments[0].order) return false;
    const cdouble* power = plan.segments[0].power;
    const int64_t len = 2 * channels / heads;  // reals per head
    const R* in_r = reals(in);
    R* out_r = reals(out);
    const int64_t stride = 2 * channels;
    bool done = false;
    auto run = [&]<class V, int K, int S>() {
      if constexpr (!RowSum::active || std::is_same_v<RowSum, OutgoingSum<R, S>>) {
        if (done || heads != S || len != K * detail::kVecLanes<V>) return;
        multi_head_csr<R, V, K, S, kConj>(rows, ptr, other, edge, scattered, power, weight,
                                          slot_scale, row_scale, in_r, out_r, stride, row_sum);
        done = true;
      }
    };
    using Wide = typename detail::VectorTypes<R>::Wide;
    using Narrow = typename detail::VectorTypes<R>::Narrow;
#if CVGNN_PACKED_HEADS
    // Heads narrower than a wide vector, G of them to a vector, in 1 or 2 vectors per row.
    for_each_packed_layout<R>([&]<int M, int H>() {
      if constexpr (!RowSum::active || std::is_same_v<RowSum, OutgoingSum<R, H>>) {
        if (done || heads != H || stride != M * detail::kVecLanes<Wide>) return;
        packed_head_csr<R, Wide, M, H, kConj>(rows, ptr, other, edge, scattered, power, weight,
                                              slot_scale, row_scale, in_r, out_r, stride, row_sum);
        done = true;
      }
    });
#endif
    run.template operator()<Wide, 1, 2>();
    run.template operator()<Wide, 2, 2>();
    run.template operator()<Wide, 4, 2>();
    run.template operator()<Wide, 1, 4>();
    run.template operator()<Wide, 2, 4>();
    run.template operator()<Wide, 1, 8>();
    if constexpr (detail::kVecLanes<Narrow> < detail::kVecLanes<Wide>) {
      run.template operator()<Narrow, 1, 2>();
      run.template operator()<Narrow, 2, 2>();
      run.template operator()<Narrow, 1, 4>();
      run.template operator()<Narrow, 2, 4>();
      run.template operator()<Narrow, 1, 8>();
    }
    return done;
  }
}
#endif

// out_row(r)[segment] = row_scale(r) * sum_{slots k of r} coefficient_segment(k) * in_row(other[k])
// for every segment: the forward pass (in-CSR, conjugate = false) and the input gradient
// (out-CSR, conjugate = true) of rotated_aggregate.
// The one-segment path's coefficients (below) for every slot of a CSR: w_e rot_e^k, conjugated
// as the pass needs, times the slot's scale, as interleaved reals [2 * slots].
template <class R, class SlotScale>
core::Storage<R> coefficient_table(const Segment& seg, bool conjugate, int64_t slots,
                                   const int64_t* edge, const R* weight, SlotScale slot_scale) {
  core::Storage<R> table(size_t(2 * slots));
  R* c = table.data();
  const auto fill = [&](auto coefficient) {
    detail::for_row_blocks(slots, 2, [&](int64_t first, int64_t last) {
      for (int64_t k = first; k < last; ++k) {
        if (conjugate) prefetch_edge(edge, slots, k, seg.power, weight, 1);
        const cdouble a = coefficient(k);
        c[2 * k] = R(a.real());
        c[2 * k + 1] = R(a.imag());
      }
    });
  };
  if (conjugate != (seg.order < 0))
    fill(SlotCoefficient<true, true, R, SlotScale>{edge, seg.power, weight, 1, 0, slot_scale});
  else
    fill(SlotCoefficient<true, false, R, SlotScale>{edge, seg.power, weight, 1, 0, slot_scale});
  return table;
}

// True if segmented_csr takes its one-segment path (with a coefficient table) for this plan.
template <class T>
bool uses_coefficient_table(const Plan& plan) {
  return core::is_complex_v<T> && plan.heads == 1 && plan.segments.size() == 1 &&
         plan.segments[0].order != 0;
}

template <class T, bool kWeighted, class SlotScale, class RowScale>
void segmented_csr(const Plan& plan, int64_t rows, const int64_t* ptr, const int64_t* other,
                   const int64_t* edge, bool conjugate, const core::real_t<T>* weight,
                   SlotScale slot_scale, RowScale row_scale, const T* in, T* out, int64_t channels,
                   const core::real_t<T>* cached_table = nullptr) {
  using R = core::real_t<T>;
#if CVGNN_GRAPH_VECTORS
  if constexpr (kWeighted) {
    const bool conj = conjugate != (!plan.segments.empty() && plan.segments[0].order < 0);
    // `conjugate` marks the input gradient, the pass over the out-CSR.
    if (conj ? try_multi_head<T, true>(plan, rows, ptr, other, edge, conjugate, weight, slot_scale,
                                       row_scale, in, out, channels)
             : try_multi_head<T, false>(plan, rows, ptr, other, edge, conjugate, weight, slot_scale,
                                        row_scale, in, out, channels))
      return;
  }
#endif
  constexpr int64_t lanes = kLanes<T>;
  const int64_t stride = lanes * channels, heads = plan.heads;
  const R* in_r = reals(in);
  R* out_r = reals(out);
  if constexpr (kWeighted && core::is_complex_v<T>) {
    if (plan.segments.size() == 1 && plan.segments[0].order != 0) {
      // One complex segment (one head, one order: a GCN layer, an attention output layer): the
      // coefficients w_e rot_e^k (times the slot's scale) first, one pass in slot order, then
      // the rows read them in order. Built inside the row loop from the edge's rotation and
      // weight (in edge order, so scattered for the out-CSR), they were most of its time. The
      // same values rounded the same way, so the same bits. Weights that are a constant of the
      // graph bring the table from Graph::memo (`cached_table`).
      core::Storage<R> table;
      if (!cached_table)
        table =
            coefficient_table<R>(plan.segments[0], conjugate, ptr[rows], edge, weight, slot_scale);
      const R* c = cached_table ? cached_table : table.data();
      const auto coefficient = [c](int64_t k) { return std::complex<R>(c[2 * k], c[2 * k + 1]); };
      detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
        detail::csr_rows_complex<R>(first, last, ptr, other, coefficient, row_scale, in_r, out_r,
                                    channels, stride);
      });
      return;
    }
  }
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      const int64_t begin = ptr[r], end = ptr[r + 1];
      const R s = R(row_scale(r));
      R* o = out_r + r * stride;
      for (const Segment& seg : plan.segments) {
        const R* x = in_r + lanes * seg.begin;
        R* y = o + lanes * seg.begin;
        if (!core::is_complex_v<T> || seg.order == 0) {
          const SlotWeight<kWeighted, R, SlotScale> w{edge, weight, heads, seg.head, slot_scale};
          detail::csr_row_real<R>(begin, end, other, x, stride, lanes * seg.channels, s, y, w);
        } else if constexpr (!core::is_complex_v<T>) {
          // unreachable: real rows have only order 0
        } else if (conjugate != (seg.order < 0)) {
          const SlotCoefficient<kWeighted, true, R, SlotScale> w{edge,  seg.power, weight,
                                                                 heads, seg.head,  slot_scale};
          detail::csr_row_complex<R>(begin, end, other, x, stride, seg.channels, s, y, w);
        } else {
          const SlotCoefficient<kWeighted, false, R, SlotScale> w{edge,  seg.power, weight,
                                                                  heads, seg.head,  slot_scale};
          detail::csr_row_complex<R>(begin, end, other, x, stride, seg.channels, s, y, w);
        }
      }
    }
  });
}

// Re(sum_c g_c conj(a x_c)) over `len` interleaved reals of complex rows (a = a_re + i a_im), or
// sum_c g_c x_c for real rows (a = 1). With P = sum g * x over the lanes and
// Q = sum sign * g * swap(x) (sign -1 on real lanes, +1 on imaginary lanes),
// sum_c g_c conj(x_c) = P + i Q and the result is a_re P + a_im Q: combined in the vector
// registers, then summed across lanes once.
template <class R, bool kComplex>
inline R weighted_dot(const R* __restrict g, const R* __restrict x, int64_t len, R a_re, R a_im) {
  R total = 0;
  int64_t c = 0;
#if CVGNN_GRAPH_VECTORS
  using Wide = typename detail::VectorTypes<R>::Wide;
  using Narrow = typename detail::VectorTypes<R>::Narrow;
  constexpr int64_t L = detail::kVecLanes<Wide>, N = detail::kVecLanes<Narrow>;
  auto accumulate = [&]<class V>(V p, int64_t step) {
    V q{};
    const V sign = detail::imaginary_sign<V>();
    for (; c + step <= len; c += step) {
      const V gv = detail::load<V>(g + c), xv = detail::load<V>(x + c);
      p += gv * xv;
      if constexpr (kComplex) q += sign * gv * detail::swap_pairs(xv);
    }
    if constexpr (kComplex) p = a_re * p + a_im * q;
    total += detail::horizontal_sum(p);
  };
  if (len >= L) accumulate(Wide{}, L);
  if constexpr (N < L)
    if (len - c >= N) accumulate(Narrow{}, N);
#endif
  if constexpr (kComplex) {
    R p = 0, q = 0;
    for (; c + 1 < len; c += 2) {
      p += g[c] * x[c] + g[c + 1] * x[c + 1];
      q += g[c + 1] * x[c] - g[c] * x[c + 1];
    }
    total += a_re * p + a_im * q;
  } else {
    for (; c < len; ++c) total += g[c] * x[c];
  }
  return total;
}

// grad_w[e, h] = s_i Re(sum_{c in h} g_i[c] conj(rot_e^{k_c} x_j[c])) for every edge e = j -> i,
// streamed by destination: each edge's row of grad_w is written once.
//
// The kernels hand each slot's row of grad_w to a sink, node by node (sink.node(i) gives the
// node's part): put(e, j, w) takes the row as one vector of H heads (or a scalar for one head);
// row(e) gives somewhere to write it head by head, and row_done(e, j) takes it from there;
// done() ends the node. StoreWeights writes grad_w; attention_aggregate's sink (below) turns each
// row into the softmax's gradient on the spot. kHeads: the head count the sink takes (0: any).
template <class R>
struct StoreWeights {
  static constexpr int kHeads = 0;
  R* grad_w;
  int64_t heads;
  struct Node {
    R* grad_w;
    int64_t heads;
    template <class HV>
    void put(int64_t e, int64_t, HV w) const {
      detail::store(grad_w + e * heads, w);
    }
    R* row(int64_t e) const { return grad_w + e * heads; }
    void row_done(int64_t, int64_t) const {}
    void done() const {}
  };
  Node node(int64_t) const { return {grad_w, heads}; }
};

#if CVGNN_GRAPH_VECTORS
// The case of one order != 0 with K vectors V per head: the rotation is loaded once per slot, and
// the lane sums, whose latency bounds this loop, are taken two at a time (two heads of a slot, or
// for a single head two consecutive slots of a node).
template <class R, class V, int K, class Sink>
void weight_gradient_one_order(const Topology& t, const double* row_scale, const cdouble* power,
                               bool conjugate, int64_t heads, const R* g, const R* x, Sink sink) {
  constexpr int64_t L = detail::kVecLanes<V>;
  const int64_t stride = heads * K * L;
  const V sign = detail::imaginary_sign<V>();
  // a_re P + a_im Q of head h for slot k (see weighted_dot), still across lanes.
  const auto head = [&](const R* gi, int64_t k, int64_t h) {
    const cdouble p = conjugate ? std::conj(power[t.in_edge[k]]) : power[t.in_edge[k]];
    const R* xj = x + t.in_src[k] * stride + h * K * L;
    const R* gh = gi + h * K * L;
    V pv{}, qv{};
#pragma GCC unroll 4
    for (int j = 0; j < K; ++j) {
      const V gv = detail::load<V>(gh + j * L), xv = detail::load<V>(xj + j * L);
      pv += gv * xv;
      qv += sign * gv * detail::swap_pairs(xv);
    }
    return R(p.real()) * pv + R(p.imag()) * qv;
  };
  // Every edge's row of grad_w belongs to its destination's block.
  detail::for_row_blocks(t.num_nodes, stride, [&](int64_t first, int64_t last) {
    for (int64_t i = first; i < last; ++i) {
      const R s = row_scale ? R(row_scale[i]) : R(1);
      const R* gi = g + i * stride;
      const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
      auto node = sink.node(i);
      if (Sink::kHeads <= 1 && heads == 1) {
        int64_t k = begin;
        for (; k + 1 < end; k += 2) {
          const auto [u, v] = detail::horizontal_sum_two(head(gi, k, 0), head(gi, k + 1, 0));
          node.put(t.in_edge[k], t.in_src[k], R(s * u));
          node.put(t.in_edge[k + 1], t.in_src[k + 1], R(s * v));
        }
        if (k < end)
          node.put(t.in_edge[k], t.in_src[k], R(s * detail::horizontal_sum(head(gi, k, 0))));
        node.done();
        continue;
      }
      if constexpr (Sink::kHeads != 1) {  // a one-head sink takes only the branch above
        for (int64_t k = begin; k < end; ++k) {
          R* w = node.row(t.in_edge[k]);
          int64_t h = 0;
          for (; h + 1 < heads; h += 2) {
            const auto [u, v] = detail::horizontal_sum_two(head(gi, k, h), head(gi, k, h + 1));
            w[h] = s * u;
            w[h + 1] = s * v;
          }
          if (h < heads) w[h] = s * detail::horizontal_sum(head(gi, k, h));
          node.row_done(t.in_edge[k], t.in_src[k]);
        }
      }
      node.done();
    }
  });
}
#endif

// weight_gradient_one_order with the head count H (2, 4 or 8) fixed and at most 8 vectors per
// row: node i's row of g and sign * g stay in registers through its slots, and the block runs in
// a function whose pointers are parameters (a lambda's captures, reloaded after each store, and
// the row reloaded per head were most of the pass).
template <class R, class V, int K, int H, class Sink>
void wide_head_weight_gradient_block(SlotArrays in, const double* row_scale, const cdouble* power,
                                     bool conjugate, const R* g, const R* x, Sink sink,
                                     int64_t first, int64_t last) {
  using HV = typename HeadVector<R, H>::type;
  constexpr int64_t L = detail::kVecLanes<V>, stride = H * K * L;
  const V sign = detail::imaginary_sign<V>();
  for (int64_t i = first; i < last; ++i) {
    const R s = row_scale ? R(row_scale[i]) : R(1);
    V gv[H * K], gs[H * K];
#pragma GCC unroll 8
    for (int j = 0; j < H * K; ++j) {
      gv[j] = detail::load<V>(g + i * stride + j * L);
      gs[j] = sign * gv[j];
    }
    auto node = sink.node(i);
    for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k) {
      const int64_t e = in.edge[k];
      const cdouble p = conjugate ? std::conj(power[e]) : power[e];
      const R a_re = R(p.real()), a_im = R(p.imag());
      const R* xj = x + in.other[k] * stride;
      const auto head = [&](int h) {
        V pv{}, qv{};
#pragma GCC unroll 4
        for (int j = 0; j < K; ++j) {
          const V xv = detail::load<V>(xj + (h * K + j) * L);
          pv += gv[h * K + j] * xv;
          qv += gs[h * K + j] * detail::swap_pairs(xv);
        }
        return a_re * pv + a_im * qv;
      };
      HV w{};
#if CVGNN_PACKED_HEADS
      if constexpr (H == 4 && detail::kVecLanes<V> >= 8) {
        w = s * horizontal_sums_four<HV>(head(0), head(1), head(2), head(3));
      } else
#endif
      {
#pragma GCC unroll 4
        for (int h = 0; h < H; h += 2) {
          const auto [u, v] = detail::horizontal_sum_two(head(h), head(h + 1));
          w[h] = s * u;
          w[h + 1] = s * v;
        }
      }
      node.put(e, in.other[k], w);
    }
    node.done();
  }
}

#if CVGNN_PACKED_HEADS
// weight_gradient_one_order for rows of M vectors holding G = H / M heads each (packed_head_csr's
// layout): per slot a_re P + a_im Q over whole vectors, then the lanes of each head summed in
// log2(L / G) shuffles within the vector, and the H sums written as one vector. The per-head
// horizontal sums of narrow vectors had been three quarters of the pass.
template <class R, class V, int M, int H, class Sink>
void packed_head_weight_gradient(const Topology& t, const double* row_scale, const cdouble* power,
                                 bool conjugate, const R* g, const R* x, Sink sink) {
  using HV = typename HeadVector<R, H>::type;
  constexpr int L = detail::kVecLanes<V>, G = H / M, n = L / G;
  constexpr int64_t stride = M * L;
  const V sign = detail::imaginary_sign<V>();
  const SlotArrays in = in_slots(t);
  // By value: the vector stores may alias anything, and would reload what a reference reads.
  detail::for_row_blocks(t.num_nodes, stride, [=](int64_t first, int64_t last) {
    for (int64_t i = first; i < last; ++i) {
      const R s = row_scale ? R(row_scale[i]) : R(1);
      V gv[M], gs[M];
      for (int m = 0; m < M; ++m) {
        gv[m] = detail::load<V>(g + i * stride + m * L);
        gs[m] = sign * gv[m];
      }
      auto node = sink.node(i);
      for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k) {
        const int64_t e = in.edge[k];
        const cdouble p = conjugate ? std::conj(power[e]) : power[e];
        const R* xj = x + in.other[k] * stride;
        V v[2];
        for_each_vector<M>([&]<int m>() {
          const V xv = detail::load<V>(xj + m * L);
          v[m] = group_sums<n>(R(p.real()) * (gv[m] * xv) +
                               R(p.imag()) * (gs[m] * detail::swap_pairs(xv)));
        });
        const HV sums =
            first_of_groups<HV, n>(v[0], M > 1 ? v[1] : v[0], std::make_index_sequence<H>{});
        node.put(e, in.other[k], sums * s);
      }
      node.done();
    }
  });
}
#endif

// grad_w[e] = s_i Re(g_i conj(rot_e x_j)) for one head of one complex channel (a GAT output
// layer), for the destinations [first, last).
template <class R, class Sink>
void one_channel_weight_gradient_block(SlotArrays in, const double* row_scale, const cdouble* power,
                                       bool conjugate, const R* g, const R* x, Sink sink,
                                       int64_t first, int64_t last) {
  for (int64_t i = first; i < last; ++i) {
    const R s = row_scale ? R(row_scale[i]) : R(1);
    const R g0 = g[2 * i], g1 = g[2 * i + 1];
    auto node = sink.node(i);
    for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k) {
      const int64_t e = in.edge[k];
      const cdouble a = conjugate ? std::conj(power[e]) : power[e];
      const R x0 = x[2 * in.other[k]], x1 = x[2 * in.other[k] + 1];
      const R p = g0 * x0 + g1 * x1, q = g1 * x0 - g0 * x1;
      node.put(e, in.other[k], R(R(0) + s * (R(a.real()) * p + R(a.imag()) * q)));
    }
    node.done();
  }
}

template <class T, class Sink>
void weight_gradient(const Plan& plan, const Topology& t, const double* row_scale, const T* g,
                     const T* x, Sink sink, int64_t channels) {
  using R = core::real_t<T>;
  constexpr int64_t lanes = kLanes<T>;
  constexpr bool complex = core::is_complex_v<T>;
  const int64_t stride = lanes * channels, heads = plan.heads;
  const R* g_r = reals(g);
  const R* x_r = reals(x);
  // One order != 0 split evenly into the heads (an attention layer's aggregation).
  bool one_order =
      complex && heads > 0 && int64_t(plan.segments.size()) == heads && plan.segments[0].order != 0;
  for (const Segment& seg : plan.segments)
    one_order = one_order && seg.order == plan.segments[0].order;
#if CVGNN_GRAPH_VECTORS
  if constexpr (complex) {
    using Wide = typename detail::VectorTypes<R>::Wide;
    using Narrow = typename detail::VectorTypes<R>::Narrow;
    const int64_t len = heads > 0 ? stride / heads : 0;  // reals per head
    if (one_order) {
      const Segment& first = plan.segments[0];
      bool done = false;
#if CVGNN_PACKED_HEADS
      for_each_packed_layout<R>([&]<int M, int H>() {
        if constexpr (Sink::kHeads == 0 || Sink::kHeads == H) {
          if (done || heads != H || stride != M * detail::kVecLanes<Wide>) return;
          packed_head_weight_gradient<R, Wide, M, H>(t, row_scale, first.power, first.order < 0,
                                                     g_r, x_r, sink);
          done = true;
        }
      });
#endif
      auto wide = [&]<class V, int K, int H>() {
        if constexpr (Sink::kHeads == 0 || Sink::kHeads == H) {
          if (done || heads != H || len != K * detail::kVecLanes<V>) return;
          const SlotArrays in = in_slots(t);
          const cdouble* power = first.power;
          const bool conj = first.order < 0;
          detail::for_row_blocks(t.num_nodes, stride, [=](int64_t begin, int64_t end) {
            wide_head_weight_gradient_block<R, V, K, H>(in, row_scale, power, conj, g_r, x_r, sink,
                                                        begin, end);
          });
          done = true;
        }
      };
      wide.template operator()<Wide, 1, 2>();
      wide.template operator()<Wide, 2, 2>();
      wide.template operator()<Wide, 4, 2>();
      wide.template operator()<Wide, 1, 4>();
      wide.template operator()<Wide, 2, 4>();
      wide.template operator()<Wide, 1, 8>();
      auto run = [&]<class V, int K>() {
        if (done || len != K * detail::kVecLanes<V>) return;
        weight_gradient_one_order<R, V, K>(t, row_scale, first.power, first.order < 0, heads, g_r,
                                           x_r, sink);
        done = true;
      };
      run.template operator()<Wide, 1>();
      run.template operator()<Wide, 2>();
      run.template operator()<Wide, 4>();
      if constexpr (detail::kVecLanes<Narrow> < detail::kVecLanes<Wide>) {
        run.template operator()<Narrow, 1>();
        run.template operator()<Narrow, 2>();
      }
      if (done) return;
    }
  }
#endif
  // One complex channel per head (a GAT output layer): per slot the scalar tail of weighted_dot
  // without the per-segment bookkeeping around it, which was most of the pass.
  const bool one_channel = one_order && stride == 2 * heads;
  if constexpr (complex) {
    if (Sink::kHeads <= 1 && one_channel && heads == 1) {  // one head: its own block function
      const SlotArrays in = in_slots(t);
      const cdouble* power = plan.segments[0].power;
      const bool conj = plan.segments[0].order < 0;
      detail::for_row_blocks(t.num_nodes, stride, [=](int64_t first, int64_t last) {
        one_channel_weight_gradient_block(in, row_scale, power, conj, g_r, x_r, sink, first, last);
      });
      return;
    }
  }
  detail::for_row_blocks(t.num_nodes, stride, [&](int64_t first, int64_t last) {
    for (int64_t i = first; i < last; ++i) {
      const R s = row_scale ? R(row_scale[i]) : R(1);
      const R* gi = g_r + i * stride;
      auto node = sink.node(i);
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t e = t.in_edge[k];
        const R* xj = x_r + t.in_src[k] * stride;
        R* w = node.row(e);
        if (one_channel) {
          const Segment& seg = plan.segments[0];
          const cdouble a = seg.order < 0 ? std::conj(seg.power[e]) : seg.power[e];
          const R a_re = R(a.real()), a_im = R(a.imag());
          for (int64_t h = 0; h < heads; ++h) {
            const R g0 = gi[2 * h], g1 = gi[2 * h + 1], x0 = xj[2 * h], x1 = xj[2 * h + 1];
            const R p = g0 * x0 + g1 * x1, q = g1 * x0 - g0 * x1;
            w[h] = R(0) + s * (a_re * p + a_im * q);
          }
          node.row_done(e, t.in_src[k]);
          continue;
        }
        std::fill(w, w + heads, R(0));
        for (const Segment& seg : plan.segments) {
          const int64_t at = lanes * seg.begin;
          cdouble a(1.0, 0.0);
          if (complex && seg.order != 0) a = seg.order < 0 ? std::conj(seg.power[e]) : seg.power[e];
          w[seg.head] += s * weighted_dot<R, complex>(gi + at, xj + at, lanes * seg.channels,
                                                      R(a.real()), R(a.imag()));
        }
        node.row_done(e, t.in_src[k]);
      }
      node.done();
    }
  });
}

template <class T>
void weight_gradient(const Plan& plan, const Topology& t, const double* row_scale, const T* g,
                     const T* x, core::real_t<T>* grad_w, int64_t channels) {
  weight_gradient<T>(plan, t, row_scale, g, x, StoreWeights<core::real_t<T>>{grad_w, plan.heads},
                     channels);
}

// out_i = s_i sum_{e = j -> i} w[e, h] rot_e^k x_j (s_i = 1 / max(count_i, 1) for a mean, else
// 1; w null: unweighted), by destination.
template <class T, bool kWeighted>
void aggregate_rows(const Plan& plan, const Topology& t, bool mean, const core::real_t<T>* w,
                    const T* x, T* out, int64_t channels,
                    const core::real_t<T>* cached_table = nullptr) {
  const double* inv = t.inv_in_count.data();
  const auto row_scale = [inv, mean](int64_t r) { return mean ? inv[r] : 1.0; };
  segmented_csr<T, kWeighted>(plan, t.num_nodes, t.in_ptr.data(), t.in_src.data(), t.in_edge.data(),
                              false, w, UnitScale{}, row_scale, x, out, channels, cached_table);
}

// Its input gradient: grad_x_j = sum_{e = j -> i} conj(w[e, h] rot_e^k) s_i g_i, by source.
template <class T, bool kWeighted>
void aggregate_input_gradient(const Plan& plan, const Topology& t, bool mean,
                              const core::real_t<T>* w, const T* g, T* gx, int64_t channels,
                              const core::real_t<T>* cached_table = nullptr) {
  const double* inv = t.inv_in_count.data();
  const int64_t* out_dst = t.out_dst.data();
  const auto run = [&](auto slot_scale) {
    segmented_csr<T, kWeighted>(plan, t.num_nodes, t.out_ptr.data(), out_dst, t.out_edge.data(),
                                true, w, slot_scale, UnitScale{}, g, gx, channels, cached_table);
  };
  if (mean)
    run([inv, out_dst](int64_t k) { return inv[out_dst[k]]; });
  else
    run(UnitScale{});
}

// The coefficient tables (segmented_csr's one-segment path) of weights that are a constant of
// the graph, from Graph::memo under `key`: built on first use exactly as segmented_csr builds
// them per call, so the same bits. Both null when there is no key or the plan has no table.
template <class R>
struct CachedTables {
  std::shared_ptr<const core::Storage<R>> in, out;
};

template <class T>
CachedTables<core::real_t<T>> cached_tables(const Graph& graph, const Plan& plan, bool mean,
                                            const core::real_t<T>* w, std::string_view key) {
  using R = core::real_t<T>;
  using Table = core::Storage<R>;
  CachedTables<R> tables;
  if (key.empty() || !uses_coefficient_table<T>(plan)) return tables;
  const Topology& t = graph.topology();
  const Segment& seg = plan.segments[0];
  const std::string base = std::string(key) + ".cvgnn.coefficients.order" +
                           std::to_string(seg.order) + (sizeof(R) == 4 ? ".f32" : ".f64");
  tables.in = graph.memo<Table>(base + ".in", [&] {
    return coefficient_table<R>(seg, false, t.num_edges(), t.in_edge.data(), w, UnitScale{});
  });
  tables.out = graph.memo<Table>(base + (mean ? ".out.mean" : ".out.sum"), [&] {
    const double* inv = t.inv_in_count.data();
    const int64_t* out_dst = t.out_dst.data();
    if (mean)
      return coefficient_table<R>(seg, true, t.num_edges(), t.out_edge.data(), w,
                                  [inv, out_dst](int64_t k) { return inv[out_dst[k]]; });
    return coefficient_table<R>(seg, true, t.num_edges(), t.out_edge.data(), w, UnitScale{});
  });
  return tables;
}

template <class T, bool kWeighted>
Variable<T> rotated_aggregate_general(const Variable<T>& x, const Graph& graph,
                                      std::shared_ptr<Plan> plan, Reduction reduction,
                                      const Variable<core::real_t<T>>& weights,
                                      std::string_view constant_weights_key = {}) {
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  const int64_t channels = row_size(xv.shape());
  const bool mean = reduction == Reduction::kMean;
  const R* wv = kWeighted ? weights.value().data() : nullptr;
  CachedTables<R> tables;
  if constexpr (kWeighted) tables = cached_tables<T>(graph, *plan, mean, wv, constant_weights_key);
  auto out = Tensor<T>::uninitialized(xv.shape());
  aggregate_rows<T, kWeighted>(*plan, graph.topology(), mean, wv, xv.data(), out.data(), channels,
                               tables.in ? tables.in->data() : nullptr);
  Node<T>* px = x.node();
  Node<R>* pw = kWeighted ? weights.node() : nullptr;
  auto backward = [px, pw, plan = std::move(plan), topo = graph.topology_ptr(),
                   frames = graph.edge_frames_ptr(), mean, channels,
                   out_table = std::move(tables.out)](Node<T>& self) {
    const Topology& t = *topo;
    const R* w = kWeighted ? pw->value.data() : nullptr;
    if (px->requires_grad) {
      auto g = Tensor<T>::uninitialized(px->value.shape());
      aggregate_input_gradient<T, kWeighted>(*plan, t, mean, w, self.grad.data(), g.data(),
                                             channels, out_table ? out_table->data() : nullptr);
      core::send_grad(px, std::move(g));
    }
    if constexpr (kWeighted) {
      if (pw->requires_grad) {
        auto gw = Tensor<R>::uninitialized(pw->value.shape());
        weight_gradient<T>(*plan, t, mean ? t.inv_in_count.data() : nullptr, self.grad.data(),
                           px->value.data(), gw.data(), channels);
        core::send_grad(pw, std::move(gw));
      }
    }
  };
  if constexpr (kWeighted)
    return core::make_result<T>(std::move(out), std::move(backward), x, weights);
  else
    return core::make_result<T>(std::move(out), std::move(backward), x);
}

// ---- per-node extremes ---------------------------------------------------------------------

// For rows r of a CSR (slots [ptr[r], ptr[r+1]) naming input rows row_of_slot[k] in ascending
// order): out[r][c] = the extreme of in[row][c] over the slots, 0 for none; arg[r][c] = the
// winning input row (the first one on ties), -1 for none. A NaN wins (the first one).
template <class R, bool kMax>
Tensor<R> extreme_rows(const Tensor<R>& in, int64_t rows, const int64_t* ptr,
                       const int64_t* row_of_slot, std::vector<int64_t>& arg) {
  const int64_t len = row_size(in.shape());
  auto out = Tensor<R>::uninitialized(in.shape().with_dim(0, rows));
  arg.resize(size_t(rows * len));
  detail::for_row_blocks(rows, len, [&](int64_t first_row, int64_t last_row) {
    for (int64_t r = first_row; r < last_row; ++r) {
      R* o = out.data() + r * len;
      int64_t* a = arg.data() + r * len;
      const int64_t begin = ptr[r], end = ptr[r + 1];
      if (begin == end) {
        std::fill(o, o + len, R(0));
        std::fill(a, a + len, int64_t(-1));
        continue;
      }
      const int64_t first = row_of_slot[begin];
      std::copy_n(in.data() + first * len, len, o);
      std::fill(a, a + len, first);
      for (int64_t k = begin + 1; k < end; ++k) {
        const int64_t row = row_of_slot[k];
        const R* x = in.data() + row * len;
        for (int64_t c = 0; c < len; ++c) {
          const R best = o[c], v = x[c];
          const bool take = best == best && (kMax ? !(v <= best) : !(v >= best));
          o[c] = take ? v : best;
          a[c] = take ? row : a[c];
        }
      }
    }
  });
  return out;
}

template <class R, bool kMax>
Variable<R> extreme(const Variable<R>& values, int64_t rows, const int64_t* ptr,
                    const int64_t* row_of_slot, const core::Index& index) {
  auto arg = std::make_shared<std::vector<int64_t>>();
  Tensor<R> out = extreme_rows<R, kMax>(values.value(), rows, ptr, row_of_slot, *arg);
  Node<R>* pv = values.node();
  return core::make_result<R>(
      std::move(out),
      [pv, arg, index](Node<R>& self) {
        // Row k of the gradient: g of its node's row where k won, else 0. One write per row.
        const int64_t len = row_size(pv->value.shape());
        auto g = Tensor<R>::uninitialized(pv->value.shape());
        const int64_t* idx = index.data();
        detail::for_row_blocks(index.size(), len, [&](int64_t first, int64_t last) {
          for (int64_t k = first; k < last; ++k) {
            const R* gi = self.grad.data() + idx[k] * len;
            const int64_t* a = arg->data() + idx[k] * len;
            R* o = g.data() + k * len;
            for (int64_t c = 0; c < len; ++c) o[c] = a[c] == k ? gi[c] : R(0);
          }
        });
        core::send_grad(pv, std::move(g));
      },
      values);
}

template <class R, bool kMax>
Variable<R> scatter_extreme(const Variable<R>& src, const core::Index& index, int64_t num_nodes,
                            const char* op) {
  check_rows(src.shape(), index.size(), op, "src");
  check_index(index, num_nodes, op);
  // A stable counting sort of the rows by index: the CSR the extremes walk.
  std::vector<int64_t> ptr(size_t(num_nodes) + 1, 0), rows(size_t(index.size()));
  for (int64_t k = 0; k < index.size(); ++k) ++ptr[size_t(index[k]) + 1];
  for (int64_t i = 0; i < num_nodes; ++i) ptr[i + 1] += ptr[i];
  std::vector<int64_t> next(ptr.begin(), ptr.end() - 1);
  for (int64_t k = 0; k < index.size(); ++k) rows[size_t(next[size_t(index[k])]++)] = k;
  return extreme<R, kMax>(src, num_nodes, ptr.data(), rows.data(), index);
}

template <class R, bool kMax>
Variable<R> edge_extreme(const Variable<R>& values, const Graph& graph, const char* op) {
  check_rows(values.shape(), graph.num_edges(), op, "edge_values");
  const Topology& t = graph.topology();
  return extreme<R, kMax>(values, t.num_nodes, t.in_ptr.data(), t.in_edge.data(), t.dst);
}

void check_orders_fit(const RotationOrders& orders, int64_t channels, const char* op,
                      const char* what) {
  if (orders.dim() != channels)
    throw Error(std::string(op) + ": the rotation orders " + orders.to_string() + " describe " +
                std::to_string(orders.dim()) + " channels but " + what + " has " +
                std::to_string(channels) + " per row");
}

template <class T>
void check_orders_dtype(const RotationOrders& orders, const Graph& graph, const char* op) {
  if (!core::is_complex_v<T> && !orders.is_invariant())
    throw Error(std::string(op) + ": real features can only have rotation order 0, not " +
                orders.to_string() + " (use a complex dtype)");
  if (!orders.is_invariant() && !graph.has_rotations())
    throw Error(std::string(op) + ": channels of order != 0 (" + orders.to_string() +
                ") need the graph's edge rotations, and it has none");
}

// Checks node features x [N, ...] against the graph and their orders; returns the channels.
template <class T>
int64_t check_node_features(const Tensor<T>& xv, const Graph& graph, const RotationOrders& orders,
                            const char* op) {
  check_rows(xv.shape(), graph.num_nodes(), op, "x");
  const int64_t channels = row_size(xv.shape());
  check_orders_fit(orders, channels, op, "x");
  check_orders_dtype<T>(orders, graph, op);
  return channels;
}

// alpha = softmax over each node's incoming edges, per head, of score(k, i, h) for slot k of node
// i. The scores are written in slot order (each node's incoming edges contiguous) and shifted by
// the node's maximum, so that the exponentials are one vectorised pass over a contiguous array
// (a scalar exp per edge and head was most of the op), then normalised per node and written back
// in edge order. H > 0: the head count at compile time, so that the per-node maxima and totals
// live in registers (in a heap array they were reloaded after every store to the scores).
template <class R, int H, class Score>
void softmax_node_range(const Topology& t, const Score& score, R* out, int64_t runtime_heads,
                        int64_t first, int64_t last) {
  constexpr R minus_inf = -std::numeric_limits<R>::infinity();
  constexpr int64_t kStack = H > 0 ? H : 1;
  const int64_t heads = H > 0 ? H : runtime_heads;
  const int64_t first_slot = t.in_ptr[first], slots = t.in_ptr[last] - first_slot;
  core::Storage<R> buffer(size_t(slots * heads));
  std::vector<R> heap(H > 0 ? 0 : size_t(heads));
  R stack[kStack];
  R* top = H > 0 ? stack : heap.data();
  R* v = buffer.data();  // slot k of the graph at (k - first_slot) * heads
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
    for (int64_t h = 0; h < heads; ++h) top[h] = minus_inf;
    for (int64_t k = begin; k < end; ++k) {
      R* row = v + (k - first_slot) * heads;
      for (int64_t h = 0; h < heads; ++h) {
        const R x = score(k, i, h);
        row[h] = x;
        top[h] = std::max(top[h], x);
      }
    }
    // All -inf: every weight 0 (exp(-inf - -inf) would be NaN; exp(-inf) is 0).
    for (int64_t h = 0; h < heads; ++h) top[h] = top[h] == minus_inf ? R(0) : top[h];
    for (int64_t k = begin; k < end; ++k)
      for (int64_t h = 0; h < heads; ++h) v[(k - first_slot) * heads + h] -= top[h];
  }
  for (int64_t j = 0, n = slots * heads; j < n; ++j) v[j] = core::detail::real_exp(v[j]);
  R* total = top;
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = t.in_ptr[i], end = t.in_ptr[i + 1];
    for (int64_t h = 0; h < heads; ++h) total[h] = 0;
    for (int64_t k = begin; k < end; ++k)
      for (int64_t h = 0; h < heads; ++h) total[h] += v[(k - first_slot) * heads + h];
    for (int64_t h = 0; h < heads; ++h) total[h] = total[h] > 0 ? R(1) / total[h] : R(0);
    for (int64_t k = begin; k < end; ++k) {
      R* a = out + t.in_edge[k] * heads;
      for (int64_t h = 0; h < heads; ++h) a[h] = v[(k - first_slot) * heads + h] * total[h];
    }
  }
}

// softmax_node_range over blocks of nodes (a block writes the rows of its nodes' incoming
// edges), with the head count fixed at compile time for the common counts.
template <class R, class MakeScore>
void softmax_rows(const Topology& t, const MakeScore& make_score, R* out, int64_t heads) {
  const auto run = [&]<int H>() {
    const auto score = make_score.template operator()<H>();
    detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
      softmax_node_range<R, H>(t, score, out, heads, first, last);
    });
  };
  switch (heads) {
    case 1:
      return run.template operator()<1>();
    case 2:
      return run.template operator()<2>();
    case 4:
      return run.template operator()<4>();
    case 8:
      return run.template operator()<8>();
    default:
      return run.template operator()<0>();
  }
}

// Backward of a softmax over incoming edges, per node i and head (g, alpha in edge order):
//   grad_s_e = alpha_e (g_e - sum_{e' -> i} alpha_e' g_e'),
// handed to emit(k, i, h, grad_s) for every slot k of i.
template <class R, int H, class Emit>
void softmax_backward_rows(const Topology& t, const R* alpha, const R* g, int64_t runtime_heads,
                           const Emit& emit) {
  const int64_t heads = H > 0 ? H : runtime_heads;
  detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
    constexpr int64_t kStack = H > 0 ? H : 1;
    std::vector<R> heap(H > 0 ? 0 : size_t(heads));
    R stack[kStack];
    R* dot = H > 0 ? stack : heap.data();
    for (int64_t i = first; i < last; ++i) {
      for (int64_t h = 0; h < heads; ++h) dot[h] = 0;
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t at = t.in_edge[k] * heads;
        for (int64_t h = 0; h < heads; ++h) dot[h] += alpha[at + h] * g[at + h];
      }
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t at = t.in_edge[k] * heads;
        for (int64_t h = 0; h < heads; ++h) emit(k, i, h, alpha[at + h] * (g[at + h] - dot[h]));
      }
    }
  });
}

template <class R, class Emit>
void softmax_backward(const Topology& t, const R* alpha, const R* g, int64_t heads,
                      const Emit& emit) {
  switch (heads) {
    case 1:
      return softmax_backward_rows<R, 1>(t, alpha, g, 1, emit);
    case 2:
      return softmax_backward_rows<R, 2>(t, alpha, g, 2, emit);
    case 4:
      return softmax_backward_rows<R, 4>(t, alpha, g, 4, emit);
    case 8:
      return softmax_backward_rows<R, 8>(t, alpha, g, 8, emit);
    default:
      return softmax_backward_rows<R, 0>(t, alpha, g, heads, emit);
  }
}

#if CVGNN_GRAPH_VECTORS
// additive_attention's passes with the H heads of a slot in one vector (H = 1, 2, 4 or 8): lane by
// lane the arithmetic of the scalar passes above, except that sums over a node's slots run in two
// halves (so equal to rounding), in a third of their time (the per-head scalar loops were a
// third of a GAT training step).
template <class V>
inline V lane_max(V a, V b) {  // std::max(a, b) per lane
  return a < b ? b : a;
}
template <class V>
inline V lane_min(V a, V b) {  // std::min(a, b) per lane
  return b < a ? b : a;
}
// 1 where x > 0, else 0, per lane. For one head (a scalar) from the bits: the sign bit clear and
// not +0. The compiler turns a scalar's R(x > 0) into a branch on the score's sign, which no
// predictor learns (a one-lane vector keeps the select but costs more elsewhere).
template <class V>
inline V lane_positive(V x) {
  if constexpr (std::is_floating_point_v<V>) {
    using U = std::conditional_t<sizeof(V) == 4, uint32_t, uint64_t>;
    constexpr int top = int(sizeof(U)) * 8 - 1;
    const U u = std::bit_cast<U>(x);
    return V((~u >> top) & ((u | (U(0) - u)) >> top));
  } else {
    return x > V{} ? V{} + 1 : V{};
  }
}

// The passes below run on blocks of nodes through functions whose pointers are parameters (a
// parallel_for lambda's captures live in memory, and every memcpy store of a vector may alias
// them, so the captures were reloaded after each store: half the time of the softmax passes).

// True if any lane of a comparison's result is set (a scalar's bool for one head).
template <class M>
inline bool any_lane(M mask) {
  if constexpr (std::is_same_v<M, bool>) {
    return mask;
  } else if constexpr (sizeof(M) % sizeof(uint64_t) == 0) {
    // The mask's words ORed: a lane-by-lane test extracted every lane (8 instructions for 4).
    uint64_t words[sizeof(M) / sizeof(uint64_t)], any = 0;
    std::memcpy(words, &mask, sizeof(M));
    for (uint64_t w : words) any |= w;
    return any != 0;
  } else {
    for (int l = 0; l < int(sizeof(M) / sizeof(mask[0])); ++l)
      if (mask[l]) return true;
    return false;
  }
}

#if CVGNN_PACKED_HEADS
// Chunks of S = L / H slots in one wide vector W of L lanes, slot s in lanes [s H, s H + H): the
// softmax passes below take a node's slots a chunk at a time (a node has about as many slots as
// a vector has lanes), where one vector per slot held only H lanes.
template <int Wd, class W, std::size_t... I>
inline W join_first(W a, W b, std::index_sequence<I...>) {  // a's first Wd lanes, then b's
  constexpr int L = int(sizeof...(I));
  return __builtin_shufflevector(a, b,
                                 (int(I) < Wd       ? int(I)
                                  : int(I) < 2 * Wd ? L + int(I) - Wd
                                                    : 0)...);
}
// N vectors whose first Wd lanes hold rows, as one vector of their N Wd lanes (rows[] clobbered).
template <int Wd, int N, class W>
inline W join_rows(W* rows) {
  if constexpr (N == 1) {
    return rows[0];
  } else {
    for (int s = 0; s < N / 2; ++s)
      rows[s] = join_first<Wd>(rows[2 * s], rows[2 * s + 1],
                               std::make_index_sequence<detail::kVecLanes<W>>{});
    return join_rows<2 * Wd, N / 2>(rows);
  }
}
// Lane l of the result: lane l % H of v (the H heads repeated across the chunk's slots).
template <int H, class W, std::size_t... I>
inline W repeat_heads(W v, std::index_sequence<I...>) {
  return __builtin_shufflevector(v, v, int(I % H)...);
}
// Every lane l gets the sum of the lanes congruent to l mod H (the per-head totals of a chunk
// sum, repeated), by halving.
template <int H, class W>
inline W fold_heads(W v) {
  constexpr int L = detail::kVecLanes<W>;
  constexpr auto lanes = std::make_index_sequence<L>{};
  if constexpr (L / 2 >= H) v += detail::rotate_lanes<L / 2>(v, lanes);
  if constexpr (L / 4 >= H) v += detail::rotate_lanes<L / 4>(v, lanes);
  if constexpr (L / 8 >= H) v += detail::rotate_lanes<L / 8>(v, lanes);
  if constexpr (L / 16 >= H) v += detail::rotate_lanes<L / 16>(v, lanes);
  return v;
}
// v with lanes from `count` on set to zero.
template <class W, std::size_t... I>
inline W first_lanes_only(W v, int count, std::index_sequence<I...>) {
  using R = std::remove_cvref_t<decltype(v[0])>;
  const W index{R(I)...};
  return index < R(count) ? v : W{};
}
#endif

// lo[h] = min_j a_j[h] and hi[h] = max_j a_j[h] over all N nodes, for additive_softmax_block's
// shifts; false (no bounds) when some a_j is -inf.
template <class R>
bool source_bounds(const R* av, int64_t n, int64_t ld, int64_t heads, R* lo, R* hi) {
  std::fill_n(lo, heads, std::numeric_limits<R>::infinity());
  std::fill_n(hi, heads, -std::numeric_limits<R>::infinity());
  for (int64_t j = 0; j < n; ++j)
    for (int64_t h = 0; h < heads; ++h) {
      lo[h] = std::min(lo[h], av[j * ld + h]);
      hi[h] = std::max(hi[h], av[j * ld + h]);
    }
  for (int64_t h = 0; h < heads; ++h)
    if (!(lo[h] > -std::numeric_limits<R>::infinity())) return false;
  return true;
}

// alpha = softmax over incoming edges of s_e = leaky_relu(a_src + b_dst), H heads per vector,
// for nodes [first, last). Every score is shifted by an upper bound of its node's scores, not by
// their maximum: leaky_relu is piecewise linear with its kink at 0, so over the interval
// [lo + b_i, hi + b_i] that holds every a_j + b_i (`bound` = lo, hi; see source_bounds) it peaks
// at an end or at 0. The maximum would cost a pass and a chain of dependent maxima over the
// slots. A shift only changes the rounding, unless it is so far above the scores that their
// exponentials lose precision: a node whose total falls below kAccept is redone with its
// maximum (as is every node when `bound` is null). Where a wide vector holds S >= 2 slots, the
// scores and the totals go a chunk of S slots at a time (the totals then sum in S interleaved
// parts, equal to rounding).
template <class R, int H>
void additive_softmax_block(SlotArrays in, const R* av, const R* bv, int64_t ld, R slope,
                            const R* bound, R* out, int64_t first, int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const V zero{}, one = zero + R(1), minus_inf = zero - std::numeric_limits<R>::infinity();
  // The largest exponential is then at least kAccept / (in-degree): far above the smallest
  // normal number, so no term that matters to the sum has lost bits.
  const V accept = zero + R(1e-20);
  const int64_t first_slot = in.ptr[first], slots = in.ptr[last] - first_slot;
#if CVGNN_PACKED_HEADS
  using Wide = typename detail::VectorTypes<R>::Wide;
  constexpr int L = detail::kVecLanes<Wide>, S = L / H;
  constexpr bool chunked = S >= 2;
  constexpr auto lanes = std::make_index_sequence<L>{};
  // Edge ids that run on with the slots (a graph whose edges are sorted by destination): whole
  // chunks of alpha are stored at once.
  int64_t jumps = 0;  // counted without an early exit, so that the loop vectorises
  for (int64_t k = first_slot, base = slots > 0 ? in.edge[first_slot] - first_slot : 0;
       k < in.ptr[last]; ++k)
    jumps += int64_t(in.edge[k] != base + k);
  const bool consecutive = chunked && slots > 0 && jumps == 0;
#else
  constexpr bool chunked = false;
#endif
  // One chunk of padding: a node's last chunk is stored whole, over its successor's first slots
  // (written after it) or past the block's last slot.
  // From the storage cache (a kernel's scratch from malloc was returned to the system and
  // faulted back in on every call); never empty, so that v below offsets a real pointer.
  core::Storage<R> buffer(size_t(slots * H + (chunked ? L : 1)));
  R* v = buffer.data() - first_slot * H;  // slot k at v + k * H
  const auto leaky = [slope, zero](V x) { return lane_max(x, zero) + slope * lane_min(x, zero); };
  const auto score = [&](int64_t slot, V b) {
    return leaky(detail::load<V>(av + in.other[slot] * ld) + b);
  };
  // Node i with its maximum: the scores' exponentials, and their total.
  const auto exact = [&](int64_t i, bool exponentials) {
    const V b = detail::load<V>(bv + i * ld);
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
    // Two running maxima (even and odd slots; the maximum is exact in any order): a node's
    // slots are a chain of dependent operations, whose latency, not their count, bounds it.
    V top0 = minus_inf, top1 = minus_inf;
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      top0 = lane_max(top0, score(k, b));
      top1 = lane_max(top1, score(k + 1, b));
    }
    if (k < end) top0 = lane_max(top0, score(k, b));
    V top = lane_max(top0, top1);
    top = top == minus_inf ? zero : top;
    V total = zero;
    for (k = begin; k < end; ++k) {
      V x = score(k, b) - top;
      if (exponentials) {
        R lanes[H];
        std::memcpy(lanes, &x, sizeof(lanes));
        for (R& e : lanes) e = core::detail::real_exp(e);
        std::memcpy(&x, lanes, sizeof(lanes));
        total += x;
      }
      detail::store(v + k * H, x);
    }
    return total;
  };
  const V lo = bound ? detail::load<V>(bound) : zero,
          hi = bound ? detail::load<V>(bound + H) : zero;
  for (int64_t i = first; i < last; ++i) {
    const V b = detail::load<V>(bv + i * ld);
    V shift = lane_max(leaky(lo + b), leaky(hi + b));
    if (slope > R(1))  // concave: the peak may be the kink
      shift = lane_max(shift, ((lo + b < zero) & (hi + b > zero)) ? zero : minus_inf);
    if (!bound || any_lane(!(shift - shift == zero))) {  // no finite shift
      exact(i, false);
      continue;
    }
#if CVGNN_PACKED_HEADS
    if constexpr (chunked) {
      const Wide bw = repeat_heads<H>(load_first_lanes<Wide, H>(bv + i * ld), lanes);
      const Wide sw =
          repeat_heads<H>(load_first_lanes<Wide, H>(reinterpret_cast<R*>(&shift)), lanes);
      const Wide wzero{};
      for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; k += S) {
        Wide rows[S];
        for (int s = 0; s < S; ++s)  // the last slot again past the node's end
          rows[s] = load_first_lanes<Wide, H>(av + in.other[std::min(k + s, end - 1)] * ld);
        const Wide x = join_rows<H, S>(rows) + bw;
        detail::store(v + k * H, lane_max(x, wzero) + slope * lane_min(x, wzero) - sw);
      }
      continue;
    }
#endif
    for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k)
      detail::store(v + k * H, score(k, b) - shift);
  }
  R* flat = buffer.data();
  for (int64_t j = 0, n = slots * H; j < n; ++j) flat[j] = core::detail::real_exp(flat[j]);
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
#if CVGNN_PACKED_HEADS
    if constexpr (chunked) {
      Wide tw{};
      for (int64_t k = begin; k < end; k += S) {
        const Wide x = detail::load<Wide>(v + k * H);
        tw += k + S <= end ? x : first_lanes_only(x, int(end - k) * H, lanes);
      }
      tw = fold_heads<H>(tw);
      V total = detail::load<V>(reinterpret_cast<const R*>(&tw));
      if (begin < end && any_lane(total < accept)) {
        total = exact(i, true);
        tw = repeat_heads<H>(load_first_lanes<Wide, H>(reinterpret_cast<R*>(&total)), lanes);
      }
      const V scale = total > zero ? one / total : zero;
      const Wide wzero{}, sw = tw > wzero ? (wzero + R(1)) / tw : wzero;
      int64_t k = begin;
      if (consecutive) {
        R* o = out + (in.edge[first_slot] - first_slot) * H;  // slot k's row at o + k * H
        for (; k + S <= end; k += S) detail::store(o + k * H, detail::load<Wide>(v + k * H) * sw);
      }
      for (; k < end; ++k) detail::store(out + in.edge[k] * H, detail::load<V>(v + k * H) * scale);
      continue;
    }
#endif
    V total0 = zero, total1 = zero;  // even and odd slots, as the maxima above
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      total0 += detail::load<V>(v + k * H);
      total1 += detail::load<V>(v + (k + 1) * H);
    }
    if (k < end) total0 += detail::load<V>(v + k * H);
    V total = total0 + total1;
    if (begin < end && any_lane(total < accept)) total = exact(i, true);
    const V scale = total > zero ? one / total : zero;
    for (int64_t k = begin; k < end; ++k)
      detail::store(out + in.edge[k] * H, detail::load<V>(v + k * H) * scale);
  }
}

// Its backward by destination: grad_s = alpha (g - sum alpha g), then through the leaky_relu:
// graw (edge order) and grad_b_i = sum_{e -> i} graw_e.
template <class R, int H>
void additive_softmax_backward_block(SlotArrays in, const R* alpha, const R* g, const R* av,
                                     const R* bv, int64_t ld, R slope, R* graw, R* gb,
                                     int64_t first, int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const V zero{}, one = zero + R(1);
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
    // Sums over the node's slots in two running halves (even and odd slots), as in the forward.
    const auto product = [&](int64_t slot) {
      const int64_t at = in.edge[slot] * H;
      return detail::load<V>(alpha + at) * detail::load<V>(g + at);
    };
    V dot0 = zero, dot1 = zero;
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      dot0 += product(k);
      dot1 += product(k + 1);
    }
    if (k < end) dot0 += product(k);
    const V dot = dot0 + dot1;
    const V b = detail::load<V>(bv + i * ld);
    const auto raw = [&](int64_t slot) {
      const int64_t at = in.edge[slot] * H;
      const V grad = detail::load<V>(alpha + at) * (detail::load<V>(g + at) - dot);
      const V x = detail::load<V>(av + in.other[slot] * ld) + b;
      const V positive = lane_positive(x);
      const V gr = grad * (positive + slope * (one - positive));
      detail::store(graw + at, gr);
      return gr;
    };
    V sum0 = zero, sum1 = zero;
    for (k = begin; k + 1 < end; k += 2) {
      sum0 += raw(k);
      sum1 += raw(k + 1);
    }
    if (k < end) sum0 += raw(k);
    detail::store(gb + i * ld, sum0 + sum1);
  }
}

// grad_a_j = sum_{e from j} graw_e, by source (out-CSR).
template <class R, int H>
void sum_outgoing_block(SlotArrays out, const R* graw, R* ga, int64_t ld, int64_t first,
                        int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const int64_t slots = out.ptr[last];
  for (int64_t j = first; j < last; ++j) {
    V row0{}, row1{};  // even and odd slots
    int64_t k = out.ptr[j];
    const int64_t end = out.ptr[j + 1];
    for (; k + 1 < end; k += 2) {
      prefetch_slot_row(out.edge, slots, k, graw, H);
      prefetch_slot_row(out.edge, slots, k + 1, graw, H);
      row0 += detail::load<V>(graw + out.edge[k] * H);
      row1 += detail::load<V>(graw + out.edge[k + 1] * H);
    }
    if (k < end) row0 += detail::load<V>(graw + out.edge[k] * H);
    detail::store(ga + j * ld, row0 + row1);
  }
}

// The drivers: node logits a and b with rows `ld` apart (H for separate tensors, 2H for one
// [N, 2H] tensor of both), gradients likewise.
template <class R, int H>
void additive_softmax_heads(const Topology& t, const R* av, const R* bv, int64_t ld, R slope,
                            R* out) {
  const SlotArrays in = in_slots(t);
  R bound[2 * H];
  const R* shift_bound = source_bounds(av, t.num_nodes, ld, H, bound, bound + H) ? bound : nullptr;
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    additive_softmax_block<R, H>(in, av, bv, ld, slope, shift_bound, out, first, last);
  });
}

template <class R, int H>
void additive_softmax_heads_backward(const Topology& t, const R* alpha, const R* g, const R* av,
                                     const R* bv, int64_t ld, R slope, R* graw, R* gb) {
  const SlotArrays in = in_slots(t);
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    additive_softmax_backward_block<R, H>(in, alpha, g, av, bv, ld, slope, graw, gb, first, last);
  });
}

template <class R, int H>
void sum_outgoing_heads(const Topology& t, const R* graw, R* ga, int64_t ld) {
  const SlotArrays out = out_slots(t);
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    sum_outgoing_block<R, H>(out, graw, ga, ld, first, last);
  });
}

// attention_aggregate's sink for the aggregation's weight gradient (see StoreWeights): slot
// e = j -> i's row w = grad_alpha[e, :] becomes, through the softmax and the leaky_relu,
//   graw_e = alpha_e (w - D_i) leaky_relu'(a_j + b_i),   grad_b_i = sum_{e -> i} graw_e,
// where D_i = sum_{e -> i} alpha_e grad_alpha_e = Re <g_i, out_i> per head (`dot`, from the
// aggregation's output): the softmax backward's per-node sum without its pass over the slots.
// graw in edge order; grad_b into gb, rows ld apart.
template <class R, int H>
struct AttentionSink {
  static constexpr int kHeads = H;
  using HV = typename HeadVector<R, H>::type;
  const R *alpha, *dot, *av, *bv;
  int64_t ld;
  R slope;
  R *graw, *gb;

  struct Node {
    const R *alpha, *av;
    int64_t ld;
    R slope;
    R *graw, *gb_row;
    HV d, b, sum;
    R row_buffer[H];

    template <class W>
    void put(int64_t e, int64_t j, W w) {
      if constexpr (std::is_same_v<W, HV>) {
        const HV zero{}, one = zero + R(1);
        const HV positive = lane_positive(detail::load<HV>(av + j * ld) + b);
        const HV gr =
            detail::load<HV>(alpha + e * H) * (w - d) * (positive + slope * (one - positive));
        detail::store(graw + e * H, gr);
        sum += gr;
      } else {
        std::abort();  // unreachable: a kernel hands other widths only for other head counts
      }
    }
    R* row(int64_t) { return row_buffer; }
    void row_done(int64_t e, int64_t j) { put(e, j, detail::load<HV>(row_buffer)); }
    void done() const { detail::store(gb_row, sum); }
  };
  Node node(int64_t i) const {
    return {alpha,
            av,
            ld,
            slope,
            graw,
            gb + i * ld,
            detail::load<HV>(dot + i * H),
            detail::load<HV>(bv + i * ld),
            HV{},
            {}};
  }
};

// Runs f.template operator()<H>() for H = 1, 2, 4 or 8 and returns true; false for other counts.
template <class F>
bool with_vector_heads(int64_t heads, F&& f) {
  switch (heads) {
    case 1:
      f.template operator()<1>();
      return true;
    case 2:
      f.template operator()<2>();
      return true;
    case 4:
      f.template operator()<4>();
      return true;
    case 8:
      f.template operator()<8>();
      return true;
    default:
      return false;
  }
}

// ---- one head of one complex channel (a GAT output layer) ----------------------------------
// attention_aggregate's passes for one head of one channel of order +-1, fused: with one complex
// value per slot the separate passes (softmax, coefficient table, weighted sum; in the backward
// the input gradient's table and sum, the head dots, the weight gradient and the sum over
// outgoing edges) were mostly bookkeeping, and a third of the 2 x 8 GAT model's training step.
// Coefficients and sums are rounded as segmented_csr's one-segment path rounds them
// (SlotCoefficient's w_e rot_e in double, then per slot a x - b swap(x) into one running pair),
// so the values and grad_x are those of the separate kernels, bit for bit.

// The running complex sum of one row: (re, im) += (a + ib) (v0 + i v1), lane by lane the
// arithmetic of the pair tile (csr_row_complex on a one-channel row), for the source pass, whose
// loop also sums graw: so the same bits, which the property test checks. (complex_pair, the
// scalar fallback, gave other last bits in the native build.)
template <class R>
inline void add_product(R& re, R& im, cdouble c, const R* v) {
  const R a = R(c.real()), b = R(c.imag());
  re += a * v[0] + -b * v[1];
  im += a * v[1] + b * v[0];
}

// Forward, for the destinations [first, last) of one block: the block's softmax
// (additive_softmax_block, into alpha in edge order), then at once each row
// out_i = sum_{e = j -> i} alpha_e rot_e^{+-1} x_j while alpha and the slots are in cache.
template <class R, bool kConj>
void one_channel_attention_block(SlotArrays in, const R* ab, R slope, const R* bound,
                                 const cdouble* power, const R* x, R* alpha, R* out, int64_t first,
                                 int64_t last) {
  additive_softmax_block<R, 1>(in, ab, ab + 1, 2, slope, bound, alpha, first, last);
  // The weighted sum's own coefficient and row kernel (segmented_csr's one-segment path).
  const SlotCoefficient<true, kConj, R, UnitScale> coefficient{in.edge, power, alpha, 1, 0, {}};
  for (int64_t i = first; i < last; ++i)
    detail::csr_row_complex<R>(in.ptr[i], in.ptr[i + 1], in.other, x, 2, 1, R(1), out + 2 * i,
                               coefficient);
}

// Backward by destination: with D_i = Re <g_i, out_i>, per slot e = j -> i
//   grad_w = Re(g_i conj(rot_e^{+-1} x_j)),
//   graw_e = alpha_e (grad_w - D_i) leaky_relu'(a_j + b_i),
// and grad_b_i = sum_{e -> i} graw_e: AttentionSink's arithmetic on one_channel_weight_gradient's
// product, with D_i formed here instead of in a pass of its own (head_dots).
// rotation: rot_k of each in-CSR slot (for float rows rounded once, Graph::float_rotations).
template <class R, bool kConj>
void one_channel_attention_backward_block(SlotArrays in, const R* ab, R slope,
                                          const std::complex<R>* rotation, const R* x,
                                          const R* alpha, const R* g, const R* o, R* graw, R* gl,
                                          int64_t first, int64_t last) {
  for (int64_t i = first; i < last; ++i) {
    const R g0 = g[2 * i], g1 = g[2 * i + 1];
    R d = 0;
    d += g0 * o[2 * i];
    d += g1 * o[2 * i + 1];
    const R b = ab[2 * i + 1];
    R sum = 0;
    for (int64_t k = in.ptr[i], end = in.ptr[i + 1]; k < end; ++k) {
      const int64_t e = in.edge[k], j = in.other[k];
      const std::complex<R> rot = kConj ? std::conj(rotation[k]) : rotation[k];
      const R x0 = x[2 * j], x1 = x[2 * j + 1];
      const R p = g0 * x0 + g1 * x1, q = g1 * x0 - g0 * x1;
      const R w = R(0) + (rot.real() * p + rot.imag() * q);
      const R positive = lane_positive(ab[2 * j] + b);
      const R gr = alpha[e] * (w - d) * (positive + slope * (R(1) - positive));
      graw[e] = gr;
      sum += gr;
    }
    gl[2 * i + 1] = sum;
  }
}

// Backward by source: grad_x_j = sum_{e = j -> i} conj(alpha_e rot_e^{+-1}) g_i and
// grad_a_j = sum_{e from j} graw_e, in one pass over the out-CSR (the sum in two halves, even and
// odd slots, as sum_outgoing_block). The slots' edge ids jump around: their alpha, rotation and
// graw are prefetched kPrefetchSlots ahead.
template <class R, bool kConj>
void one_channel_attention_source_block(SlotArrays out, const cdouble* power, const R* alpha,
                                        const R* graw, const R* g, R* gx, R* gl, int64_t first,
                                        int64_t last) {
  const int64_t slots = out.ptr[last];
  const auto term = [&](int64_t k, R& re, R& im) {
    prefetch_edge(out.edge, slots, k, power, alpha, 1);
    prefetch_slot_row(out.edge, slots, k, graw, 1);
    const int64_t e = out.edge[k];
    const cdouble rot = kConj ? std::conj(power[e]) : power[e];
    add_product(re, im, rot * double(alpha[e]), g + 2 * out.other[k]);
    return graw[e];
  };
  for (int64_t j = first; j < last; ++j) {
    R re = 0, im = 0, row0 = 0, row1 = 0;
    int64_t k = out.ptr[j];
    const int64_t end = out.ptr[j + 1];
    for (; k + 1 < end; k += 2) {
      row0 += term(k, re, im);
      row1 += term(k + 1, re, im);
    }
    if (k < end) row0 += term(k, re, im);
    if (gx) {
      gx[2 * j] = re;
      gx[2 * j + 1] = im;
    }
    gl[2 * j] = row0 + row1;
  }
}
#endif

// Throws unless every value is finite or -inf (NaN and +inf have no softmax weight).
template <class R>
void check_scores(const Tensor<R>& s, int64_t heads, const char* op, const char* what,
                  const char* row) {
  // A branch-free count first (it vectorises); the position only when there is something to
  // report.
  int64_t bad = 0;
  for (int64_t k = 0; k < s.numel(); ++k)
    bad += int64_t(s[k] != s[k]) + int64_t(s[k] == std::numeric_limits<R>::infinity());
  for (int64_t k = 0; bad > 0 && k < s.numel(); ++k)
    if (std::isnan(s[k]) || s[k] == std::numeric_limits<R>::infinity())
      throw Error(std::string(op) + ": " + what + " " + std::to_string(double(s[k])) + " of " +
                  row + " " + std::to_string(k / std::max<int64_t>(heads, 1)) + " is not finite");
}

}  // namespace

template <class T>
Variable<T> rotated_aggregate(const Variable<T>& x, const Graph& graph,
                              const RotationOrders& orders, Reduction reduction,
                              const Variable<core::real_t<T>>& edge_weights,
                              std::string_view constant_weights_key) {
  const char* op = "rotated_aggregate";
  const Tensor<T>& xv = x.value();
  const int64_t channels = check_node_features(xv, graph, orders, op);
  const bool mean = reduction == Reduction::kMean;
  if (!constant_weights_key.empty() && (!edge_weights.defined() || edge_weights.requires_grad()))
    throw Error(std::string(op) + ": constant_weights_key \"" + std::string(constant_weights_key) +
                "\" names weights that are a constant of the graph, but the edge_weights " +
                (edge_weights.defined() ? "require grad" : "are undefined"));
  if (!edge_weights.defined()) {
    if constexpr (core::is_complex_v<T>)
      if (mean && orders.is_uniform(1)) return rotated_mean(x, graph);
    if (mean && orders.is_invariant()) return mean_aggregate(x, graph);
    return rotated_aggregate_general<T, false>(x, graph, make_plan(orders, 1, graph), reduction,
                                               edge_weights);
  }
  const Shape& ws = edge_weights.shape();
  if ((ws.rank() != 1 && ws.rank() != 2) || ws[0] != graph.num_edges())
    throw Error(std::string(op) + ": edge_weights of shape " + ws.to_string() + " must be [" +
                std::to_string(graph.num_edges()) + ", H] (one row per edge)");
  const int64_t heads = ws.rank() == 2 ? ws[1] : 1;
  if (heads < 1 || channels % heads != 0)
    throw Error(std::string(op) + ": edge_weights has " + std::to_string(heads) +
                " heads, which must divide the " + std::to_string(channels) + " channels of x");
  return rotated_aggregate_general<T, true>(x, graph, make_plan(orders, heads, graph), reduction,
                                            edge_weights, constant_weights_key);
}

template <class R>
Variable<R> edge_softmax(const Variable<R>& scores, const Graph& graph) {
  const char* op = "edge_softmax";
  const Tensor<R>& s = scores.value();
  check_rows(s.shape(), graph.num_edges(), op, "scores");
  if (s.rank() > 2)
    throw Error(std::string(op) + ": scores of shape " + s.shape().to_string() +
                " must be [E] or [E, H]");
  const int64_t heads = row_size(s.shape());
  check_scores(s, heads, op, "score", "edge");
  const Topology& t = graph.topology();
  auto out = Tensor<R>::uninitialized(s.shape());
  const R* sv = s.data();
  const int64_t* in_edge = t.in_edge.data();
  softmax_rows<R>(
      t,
      [&]<int H>() {
        return [sv, in_edge, heads](int64_t k, int64_t, int64_t h) {
          const int64_t hs = H > 0 ? H : heads;
          return sv[in_edge[k] * hs + h];
        };
      },
      out.data(), heads);
  Node<R>* ps = scores.node();
  return core::make_result<R>(
      std::move(out),
      [ps, topo = graph.topology_ptr(), heads](Node<R>& self) {
        const Topology& t = *topo;
        auto gs = Tensor<R>::uninitialized(ps->value.shape());
        R* out = gs.data();
        const int64_t* in_edge = t.in_edge.data();
        softmax_backward<R>(t, self.value.data(), self.grad.data(), heads,
                            [out, in_edge, heads](int64_t k, int64_t, int64_t h, R grad) {
                              out[in_edge[k] * heads + h] = grad;
                            });
        core::send_grad(ps, std::move(gs));
      },
      scores);
}

namespace {
// additive_attention on node logits a = av and b = bv, rows `ld` apart, H heads: alpha [E, H].
template <class R>
Tensor<R> additive_softmax(const Topology& t, const R* av, const R* bv, int64_t ld, int64_t heads,
                           R slope) {
  auto out = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});
  const int64_t* in_src = t.in_src.data();
  bool vectorised = false;
#if CVGNN_GRAPH_VECTORS
  vectorised = with_vector_heads(
      heads, [&]<int H>() { additive_softmax_heads<R, H>(t, av, bv, ld, slope, out.data()); });
#endif
  if (!vectorised)
    softmax_rows<R>(
        t,
        [&]<int H>() {
          return [av, bv, in_src, ld, slope](int64_t k, int64_t i, int64_t h) {
            // max(x, 0) + slope min(x, 0): leaky_relu without a branch (a score's sign is
            // unpredictable, and a mispredicted branch per edge cost more than the arithmetic).
            const R x = av[in_src[k] * ld + h] + bv[i * ld + h];
            return std::max(x, R(0)) + slope * std::min(x, R(0));
          };
        },
        out.data(), heads);
  return out;
}

// Its backward: grad_raw_e = leaky_relu'(a_j + b_i) grad_s_e (slope at 0, as PyTorch), then
//   grad_b_i = sum_{e -> i} grad_raw_e   (by destination, in the same pass; into gb, rows ld apart)
//   grad_a_j = sum_{e from j} grad_raw_e (by source, over the transposed CSR; into ga if not null).
// gb must be zero on entry.
template <class R>
void additive_softmax_backward(const Topology& t, const R* alpha, const R* g, const R* av,
                               const R* bv, int64_t ld, int64_t heads, R slope, R* ga, R* gb) {
  const int64_t* in_src = t.in_src.data();
  const int64_t* in_edge = t.in_edge.data();
  auto raw = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});  // grad_raw, edge order
  R* graw = raw.data();
  bool vectorised = false;
#if CVGNN_GRAPH_VECTORS
  vectorised = with_vector_heads(heads, [&]<int H>() {
    additive_softmax_heads_backward<R, H>(t, alpha, g, av, bv, ld, slope, graw, gb);
  });
#endif
  if (!vectorised)
    softmax_backward<R>(t, alpha, g, heads, [=](int64_t k, int64_t i, int64_t h, R grad) {
      const R x = av[in_src[k] * ld + h] + bv[i * ld + h];
      const R gr = grad * (R(x > 0) + slope * R(x <= 0));
      graw[in_edge[k] * heads + h] = gr;
      gb[i * ld + h] += gr;
    });
  if (!ga) return;
  bool summed = false;
#if CVGNN_GRAPH_VECTORS
  summed = with_vector_heads(heads, [&]<int H>() { sum_outgoing_heads<R, H>(t, graw, ga, ld); });
#endif
  if (!summed)
    detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
      for (int64_t j = first; j < last; ++j) {
        R* row = ga + j * ld;
        for (int64_t h = 0; h < heads; ++h) row[h] = 0;
        for (int64_t k = t.out_ptr[j]; k < t.out_ptr[j + 1]; ++k) {
          const R* gr = graw + t.out_edge[k] * heads;
          for (int64_t h = 0; h < heads; ++h) row[h] += gr[h];
        }
      }
    });
}

template <class R>
void check_slope(R negative_slope, const char* op) {
  if (!std::isfinite(negative_slope))
    throw Error(std::string(op) + ": negative_slope " + std::to_string(double(negative_slope)) +
                " is not finite");
}

// Checks [N, 2H] logits (and the slope) for additive_attention's paired form; returns H.
template <class R>
int64_t check_paired_logits(const Tensor<R>& ab, int64_t n, R negative_slope, const char* op) {
  if (ab.rank() != 2 || ab.dim(0) != n || ab.dim(1) < 2 || ab.dim(1) % 2 != 0)
    throw Error(std::string(op) + ": logits of shape " + ab.shape().to_string() + " must be [" +
                std::to_string(n) + ", 2H] (per node the H source terms, then the H target terms)");
  check_slope(negative_slope, op);
  const int64_t heads = ab.dim(1) / 2;
  check_scores(ab, 2 * heads, op, "logit", "node");
  return heads;
}

// The target terms' columns of paired logits (or of their gradient); an empty tensor has no
// storage to offset into.
inline auto target_columns(int64_t heads) {
  return [heads](auto* p) { return p ? p + heads : p; };
}
}  // namespace

template <class R>
Variable<R> additive_attention(const Variable<R>& source_logits, const Variable<R>& target_logits,
                               const Graph& graph, std::type_identity_t<R> negative_slope) {
  const char* op = "additive_attention";
  const Tensor<R>& a = source_logits.value();
  const Tensor<R>& b = target_logits.value();
  const int64_t n = graph.num_nodes();
  if (a.rank() != 2 || a.dim(0) != n || a.dim(1) < 1)
    throw Error(std::string(op) + ": source_logits of shape " + a.shape().to_string() +
                " must be [" + std::to_string(n) + ", H] (one row per node)");
  if (b.shape() != a.shape())
    throw Error(std::string(op) + ": target_logits of shape " + b.shape().to_string() +
                " must match source_logits " + a.shape().to_string());
  check_slope(negative_slope, op);
  const int64_t heads = a.dim(1);
  check_scores(a, heads, op, "source logit", "node");
  check_scores(b, heads, op, "target logit", "node");
  const R slope = negative_slope;
  Tensor<R> out = additive_softmax(graph.topology(), a.data(), b.data(), heads, heads, slope);
  Node<R>*pa = source_logits.node(), *pb = target_logits.node();
  auto backward = [pa, pb, topo = graph.topology_ptr(), heads, slope](Node<R>& self) {
    Tensor<R> gb(pb->value.shape());
    auto ga = Tensor<R>::uninitialized(pa->requires_grad ? pa->value.shape() : Shape{0});
    additive_softmax_backward(*topo, self.value.data(), self.grad.data(), pa->value.data(),
                              pb->value.data(), heads, heads, slope,
                              pa->requires_grad ? ga.data() : nullptr, gb.data());
    if (pa->requires_grad) core::send_grad(pa, std::move(ga));
    core::send_grad(pb, std::move(gb));
  };
  return core::make_result<R>(std::move(out), std::move(backward), source_logits, target_logits);
}

template <class R>
Variable<R> additive_attention(const Variable<R>& logits, const Graph& graph,
                               std::type_identity_t<R> negative_slope) {
  const char* op = "additive_attention";
  const Tensor<R>& ab = logits.value();
  const int64_t heads = check_paired_logits(ab, graph.num_nodes(), R(negative_slope), op);
  const R slope = negative_slope;
  const auto targets = target_columns(heads);
  Tensor<R> out =
      additive_softmax(graph.topology(), ab.data(), targets(ab.data()), 2 * heads, heads, slope);
  Node<R>* pl = logits.node();
  auto backward = [pl, topo = graph.topology_ptr(), heads, slope, targets](Node<R>& self) {
    Tensor<R> g(pl->value.shape());  // zeros: the target half is summed into
    const R* ab = pl->value.data();
    additive_softmax_backward(*topo, self.value.data(), self.grad.data(), ab, targets(ab),
                              2 * heads, heads, slope, g.data(), targets(g.data()));
    core::send_grad(pl, std::move(g));
  };
  return core::make_result<R>(std::move(out), std::move(backward), logits);
}

// d[q] = sum_{r < len} g[q len + r] o[q len + r] for the heads q in [first, last) (all rows'
// heads in a row); Len > 0 fixes len at compile time.
template <class R, int Len>
void head_dots(const R* __restrict g, const R* __restrict o, R* __restrict d, int64_t first,
               int64_t last, int64_t runtime_len) {
  const int64_t len = Len > 0 ? Len : runtime_len;
  for (int64_t q = first; q < last; ++q) {
    R sum = 0;
    for (int64_t r = q * len; r < (q + 1) * len; ++r) sum += g[r] * o[r];
    d[q] = sum;
  }
}

#if CVGNN_GRAPH_VECTORS
namespace {
// attention_aggregate for one head of one channel of order +-1 (checked by the caller): the
// fused passes above.
template <class T>
Variable<T> one_channel_attention(const Variable<T>& x, const Variable<core::real_t<T>>& logits,
                                  const Graph& graph, bool negative_order, core::real_t<T> slope) {
  using R = core::real_t<T>;
  const Topology& t = graph.topology();
  const R* ab = logits.value().data();
  R bound[2];
  const R* shift_bound = source_bounds(ab, t.num_nodes, 2, 1, bound, bound + 1) ? bound : nullptr;
  auto alpha = std::make_shared<Tensor<R>>(Tensor<R>::uninitialized(Shape{t.num_edges(), 1}));
  auto out = Tensor<T>::uninitialized(x.value().shape());
  const SlotArrays in = in_slots(t);
  const cdouble* power = graph.rotations().data();
  const R* xv = reals(x.value().data());
  R* a = alpha->data();
  R* o = reals(out.data());
  detail::for_row_blocks(t.num_nodes, 8, [=](int64_t first, int64_t last) {
    if (negative_order)
      one_channel_attention_block<R, true>(in, ab, slope, shift_bound, power, xv, a, o, first,
                                           last);
    else
      one_channel_attention_block<R, false>(in, ab, slope, shift_bound, power, xv, a, o, first,
                                            last);
  });
  Node<T>* px = x.node();
  Node<R>* pl = logits.node();
  const std::complex<R>* rotation;
  if constexpr (std::is_same_v<R, float>)
    rotation = graph.float_rotations().in_rotation.data();
  else
    rotation = graph.edge_frames().in_rotation.data();
  auto backward = [px, pl, alpha = std::move(alpha), topo = graph.topology_ptr(),
                   frames = graph.edge_frames_ptr(), rotation, negative_order,
                   slope](Node<T>& self) {
    const Topology& t = *topo;
    const cdouble* power = frames->rotations.data();
    const R* g = reals(self.grad.data());
    const R* xv = reals(px->value.data());
    if (!pl->requires_grad) {  // grad_x only: the weighted sum's input gradient
      if (!px->requires_grad) return;
      const Plan plan{{Segment{0, 1, negative_order ? -1 : 1, 0, power}}, {}, 1};
      auto gx = Tensor<T>::uninitialized(px->value.shape());
      aggregate_input_gradient<T, true>(plan, t, false, alpha->data(), self.grad.data(), gx.data(),
                                        1);
      core::send_grad(px, std::move(gx));
      return;
    }
    auto graw = Tensor<R>::uninitialized(Shape{t.num_edges(), 1});
    auto gl = Tensor<R>::uninitialized(pl->value.shape());
    auto gx = Tensor<T>::uninitialized(px->requires_grad ? px->value.shape() : Shape{0});
    const R* ab = pl->value.data();
    const R* o = reals(self.value.data());
    const R* a = alpha->data();
    R* gr = graw.data();
    R* glv = gl.data();
    R* gxv = px->requires_grad ? reals(gx.data()) : nullptr;
    const SlotArrays in = in_slots(t), out = out_slots(t);
    detail::for_row_blocks(t.num_nodes, 8, [=](int64_t first, int64_t last) {
      if (negative_order)
        one_channel_attention_backward_block<R, true>(in, ab, slope, rotation, xv, a, g, o, gr, glv,
                                                      first, last);
      else
        one_channel_attention_backward_block<R, false>(in, ab, slope, rotation, xv, a, g, o, gr,
                                                       glv, first, last);
    });
    // grad_x takes conj(alpha_e rot_e^k): conj(rot) for order +1, rot for order -1.
    detail::for_row_blocks(t.num_nodes, 8, [=](int64_t first, int64_t last) {
      if (negative_order)
        one_channel_attention_source_block<R, false>(out, power, a, gr, g, gxv, glv, first, last);
      else
        one_channel_attention_source_block<R, true>(out, power, a, gr, g, gxv, glv, first, last);
    });
    if (px->requires_grad) core::send_grad(px, std::move(gx));
    core::send_grad(pl, std::move(gl));
  };
  return core::make_result<T>(std::move(out), std::move(backward), x, logits);
}
}  // namespace
#endif

template <class T>
Variable<T> attention_aggregate(const Variable<T>& x, const Variable<core::real_t<T>>& logits,
                                const Graph& graph, const RotationOrders& orders,
                                std::type_identity_t<core::real_t<T>> negative_slope) {
  using R = core::real_t<T>;
  const char* op = "attention_aggregate";
  const Tensor<T>& xv = x.value();
  const int64_t channels = check_node_features(xv, graph, orders, op);
  const Tensor<R>& ab = logits.value();
  const int64_t heads = check_paired_logits(ab, graph.num_nodes(), R(negative_slope), op);
  if (channels % heads != 0)
    throw Error(std::string(op) + ": logits have " + std::to_string(heads) +
                " heads, which must divide the " + std::to_string(channels) + " channels of x");
  const R slope = negative_slope;
#if CVGNN_GRAPH_VECTORS
  if constexpr (core::is_complex_v<T>)
    if (heads == 1 && channels == 1 && std::abs(orders.order(0)) == 1)
      return one_channel_attention(x, logits, graph, orders.order(0) < 0, slope);
  if (heads == 1 || heads == 2 || heads == 4 || heads == 8) {
    const Topology& t = graph.topology();
    const auto targets = target_columns(heads);
    auto alpha = std::make_shared<Tensor<R>>(
        additive_softmax(t, ab.data(), targets(ab.data()), 2 * heads, heads, slope));
    std::shared_ptr<Plan> plan = make_plan(orders, heads, graph);
    auto out = Tensor<T>::uninitialized(xv.shape());
    aggregate_rows<T, true>(*plan, t, false, alpha->data(), xv.data(), out.data(), channels);
    Node<T>* px = x.node();
    Node<R>* pl = logits.node();
    auto backward = [px, pl, plan = std::move(plan), alpha = std::move(alpha),
                     topo = graph.topology_ptr(), frames = graph.edge_frames_ptr(), heads, slope,
                     channels, targets](Node<T>& self) {
      const Topology& t = *topo;
      const auto input_gradient = [&] {
        auto gx = Tensor<T>::uninitialized(px->value.shape());
        aggregate_input_gradient<T, true>(*plan, t, false, alpha->data(), self.grad.data(),
                                          gx.data(), channels);
        core::send_grad(px, std::move(gx));
      };
      if (!pl->requires_grad) {
        if (px->requires_grad) input_gradient();
        return;
      }
      // D_i per head: Re <g_i, out_i>, a dot product of the rows' reals over the head's part.
      const int64_t n = t.num_nodes, len = kLanes<T> * channels / heads;
      auto dot = Tensor<R>::uninitialized(Shape{n, heads});
      const R* g = reals(self.grad.data());
      const R* o = reals(self.value.data());
      R* d = dot.data();
      detail::for_row_blocks(n, heads * len, [=](int64_t first, int64_t last) {
        switch (len) {  // the common head widths unrolled
          case 2:
            return head_dots<R, 2>(g, o, d, first * heads, last * heads, len);
          case 4:
            return head_dots<R, 4>(g, o, d, first * heads, last * heads, len);
          case 8:
            return head_dots<R, 8>(g, o, d, first * heads, last * heads, len);
          case 16:
            return head_dots<R, 16>(g, o, d, first * heads, last * heads, len);
          default:
            return head_dots<R, 0>(g, o, d, first * heads, last * heads, len);
        }
      });
      auto graw = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});
      auto gl = Tensor<R>::uninitialized(pl->value.shape());
      const R* ab = pl->value.data();
      with_vector_heads(heads, [&]<int H>() {
        const AttentionSink<R, H> sink{alpha->data(), dot.data(), ab,          targets(ab),
                                       2 * heads,     slope,      graw.data(), targets(gl.data())};
        weight_gradient<T>(*plan, t, nullptr, self.grad.data(), px->value.data(), sink, channels);
        // grad_x and grad_a_j = sum_{e from j} graw_e are both sums over the out-CSR: one pass
        // where a multi-head kernel takes this layout, else two.
        bool both = false;
        if (px->requires_grad) {
          auto gx = Tensor<T>::uninitialized(px->value.shape());
          const bool conj = plan->segments[0].order > 0;  // conj(rot^k) for k > 0
          const OutgoingSum<R, H> sum{graw.data(), gl.data(), 2 * heads};
          const auto run = [&](auto conj_tag) {
            return try_multi_head<T, decltype(conj_tag)::value>(
                *plan, t.num_nodes, t.out_ptr.data(), t.out_dst.data(), t.out_edge.data(), true,
                alpha->data(), UnitScale{}, UnitScale{}, self.grad.data(), gx.data(), channels,
                sum);
          };
          both = conj ? run(std::true_type{}) : run(std::false_type{});
          if (both)
            core::send_grad(px, std::move(gx));
          else
            input_gradient();
        }
        if (!both) sum_outgoing_heads<R, H>(t, graw.data(), gl.data(), 2 * heads);
      });
      core::send_grad(pl, std::move(gl));
    };
    return core::make_result<T>(std::move(out), std::move(backward), x, logits);
  }
#endif
  return rotated_aggregate(x, graph, orders, Reduction::kSum,
                           additive_attention(logits, graph, slope));
}

template <class T>
Variable<T> edge_sum(const Variable<T>& edge_values, const Graph& graph) {
  using R = core::real_t<T>;
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), "edge_sum", "edge_values");
  const int64_t len = kLanes<T> * row_size(ev.shape());
  const Topology& t = graph.topology();
  auto out = Tensor<T>::uninitialized(ev.shape().with_dim(0, t.num_nodes));
  detail::csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_edge.data(), [](int64_t) { return R(1); },
      [](int64_t) { return R(1); }, reals(ev.data()), reals(out.data()), len);
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      std::move(out),
      [pe, topo = graph.topology_ptr(), len](Node<T>& self) {
        // Each edge row is its destination's gradient row: one copy per edge.
        auto g = Tensor<T>::uninitialized(pe->value.shape());
        const R* gi = reals(self.grad.data());
        R* ge = reals(g.data());
        const int64_t* dst = topo->dst.data();
        detail::for_row_blocks(topo->num_edges(), len, [&](int64_t first, int64_t last) {
          for (int64_t k = first; k < last; ++k) std::copy_n(gi + dst[k] * len, len, ge + k * len);
        });
        core::send_grad(pe, std::move(g));
      },
      edge_values);
}

template <class R>
Variable<R> edge_max(const Variable<R>& edge_values, const Graph& graph) {
  return edge_extreme<R, true>(edge_values, graph, "edge_max");
}
template <class R>
Variable<R> edge_min(const Variable<R>& edge_values, const Graph& graph) {
  return edge_extreme<R, false>(edge_values, graph, "edge_min");
}
template <class R>
Variable<R> scatter_max(const Variable<R>& src, const core::Index& index, int64_t num_nodes) {
  return scatter_extreme<R, true>(src, index, num_nodes, "scatter_max");
}
template <class R>
Variable<R> scatter_min(const Variable<R>& src, const core::Index& index, int64_t num_nodes) {
  return scatter_extreme<R, false>(src, index, num_nodes, "scatter_min");
}

template <class T>
Variable<T> rotate_edges(const Variable<T>& edge_values, const Graph& graph,
                         const RotationOrders& orders) {
  const char* op = "rotate_edges";
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), op, "edge_values");
  const int64_t channels = row_size(ev.shape());
  check_orders_fit(orders, channels, op, "edge_values");
  check_orders_dtype<T>(orders, graph, op);
  // y[e, c] = a_e * v[e, c] per block, a_e = rot_e^k (conj'd for the gradient).
  auto rotate = [orders, channels](const Tensor<T>& v, const std::vector<cdouble>& rot,
                                   bool conjugate) {
    static_cast<void>(channels);  // unused for real T (orders are then all 0)
    Tensor<T> out = v;
    if constexpr (core::is_complex_v<T>) {
      detail::for_row_blocks(out.dim(0), 2 * channels, [&](int64_t first, int64_t last) {
        for (int64_t e = first; e < last; ++e) {
          T* row = out.data() + e * channels;
          for (const OrderBlock& b : orders.blocks()) {
            if (b.order != 0) {
              const cdouble a = detail::unit_power(rot[e], conjugate ? -b.order : b.order);
              const T ac(a);
              for (int64_t c = 0; c < b.multiplicity; ++c) row[c] *= ac;
            }
            row += b.multiplicity;
          }
        }
      });
    }
    return out;
  };
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      rotate(ev, graph.rotations(), false),
      [pe, rotate, frames = graph.edge_frames_ptr()](Node<T>& self) {
        core::send_grad(pe, rotate(self.grad, frames->rotations, true));
      },
      edge_values);
}

#define CVGNN_INSTANTIATE(T)                                                                      \
  template Variable<T> rotated_aggregate(const Variable<T>&, const Graph&, const RotationOrders&, \
                                         Reduction, const Variable<core::real_t<T>>&,             \
                                         std::string_view);                                       \
  template Variable<T> edge_sum(const Variable<T>&, const Graph&);                                \
  template Variable<T> attention_aggregate(const Variable<T>&, const Variable<core::real_t<T>>&,  \
                                           const Graph&, const RotationOrders&, core::real_t<T>); \
  template Variable<T> rotate_edges(const Variable<T>&, const Graph&, const RotationOrders&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE
#define CVGNN_INSTANTIATE(R)                                                                    \
  template Variable<R> edge_softmax(const Variable<R>&, const Graph&);                          \
  template Variable<R> additive_attention(const Variable<R>&, const Variable<R>&, const Graph&, \
                                          std::type_identity_t<R>);                             \
  template Variable<R> additive_attention(const Variable<R>&, const Graph&,                     \
                                          std::type_identity_t<R>);                             \
  template Variable<R> edge_max(const Variable<R>&, const Graph&);                              \
  template Variable<R> edge_min(const Variable<R>&, const Graph&);                              \
  template Variable<R> scatter_max(const Variable<R>&, const core::Index&, int64_t);            \
  template Variable<R> scatter_min(const Variable<R>&, const core::Index&, int64_t);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
