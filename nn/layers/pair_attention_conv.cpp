#include "cvgnn/nn/layers/pair_attention_conv.h"

#include <cmath>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/conditioned_aggregation.h"

namespace cvgnn::nn {

namespace {

graph::RotationOrders all_heads(const graph::RotationOrders& head, int64_t heads) {
  if (heads < 1)
    throw core::Error("PairAttentionConv: heads must be >= 1, got " + std::to_string(heads));
  if (head.dim() < 1) throw core::Error("PairAttentionConv: a head needs >= 1 channel");
  return head.repeated(heads);
}

}  // namespace

template <class R>
PairAttentionConv<R>::PairAttentionConv(graph::RotationOrders in,
                                        graph::RotationOrders out_per_head, int64_t heads,
                                        core::Generator& gen)
    : MessagePassing<R, C>(Aggregation::kSoftmax, in, all_heads(out_per_head, heads)),
      linear(in, all_heads(out_per_head, heads).repeated(3), gen),
      heads_(heads),
      head_orders_(std::move(out_per_head)) {
  this->register_module("linear", linear);
}

template <class R>
core::Variable<std::complex<R>> PairAttentionConv<R>::forward(const core::Variable<C>& x,
                                                              const graph::Graph& graph) const {
  this->check_input(x, graph, "PairAttentionConv");
  return this->propagate(graph, linear.forward(x), this->out_orders().repeated(3));
}

namespace {

// The logits Re(pair_products(q, k)) / sqrt(D) of [q | k | v].
template <class R>
core::Variable<R> logits(const core::Variable<std::complex<R>>& qkv, const graph::Graph& graph,
                         const graph::RotationOrders& orders, int64_t heads) {
  const int64_t width = orders.dim();
  const core::Variable<std::complex<R>> q = core::slice_columns(qkv, 0, width);
  const core::Variable<std::complex<R>> k = core::slice_columns(qkv, width, 2 * width);
  const R scale = R(1 / std::sqrt(double(width / heads)));
  return core::real(graph::pair_products(q, k, graph, orders, heads)) * scale;
}

}  // namespace

template <class R>
core::Variable<R> PairAttentionConv<R>::scores(const core::Variable<C>& x,
                                               const graph::Graph& graph) const {
  this->check_input(x, graph, "PairAttentionConv");
  return logits(linear.forward(x), graph, this->out_orders(), heads_);
}

template <class R>
Message<std::complex<R>> PairAttentionConv<R>::message(const EdgeInputs<C>& edges) const {
  const int64_t width = this->out_channels();
  const core::Variable<C> v = core::slice_columns(edges.x(), 2 * width, 3 * width);
  return Message<C>::rotated_source(v, this->out_orders())
      .scored(logits(edges.x(), edges.graph(), this->out_orders(), heads_));
}

template class PairAttentionConv<float>;
template class PairAttentionConv<double>;

}  // namespace cvgnn::nn
