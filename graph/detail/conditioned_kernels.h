// Internal (not installed): the kernels of the edge-conditioned aggregations
// (conditioned_aggregation.cpp). A row splits into segments, runs of channels of one head whose
// per-edge factor t_e = rot_e^k Y_p(r_e) is one table, so that each slot contributes one complex
// coefficient per segment,
//   a = t_e w[e, head] s_k      (either factor conjugated as the pass needs),
// and each segment streams through the CSR row kernels of csr_kernels.h (ComplexTerm). The edge
// dots (weight gradients, pair products) take per slot and segment one complex dot product of
// a destination row and a source row, summed in vector registers and across lanes once.
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/kernels/dispatch.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph::detail {

// Internal linkage: see edge_slots.h.
namespace {

using core::cdouble;

// Channels [begin, begin + channels) of one head, all multiplied per edge by factor[e]
// (null: by 1).
struct ConditionedSegment {
  int64_t begin, channels, head;
  const cdouble* factor;
};

// The segments of a row and the factor tables they read (kept alive here; a table may also be
// held in Graph::memo), shared by a forward pass and its backward closure.
struct ConditionedPlan {
  std::vector<ConditionedSegment> segments;
  std::vector<std::shared_ptr<const std::vector<cdouble>>> tables;
  int64_t heads = 1;
};

// a * b written out as products and sums: std::complex's product may be contracted into fused
// multiply-add-subtracts by GCC 12 even with -ffp-contract=off, and then the kernels and the
// reference would round differently.
inline cdouble times(cdouble a, cdouble b) {
  return {a.real() * b.real() + (-a.imag()) * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// The factor table of rotation order k and attribute power p: t_e = rot_e^k Y_p(r_e) by edge id,
// with Y_p(r) = r^p for p >= 0 and conj(r)^{-p} for p < 0 (unit_power); r_e = attribute[e].
inline std::vector<cdouble> factor_table(const Graph& graph, const cdouble* attribute, int order,
                                         int power) {
  const int64_t edges = graph.num_edges();
  std::vector<cdouble> table(static_cast<size_t>(edges));
  for (int64_t e = 0; e < edges; ++e) {
    cdouble v(1.0, 0.0);
    if (order != 0) v = unit_power(graph.rotations()[size_t(e)], order);
    if (power != 0) v = times(v, unit_power(attribute[e], power));
    table[size_t(e)] = v;
  }
  return table;
}

// The plan for channels of rotation orders `orders` times Y_{p_c}(r_e) (p_c: the channel orders of
// `powers`, dim 0 for none), in `heads` equal heads. table(k, p) gives the factor table of order
// k != 0 or power p != 0 as a shared vector (factor_table's values); order 1 without a power reads
// the graph's rotations.
template <class TableOf>
std::shared_ptr<ConditionedPlan> make_conditioned_plan(const RotationOrders& orders,
                                                       const RotationOrders& powers, int64_t heads,
                                                       const Graph& graph, TableOf&& table) {
  auto plan = std::make_shared<ConditionedPlan>();
  plan->heads = heads;
  const int64_t channels = orders.dim(), per_head = heads > 0 ? channels / heads : 0;
  const std::vector<int> k = orders.channel_orders();
  const std::vector<int> p =
      powers.dim() == 0 ? std::vector<int>(size_t(channels), 0) : powers.channel_orders();
  std::vector<std::pair<int, int>> keys;  // (k, p) of each of plan->tables
  const auto factor = [&](int order, int power) -> const cdouble* {
    if (order == 0 && power == 0) return nullptr;
    if (order == 1 && power == 0) return graph.rotations().data();
    for (size_t t = 0; t < keys.size(); ++t)
      if (keys[t] == std::pair{order, power}) return plan->tables[t]->data();
    plan->tables.push_back(table(order, power));
    keys.emplace_back(order, power);
    return plan->tables.back()->data();
  };
  for (int64_t c = 0; c < channels;) {
    const int64_t head = c / per_head, head_end = (head + 1) * per_head;
    int64_t end = c + 1;
    while (end < head_end && k[size_t(end)] == k[size_t(c)] && p[size_t(end)] == p[size_t(c)])
      ++end;
    plan->segments.push_back({c, end - c, head, factor(k[size_t(c)], p[size_t(c)])});
    c = end;
  }
  return plan;
}

// The coefficient of slot k in one segment: factor[e] w[e, head] slot_scale(k), each factor
// conjugated if asked; W is real (a gate) or complex, and either may be absent (null).
template <bool kConjFactor, bool kConjWeight, class W, class SlotScale>
struct ConditionedCoefficient {
  const int64_t* edge;
  const cdouble* factor;
  const W* weight;
  int64_t heads, head;
  SlotScale slot_scale;
  CVGNN_KERNEL_INLINE cdouble operator()(int64_t k) const {
    const int64_t e = edge[k];
    cdouble a(slot_scale(k), 0.0);
    if (factor) a = times(a, kConjFactor ? std::conj(factor[e]) : factor[e]);
    if (weight) {
      const W w = weight[e * heads + head];
      if constexpr (core::is_complex_v<W>) {
        const cdouble wc(w);
        a = times(a, kConjWeight ? std::conj(wc) : wc);
      } else {
        a *= double(w);
      }
    }
    return a;
  }
};

// What edge_dots computes per slot and head from the segments' dots D_seg = sum a_i conj(b_j):
//   kWeightGradient:  out[e, h] = s_i sum_seg conj(t_e) D_seg    (Re of it for a real W)
//   kPairProduct:     out[e, h] = sum_seg t_e conj(D_seg) = sum_c conj(a_i[c]) t_e b_j[c]
enum class EdgeDot { kWeightGradient, kPairProduct };

// ---- one weight per channel ------------------------------------------------------------------
// With one head per channel (a gate or a complex weight for every channel of every edge: the
// radial weights of a tensor product, an edge MLP's gates) every segment is one channel, and
// the segment passes would walk a row's slots once per channel. These passes walk them once per
// row, over runs of channels that share a factor table: per slot the factor t_e s_k once per run,
// rounded to R, then per channel u = t x and w u in R (either factor conjugated as above),
// written as plain loops over channels that the compiler vectorises lane by lane (the same
// operations in the same order on every lane, so the bits do not depend on the vector width).

// Channels [begin, begin + channels) sharing one factor table (null: 1).
struct FactorRun {
  int64_t begin, channels;
  const cdouble* factor;
};
inline std::vector<FactorRun> factor_runs(const ConditionedPlan& plan) {
  std::vector<FactorRun> runs;
  for (const ConditionedSegment& seg : plan.segments) {
    if (!runs.empty() && runs.back().factor == seg.factor &&
        runs.back().begin + runs.back().channels == seg.begin)
      runs.back().channels += seg.channels;
    else
      runs.push_back({seg.begin, seg.channels, seg.factor});
  }
  return runs;
}

// True if a plan has one head per channel, where the passes below run (rows, with weights).
inline bool per_channel_plan(const ConditionedPlan& plan, int64_t channels) {
  return channels > 1 && plan.heads == channels;
}

// The factor of a run for slot k of edge e: t_e (conjugated when kConj) times the slot's scale,
// as complex<R>.
template <class R, bool kConj>
CVGNN_KERNEL_INLINE inline std::complex<R> run_factor(const cdouble* factor, int64_t e,
                                                      double scale) {
  cdouble a(scale, 0.0);
  if (factor) a = times(a, kConj ? std::conj(factor[e]) : factor[e]);
  return std::complex<R>(a);
}

// Lane maps of the per-channel chunks: each pair's real part (EvenLanes) or imaginary part
// (OddLanes) on both its lanes, lane i / 2 of a vector's first half (HalfSpread: one real weight
// per complex channel), and every pair's real part side by side (RealParts, into half a vector).
struct EvenLanes {
  static constexpr int at(int i) { return i & ~1; }
};
struct OddLanes {
  static constexpr int at(int i) { return i | 1; }
};
struct HalfSpread {
  static constexpr int at(int i) { return i / 2; }
};
template <class Half, class V, std::size_t... I>
inline Half real_parts(V v, std::index_sequence<I...>) {
  return detail::shuffle<Half, int(2 * I)...>(v, v);
}

// The chunk of L / 2 complex channels at x (V of L lanes) times the run's factor t:
// u = t x with tr = Re t on every lane and tis = Im t times imaginary_sign.
template <class V>
CVGNN_KERNEL_INLINE inline V times_factor(V x, V tr, V tis) {
  return tr * x + tis * detail::swap_pairs(x);
}

// One output row's run of n complex channels (interleaved reals, from column 2 begin):
//   o[c] = s sum_{slots k} w_k[c] (t_k x_k[c]),  x_k = in + other[k] stride, w_k = weight row
// with t_k the slot's factor (factors[k - first slot]). Vector chunks of the run, each summed
// over the slots in registers and stored once, then one channel at a time; every lane adds the
// same terms in slot order with the scalar loop's arithmetic (so the same bits at any width).
template <class R, bool kConjWeight, class W>
CVGNN_KERNEL_INLINE inline void run_of_row(R* __restrict o, const R* __restrict in, int64_t stride,
                                           const W* __restrict weight, int64_t channels,
                                           const int64_t* other, const int64_t* edge, int64_t begin,
                                           int64_t end, const std::complex<R>* factors,
                                           int64_t first, int64_t n, R s) {
  int64_t c = 0;
  const auto chunks = [&]<class V>(V) CVGNN_KERNEL_INLINE {
    constexpr int L = detail::kLanesOf<V>;
    const V sign = detail::imaginary_sign<V>();
    for (; c + L / 2 <= n; c += L / 2) {
      V a{};
      for (int64_t k = begin; k < end; ++k) {
        const std::complex<R> t = factors[k - begin];
        const V u = times_factor(detail::load<V>(in + other[k] * stride + 2 * (first + c)),
                                 t.real() - V{}, t.imag() * sign);
        const W* w = weight + edge[k] * channels + first + c;
        if constexpr (core::is_complex_v<W>) {
          const V wv = detail::load<V>(reinterpret_cast<const R*>(w));
          const V wr = detail::permute_by(wv, EvenLanes{});
          V wi = detail::permute_by(wv, OddLanes{});
          if constexpr (kConjWeight) wi = -wi;
          a += wr * u + (wi * sign) * detail::swap_pairs(u);
        } else {
          a += detail::permute_by(detail::load_first_lanes<V, L / 2>(w), HalfSpread{}) * u;
        }
      }
      detail::store(o + 2 * (first + c), a * s);
    }
  };
  // Wide vectors, then 32 and 16 bytes where narrower (a run is often a few channels).
  using Wide = typename detail::VectorTypes<R>::Wide;
  chunks(Wide{});
  if constexpr (sizeof(Wide) > 32) chunks(detail::Vector<R, 32>{});
  if constexpr (sizeof(Wide) > 16) chunks(detail::Vector<R, 16>{});
  for (; c < n; ++c) {
    R re = 0, im = 0;
    for (int64_t k = begin; k < end; ++k) {
      const std::complex<R> t = factors[k - begin];
      const R tr = t.real(), ti = t.imag();
      const R* x = in + other[k] * stride + 2 * (first + c);
      const R xr = x[0], xi = x[1];
      const R ur = tr * xr + (-ti) * xi, ui = tr * xi + ti * xr;
      const W w = weight[edge[k] * channels + first + c];
      if constexpr (core::is_complex_v<W>) {
        const R wr = w.real(), wi = kConjWeight ? -w.imag() : w.imag();
        re += wr * ur + (-wi) * ui;
        im += wr * ui + wi * ur;
      } else {
        re += w * ur;
        im += w * ui;
      }
    }
    o[2 * (first + c)] = re * s;
    o[2 * (first + c) + 1] = im * s;
  }
}

// z[c] for n channels of x, y (interleaved reals), from d = x[c] conj(y[c]):
//   kWeightGradient: t d (t already conjugated and scaled; its real part for a real W)
//   kPairProduct:    t conj(d)
// vector chunks, then one channel at a time, every lane the scalar loop's arithmetic.
template <class R, EdgeDot kDot, class W>
CVGNN_KERNEL_INLINE inline void channel_dots(W* __restrict z, const R* __restrict x,
                                             const R* __restrict y, R tr, R ti, int64_t n) {
  int64_t c = 0;
  const auto chunks = [&]<class V>(V) CVGNN_KERNEL_INLINE {
    constexpr int L = detail::kLanesOf<V>;
    const V sign = detail::imaginary_sign<V>(), nsign = -sign;
    const V trv = tr - V{}, tiv = ti - V{};
    for (; c + L / 2 <= n; c += L / 2) {
      const V xv = detail::load<V>(x + 2 * c), yv = detail::load<V>(y + 2 * c);
      const V yr = detail::permute_by(yv, EvenLanes{}), yi = detail::permute_by(yv, OddLanes{});
      const V d = yr * xv + (yi * nsign) * detail::swap_pairs(xv);  // x conj(y)
      if constexpr (kDot == EdgeDot::kWeightGradient) {
        const V v = trv * d + (tiv * sign) * detail::swap_pairs(d);
        if constexpr (core::is_complex_v<W>) {
          detail::store(reinterpret_cast<R*>(z + c), v);
        } else if constexpr (L == 2) {
          z[c] = v[0];
        } else {
          using Half = typename HeadVector<R, L / 2>::type;
          detail::store(z + c, real_parts<Half>(v, std::make_index_sequence<L / 2>{}));
        }
      } else {
        const V v = (trv * nsign) * d + tiv * detail::swap_pairs(d);
        detail::store(reinterpret_cast<R*>(z + c), v);
      }
    }
  };
  // Wide vectors, then 32 and 16 bytes where narrower (a run is often a few channels).
  using Wide = typename detail::VectorTypes<R>::Wide;
  chunks(Wide{});
  if constexpr (sizeof(Wide) > 32) chunks(detail::Vector<R, 32>{});
  if constexpr (sizeof(Wide) > 16) chunks(detail::Vector<R, 16>{});
  for (; c < n; ++c) {
    const R xr = x[2 * c], xi = x[2 * c + 1], yr = y[2 * c], yi = y[2 * c + 1];
    const R dr = xr * yr + xi * yi, di = xi * yr + (-xr) * yi;  // x conj(y)
    if constexpr (kDot == EdgeDot::kWeightGradient) {
      const R vr = tr * dr + (-ti) * di;
      if constexpr (core::is_complex_v<W>)
        z[c] = W(vr, tr * di + ti * dr);
      else
        z[c] = vr;
    } else {  // t conj(d)
      z[c] = W(tr * dr + ti * di, ti * dr + (-tr) * di);
    }
  }
}

template <class R, bool kConjFactor, bool kConjWeight, class W, class SlotScale, class RowScale>
void per_channel_rows(const ConditionedPlan& plan, int64_t rows, SlotArrays slots, const W* weight,
                      SlotScale slot_scale, RowScale row_scale, const std::complex<R>* in,
                      std::complex<R>* out, int64_t channels) {
  const std::vector<FactorRun> runs = factor_runs(plan);
  const int64_t stride = 2 * channels;
  const R* in_r = reals(in);
  R* out_r = reals(out);
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    std::vector<std::complex<R>> factors;  // one run's factor per slot of the row
    for (int64_t r = first; r < last; ++r) {
      const int64_t begin = slots.ptr[r], end = slots.ptr[r + 1];
      factors.resize(static_cast<size_t>(end - begin));
      const R s = R(row_scale(r));
      for (const FactorRun& run : runs) {
        for (int64_t k = begin; k < end; ++k)
          factors[size_t(k - begin)] =
              run_factor<R, kConjFactor>(run.factor, slots.edge[k], slot_scale(k));
        run_of_row<R, kConjWeight>(out_r + r * stride, in_r, stride, weight, channels, slots.other,
                                   slots.edge, begin, end, factors.data(), run.begin, run.channels,
                                   s);
      }
    }
  });
}

// edge_dots with one head per channel: per slot and channel, from d = a_i[c] conj(b_j[c]),
//   kWeightGradient: out[e, c] = s_i conj(t_e) d (its real part for a real W)
//   kPairProduct:    out[e, c] = t_e conj(d)
// in R.
template <class R, EdgeDot kDot, class W, class RowScale>
void per_channel_dots(const ConditionedPlan& plan, int64_t rows, SlotArrays slots,
                      RowScale row_scale, const std::complex<R>* a, const std::complex<R>* b,
                      W* out, int64_t channels) {
  const std::vector<FactorRun> runs = factor_runs(plan);
  const int64_t stride = 2 * channels;
  const R* a_r = reals(a);
  const R* b_r = reals(b);
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      const R* ar = a_r + r * stride;
      const double s = row_scale(r);
      for (int64_t k = slots.ptr[r]; k < slots.ptr[r + 1]; ++k) {
        const int64_t e = slots.edge[k];
        const R* br = b_r + slots.other[k] * stride;
        W* o = out + e * channels;
        for (const FactorRun& run : runs) {
          // kWeightGradient: conj(t) s; kPairProduct: t.
          const std::complex<R> t =
              run_factor<R, kDot == EdgeDot::kWeightGradient>(run.factor, e, s);
          channel_dots<R, kDot>(o + run.begin, ar + 2 * run.begin, br + 2 * run.begin, t.real(),
                                t.imag(), run.channels);
        }
      }
    }
  });
}

