// Internal (not installed): the attention ops' kernels besides their forward softmax
// (softmax_kernels.h): the softmax backward passes of edge_softmax and additive_attention
// (attention.cpp), and attention_aggregate's (attention_aggregate.cpp): the sink that turns the
// aggregation's weight gradient into the scores' gradient, the per-head dot products, and the
// fused passes of one head of one complex channel. In a header so that the kernel-reference
// test (tests/kernels/attention_sweep.cpp) runs them against attention_reference.h.
#pragma once

#include <complex>
#include <cstdint>
#include <cstdlib>
#include <type_traits>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/softmax_kernels.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph::detail {

// Internal linkage: see edge_slots.h.
namespace {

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

// softmax_backward_rows with the head count fixed at compile time for the common counts
// (SoftmaxHeads, as the forward's softmax_rows).
template <class R, class Emit>
void softmax_backward(const Topology& t, const R* alpha, const R* g, int64_t heads,
                      const Emit& emit) {
  dispatch_count(SoftmaxHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
    softmax_backward_rows<R, H>(t, alpha, g, heads, emit);
  });
}

// additive_softmax_block's backward by destination: grad_s = alpha (g - sum alpha g), then through
// the leaky_relu: graw (edge order) and grad_b_i = sum_{e -> i} graw_e.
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

// The backward's driver, rows as in additive_softmax_heads.
template <class R, int H>
void additive_softmax_heads_backward(const Topology& t, const R* alpha, const R* g, const R* av,
                                     const R* bv, int64_t ld, R slope, R* graw, R* gb) {
  const SlotArrays in = in_slots(t);
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    additive_softmax_backward_block<R, H>(in, alpha, g, av, bv, ld, slope, graw, gb, first, last);
  });
}

// additive_softmax's backward: grad_raw_e = leaky_relu'(a_j + b_i) grad_s_e (slope at 0, as
// PyTorch), then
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
  const bool vectorised = dispatch_count(VectorHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
    additive_softmax_heads_backward<R, H>(t, alpha, g, av, bv, ld, slope, graw, gb);
  });
  if (!vectorised)
    softmax_backward<R>(t, alpha, g, heads, [=](int64_t k, int64_t i, int64_t h, R grad) {
      const R x = av[in_src[k] * ld + h] + bv[i * ld + h];
      const R gr = grad * (R(x > 0) + slope * R(x <= 0));
      graw[in_edge[k] * heads + h] = gr;
      gb[i * ld + h] += gr;
    });
  if (!ga) return;
  const bool summed = dispatch_count(VectorHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
    sum_outgoing_heads<R, H>(t, graw, ga, ld);
  });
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

// ---- attention_aggregate ---------------------------------------------------------------------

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

// ---- one head of one complex channel (a GAT output layer) ----------------------------------
// attention_aggregate's passes for one head of one channel of order +-1, fused: with one complex
// value per slot the separate passes (softmax, coefficient table, weighted sum; in the backward
// the input gradient's table and sum, the head dots, the weight gradient and the sum over
// outgoing edges) were mostly bookkeeping, and a large share of a 2 x 8 GAT training step.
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
  if (first >= last) return;  // no destinations (and `ab` may be null)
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

// The head widths (reals per head) head_dots has an instance for, then 0: any other width.
using HeadDotLengths = LayoutList<Layout<2>, Layout<4>, Layout<8>, Layout<16>, Layout<0>>;
template <class R>
void head_dot_range(const R* g, const R* o, R* d, int64_t first, int64_t last, int64_t len) {
  dispatch_count(HeadDotLengths{}, len, [&]<int Len>() CVGNN_KERNEL_INLINE {
    head_dots<R, Len>(g, o, d, first, last, len);
  });
}

}  // namespace
}  // namespace cvgnn::graph::detail
