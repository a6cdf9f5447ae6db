// Messages of a message-passing layer: what an aggregation (aggregator.h) reduces over each
// node's incoming edges j -> i.
//
// A Message is a form (how m_e is obtained) plus per-edge modifiers that work with every form:
//   m_e[c] = w[e, head(c)] * form_e[c]                 weighted(w)        (w: [E, H], order 0)
//   attention logits s [E, H] for a softmax            scored(s), scored_additive(a, b)
// The library's forms are RotatedSource (form_e = rot_ij^{k_c} v_j[c], lazily: the fused CSR
// kernels never build an [E, C] tensor), ConditionedSource (the same times per-edge quantities of
// known order: powers of an edge attribute, complex per-edge weights; also fused) and EdgeValues
// (an explicit [E, C] tensor). A user form
// derives from MessageForm: it must say what its messages are as an [E, C] tensor
// (materialize, the fallback every aggregation can reduce), and may offer fused weighted sums
// (reduce, attend) that the sum, mean and softmax aggregations then use instead.
//
// Equivariance: a message of order k must be expressed in the receiver's frame; weights and
// scores must be built from order-0 quantities.
#pragma once

#include <complex>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/conditioned_aggregation.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::nn {

// How a message's values are obtained per edge. Immutable once built (messages share it).
template <class T>
class MessageForm {
 public:
  using R = core::real_t<T>;
  virtual ~MessageForm() = default;

  // For error messages ("rotated_source", "edges", ...).
  virtual std::string name() const = 0;
  // Throws core::Error unless the form's tensors fit `graph` and C = orders.dim() channels.
  // Optional: the shape of materialize() is checked where it is used, and the kernels of a fused
  // path check their own inputs; an early check gives a clearer error.
  virtual void check(const graph::Graph& /*graph*/, const graph::RotationOrders& /*orders*/) const {
  }
  // The messages as an [E, C] tensor in the receiver's frame, in the graph's edge order.
  virtual core::Variable<T> materialize(const graph::Graph& graph,
                                        const graph::RotationOrders& orders) const = 0;
  // Optional fused paths; an undefined result means "none", and the caller reduces
  // materialize() instead. The result must equal the fallback up to rounding.
  //   reduce:  out_i = reduce_{e -> i} weights[e, head(c)] * m_e[c]  (kSum or kMean; weights
  //            [E, H] or undefined = all 1; constant_weights_key as graph::rotated_aggregate's)
  //   attend:  out_i = sum_{e -> i} additive_attention(logits, G, slope)[e, head(c)] * m_e[c]
  virtual core::Variable<T> reduce(const graph::Graph& /*graph*/,
                                   const graph::RotationOrders& /*orders*/,
                                   graph::Reduction /*reduction*/,
                                   const core::Variable<R>& /*weights*/,
                                   std::string_view /*constant_weights_key*/) const {
    return {};
  }
  virtual core::Variable<T> attend(const graph::Graph& /*graph*/,
                                   const graph::RotationOrders& /*orders*/,
                                   const core::Variable<R>& /*paired_logits*/,
                                   R /*negative_slope*/) const {
    return {};
  }
};

// m_e = rot_ij^k * v_j for node values v [N, C]: graph::rotated_aggregate and
// graph::attention_aggregate fused, without an [E, C] tensor.
template <class T>
class RotatedSource final : public MessageForm<T> {
 public:
  using R = core::real_t<T>;
  explicit RotatedSource(core::Variable<T> node_values) : node_values_(std::move(node_values)) {}
  const core::Variable<T>& node_values() const { return node_values_; }

  std::string name() const override { return "rotated_source"; }
  void check(const graph::Graph& graph, const graph::RotationOrders& orders) const override;
  core::Variable<T> materialize(const graph::Graph& graph,
                                const graph::RotationOrders& orders) const override;
  core::Variable<T> reduce(const graph::Graph& graph, const graph::RotationOrders& orders,
                           graph::Reduction reduction, const core::Variable<R>& weights,
                           std::string_view constant_weights_key) const override;
  core::Variable<T> attend(const graph::Graph& graph, const graph::RotationOrders& orders,
                           const core::Variable<R>& paired_logits, R negative_slope) const override;

