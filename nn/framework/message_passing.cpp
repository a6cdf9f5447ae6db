#include "cvgnn/nn/framework/message_passing.h"

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"

namespace cvgnn::nn {

namespace {

template <class T>
core::Tensor<core::real_t<T>> per_edge(const graph::Graph& g, bool source) {
  const auto& degree = g.in_degree();
  const auto& index = source ? g.src() : g.dst();
  auto out = core::Tensor<core::real_t<T>>::uninitialized(core::Shape{g.num_edges(), 1});
  for (int64_t e = 0; e < g.num_edges(); ++e) out[e] = core::real_t<T>(degree[index[e]]);
  return out;
}

}  // namespace

// ---- EdgeInputs ------------------------------------------------------------------------------

template <class T>
core::Variable<T> EdgeInputs<T>::gather_source_rotated(const core::Variable<T>& node_values,
                                                       const graph::RotationOrders& orders) const {
  core::Variable<T> xj = graph::gather_source(node_values, graph_);
  if (orders.is_invariant()) return xj;
  if constexpr (core::is_complex_v<T>)
    return graph::rotate_edges(xj, graph_, orders);
  else
    throw core::Error("EdgeInputs: real features cannot have order " + orders.to_string());
}

template <class T>
core::Variable<T> EdgeInputs<T>::edge_attributes() const {
  if (!graph_.has_edge_attributes())
    throw core::Error("EdgeInputs: the graph has no edge attributes");
  const auto& a = graph_.edge_attributes();
  auto out = core::Tensor<T>::uninitialized(a.shape());
  if constexpr (core::is_complex_v<T>) {
    for (int64_t k = 0; k < a.numel(); ++k) out[k] = T(a[k]);
  } else {
    if (!graph_.edge_attribute_orders().is_invariant())
      throw core::Error("EdgeInputs: real features can use only order-0 edge attributes, got " +
                        graph_.edge_attribute_orders().to_string());
    for (int64_t k = 0; k < a.numel(); ++k) out[k] = T(a[k].real());
  }
  return core::Variable<T>(std::move(out));
}

template <class T>
core::Variable<core::real_t<T>> EdgeInputs<T>::source_in_degree() const {
  return core::Variable<R>(per_edge<T>(graph_, true));
}
template <class T>
core::Variable<core::real_t<T>> EdgeInputs<T>::target_in_degree() const {
  return core::Variable<R>(per_edge<T>(graph_, false));
}

// ---- MessagePassing --------------------------------------------------------------------------

template <class R, class T>
MessagePassing<R, T>::MessagePassing(Aggregation aggregation, graph::RotationOrders in_orders,
                                     graph::RotationOrders out_orders)
    : MessagePassing(make_aggregator<R, T>(aggregation), std::move(in_orders),
                     std::move(out_orders)) {
  builtin_ = aggregation;
}

template <class R, class T>
MessagePassing<R, T>::MessagePassing(std::unique_ptr<Aggregator<R, T>> aggregator,
                                     graph::RotationOrders in_orders,
                                     graph::RotationOrders out_orders)
    : aggregator_(std::move(aggregator)),
      in_orders_(std::move(in_orders)),
      out_orders_(std::move(out_orders)) {
  if (!aggregator_) throw core::Error("MessagePassing: no aggregator");
  if constexpr (!core::is_complex_v<T>) {
    if (!in_orders_.is_invariant() || !out_orders_.is_invariant())
      throw core::Error("MessagePassing: a real layer has order-0 channels only, got " +
                        in_orders_.to_string() + " -> " + out_orders_.to_string());
  }
  this->register_module("aggregation", *aggregator_);
}

template <class R, class T>
Aggregation MessagePassing<R, T>::aggregation() const {
  if (!builtin_)
    throw core::Error("MessagePassing: the aggregation \"" + aggregator_->name() +
                      "\" is not a built-in one; use aggregator()");
  return *builtin_;
}

template <class R, class T>
core::Variable<T> MessagePassing<R, T>::forward(const core::Variable<T>& x,
                                                const graph::Graph& graph) const {
  this->check_input(x, graph, "MessagePassing");
  return propagate(graph, x);
}

template <class R, class T>
core::Variable<T> MessagePassing<R, T>::propagate(const graph::Graph& graph,
                                                  const core::Variable<T>& x,
                                                  const graph::RotationOrders& x_orders) const {
  if (x.value().rank() != 2 || x.dim(0) != graph.num_nodes() || x.dim(1) != x_orders.dim())
    throw core::Error("propagate: x must be [" + std::to_string(graph.num_nodes()) + ", " +
                      std::to_string(x_orders.dim()) + "] (one row per node, orders " +
                      x_orders.to_string() + "), got " + x.shape().to_string());
  const EdgeInputs<T> edges(graph, x, x_orders);
  const core::Variable<T> aggregated = aggregator_->aggregate(message(edges), graph);
  core::Variable<T> y = update(aggregated, x, graph);
  if (y.value().rank() != 2 || y.dim(0) != graph.num_nodes() || y.dim(1) != out_orders_.dim())
    throw core::Error("propagate: update returned " + y.shape().to_string() + ", the layer's " +
                      "out orders " + out_orders_.to_string() + " need [" +
                      std::to_string(graph.num_nodes()) + ", " + std::to_string(out_orders_.dim()) +
                      "]");
  return y;
}

template <class R, class T>
core::Variable<T> MessagePassing<R, T>::update(const core::Variable<T>& aggregated,
                                               const core::Variable<T>&,
                                               const graph::Graph&) const {
  return aggregated;
}

template class EdgeInputs<float>;
template class EdgeInputs<double>;
template class EdgeInputs<std::complex<float>>;
template class EdgeInputs<std::complex<double>>;
template class MessagePassing<float, float>;
template class MessagePassing<double, double>;
template class MessagePassing<float, std::complex<float>>;
template class MessagePassing<double, std::complex<double>>;

}  // namespace cvgnn::nn
