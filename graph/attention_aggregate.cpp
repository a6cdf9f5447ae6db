// attention_aggregate (attention.h): GAT's softmax weights (softmax_kernels.h) and the weighted
// rotated sum (rotated_kernels.h) as one op, whose backward folds the softmax's gradient into
// the sum's weight gradient (AttentionSink, attention_kernels.h); one head of one complex channel
// has fused passes of its own (attention_kernels.h).
#include "cvgnn/graph/attention.h"

#include <complex>
#include <cstdint>
#include <memory>
#include <string>
#include <type_traits>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/attention_kernels.h"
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
using detail::AttentionSink;
using detail::check_node_features;
using detail::check_paired_logits;
using detail::in_slots;
using detail::kLanes;
using detail::make_plan;
using detail::one_channel_attention_backward_block;
using detail::one_channel_attention_block;
using detail::one_channel_attention_source_block;
using detail::out_slots;
using detail::OutgoingSum;
using detail::Plan;
using detail::reals;
using detail::Segment;
using detail::SlotArrays;
using detail::source_bounds;
using detail::sum_outgoing_heads;
using detail::target_columns;
using detail::try_multi_head;
using detail::UnitScale;
using detail::weight_gradient;

// attention_aggregate for one head of one channel of order +-1 (checked by the caller): the
// fused passes of attention_kernels.h.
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
  if (detail::has_layout(detail::VectorHeads{}, heads)) {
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
        detail::head_dot_range<R>(g, o, d, first * heads, last * heads, len);
      });
      auto graw = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});
      auto gl = Tensor<R>::uninitialized(pl->value.shape());
      const R* ab = pl->value.data();
      detail::dispatch_count(detail::VectorHeads{}, heads, [&]<int H>() CVGNN_KERNEL_INLINE {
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