 private:
  core::Variable<T> node_values_;
};

// m_e[c] = u[e, head(c)] * Y_{p_c}(r_e) * rot_ij^{k_c} * v_j[c] for node values v [N, C] of
// orders k (`source_orders`), an edge attribute r with powers p (graph::EdgeAttributePowers) and
// optional complex per-edge weights u [E, H] (order 0): graph::conditioned_aggregate, fused. The
// message's orders are graph::conditioned_orders(source_orders, attribute): k_c + p_c o. Complex
// T only.
template <class T>
class ConditionedSource final : public MessageForm<T> {
 public:
  using R = core::real_t<T>;
  ConditionedSource(core::Variable<T> node_values, graph::RotationOrders source_orders,
                    graph::EdgeAttributePowers attribute, core::Variable<T> complex_weights = {});
  const core::Variable<T>& node_values() const { return node_values_; }
  const graph::RotationOrders& source_orders() const { return source_orders_; }
  const graph::EdgeAttributePowers& attribute() const { return attribute_; }
  const core::Variable<T>& complex_weights() const { return complex_weights_; }

  std::string name() const override { return "conditioned_source"; }
  void check(const graph::Graph& graph, const graph::RotationOrders& orders) const override;
  core::Variable<T> materialize(const graph::Graph& graph,
                                const graph::RotationOrders& orders) const override;
  core::Variable<T> reduce(const graph::Graph& graph, const graph::RotationOrders& orders,
                           graph::Reduction reduction, const core::Variable<R>& weights,
                           std::string_view constant_weights_key) const override;

 private:
  core::Variable<T> node_values_;
  graph::RotationOrders source_orders_;
  graph::EdgeAttributePowers attribute_;
  core::Variable<T> complex_weights_;
};

// m_e = edge_values[e] ([E, C], already in the receiver's frame).
template <class T>
class EdgeValues final : public MessageForm<T> {
 public:
  explicit EdgeValues(core::Variable<T> edge_values) : edge_values_(std::move(edge_values)) {}
  const core::Variable<T>& edge_values() const { return edge_values_; }

  std::string name() const override { return "edges"; }
  void check(const graph::Graph& graph, const graph::RotationOrders& orders) const override;
  core::Variable<T> materialize(const graph::Graph&, const graph::RotationOrders&) const override {
    return edge_values_;
  }

 private:
  core::Variable<T> edge_values_;
};

template <class T>
class Message {
 public:
  using R = core::real_t<T>;

  // m_e = rot_ij^k * node_values_j (node_values: [N, C], orders: dim C).
  static Message rotated_source(core::Variable<T> node_values, graph::RotationOrders orders);
  // m_e = edge_values[e] ([E, C], already in the receiver's frame).
  static Message edges(core::Variable<T> edge_values, graph::RotationOrders orders);
  // m_e[c] = u[e, head(c)] Y_{p_c}(r_e) rot_ij^{k_c} node_values_j[c] (ConditionedSource; complex
  // T): orders graph::conditioned_orders(source_orders, attribute).
  static Message conditioned_source(core::Variable<T> node_values,
                                    graph::RotationOrders source_orders,
                                    graph::EdgeAttributePowers attribute,
                                    core::Variable<T> complex_weights = {});
  // m_e[c] = (rot_ij^{k_a} a_j[c]) (rot_ij^{k_b} b_j[c]) for a, b [N, C] of orders k_a, k_b:
  // the planar Clebsch-Gordan product of two rotated messages, of orders k_a + k_b. As
  // rot^{k_a} rot^{k_b} = rot^{k_a + k_b}, the product is formed per node and sent as one rotated
  // source (no [E, C] tensor). Throws core::Error for shapes or orders that differ in width.
  static Message rotated_product(const core::Variable<T>& a, const graph::RotationOrders& a_orders,
                                 const core::Variable<T>& b, const graph::RotationOrders& b_orders);
  // A message of a user form with channels of `orders`.
  static Message of_form(std::shared_ptr<const MessageForm<T>> form, graph::RotationOrders orders);