// out_row(r)[seg] = row_scale(r) sum_{slots k of r} coefficient_seg(k) in_row(other[k])[seg]
// for every segment, on complex rows of `channels`: the conditioned aggregation (in-CSR) and its
// input gradient (out-CSR, both factors conjugated), and the pair products' input gradients.
template <class R, bool kConjFactor, bool kConjWeight, class W, class SlotScale, class RowScale>
void conditioned_rows(const ConditionedPlan& plan, int64_t rows, SlotArrays slots, const W* weight,
                      SlotScale slot_scale, RowScale row_scale, const std::complex<R>* in,
                      std::complex<R>* out, int64_t channels) {
  if (weight && per_channel_plan(plan, channels))
    return per_channel_rows<R, kConjFactor, kConjWeight>(plan, rows, slots, weight, slot_scale,
                                                         row_scale, in, out, channels);
  const int64_t stride = 2 * channels, heads = plan.heads;
  const R* in_r = reals(in);
  R* out_r = reals(out);
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    for (int64_t r = first; r < last; ++r) {
      const int64_t begin = slots.ptr[r], end = slots.ptr[r + 1];
      const R s = R(row_scale(r));
      R* o = out_r + r * stride;
      for (const ConditionedSegment& seg : plan.segments) {
        const ConditionedCoefficient<kConjFactor, kConjWeight, W, SlotScale> coefficient{
            slots.edge, seg.factor, weight, heads, seg.head, slot_scale};
        detail::csr_row_complex<R>(begin, end, slots.other, in_r + 2 * seg.begin, stride,
                                   seg.channels, s, o + 2 * seg.begin, coefficient);
      }
    }
  });
}

