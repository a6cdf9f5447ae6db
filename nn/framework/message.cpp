#include "cvgnn/nn/framework/message.h"

#include <cmath>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/conditioned_aggregation.h"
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

// The library's forms carry their tensor from construction: its width must match the orders.
template <class T>
void check_values(const core::Variable<T>& values, const graph::RotationOrders& orders) {
  if (!values.defined()) throw core::Error("Message: no values");
  if (values.value().rank() != 2 || values.dim(1) != orders.dim())
    throw core::Error("Message: values " + values.shape().to_string() + " do not match orders " +
                      orders.to_string() + " (" + std::to_string(orders.dim()) + " channels)");
}

}  // namespace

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

// ---- the library's forms ---------------------------------------------------------------------

template <class T>
void RotatedSource<T>::check(const graph::Graph& g, const graph::RotationOrders& orders) const {
  check_rows(node_values_, g.num_nodes(), orders.dim(), "rotated_source values");
}

template <class T>
core::Variable<T> RotatedSource<T>::materialize(const graph::Graph& g,
                                                const graph::RotationOrders& orders) const {
  core::Variable<T> xj = graph::gather_source(node_values_, g);
  if constexpr (core::is_complex_v<T>)
    if (!orders.is_invariant()) return graph::rotate_edges(xj, g, orders);
  return xj;
}

template <class T>
core::Variable<T> RotatedSource<T>::reduce(const graph::Graph& g,
                                           const graph::RotationOrders& orders,
                                           graph::Reduction reduction,
                                           const core::Variable<R>& weights,
                                           std::string_view constant_weights_key) const {
  return graph::rotated_aggregate(node_values_, g, orders, reduction, weights,
                                  constant_weights_key);
}

template <class T>
core::Variable<T> RotatedSource<T>::attend(const graph::Graph& g,
                                           const graph::RotationOrders& orders,
                                           const core::Variable<R>& paired_logits,
                                           R negative_slope) const {
  return graph::attention_aggregate(node_values_, paired_logits, g, orders, negative_slope);
}

template <class T>
ConditionedSource<T>::ConditionedSource(core::Variable<T> node_values,
                                        graph::RotationOrders source_orders,
                                        graph::EdgeAttributePowers attribute,
                                        core::Variable<T> complex_weights)
    : node_values_(std::move(node_values)),
      source_orders_(std::move(source_orders)),
      attribute_(std::move(attribute)),
      complex_weights_(std::move(complex_weights)) {
  check_values(node_values_, source_orders_);
  if (attribute_.powers.dim() != 0 && attribute_.powers.dim() != source_orders_.dim())
    throw core::Error("Message: the attribute powers " + attribute_.powers.to_string() +
                      " must describe the " + std::to_string(source_orders_.dim()) +
                      " channels of the values, or none");
  if (complex_weights_.defined() &&
      (complex_weights_.value().rank() != 2 || complex_weights_.dim(1) < 1 ||
       source_orders_.dim() % complex_weights_.dim(1) != 0))
    throw core::Error("Message: complex weights must be [E, H] with H dividing " +
                      std::to_string(source_orders_.dim()) + " channels, got " +
                      complex_weights_.shape().to_string());
}

template <class T>
void ConditionedSource<T>::check(const graph::Graph& g, const graph::RotationOrders&) const {
  check_rows(node_values_, g.num_nodes(), source_orders_.dim(), "conditioned_source values");
  if (complex_weights_.defined())
    check_rows(complex_weights_, g.num_edges(), -1, "conditioned_source complex weights");
}

template <class T>
core::Variable<T> ConditionedSource<T>::materialize(const graph::Graph& g,
                                                    const graph::RotationOrders&) const {
  // rot^k x_j, times the constant [E, C] table Y_{p_c}(r_e), times u per head.
  core::Variable<T> m =
      graph::rotate_edges(graph::gather_source(node_values_, g), g, source_orders_);
  const graph::RotationOrders& powers = attribute_.powers;
  const int64_t e = g.num_edges(), c = source_orders_.dim();
  if (powers.dim() != 0 && !powers.is_invariant()) {
    if (!attribute_.attribute || attribute_.attribute->numel() != e)
      throw core::Error("Message: conditioned_source needs an edge attribute of " +
                        std::to_string(e) + " values");
    const std::vector<int> p = powers.channel_orders();
    core::Tensor<T> factors(core::Shape{e, c});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t ch = 0; ch < c; ++ch) {
        const int q = p[size_t(ch)];
        const core::cdouble r = (*attribute_.attribute)[k];
        factors[k * c + ch] = T(q >= 0 ? std::pow(r, q) : std::pow(std::conj(r), -q));
      }
    m = m * core::Variable<T>(std::move(factors));
  }
  if (complex_weights_.defined()) {
    const int64_t h = complex_weights_.dim(1);
    m = core::reshape(core::reshape(m, {e, h, c / h}) * core::reshape(complex_weights_, {e, h, 1}),
                      {e, c});
  }
  return m;
}

