// Internal (not installed): the weight gradient of rotated_aggregate,
//   grad_w[e, h] = s_i Re(sum_{c in h} g_i[c] conj(rot_e^{k_c} x_j[c])),
// streamed by destination. Its sink interface lets attention_aggregate turn each edge's row into
// the softmax's gradient where it is formed (attention_aggregate.cpp).
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <utility>

#include "cvgnn/core/dtype.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/rotated_kernels.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph::detail {

// Internal linkage: see edge_slots.h.
namespace {

using core::cdouble;

// Re(sum_c g_c conj(a x_c)) over `len` interleaved reals of complex rows (a = a_re + i a_im), or
// sum_c g_c x_c for real rows (a = 1). With P = sum g * x over the lanes and
// Q = sum sign * g * swap(x) (sign -1 on real lanes, +1 on imaginary lanes),
// sum_c g_c conj(x_c) = P + i Q and the result is a_re P + a_im Q: combined in the vector
// registers, then summed across lanes once.
template <class R, bool kComplex>
inline R weighted_dot(const R* __restrict g, const R* __restrict x, int64_t len, R a_re, R a_im) {
  R total = 0;
  int64_t c = 0;
  using Wide = typename detail::VectorTypes<R>::Wide;
  using Narrow = typename detail::VectorTypes<R>::Narrow;
  constexpr int64_t L = detail::kLanesOf<Wide>, N = detail::kLanesOf<Narrow>;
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
// done() ends the node. StoreWeights writes grad_w; attention_aggregate's sink (AttentionSink)
// turns each row into the softmax's gradient on the spot. kHeads: the head count the sink takes (0:
// any).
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

// The case of one order != 0 with K vectors V per head: the rotation is loaded once per slot, and
// the lane sums, whose latency bounds this loop, are taken two at a time (two heads of a slot, or
// for a single head two consecutive slots of a node).
template <class R, class V, int K, class Sink>
void weight_gradient_one_order(const Topology& t, const double* row_scale, const cdouble* power,
                               bool conjugate, int64_t heads, const R* g, const R* x, Sink sink) {
  constexpr int64_t L = detail::kLanesOf<V>;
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

// weight_gradient_one_order with the head count H (2, 4 or 8) fixed and at most 8 vectors per
// row: node i's row of g and sign * g stay in registers through its slots, and the block runs in
// a function whose pointers are parameters (a lambda's captures, reloaded after each store, and
// the row reloaded per head were most of the pass).
template <class R, class V, int K, int H, class Sink>
void wide_head_weight_gradient_block(SlotArrays in, const double* row_scale, const cdouble* power,
                                     bool conjugate, const R* g, const R* x, Sink sink,
                                     int64_t first, int64_t last) {
  using HV = typename HeadVector<R, H>::type;
  constexpr int64_t L = detail::kLanesOf<V>, stride = H * K * L;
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
      if constexpr (H == 4 && detail::kLanesOf<V> >= 8) {
        w = s * horizontal_sums_four<HV>(head(0), head(1), head(2), head(3));
      } else {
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

// weight_gradient_one_order for rows of M vectors holding G = H / M heads each (packed_head_csr's
// layout): per slot a_re P + a_im Q over whole vectors, then the lanes of each head summed in
// log2(L / G) shuffles within the vector, and the H sums written as one vector. Per-head
// horizontal sums of narrow vectors would dominate the pass.
template <class R, class V, int M, int H, class Sink>
void packed_head_weight_gradient(const Topology& t, const double* row_scale, const cdouble* power,
                                 bool conjugate, const R* g, const R* x, Sink sink) {
  using HV = typename HeadVector<R, H>::type;
  constexpr int L = detail::kLanesOf<V>, G = H / M, n = L / G;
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
        for_each_index<M>([&]<int m>() CVGNN_KERNEL_INLINE {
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

// The layouts of the one-order weight gradients, tried after PackedHeadLayouts (see
// rotated_kernels.h), in this order.
// wide_head_weight_gradient_block's <Bytes, K, H>: H heads of K wide vectors each.
using FixedHeadGradientLayouts =
    LayoutList<Layout<kWideBytes, 1, 2>, Layout<kWideBytes, 2, 2>, Layout<kWideBytes, 4, 2>,
               Layout<kWideBytes, 1, 4>, Layout<kWideBytes, 2, 4>, Layout<kWideBytes, 1, 8>>;
// weight_gradient_one_order's <Bytes, K>: heads of K vectors each, any number of heads; wide
// vectors, then (where a wide vector is wider) 16-byte ones.
using OneOrderGradientLayouts = typename JoinedLayouts<
    LayoutList<Layout<kWideBytes, 1>, Layout<kWideBytes, 2>, Layout<kWideBytes, 4>>,
    std::conditional_t<(kWideBytes > 16), LayoutList<Layout<16, 1>, Layout<16, 2>>,
                       LayoutList<>>>::type;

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
  if constexpr (complex) {
    const int64_t len = heads > 0 ? stride / heads : 0;  // reals per head
    if (one_order) {
      const Segment& first = plan.segments[0];
      const auto run_packed = [&]<int Bytes, int M, int H>() CVGNN_KERNEL_INLINE {
        if constexpr (!packed_layout_fits<R, Bytes, M, H>() ||
                      !(Sink::kHeads == 0 || Sink::kHeads == H)) {
          return false;
        } else {
          using V = Vector<R, Bytes>;
          if (heads != H || stride != M * kLanesOf<V>) return false;
          CVGNN_ROTATED_LAYOUT_RAN(packed_head_weight_gradient, Bytes, M, H);
          packed_head_weight_gradient<R, V, M, H>(t, row_scale, first.power, first.order < 0, g_r,
                                                  x_r, sink);
          return true;
        }
      };
      const auto run_fixed_heads = [&]<int Bytes, int K, int H>() CVGNN_KERNEL_INLINE {
        if constexpr (!(Sink::kHeads == 0 || Sink::kHeads == H)) {
          return false;
        } else {
          using V = Vector<R, Bytes>;
          if (heads != H || len != K * kLanesOf<V>) return false;
          CVGNN_ROTATED_LAYOUT_RAN(wide_head_weight_gradient_block, Bytes, K, H);
          const SlotArrays in = in_slots(t);
          const cdouble* power = first.power;
          const bool conj = first.order < 0;
          detail::for_row_blocks(t.num_nodes, stride, [=](int64_t begin, int64_t end) {
            wide_head_weight_gradient_block<R, V, K, H>(in, row_scale, power, conj, g_r, x_r, sink,
                                                        begin, end);
          });
          return true;
        }
      };
      const auto run_any_heads = [&]<int Bytes, int K>() CVGNN_KERNEL_INLINE {
        using V = Vector<R, Bytes>;
        if (len != K * kLanesOf<V>) return false;
        CVGNN_ROTATED_LAYOUT_RAN(weight_gradient_one_order, Bytes, K);
        weight_gradient_one_order<R, V, K>(t, row_scale, first.power, first.order < 0, heads, g_r,
                                           x_r, sink);
        return true;
      };
      if (dispatch(PackedHeadLayouts{}, run_packed) ||
          dispatch(FixedHeadGradientLayouts{}, run_fixed_heads) ||
          dispatch(OneOrderGradientLayouts{}, run_any_heads))
        return;
    }
  }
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

}  // namespace
}  // namespace cvgnn::graph::detail