  // Scales the channels of head h of edge e by weights[e, h] ([E, H], H divides C; order 0).
  Message weighted(core::Variable<R> weights) const;
  // The same for weights that are a constant of the graph under `constant_key` (no gradient; the
  // same values whenever the key is used with a graph, such as a GCN's normalisation kept in
  // Graph::memo under that key): the aggregation keeps what it builds from them in Graph::memo
  // too (graph::rotated_aggregate's constant_weights_key), rather than rebuilding it per call.
  Message weighted(core::Variable<R> weights, std::string constant_key) const;
  // Attention logits [E, H] for a softmax aggregation (order 0).
  Message scored(core::Variable<R> scores) const;
  // GAT's additive logits for a softmax aggregation, from per-node terms [N, H] (order 0):
  //   s[e, h] = leaky_relu(source_logits[j, h] + target_logits[i, h], negative_slope),
  // scored and normalised in one kernel (graph::additive_attention) without an [E, H] tensor.
  Message scored_additive(core::Variable<R> source_logits, core::Variable<R> target_logits,
                          double negative_slope = 0.2) const;
  // The same with both terms in one [N, 2H] tensor: columns [0, H) are source_logits, [H, 2H)
  // target_logits (one op's output used whole, without slicing it).
  Message scored_additive(core::Variable<R> logits, double negative_slope = 0.2) const;

  const MessageForm<T>& form() const { return *form_; }
  bool is_lazy() const;                     // any form but EdgeValues
  const core::Variable<T>& values() const;  // [N, C] (RotatedSource) or [E, C] (EdgeValues)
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

  // ---- for aggregations (aggregator.h) ----
  // Throws core::Error unless the form, weights and scores fit the graph.
  void check(const graph::Graph& graph) const;
  // The weighted messages w_e * m_e as an [E, C] tensor (what max, min and user aggregations
  // reduce; builds the tensor unless the form is EdgeValues without weights).
  core::Variable<T> edge_values(const graph::Graph& graph) const;
  // sum (mean) over incoming edges of extra_weights[e, head] * w_e * m_e: the form's fused path
  // where it has one, else the weighted edge_values.
  core::Variable<T> reduce(const graph::Graph& graph, graph::Reduction reduction,
                           const core::Variable<R>& extra_weights = {}) const;
  // The attention logits as an [E, H] tensor (scored_additive's built from its terms).
  core::Variable<R> edge_scores(const graph::Graph& graph) const;
  // softmax_{e -> i} of the logits per head, [E, H] (one kernel for the additive forms).
  core::Variable<R> attention(const graph::Graph& graph) const;

 private:
  Message(std::shared_ptr<const MessageForm<T>> form, graph::RotationOrders orders);
  std::shared_ptr<const MessageForm<T>> form_;
  graph::RotationOrders orders_;
  core::Variable<R> weights_, scores_;
  core::Variable<R> source_logits_, target_logits_, paired_logits_;
  double negative_slope_ = 0.2;
  std::string constant_weights_key_;
};

// Edge values [E, C] times per-head weights [E, H]: channel c gets weights[e, c / (C / H)].
template <class T>
core::Variable<T> scale_heads(const core::Variable<T>& values,
                              const core::Variable<core::real_t<T>>& weights);

extern template class RotatedSource<float>;
extern template class RotatedSource<double>;
extern template class RotatedSource<std::complex<float>>;
extern template class RotatedSource<std::complex<double>>;
extern template class ConditionedSource<std::complex<float>>;
extern template class ConditionedSource<std::complex<double>>;
extern template class EdgeValues<float>;
extern template class EdgeValues<double>;
extern template class EdgeValues<std::complex<float>>;
extern template class EdgeValues<std::complex<double>>;
extern template class Message<float>;
extern template class Message<double>;
extern template class Message<std::complex<float>>;
extern template class Message<std::complex<double>>;

}  // namespace cvgnn::nn
