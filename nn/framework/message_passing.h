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
// as are max and min (PyG's convention).
//
// Equivariance: a message of order k must be expressed in the receiver's frame; x_j of order k
// is brought there by rot_ij^k (rotated_source, x_j_rotated). Scores, gates and weights must be
// built from order-0 quantities. Test a layer with assert_equivariant (equivariance.h).
#pragma once

#include <complex>
#include <cstdint>
#include <string>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/graph/scatter.h"

namespace cvgnn::nn {

enum class Aggregation { kSum, kMean, kMax, kMin, kSoftmax };
const char* aggregation_name(Aggregation a);

template <class T>
class Message {
 public:
  using R = core::real_t<T>;

  // m_e = rot_ij^k * node_values_j (node_values: [N, C], orders: dim C).
  static Message rotated_source(core::Variable<T> node_values, graph::RotationOrders orders);
  // m_e = edge_values[e] ([E, C], already in the receiver's frame).
  static Message edges(core::Variable<T> edge_values, graph::RotationOrders orders);

  // Scales the channels of head h of edge e by weights[e, h] ([E, H], H divides C; order 0).
  Message weighted(core::Variable<R> weights) const;
  // The same for weights that are a constant of the graph under `constant_key` (no gradient; the
  // same values whenever the key is used with a graph, such as a GCN's normalisation kept in
  // Graph::memo under that key): the aggregation keeps what it builds from them in Graph::memo
  // too (graph::rotated_aggregate's constant_weights_key), rather than rebuilding it per call.
  Message weighted(core::Variable<R> weights, std::string constant_key) const;
  // Attention logits [E, H] for Aggregation::kSoftmax (order 0).
  Message scored(core::Variable<R> scores) const;
  // GAT's additive logits for Aggregation::kSoftmax, from per-node terms [N, H] (order 0):
  //   s[e, h] = leaky_relu(source_logits[j, h] + target_logits[i, h], negative_slope),
  // scored and normalised in one kernel (graph::additive_attention) without an [E, H] tensor.
  Message scored_additive(core::Variable<R> source_logits, core::Variable<R> target_logits,
                          double negative_slope = 0.2) const;
  // The same with both terms in one [N, 2H] tensor: columns [0, H) are source_logits, [H, 2H)
  // target_logits (one op's output used whole, without slicing it).
  Message scored_additive(core::Variable<R> logits, double negative_slope = 0.2) const;

  bool is_lazy() const { return lazy_; }
  const core::Variable<T>& values() const { return values_; }  // [N, C] if lazy, else [E, C]
  const graph::RotationOrders& orders() const { return orders_; }
  const core::Variable<R>& weights() const { return weights_; }
  const core::Variable<R>& scores() const { return scores_; }  // undefined if additive
  const core::Variable<R>& source_logits() const { return source_logits_; }
  const core::Variable<R>& target_logits() const { return target_logits_; }
  const core::Variable<R>& paired_logits() const { return paired_logits_; }  // [N, 2H] or none
  double negative_slope() const { return negative_slope_; }
  const std::string& constant_weights_key() const { return constant_weights_key_; }  // or ""
  bool is_scored() const {
    return scores_.defined() || source_logits_.defined() || paired_logits_.defined();
  }
  int64_t channels() const { return orders_.dim(); }

 private:
  Message(core::Variable<T> values, graph::RotationOrders orders, bool lazy);
  core::Variable<T> values_;
  graph::RotationOrders orders_;
  bool lazy_ = false;
  core::Variable<R> weights_, scores_;
  core::Variable<R> source_logits_, target_logits_, paired_logits_;
  double negative_slope_ = 0.2;
  std::string constant_weights_key_;
};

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
    return graph::gather(node_values, graph_.dst());
  }
  template <class U>
  core::Variable<U> gather_source(const core::Variable<U>& node_values) const {
    return graph::gather(node_values, graph_.src());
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
  MessagePassing(Aggregation aggregation, graph::RotationOrders in_orders,
                 graph::RotationOrders out_orders);

  // Default: check the input, propagate(graph, x) and check the output's width.
  core::Variable<T> forward(const core::Variable<T>& x, const graph::Graph& graph) const override;
  int64_t in_channels() const override { return in_orders_.dim(); }
  int64_t out_channels() const override { return out_orders_.dim(); }
  const graph::RotationOrders& in_orders() const { return in_orders_; }
  const graph::RotationOrders& out_orders() const { return out_orders_; }
  Aggregation aggregation() const { return aggregation_; }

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
  Aggregation aggregation_;
  graph::RotationOrders in_orders_, out_orders_;
};

// The reduction of propagate on its own: aggregates a message over each node's incoming edges.
template <class T>
core::Variable<T> aggregate(const Message<T>& message, const graph::Graph& graph,
                            Aggregation aggregation);

extern template class Message<float>;
extern template class Message<double>;
extern template class Message<std::complex<float>>;
extern template class Message<std::complex<double>>;
extern template class EdgeInputs<float>;
extern template class EdgeInputs<double>;
extern template class EdgeInputs<std::complex<float>>;
extern template class EdgeInputs<std::complex<double>>;
extern template class MessagePassing<float, float>;
extern template class MessagePassing<double, double>;
extern template class MessagePassing<float, std::complex<float>>;
extern template class MessagePassing<double, std::complex<double>>;

}  // namespace cvgnn::nn
