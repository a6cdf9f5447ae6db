#include "cvgnn/nn/complex_gcn_conv.h"

#include <cmath>
#include <string>
#include <vector>

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

namespace {
// The layer's Graph::memo keys, one per value and precision.
template <class R>
std::string memo_key(const char* what) {
  return std::string("cvgnn.ComplexGCNConv.") + what + (sizeof(R) == 4 ? ".f32" : ".f64");
}
}  // namespace

template <class R>
ComplexGCNConv<R>::ComplexGCNConv(graph::RotationOrders in, graph::RotationOrders out,
                                  core::Generator& gen, bool bias)
    : MessagePassing<R, C>(Aggregation::kSum, in, out), linear(in, out, gen) {
  this->register_module("linear", linear);
  if (bias) {
    bias_ = this->register_parameter("bias", core::Tensor<C>(core::Shape{this->out_channels()}));
    bias_mask_ = core::Variable<C>(order_zero_mask<R>(this->out_orders()));
  }
}

template <class R>
core::Variable<std::complex<R>> ComplexGCNConv<R>::forward(const core::Variable<C>& x,
                                                           const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexGCNConv");
  return this->propagate(graph, linear.forward(x), this->out_orders());
}

template <class R>
Message<std::complex<R>> ComplexGCNConv<R>::message(const EdgeInputs<C>& edges) const {
  // w_e = 1 / sqrt(d_i d_j) with d = in-degree + 1, a constant of the graph: computed once per
  // graph (Graph::memo, PyG's cached=True), from s = 1 / sqrt(d) per node and one product per
  // edge (a square root per edge was a sixth of a training step).
  const graph::Graph& g = edges.graph();
  const auto weights = g.memo<core::Tensor<R>>(memo_key<R>("edge_weights"), [&g] {
    const auto& degree = g.in_degree();
    std::vector<R> s(size_t(g.num_nodes()));
    for (int64_t i = 0; i < g.num_nodes(); ++i) s[size_t(i)] = R(1.0 / std::sqrt(degree[i] + 1.0));
    auto w = core::Tensor<R>::uninitialized(core::Shape{g.num_edges(), 1});
    const int64_t* src = g.src().data();
    const int64_t* dst = g.dst().data();
    for (int64_t e = 0; e < g.num_edges(); ++e) w[e] = s[size_t(src[e])] * s[size_t(dst[e])];
    return w;
  });
  // Named as a constant, so that the aggregation keeps its w_e rot_e tables in Graph::memo too.
  return edges.rotated_x_j().weighted(core::Variable<R>(core::Tensor<R>(*weights)),
                                      memo_key<R>("edge_weights"));
}

template <class R>
core::Variable<std::complex<R>> ComplexGCNConv<R>::update(const core::Variable<C>& aggregated,
                                                          const core::Variable<C>& h,
                                                          const graph::Graph& graph) const {
  // h_i / d_i: the self loop's term, also a constant of the graph.
  const auto self = graph.memo<core::Tensor<C>>(memo_key<R>("self_weights"), [&graph] {
    const auto& degree = graph.in_degree();
    auto t = core::Tensor<C>::uninitialized(core::Shape{graph.num_nodes(), 1});
    for (int64_t i = 0; i < graph.num_nodes(); ++i) t[i] = C(R(1.0 / (degree[i] + 1.0)));
    return t;
  });
  core::Variable<C> y = aggregated + h * core::Variable<C>(core::Tensor<C>(*self));
  if (bias_.defined()) y = y + bias_ * bias_mask_;
  return y;
}

template class ComplexGCNConv<float>;
template class ComplexGCNConv<double>;

}  // namespace cvgnn::nn
