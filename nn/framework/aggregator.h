// Aggregations: how a message-passing layer reduces the messages on each node's incoming edges,
//   a_i = aggregate_{e = j -> i} m_e                                   [N, C] from a Message
// as PyTorch Geometric's Aggregation modules. An Aggregator is a Module, so an aggregation may
// have parameters (a learnable softmax temperature, a power mean's exponent): a MessagePassing
// layer registers it as its child "aggregation", so they appear as "aggregation.<name>" and
// optimizers and model files see them.
//
// The built-ins, named by the enum Aggregation:
//   kSum, kMean    sum / mean (1 / max(count_i, 1)) of the weighted messages
//   kMax, kMin     per channel, of real (order-0) features
//   kSoftmax       sum_e softmax_{e -> i}(s[., head(c)])_e * m_e[c], for scored messages
// Every one gives 0 at a node without incoming edges. Sum, mean and softmax run the message
// form's fused path (MessageForm::reduce, attend; no [E, C] tensor for RotatedSource); max and
// min reduce Message::edge_values.
//
// A user aggregation derives from Aggregator and implements forward(message, graph), built from
// the Message helpers (edge_values, reduce, edge_scores, attention) and graph:: reductions, so it
// works with every message form. aggregate() checks the message against the graph first.
// Equivariance: an aggregation of messages of order k != 0 may combine them only linearly with
// order-0 coefficients (as sum, mean and softmax do); anything else (powers, max) is for order-0
// channels.
#pragma once

#include <complex>
#include <memory>
#include <string>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/framework/message.h"
#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

enum class Aggregation { kSum, kMean, kMax, kMin, kSoftmax };
const char* aggregation_name(Aggregation a);

template <class R, class T = std::complex<R>>
class Aggregator : public Module<R> {
 public:
  // For error messages and reports ("mean", "power_mean", ...).
  virtual std::string name() const = 0;
  // Checks the message against the graph, runs forward, and checks it returned N rows.
  core::Variable<T> aggregate(const Message<T>& message, const graph::Graph& graph) const;

 protected:
  // a [N, C'] (usually C' = C): row i reduces the messages of the edges into i.
  virtual core::Variable<T> forward(const Message<T>& message, const graph::Graph& graph) const = 0;
};

template <class R, class T = std::complex<R>>
class SumAggregator : public Aggregator<R, T> {
 public:
  std::string name() const override { return "sum"; }

 protected:
  core::Variable<T> forward(const Message<T>& message, const graph::Graph& graph) const override;
};

template <class R, class T = std::complex<R>>
class MeanAggregator : public Aggregator<R, T> {
 public:
  std::string name() const override { return "mean"; }

 protected:
  core::Variable<T> forward(const Message<T>& message, const graph::Graph& graph) const override;
};

// kMax (largest = true) and kMin; complex T is refused when aggregating (no order on C).
template <class R, class T = std::complex<R>>
class ExtremeAggregator : public Aggregator<R, T> {
 public:
  explicit ExtremeAggregator(bool largest) : largest_(largest) {}
  std::string name() const override { return largest_ ? "max" : "min"; }

 protected:
  core::Variable<T> forward(const Message<T>& message, const graph::Graph& graph) const override;

 private:
  bool largest_;
};

template <class R, class T = std::complex<R>>
class SoftmaxAggregator : public Aggregator<R, T> {
 public:
  std::string name() const override { return "softmax"; }

 protected:
  core::Variable<T> forward(const Message<T>& message, const graph::Graph& graph) const override;
};

// `a` if it is kMean or kSum, else core::Error naming `layer` (for layers whose message is
// linear in the edges' weights).
Aggregation mean_or_sum(Aggregation a, const char* layer);

// A new built-in aggregator (what MessagePassing(Aggregation, ...) owns).
template <class R, class T = std::complex<R>>
std::unique_ptr<Aggregator<R, T>> make_aggregator(Aggregation aggregation);

// The reduction of propagate on its own: aggregates a message over each node's incoming edges
// with a built-in aggregation.
template <class T>
core::Variable<T> aggregate(const Message<T>& message, const graph::Graph& graph,
                            Aggregation aggregation);

#define CVGNN_AGGREGATOR_EXTERN(R, T)            \
  extern template class Aggregator<R, T>;        \
  extern template class SumAggregator<R, T>;     \
  extern template class MeanAggregator<R, T>;    \
  extern template class ExtremeAggregator<R, T>; \
  extern template class SoftmaxAggregator<R, T>;
CVGNN_AGGREGATOR_EXTERN(float, float)
CVGNN_AGGREGATOR_EXTERN(double, double)
CVGNN_AGGREGATOR_EXTERN(float, std::complex<float>)
CVGNN_AGGREGATOR_EXTERN(double, std::complex<double>)
#undef CVGNN_AGGREGATOR_EXTERN

}  // namespace cvgnn::nn
