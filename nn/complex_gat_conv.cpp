#include "cvgnn/nn/complex_gat_conv.h"

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/graph_transforms.h"
#include "cvgnn/graph/aggregations.h"
#include "cvgnn/graph/message_passing.h"

namespace cvgnn::nn {

namespace {
graph::RotationOrders repeated(const graph::RotationOrders& orders, int64_t times) {
  graph::RotationOrders all;
  for (int64_t h = 0; h < times; ++h) all = all + orders;
  return all;
}
graph::RotationOrders layer_out(const graph::RotationOrders& head, const GATOptions& o) {
  if (o.heads < 1) throw core::Error("ComplexGATConv: heads must be >= 1");
  return o.concat ? repeated(head, o.heads) : head;
}
}  // namespace

template <class R>
ComplexGATConv<R>::ComplexGATConv(graph::RotationOrders in, graph::RotationOrders out_per_head,
                                  core::Generator& gen, GATOptions options)
    : MessagePassing<R, C>(Aggregation::kSoftmax, in, layer_out(out_per_head, options)),
      linear(in, repeated(out_per_head, options.heads), gen),
      options_(options),
      head_orders_(std::move(out_per_head)),
      all_heads_(repeated(head_orders_, options.heads)) {
  if (head_orders_.dim() < 1) throw core::Error("ComplexGATConv: a head needs >= 1 channel");
  this->register_module("linear", linear);
  const int64_t hc = all_heads_.dim();
  const double bound = 1.0 / std::sqrt(double(head_orders_.dim()));
  attention_source = this->register_parameter(
      "attention_source", core::Tensor<R>::uniform({hc}, gen, R(-bound), R(bound)));
  attention_target = this->register_parameter(
      "attention_target", core::Tensor<R>::uniform({hc}, gen, R(-bound), R(bound)));
  if (options_.bias) {
    bias_ = this->register_parameter("bias", core::Tensor<C>(core::Shape{this->out_channels()}));
    bias_mask_ = core::Variable<C>(order_zero_mask<R>(this->out_orders()));
  }
}

template <class R>
core::Variable<std::complex<R>> ComplexGATConv<R>::forward(const core::Variable<C>& x,
                                                           const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexGATConv");
  const core::Variable<C> h = linear.forward(x);
  if (options_.self_loops) return this->propagate(graph::add_self_loops(graph), h, all_heads_);
  return this->propagate(graph, h, all_heads_);
}

template <class R>
Message<std::complex<R>> ComplexGATConv<R>::message(const EdgeInputs<C>& edges) const {
  const core::Variable<C>& h = edges.x();
  const int64_t n = h.dim(0), heads = options_.heads, ch = head_orders_.dim();
  // Per node and head: a . |h| (order 0), [N, H].
  const core::Variable<R> modulus = core::abs(h);
  auto per_head = [&](const core::Variable<R>& a) {
    return core::sum(core::reshape(modulus * a, {n, heads, ch}), 2);
  };
  const core::Variable<R> s = edges.gather_source(per_head(attention_source)) +
                              edges.gather_target(per_head(attention_target));
  return edges.rotated_x_j().scored(core::leaky_relu(s, R(options_.negative_slope)));
}

template <class R>
core::Variable<std::complex<R>> ComplexGATConv<R>::update(const core::Variable<C>& aggregated,
                                                          const core::Variable<C>&,
                                                          const graph::Graph&) const {
  core::Variable<C> y = aggregated;
  if (!options_.concat && options_.heads > 1)
    y = core::mean(core::reshape(y, {y.dim(0), options_.heads, head_orders_.dim()}), 1);
  if (bias_.defined()) y = y + bias_ * bias_mask_;
  return y;
}

template class ComplexGATConv<float>;
template class ComplexGATConv<double>;

}  // namespace cvgnn::nn