// sum_c a_c conj(b_c) over `len` interleaved reals of complex rows. With P = sum a * b over the
// lanes and Q = sum sign * a * swap(b) (sign -1 on real lanes, +1 on imaginary lanes), the sum is
// P + i Q: accumulated in vector registers, then summed across lanes once.
template <class R>
inline std::complex<R> conj_dot(const R* __restrict a, const R* __restrict b, int64_t len) {
  R p = 0, q = 0;
  int64_t c = 0;
  using Wide = typename detail::VectorTypes<R>::Wide;
  using Narrow = typename detail::VectorTypes<R>::Narrow;
  constexpr int64_t L = detail::kLanesOf<Wide>, N = detail::kLanesOf<Narrow>;
  const auto accumulate = [&]<class V>(V, int64_t step) {
    V pv{}, qv{};
    const V sign = detail::imaginary_sign<V>();
    for (; c + step <= len; c += step) {
      const V av = detail::load<V>(a + c), bv = detail::load<V>(b + c);
      pv += av * bv;
      qv += sign * av * detail::swap_pairs(bv);
    }
    const auto [ps, qs] = detail::horizontal_sum_two(pv, qv);
    p += ps;
    q += qs;
  };
  if (len >= L) accumulate(Wide{}, L);
  if constexpr (N < L)
    if (len - c >= N) accumulate(Narrow{}, N);
  for (; c + 1 < len; c += 2) {
    p += a[c] * b[c] + a[c + 1] * b[c + 1];
    q += a[c + 1] * b[c] + (-a[c]) * b[c + 1];
  }
  return {p, q};
}