template <class T>
core::Variable<T> ConditionedSource<T>::reduce(const graph::Graph& g, const graph::RotationOrders&,
                                               graph::Reduction reduction,
                                               const core::Variable<R>& weights,
                                               std::string_view) const {
  if (!complex_weights_.defined())
    return graph::conditioned_aggregate(node_values_, g, source_orders_, reduction, weights,
                                        attribute_);
  if (!weights.defined())
    return graph::conditioned_aggregate(node_values_, g, source_orders_, reduction,
                                        complex_weights_, attribute_);
  // Both: one complex weight per edge and head, where the head counts agree or one is 1.
  const int64_t hc = complex_weights_.dim(1), hw = weights.dim(1);
  if (hc != hw && hc != 1 && hw != 1) return {};
  return graph::conditioned_aggregate(
      node_values_, g, source_orders_, reduction,
      core::Variable<T>(complex_weights_ * core::to_complex(weights)), attribute_);
}

template <class T>
void EdgeValues<T>::check(const graph::Graph& g, const graph::RotationOrders& orders) const {
  check_rows(edge_values_, g.num_edges(), orders.dim(), "edge values");
}

// ---- Message ---------------------------------------------------------------------------------

template <class T>
Message<T>::Message(std::shared_ptr<const MessageForm<T>> form, graph::RotationOrders orders)
    : form_(std::move(form)), orders_(std::move(orders)) {
  if (!form_) throw core::Error("Message: no form");
  if constexpr (!core::is_complex_v<T>)
    if (!orders_.is_invariant())
      throw core::Error("Message: real features must have order 0, got " + orders_.to_string());
}

template <class T>
Message<T> Message<T>::rotated_source(core::Variable<T> node_values, graph::RotationOrders orders) {
  check_values(node_values, orders);
  return Message(std::make_shared<RotatedSource<T>>(std::move(node_values)), std::move(orders));
}

template <class T>
Message<T> Message<T>::edges(core::Variable<T> edge_values, graph::RotationOrders orders) {
  check_values(edge_values, orders);
  return Message(std::make_shared<EdgeValues<T>>(std::move(edge_values)), std::move(orders));
}

template <class T>
Message<T> Message<T>::of_form(std::shared_ptr<const MessageForm<T>> form,
                               graph::RotationOrders orders) {
  return Message(std::move(form), std::move(orders));
}

template <class T>
Message<T> Message<T>::conditioned_source(core::Variable<T> node_values,
                                          graph::RotationOrders source_orders,
                                          graph::EdgeAttributePowers attribute,
                                          core::Variable<T> complex_weights) {
  if constexpr (!core::is_complex_v<T>) {
    throw core::Error("Message: conditioned_source is for complex features");
  } else {
    graph::RotationOrders orders = graph::conditioned_orders(source_orders, attribute);
    return Message(
        std::make_shared<ConditionedSource<T>>(std::move(node_values), std::move(source_orders),
                                               std::move(attribute), std::move(complex_weights)),
        std::move(orders));
  }
}

template <class T>
Message<T> Message<T>::rotated_product(const core::Variable<T>& a,
                                       const graph::RotationOrders& a_orders,
                                       const core::Variable<T>& b,
                                       const graph::RotationOrders& b_orders) {
  check_values(a, a_orders);
  check_values(b, b_orders);
  if (a.shape() != b.shape())
    throw core::Error("Message: rotated_product of a " + a.shape().to_string() + " and b " +
                      b.shape().to_string() + " (they must have one shape)");
  graph::RotationOrders orders = graph::conditioned_orders(a_orders, b_orders, 1);
  return rotated_source(a * b, std::move(orders));
}

template <class T>
bool Message<T>::is_lazy() const {
  return dynamic_cast<const EdgeValues<T>*>(form_.get()) == nullptr;
}

