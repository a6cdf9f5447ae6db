#include "cvgnn/nn/framework/aggregator.h"

#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/rotated_aggregation.h"

namespace cvgnn::nn {

namespace {

// Scores belong to a softmax; silently dropping them elsewhere would hide a wrong layer.
template <class T>
void reject_scores(const Message<T>& m) {
  if (m.is_scored()) throw core::Error("aggregate: scores are used only by softmax aggregation");
}

}  // namespace

const char* aggregation_name(Aggregation a) {
  switch (a) {
    case Aggregation::kSum:
      return "sum";
    case Aggregation::kMean:
      return "mean";
    case Aggregation::kMax:
      return "max";
    case Aggregation::kMin:
      return "min";
    case Aggregation::kSoftmax:
      return "softmax";
  }
  return "?";
}

Aggregation mean_or_sum(Aggregation a, const char* layer) {
  if (a != Aggregation::kMean && a != Aggregation::kSum)
    throw core::Error(std::string(layer) + ": the aggregation must be mean or sum, not " +
                      aggregation_name(a));
  return a;
}

template <class R, class T>
core::Variable<T> Aggregator<R, T>::aggregate(const Message<T>& message,
                                              const graph::Graph& graph) const {
  message.check(graph);
  core::Variable<T> out = forward(message, graph);
  if (!out.defined() || out.value().rank() != 2 || out.dim(0) != graph.num_nodes())
    throw core::Error("aggregate: the " + name() + " aggregation returned " +
                      (out.defined() ? out.shape().to_string() : std::string("nothing")) +
                      ", not one row per node (" + std::to_string(graph.num_nodes()) + ")");
  return out;
}

template <class R, class T>
core::Variable<T> SumAggregator<R, T>::forward(const Message<T>& m, const graph::Graph& g) const {
  reject_scores(m);
  return m.reduce(g, graph::Reduction::kSum);
}

template <class R, class T>
core::Variable<T> MeanAggregator<R, T>::forward(const Message<T>& m, const graph::Graph& g) const {
  reject_scores(m);
  return m.reduce(g, graph::Reduction::kMean);
}

template <class R, class T>
core::Variable<T> ExtremeAggregator<R, T>::forward(const Message<T>& m,
                                                   const graph::Graph& g) const {
  reject_scores(m);
  if constexpr (core::is_complex_v<T>) {
    throw core::Error("aggregate: " + name() +
                      " aggregation needs real (order-0) features; complex numbers have no order");
  } else {
    const core::Variable<T> values = m.edge_values(g);
    return largest_ ? graph::edge_max(values, g) : graph::edge_min(values, g);
  }
}

template <class R, class T>
core::Variable<T> SoftmaxAggregator<R, T>::forward(const Message<T>& m,
                                                   const graph::Graph& g) const {
  if (!m.is_scored())
    throw core::Error(
        "aggregate: softmax aggregation needs Message::scored or Message::scored_additive");
  // A GAT layer's aggregation: the attention and the weighted sum as one op, where the form has
  // it.
  if (!m.weights().defined() && m.paired_logits().defined()) {
    core::Variable<T> fused =
        m.form().attend(g, m.orders(), m.paired_logits(), R(m.negative_slope()));
    if (fused.defined()) return fused;
  }
  return m.reduce(g, graph::Reduction::kSum, m.attention(g));
}

template <class R, class T>
std::unique_ptr<Aggregator<R, T>> make_aggregator(Aggregation aggregation) {
  switch (aggregation) {
    case Aggregation::kSum:
      return std::make_unique<SumAggregator<R, T>>();
    case Aggregation::kMean:
      return std::make_unique<MeanAggregator<R, T>>();
    case Aggregation::kMax:
      return std::make_unique<ExtremeAggregator<R, T>>(true);
    case Aggregation::kMin:
      return std::make_unique<ExtremeAggregator<R, T>>(false);
    case Aggregation::kSoftmax:
      return std::make_unique<SoftmaxAggregator<R, T>>();
  }
  throw core::Error("make_aggregator: unknown aggregation " +
                    std::to_string(static_cast<int>(aggregation)));
}

template <class T>
core::Variable<T> aggregate(const Message<T>& message, const graph::Graph& graph,
                            Aggregation aggregation) {
  using R = core::real_t<T>;
  // One shared instance per built-in: they have no parameters and no state.
  static const SumAggregator<R, T> sum;
  static const MeanAggregator<R, T> mean;
  static const ExtremeAggregator<R, T> max(true), min(false);
  static const SoftmaxAggregator<R, T> softmax;
  const Aggregator<R, T>* a = nullptr;
  switch (aggregation) {
    case Aggregation::kSum:
      a = &sum;
      break;
    case Aggregation::kMean:
      a = &mean;
      break;
    case Aggregation::kMax:
      a = &max;
      break;
    case Aggregation::kMin:
      a = &min;
      break;
    case Aggregation::kSoftmax:
      a = &softmax;
      break;
  }
  if (!a)
    throw core::Error("aggregate: unknown aggregation " +
                      std::to_string(static_cast<int>(aggregation)));
  return a->aggregate(message, graph);
}

#define CVGNN_INSTANTIATE(R, T)                                                  \
  template class Aggregator<R, T>;                                               \
  template class SumAggregator<R, T>;                                            \
  template class MeanAggregator<R, T>;                                           \
  template class ExtremeAggregator<R, T>;                                        \
  template class SoftmaxAggregator<R, T>;                                        \
  template std::unique_ptr<Aggregator<R, T>> make_aggregator<R, T>(Aggregation); \
  template core::Variable<T> aggregate<T>(const Message<T>&, const graph::Graph&, Aggregation);
CVGNN_INSTANTIATE(float, float)
CVGNN_INSTANTIATE(double, double)
CVGNN_INSTANTIATE(float, std::complex<float>)
CVGNN_INSTANTIATE(double, std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