// ---- heads packed in wide vectors ------------------------------------------------------------
// A plan of H heads, each one segment (one factor table) of Lh = 2 C / H reals, Lh dividing the
// wide vector's L lanes, and rows of M whole wide vectors: each slot's dots of every head come
// from M vector products and in-vector group sums, where the per-segment path takes a chain of
// narrow loads and two horizontal sums per head (most of a pair-score layer's time). The sums run
// in another order than the per-segment path's, so the results equal it to rounding.

// edge_dots' packed layouts <M, Lh>: M wide vectors per row, heads of Lh reals.
using PackedDotLayouts = LayoutList<Layout<1, 4>, Layout<1, 8>, Layout<1, 16>, Layout<2, 4>,
                                    Layout<2, 8>, Layout<2, 16>, Layout<4, 8>, Layout<4, 16>>;

// True if the plan's heads are one segment each, of Lh reals, in rows of M wide vectors.
template <class R, int M, int Lh>
bool packed_dots_fit(const ConditionedPlan& plan, int64_t channels) {
  constexpr int L = detail::kLanesOf<typename detail::VectorTypes<R>::Wide>;
  if constexpr (Lh > L || L % Lh != 0) {
    return false;
  } else {
    if (2 * channels != M * L || int64_t(plan.segments.size()) != plan.heads ||
        2 * channels / plan.heads != Lh)
      return false;
    return true;
  }
}

