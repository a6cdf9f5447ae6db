#include "cvgnn/nn/framework/message_passing.h"

#include <cmath>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"

namespace cvgnn::nn {

namespace {

template <class T>
void check_rows(const core::Variable<T>& v, int64_t rows, int64_t cols, const char* what) {
  if (v.value().rank() != 2 || v.dim(0) != rows || (cols >= 0 && v.dim(1) != cols))
    throw core::Error(std::string("Message: ") + what + " must be [" + std::to_string(rows) + ", " +
                      (cols >= 0 ? std::to_string(cols) : std::string("H")) + "], got " +
                      v.shape().to_string());
}

// Edge values [E, C] times per-head weights [E, H]: channel c gets weights[e, c / (C / H)].
template <class T>
core::Variable<T> scale_heads(const core::Variable<T>& values,
                              const core::Variable<core::real_t<T>>& weights) {
  const int64_t e = values.dim(0), c = values.dim(1), h = weights.dim(1);
  core::Variable<T> w;
  if constexpr (core::is_complex_v<T>)
    w = core::to_complex(weights);
  else
    w = weights;
  if (h == 1) return values * w;
  return core::reshape(core::reshape(values, {e, h, c / h}) * core::reshape(w, {e, h, 1}), {e, c});
}

template <class T>
core::Tensor<core::real_t<T>> per_edge(const graph::Graph& g, bool source) {
  const auto& degree = g.in_degree();
  const auto& index = source ? g.src() : g.dst();
  auto out = core::Tensor<core::real_t<T>>::uninitialized(core::Shape{g.num_edges(), 1});
  for (int64_t e = 0; e < g.num_edges(); ++e) out[e] = core::real_t<T>(degree[index[e]]);
  return out;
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

// ---- Message ---------------------------------------------------------------------------------

template <class T>
Message<T>::Message(core::Variable<T> values, graph::RotationOrders orders, bool lazy)
    : values_(std::move(values)), orders_(std::move(orders)), lazy_(lazy) {
  if (!values_.defined()) throw core::Error("Message: no values");
  if (values_.value().rank() != 2 || values_.dim(1) != orders_.dim())
    throw core::Error("Message: values " + values_.shape().to_string() + " do not match orders " +
                      orders_.to_string() + " (" + std::to_string(orders_.dim()) + " channels)");
  if constexpr (!core::is_complex_v<T>)
    if (!orders_.is_invariant())
      throw core::Error("Message: real features must have order 0, got " + orders_.to_string());
}

template <class T>
Message<T> Message<T>::rotated_source(core::Variable<T> node_values, graph::RotationOrders orders) {
  return Message(std::move(node_values), std::move(orders), true);
}

template <class T>
Message<T> Message<T>::edges(core::Variable<T> edge_values, graph::RotationOrders orders) {
  return Message(std::move(edge_values), std::move(orders), false);
}

template <class T>
Message<T> Message<T>::weighted(core::Variable<R> weights) const {
  if (weights.value().rank() != 2 || weights.dim(1) < 1 || channels() % weights.dim(1) != 0)
    throw core::Error("Message: weights must be [E, H] with H dividing " +
                      std::to_string(channels()) + " channels, got " + weights.shape().to_string());
  Message m = *this;
  m.weights_ = weights_.defined() ? core::Variable<R>(weights_ * weights) : std::move(weights);
  m.constant_weights_key_.clear();  // a product with other weights is not the named constant
  return m;
}

template <class T>
Message<T> Message<T>::weighted(core::Variable<R> weights, std::string constant_key) const {
  if (constant_key.empty()) throw core::Error("Message::weighted: the constant's key is empty");
  if (weights.requires_grad())
    throw core::Error("Message::weighted: weights named as a constant of the graph (\"" +
                      constant_key + "\") must not require grad");
  const bool alone = !weights_.defined();
  Message m = weighted(std::move(weights));
  if (alone) m.constant_weights_key_ = std::move(constant_key);
  return m;
}

template <class T>
Message<T> Message<T>::scored(core::Variable<R> scores) const {
  if (scores.value().rank() != 2 || scores.dim(1) < 1 || channels() % scores.dim(1) != 0)
    throw core::Error("Message: scores must be [E, H] with H dividing " +
                      std::to_string(channels()) + " channels, got " + scores.shape().to_string());
  if (source_logits_.defined() || paired_logits_.defined())
    throw core::Error("Message: already scored (scored_additive); give one kind of scores");
  Message m = *this;
  m.scores_ = std::move(scores);
  return m;
}

template <class T>
Message<T> Message<T>::scored_additive(core::Variable<R> source_logits,
                                       core::Variable<R> target_logits,
                                       double negative_slope) const {
  for (const auto* p : {&source_logits, &target_logits})
    if (!p->defined() || p->value().rank() != 2 || p->dim(1) < 1 || channels() % p->dim(1) != 0)
      throw core::Error("Message: additive logits must be [N, H] with H dividing " +
                        std::to_string(channels()) + " channels, got " +
                        (p->defined() ? p->shape().to_string() : std::string("none")));
  if (source_logits.shape() != target_logits.shape())
    throw core::Error("Message: source_logits " + source_logits.shape().to_string() +
                      " and target_logits " + target_logits.shape().to_string() + " differ");
  if (!std::isfinite(negative_slope))
    throw core::Error("Message: negative_slope " + std::to_string(negative_slope) +
                      " is not finite");
  if (scores_.defined())
    throw core::Error("Message: already scored (scored); give one kind of scores");
  if (paired_logits_.defined())
    throw core::Error("Message: already scored (scored_additive); give one kind of scores");
  Message m = *this;
  m.source_logits_ = std::move(source_logits);
  m.target_logits_ = std::move(target_logits);
  m.negative_slope_ = negative_slope;
  return m;
}

template <class T>
Message<T> Message<T>::scored_additive(core::Variable<R> logits, double negative_slope) const {
  if (!logits.defined() || logits.value().rank() != 2 || logits.dim(1) < 2 ||
      logits.dim(1) % 2 != 0 || channels() % (logits.dim(1) / 2) != 0)
    throw core::Error("Message: paired additive logits must be [N, 2H] with H dividing " +
                      std::to_string(channels()) + " channels, got " +
                      (logits.defined() ? logits.shape().to_string() : std::string("none")));
  if (!std::isfinite(negative_slope))
    throw core::Error("Message: negative_slope " + std::to_string(negative_slope) +
                      " is not finite");
  if (scores_.defined())
    throw core::Error("Message: already scored (scored); give one kind of scores");
  if (source_logits_.defined() || paired_logits_.defined())
    throw core::Error("Message: already scored (scored_additive); give one kind of scores");
  Message m = *this;
  m.paired_logits_ = std::move(logits);
  m.negative_slope_ = negative_slope;
  return m;
}

// ---- EdgeInputs ------------------------------------------------------------------------------

template <class T>
core::Variable<T> EdgeInputs<T>::gather_source_rotated(const core::Variable<T>& node_values,
                                                       const graph::RotationOrders& orders) const {
  core::Variable<T> xj = graph::gather(node_values, graph_.src());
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

// ---- aggregation -----------------------------------------------------------------------------

template <class T>
core::Variable<T> aggregate(const Message<T>& m, const graph::Graph& g, Aggregation aggregation) {
  using R = core::real_t<T>;
  const int64_t n = g.num_nodes(), e = g.num_edges();
  if (m.is_lazy())
    check_rows(m.values(), n, m.channels(), "rotated_source values");
  else
    check_rows(m.values(), e, m.channels(), "edge values");
  if (m.weights().defined()) check_rows(m.weights(), e, -1, "weights");
  if (m.scores().defined()) check_rows(m.scores(), e, -1, "scores");
  if (m.source_logits().defined()) {
    check_rows(m.source_logits(), n, -1, "source_logits");
    check_rows(m.target_logits(), n, -1, "target_logits");
  }
  if ((aggregation == Aggregation::kSoftmax) != m.is_scored())
    throw core::Error(std::string("aggregate: ") +
                      (m.is_scored() ? "scores are used only by softmax aggregation"
                                     : "softmax aggregation needs Message::scored or "
                                       "Message::scored_additive"));

  core::Variable<R> weights = m.weights();
  // A GAT layer's aggregation: the attention and the weighted sum as one op.
  if (aggregation == Aggregation::kSoftmax && m.is_lazy() && !weights.defined() &&
      m.paired_logits().defined())
    return graph::attention_aggregate(m.values(), m.paired_logits(), g, m.orders(),
                                      R(m.negative_slope()));
  if (aggregation == Aggregation::kSoftmax) {
    const core::Variable<R> alpha =
        m.scores().defined() ? graph::edge_softmax(m.scores(), g)
        : m.paired_logits().defined()
            ? graph::additive_attention(m.paired_logits(), g, R(m.negative_slope()))
            : graph::additive_attention(m.source_logits(), m.target_logits(), g,
                                        R(m.negative_slope()));
    weights = weights.defined() ? core::Variable<R>(weights * alpha) : alpha;
  }
  if (aggregation == Aggregation::kMax || aggregation == Aggregation::kMin) {
    if constexpr (core::is_complex_v<T>) {
      throw core::Error(
          std::string("aggregate: ") + aggregation_name(aggregation) +
          " aggregation needs real (order-0) features; complex numbers have no order");
    } else {
      core::Variable<T> values = m.values();
      if (m.is_lazy()) values = graph::gather(values, g.src());
      if (weights.defined()) values = scale_heads(values, weights);
      return aggregation == Aggregation::kMax ? graph::edge_max(values, g)
                                              : graph::edge_min(values, g);
    }
  }
  const graph::Reduction reduction =
      aggregation == Aggregation::kMean ? graph::Reduction::kMean : graph::Reduction::kSum;
  if (m.is_lazy())
    return graph::rotated_aggregate(m.values(), g, m.orders(), reduction, weights,
                                    aggregation == Aggregation::kSoftmax
                                        ? std::string_view()
                                        : std::string_view(m.constant_weights_key()));
  core::Variable<T> values = m.values();
  if (weights.defined()) values = scale_heads(values, weights);
  return reduction == graph::Reduction::kMean ? graph::edge_mean(values, g)
                                              : graph::edge_sum(values, g);
}

// ---- MessagePassing --------------------------------------------------------------------------

template <class R, class T>
MessagePassing<R, T>::MessagePassing(Aggregation aggregation, graph::RotationOrders in_orders,
                                     graph::RotationOrders out_orders)
    : aggregation_(aggregation),
      in_orders_(std::move(in_orders)),
      out_orders_(std::move(out_orders)) {
  if constexpr (!core::is_complex_v<T>) {
    if (!in_orders_.is_invariant() || !out_orders_.is_invariant())
      throw core::Error("MessagePassing: a real layer has order-0 channels only, got " +
                        in_orders_.to_string() + " -> " + out_orders_.to_string());
  }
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
  const core::Variable<T> aggregated = aggregate(message(edges), graph, aggregation_);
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

template class Message<float>;
template class Message<double>;
template class Message<std::complex<float>>;
template class Message<std::complex<double>>;
template class EdgeInputs<float>;
template class EdgeInputs<double>;
template class EdgeInputs<std::complex<float>>;
template class EdgeInputs<std::complex<double>>;
template class MessagePassing<float, float>;
template class MessagePassing<double, double>;
template class MessagePassing<float, std::complex<float>>;
template class MessagePassing<double, std::complex<double>>;
#define CVGNN_INSTANTIATE(T) \
  template core::Variable<T> aggregate<T>(const Message<T>&, const graph::Graph&, Aggregation);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(std::complex<float>)
CVGNN_INSTANTIATE(std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