template <class T>
const core::Variable<T>& Message<T>::values() const {
  if (const auto* source = dynamic_cast<const RotatedSource<T>*>(form_.get()))
    return source->node_values();
  if (const auto* edges = dynamic_cast<const EdgeValues<T>*>(form_.get()))
    return edges->edge_values();
  throw core::Error("Message: values() is for the library's forms; this one is \"" + form_->name() +
                    "\" (use edge_values(graph))");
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

// ---- for aggregations ------------------------------------------------------------------------

template <class T>
void Message<T>::check(const graph::Graph& g) const {
  const int64_t n = g.num_nodes(), e = g.num_edges();
  form_->check(g, orders_);
  if (weights_.defined()) check_rows(weights_, e, -1, "weights");
  if (scores_.defined()) check_rows(scores_, e, -1, "scores");
  if (source_logits_.defined()) {
    check_rows(source_logits_, n, -1, "source_logits");
    check_rows(target_logits_, n, -1, "target_logits");
  }
}

template <class T>
core::Variable<T> Message<T>::edge_values(const graph::Graph& g) const {
  core::Variable<T> values = form_->materialize(g, orders_);
  check_rows(values, g.num_edges(), channels(), (form_->name() + " messages").c_str());
  return weights_.defined() ? scale_heads(values, weights_) : values;
}

template <class T>
core::Variable<T> Message<T>::reduce(const graph::Graph& g, graph::Reduction reduction,
                                     const core::Variable<R>& extra_weights) const {
  core::Variable<R> weights = weights_;
  std::string_view key = constant_weights_key_;
  if (extra_weights.defined()) {
    weights = weights.defined() ? core::Variable<R>(weights * extra_weights) : extra_weights;
    key = {};  // the product is not the named constant
  }
  core::Variable<T> fused = form_->reduce(g, orders_, reduction, weights, key);
  if (fused.defined()) return fused;
  core::Variable<T> values = form_->materialize(g, orders_);
  check_rows(values, g.num_edges(), channels(), (form_->name() + " messages").c_str());
  if (weights.defined()) values = scale_heads(values, weights);
  return reduction == graph::Reduction::kMean ? graph::edge_mean(values, g)
                                              : graph::edge_sum(values, g);
}

template <class T>
core::Variable<core::real_t<T>> Message<T>::edge_scores(const graph::Graph& g) const {
  if (scores_.defined()) return scores_;
  const R slope = R(negative_slope_);
  if (source_logits_.defined())
    return core::leaky_relu(
        graph::gather_source(source_logits_, g) + graph::gather_target(target_logits_, g), slope);
  if (paired_logits_.defined()) {
    const int64_t h = paired_logits_.dim(1) / 2;
    return core::leaky_relu(
        graph::gather_source(core::slice_columns(paired_logits_, 0, h), g) +
            graph::gather_target(core::slice_columns(paired_logits_, h, 2 * h), g),
        slope);
  }
  throw core::Error("Message: not scored (Message::scored or Message::scored_additive)");
}

template <class T>
core::Variable<core::real_t<T>> Message<T>::attention(const graph::Graph& g) const {
  const R slope = R(negative_slope_);
  if (scores_.defined()) return graph::edge_softmax(scores_, g);
  if (paired_logits_.defined()) return graph::additive_attention(paired_logits_, g, slope);
  if (source_logits_.defined())
    return graph::additive_attention(source_logits_, target_logits_, g, slope);
  throw core::Error("Message: not scored (Message::scored or Message::scored_additive)");
}

template class RotatedSource<float>;
template class RotatedSource<double>;
template class RotatedSource<std::complex<float>>;
template class RotatedSource<std::complex<double>>;
template class ConditionedSource<std::complex<float>>;
template class ConditionedSource<std::complex<double>>;
template class EdgeValues<float>;
template class EdgeValues<double>;
template class EdgeValues<std::complex<float>>;
template class EdgeValues<std::complex<double>>;
template class Message<float>;
template class Message<double>;
template class Message<std::complex<float>>;
template class Message<std::complex<double>>;
#define CVGNN_INSTANTIATE(T)                                          \
  template core::Variable<T> scale_heads<T>(const core::Variable<T>&, \
                                            const core::Variable<core::real_t<T>>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(std::complex<float>)
CVGNN_INSTANTIATE(std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