#ifndef CVGNN_CONDITIONED_LAYOUT_RAN
#define CVGNN_CONDITIONED_LAYOUT_RAN(kernel, ...) static_cast<void>(0)
#endif

template <class R, EdgeDot kDot, int M, int Lh, class W, class RowScale>
void packed_dots(const ConditionedPlan& plan, int64_t rows, SlotArrays slots, RowScale row_scale,
                 const R* a_r, const R* b_r, W* out) {
  using V = typename detail::VectorTypes<R>::Wide;
  constexpr int L = detail::kLanesOf<V>, G = L / Lh, H = M * G;
  constexpr int64_t stride = int64_t(M) * L;
  const ConditionedSegment* seg = plan.segments.data();
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    const V sign = detail::imaginary_sign<V>();
    for (int64_t r = first; r < last; ++r) {
      const double s = row_scale(r);
      V ar[M];
      for (int m = 0; m < M; ++m) ar[m] = detail::load<V>(a_r + r * stride + m * L);
      for (int64_t k = slots.ptr[r]; k < slots.ptr[r + 1]; ++k) {
        const int64_t e = slots.edge[k];
        const R* br = b_r + slots.other[k] * stride;
        W* o = out + e * H;
        for_each_index<M>([&]<int m>() CVGNN_KERNEL_INLINE {
          const V bv = detail::load<V>(br + m * L);
          const V p = group_sums<Lh>(ar[m] * bv);
          const V q = group_sums<Lh>(sign * ar[m] * detail::swap_pairs(bv));
          for (int g = 0; g < G; ++g) {
            const int h = m * G + g;
            cdouble v(p[g * Lh], q[g * Lh]);  // sum a conj(b) over the head
            if constexpr (kDot == EdgeDot::kWeightGradient) {
              if (seg[h].factor) v = times(std::conj(seg[h].factor[e]), v);
            } else {
              v = std::conj(v);
              if (seg[h].factor) v = times(seg[h].factor[e], v);
            }
            v *= s;
            if constexpr (core::is_complex_v<W>)
              o[h] = W(v);
            else
              o[h] = W(v.real());
          }
        });
      }
    }
  });
}

