// MessagePassing: the base for equivariant (and real) message-passing layers, in PyTorch
// Geometric's vocabulary: a layer defines message() and, if it needs one, update(), picks an
// Aggregation, and calls propagate(graph, x). Channels are typed by rotation order
// (graph::RotationOrders, SPEC.md section 6).
//
//   propagate(G, x):   m_e   = message(edges of G, x)            per edge e = j -> i
//                      a_i   = aggregate_{e -> i} m_e             sum | mean | max | min | softmax
//                      y_i   = update(a, x, G)_i                 (default: a)
//
// A message is either lazy, "the sender's node values rotated into the receiver's frame,
// optionally scaled per edge and head":
//      m_e[c] = w[e, head(c)] * rot_ij^{k_c} * v_j[c]          Message::rotated_source(v, orders)
// which runs as one fused CSR kernel without building an [E, C] tensor, or an explicit [E, C]
// tensor built from the EdgeInputs helpers with any differentiable ops (Message::edges). For
// softmax aggregation the message carries attention logits [E, H] (Message::scored), or GAT's
// additive logits from per-node terms (Message::scored_additive, one fused kernel):
//      a_i[c] = sum_{e -> i} softmax_{e -> i}(s[., head(c)])_e * m_e[c].
// Max and min aggregation are for real features (order 0); sum and mean of an empty set are 0,
// as are max and min (PyG's convention). Both ends are open: a user aggregation is an Aggregator
// (aggregator.h) passed to the constructor, a user message form a MessageForm (message.h)
// returned as Message::of_form; each works with every one of the other kind.
//
// Equivariance: a message of order k must be expressed in the receiver's frame; x_j of order k
// is brought there by rot_ij^k (rotated_source, x_j_rotated). Scores, gates and weights must be
// built from order-0 quantities. Test a layer with assert_equivariant (equivariance.h).
#pragma once

#include <complex>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/graph/scatter.h"
#include "cvgnn/nn/framework/aggregator.h"
#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/framework/message.h"

namespace cvgnn::nn {

// What message() sees: the graph, the propagated features and per-edge gathers of them.
template <class T>
class EdgeInputs {
 public:
  using R = core::real_t<T>;
  EdgeInputs(const graph::Graph& graph, const core::Variable<T>& x,
             const graph::RotationOrders& orders)
      : graph_(graph), x_(x), orders_(orders) {}

  const graph::Graph& graph() const { return graph_; }
  const core::Variable<T>& x() const { return x_; }
  const graph::RotationOrders& orders() const { return orders_; }
  int64_t num_edges() const { return graph_.num_edges(); }

  // Lazy rot_ij^k x_j (the fused path).
  Message<T> rotated_x_j() const { return Message<T>::rotated_source(x_, orders_); }
  // Lazy u_e Y_p(r_e) rot_ij^k x_j (the fused conditioned path; complex T): x_j times powers of
  // an edge attribute and optional complex per-edge weights u [E, H], of orders
  // graph::conditioned_orders(orders(), attribute).
  Message<T> conditioned_x_j(graph::EdgeAttributePowers attribute,
                             core::Variable<T> complex_weights = {}) const {
    return Message<T>::conditioned_source(x_, orders_, std::move(attribute),
                                          std::move(complex_weights));
  }
  // [E, C] tensors: the receiver's own row (its frame), the sender's row rotated into the
  // receiver's frame, and the same for other node tensors.
  core::Variable<T> x_i() const { return gather_target(x_); }
  core::Variable<T> x_j_rotated() const { return gather_source_rotated(x_, orders_); }
  core::Variable<T> gather_source_rotated(const core::Variable<T>& node_values,
                                          const graph::RotationOrders& orders) const;
  // Rows of any node tensor (real or complex) per edge: the receiver's, and the sender's in
  // its own frame (only order-0 channels of the sender may be combined freely).
  template <class U>
  core::Variable<U> gather_target(const core::Variable<U>& node_values) const {
    return graph::gather_target(node_values, graph_);
  }
  template <class U>
  core::Variable<U> gather_source(const core::Variable<U>& node_values) const {
    return graph::gather_source(node_values, graph_);
  }
  // The graph's edge attributes [E, D] in the receiver's frame (complex T), or their real
  // parts (real T; the attributes must then be order 0). Throws if the graph has none.
  core::Variable<T> edge_attributes() const;
  // Per-edge constants of the graph as [E, 1] real tensors.
  core::Variable<R> source_in_degree() const;  // in-degree of j, as a real number
  core::Variable<R> target_in_degree() const;  // in-degree of i

 private:
  const graph::Graph& graph_;
  const core::Variable<T>& x_;
  const graph::RotationOrders& orders_;
};

template <class R, class T = std::complex<R>>
class MessagePassing : public GraphLayer<R, T> {
 public:
  // A built-in aggregation.
  MessagePassing(Aggregation aggregation, graph::RotationOrders in_orders,
                 graph::RotationOrders out_orders);
  // Any aggregation (aggregator.h), owned by the layer and registered as its child module
  // "aggregation" (its parameters are the layer's "aggregation.<name>").
  MessagePassing(std::unique_ptr<Aggregator<R, T>> aggregator, graph::RotationOrders in_orders,
                 graph::RotationOrders out_orders);

  // Default: check the input, propagate(graph, x) and check the output's width.
  core::Variable<T> forward(const core::Variable<T>& x, const graph::Graph& graph) const override;
  int64_t in_channels() const override { return in_orders_.dim(); }
  int64_t out_channels() const override { return out_orders_.dim(); }
  const graph::RotationOrders& in_orders() const { return in_orders_; }
  const graph::RotationOrders& out_orders() const { return out_orders_; }
  const Aggregator<R, T>& aggregator() const { return *aggregator_; }
  // The built-in the layer was made with; throws core::Error for a user aggregator.
  Aggregation aggregation() const;

 protected:
  // message -> aggregate -> update, for x with the layer's in_orders, or with `x_orders` (a
  // layer that transforms before propagating, e.g. x W, passes the orders of x W).
  core::Variable<T> propagate(const graph::Graph& graph, const core::Variable<T>& x) const {
    return propagate(graph, x, in_orders_);
  }
  core::Variable<T> propagate(const graph::Graph& graph, const core::Variable<T>& x,
                              const graph::RotationOrders& x_orders) const;
  virtual Message<T> message(const EdgeInputs<T>& edges) const = 0;
  virtual core::Variable<T> update(const core::Variable<T>& aggregated, const core::Variable<T>& x,
                                   const graph::Graph& graph) const;

 private:
  std::unique_ptr<Aggregator<R, T>> aggregator_;
  std::optional<Aggregation> builtin_;  // none for a user aggregator
  graph::RotationOrders in_orders_, out_orders_;
};

extern template class EdgeInputs<float>;
extern template class EdgeInputs<double>;
extern template class EdgeInputs<std::complex<float>>;
extern template class EdgeInputs<std::complex<double>>;
extern template class MessagePassing<float, float>;
extern template class MessagePassing<double, double>;
extern template class MessagePassing<float, std::complex<float>>;
extern template class MessagePassing<double, std::complex<double>>;

}  // namespace cvgnn::nn
