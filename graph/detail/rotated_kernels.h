// Internal (not installed): the kernels of rotated_aggregate's forward pass and input gradient
// (rotated_aggregation.cpp), which attention_aggregate (attention_aggregate.cpp) runs with its
// attention weights. The weighted rotated sum splits a row into segments, runs of channels that
// share one rotation order and one head, so that every slot of the CSR contributes one
// coefficient w[e, h] * rot_e^k per segment, and streams each segment through the CSR row
// kernels of csr_kernels.h; the multi-head kernels take a row's heads in one pass.
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/storage.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/feature_checks.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph::detail {

// Internal linkage: see edge_slots.h.
namespace {

using core::cdouble;
using core::Error;
using core::Tensor;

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

inline std::shared_ptr<Plan> make_plan(const RotationOrders& orders, int64_t heads,
                                       const Graph& graph) {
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

// Rows whose heads are narrower than one vector (the 2 x 8 model's 4 heads of 2 complex
// channels: one 16-lane vector) hold G = H / M heads in each of their M vectors. Lane l of vector
// m belongs to head m G + l / (L / G).

template <class V, int G, int M, std::size_t... I>
inline V spread_heads(V w, std::index_sequence<I...>) {
  constexpr int n = int(sizeof...(I)) / G;
  return detail::shuffle<V, (M * G + int(I) / n)...>(w, w);
}
// Lane l of the result: head M G + l / (L / G) of w's first lanes.
template <class V, int G, int M>
inline V spread_heads(V w) {
  return spread_heads<V, G, M>(w, std::make_index_sequence<detail::kLanesOf<V>>{});
}
// The first lane of each group of n, from one or two vectors: the H = M G head sums in order.
template <class HV, int n, class V, std::size_t... J>
inline HV first_of_groups(V a, V b, std::index_sequence<J...>) {
  return detail::shuffle<HV, int(J * n)...>(a, b);
}
// The lane sums of four vectors a, b, c, d as one vector of four, in a reduction tree over all
// four at once: fold_two pairs them up (a | b, c | d), quarters() brings the four halves' halves
// together (a | b | c | d, L / 4 lanes each), and group_sums finishes within each quarter. Two
// horizontal_sum_two took twice the shuffles, then rebuilt the four sums from scalars.
template <int Second, class V, std::size_t... I>
inline V quarters(V ab, V cd, std::index_sequence<I...>) {
  constexpr int L = int(sizeof...(I)), Q = L / 4;
  return detail::shuffle<V, (int(I) / Q % 2 * (L / 2) + int(I) / Q / 2 * L + int(I) % Q +
                             Second * Q)...>(ab, cd);
}
template <class HV, class V>
inline HV horizontal_sums_four(V a, V b, V c, V d) {
  constexpr int L = detail::kLanesOf<V>, Q = L / 4;
  static_assert(L >= 8, "vectors of at least 8 lanes");
  constexpr auto lanes = std::make_index_sequence<L>{};
  const V ab = detail::fold_two(a, b, lanes), cd = detail::fold_two(c, d, lanes);
  const V v = group_sums<Q>(quarters<0>(ab, cd, lanes) + quarters<1>(ab, cd, lanes));
  return first_of_groups<HV, Q>(v, v, std::make_index_sequence<4>{});
}

// The layouts of the multi-head kernels, named once so that the kernel-reference sweep
// (tests/kernels/rotated_sweep.cpp) runs the lists the library dispatches on. The first value
// of each layout is the vector width in bytes (kWideBytes or 16), mapped to Vector<R, Bytes>.

// packed_head_csr's and packed_head_weight_gradient's <Bytes, M, H>: H heads in M wide vectors
// per row (M = 1 or 2, H = 2, 4 or 8), for the R where packed_layout_fits.
using PackedHeadLayouts =
    LayoutList<Layout<kWideBytes, 1, 2>, Layout<kWideBytes, 1, 4>, Layout<kWideBytes, 1, 8>,
               Layout<kWideBytes, 2, 4>, Layout<kWideBytes, 2, 8>>;
// Every head a whole number of complex channels within a vector.
template <class R, int Bytes, int M, int H>
constexpr bool packed_layout_fits() {
  constexpr int L = kLanesOf<Vector<R, Bytes>>, G = H / M;
  return L % G == 0 && L / G >= 2;
}

template <class A, class B>
struct JoinedLayouts;
template <class... A, class... B>
struct JoinedLayouts<LayoutList<A...>, LayoutList<B...>> {
  using type = LayoutList<A..., B...>;
};

// multi_head_csr's <Bytes, K, S>: S heads of K vectors each, wide vectors first, then (where a
// wide vector is wider) 16-byte ones. After PackedHeadLayouts: a packed layout takes the sizes
// it shares with one of these.
using MultiHeadLayouts = typename JoinedLayouts<
    LayoutList<Layout<kWideBytes, 1, 2>, Layout<kWideBytes, 2, 2>, Layout<kWideBytes, 4, 2>,
               Layout<kWideBytes, 1, 4>, Layout<kWideBytes, 2, 4>, Layout<kWideBytes, 1, 8>>,
    std::conditional_t<(kWideBytes > 16),
                       LayoutList<Layout<16, 1, 2>, Layout<16, 2, 2>, Layout<16, 1, 4>,
                                  Layout<16, 2, 4>, Layout<16, 1, 8>>,
                       LayoutList<>>>::type;

// The kernel-reference sweep defines this to learn which kernel ran at which layout. The
// kernels here have internal linkage, so its definition reaches only its own instances.
#ifndef CVGNN_ROTATED_LAYOUT_RAN
#define CVGNN_ROTATED_LAYOUT_RAN(kernel, ...) static_cast<void>(0)
#endif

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
  constexpr int L = detail::kLanesOf<V>, G = H / M;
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
        for_each_index<M>([&]<int m>() CVGNN_KERNEL_INLINE {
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
  constexpr int L = detail::kLanesOf<V>;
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

// A kernel of H heads takes no RowSum or one of H heads.
template <class RowSum, class R, int H>
constexpr bool kTakesRowSum = !RowSum::active || std::is_same_v<RowSum, OutgoingSum<R, H>>;

// Runs packed_head_csr or multi_head_csr if the plan is one order != 0 split into 2, 4 or 8 heads
// whose width is a whole number of vectors, at most 8 in all; false otherwise. A RowSum other than
// NoRowSum (one of H heads) runs only with kernels of H heads.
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
    // Heads narrower than a wide vector, G of them to a vector, in 1 or 2 vectors per row.
    const auto packed = [&]<int Bytes, int M, int H>() CVGNN_KERNEL_INLINE {
      if constexpr (!packed_layout_fits<R, Bytes, M, H>() || !kTakesRowSum<RowSum, R, H>) {
        return false;
      } else {
        using V = Vector<R, Bytes>;
        if (heads != H || stride != M * kLanesOf<V>) return false;
        CVGNN_ROTATED_LAYOUT_RAN(packed_head_csr, Bytes, M, H);
        packed_head_csr<R, V, M, H, kConj>(rows, ptr, other, edge, scattered, power, weight,
                                           slot_scale, row_scale, in_r, out_r, stride, row_sum);
        return true;
      }
    };
    // Heads of K whole vectors.
    const auto whole = [&]<int Bytes, int K, int S>() CVGNN_KERNEL_INLINE {
      if constexpr (!kTakesRowSum<RowSum, R, S>) {
        return false;
      } else {
        using V = Vector<R, Bytes>;
        if (heads != S || len != K * kLanesOf<V>) return false;
        CVGNN_ROTATED_LAYOUT_RAN(multi_head_csr, Bytes, K, S);
        multi_head_csr<R, V, K, S, kConj>(rows, ptr, other, edge, scattered, power, weight,
                                          slot_scale, row_scale, in_r, out_r, stride, row_sum);
        return true;
      }
    };
    return dispatch(PackedHeadLayouts{}, packed) || dispatch(MultiHeadLayouts{}, whole);
  }
}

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
  if constexpr (kWeighted) {
    const bool conj = conjugate != (!plan.segments.empty() && plan.segments[0].order < 0);
    // `conjugate` marks the input gradient, the pass over the out-CSR.
    if (conj ? try_multi_head<T, true>(plan, rows, ptr, other, edge, conjugate, weight, slot_scale,
                                       row_scale, in, out, channels)
             : try_multi_head<T, false>(plan, rows, ptr, other, edge, conjugate, weight, slot_scale,
                                        row_scale, in, out, channels))
      return;
  }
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

}  // namespace
}  // namespace cvgnn::graph::detail