// For every slot k of the rows of a CSR (edge e = edge[k], i = the row, j = other[k]) one row of
// `heads` values, written once, in edge order: the weight gradient of the conditioned
// aggregation (a = g, b = x) and the pair products (a = q, b = p), on the in-CSR.
template <class R, EdgeDot kDot, class W, class RowScale>
void edge_dots(const ConditionedPlan& plan, int64_t rows, SlotArrays slots, RowScale row_scale,
               const std::complex<R>* a, const std::complex<R>* b, W* out, int64_t channels) {
  if (per_channel_plan(plan, channels))
    return per_channel_dots<R, kDot>(plan, rows, slots, row_scale, a, b, out, channels);
  const bool packed = dispatch(PackedDotLayouts{}, [&]<int M, int Lh>() CVGNN_KERNEL_INLINE {
    constexpr int L = detail::kLanesOf<typename detail::VectorTypes<R>::Wide>;
    if constexpr (Lh > L || L % Lh != 0) {
      return false;
    } else {
      if (!packed_dots_fit<R, M, Lh>(plan, channels)) return false;
      CVGNN_CONDITIONED_LAYOUT_RAN(packed_dots, M, Lh);
      packed_dots<R, kDot, M, Lh>(plan, rows, slots, row_scale, reals(a), reals(b), out);
      return true;
    }
  });
  if (packed) return;
  const int64_t stride = 2 * channels, heads = plan.heads;
  const R* a_r = reals(a);
  const R* b_r = reals(b);
  detail::for_row_blocks(rows, stride, [&](int64_t first, int64_t last) {
    std::vector<cdouble> acc(static_cast<size_t>(heads));
    for (int64_t r = first; r < last; ++r) {
      const double s = row_scale(r);
      const R* ar = a_r + r * stride;
      for (int64_t k = slots.ptr[r]; k < slots.ptr[r + 1]; ++k) {
        const int64_t e = slots.edge[k];
        const R* br = b_r + slots.other[k] * stride;
        std::fill(acc.begin(), acc.end(), cdouble(0.0, 0.0));
        for (const ConditionedSegment& seg : plan.segments) {
          const std::complex<R> d =
              conj_dot<R>(ar + 2 * seg.begin, br + 2 * seg.begin, 2 * seg.channels);
          cdouble v(d);
          if constexpr (kDot == EdgeDot::kWeightGradient) {
            if (seg.factor) v = times(std::conj(seg.factor[e]), v);
          } else {
            v = std::conj(v);
            if (seg.factor) v = times(seg.factor[e], v);
          }
          acc[size_t(seg.head)] += v;
        }
        W* o = out + e * heads;
        for (int64_t h = 0; h < heads; ++h) {
          const cdouble v = acc[size_t(h)] * s;
          if constexpr (core::is_complex_v<W>)
            o[h] = W(v);
          else
            o[h] = W(v.real());
        }
      }
    }
  });
}

}  // namespace
}  // namespace cvgnn::graph::detail
