// attention_aggregate (attention.h): GAT's softmax weights (softmax_kernels.h) and the weighted
// rotated sum (rotated_kernels.h) as one op, whose backward folds the softmax's gradient into
// the sum's weight gradient (AttentionSink below); one head of one complex channel has fused
// passes of its own.
#include "cvgnn/graph/attention.h"

#include <complex>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/rotated_kernels.h"
#include "cvgnn/graph/detail/rotated_weight_gradient.h"
#include "cvgnn/graph/detail/softmax_kernels.h"
#include "cvgnn/graph/rotated_aggregation.h"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;
using detail::additive_softmax;
using detail::aggregate_input_gradient;
using detail::aggregate_rows;
using detail::check_node_features;
using detail::check_paired_logits;
using detail::in_slots;
using detail::kLanes;
using detail::make_plan;
using detail::out_slots;
using detail::Plan;
using detail::reals;
using detail::Segment;
using detail::SlotArrays;
using detail::SlotCoefficient;
using detail::target_columns;
using detail::UnitScale;
using detail::weight_gradient;
using detail::additive_softmax_block;
using detail::HeadVector;
using detail::lane_positive;
using detail::OutgoingSum;
using detail::prefetch_edge;
using detail::prefetch_slot_row;
using detail::source_bounds;
using detail::sum_outgoing_heads;
using detail::try_multi_head;
using detail::with_vector_heads;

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

}  // namespace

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
  return rotated_aggregate(x, graph, orders, Reduction::kSum,
                           additive_attention(logits, graph, slope));
}

#define CVGNN_INSTANTIATE(T)                                                                     \
  template Variable<T> attention_aggregate(const Variable<T>&, const Variable<core::real_t<T>>&, \
                                           const Graph&, const RotationOrders&, core::real_t<T>);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
