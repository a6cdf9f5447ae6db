// Edge-conditioned layers written from outside the library (docs/extending.md, "Messages that
// depend on the edge"), built only from installed headers on the message forms the library
// fuses: explicit attention scores, invariant pair scores, and a tensor product with the edge's
// direction.
//
//   OutsideScoredGAT         GAT with its logits as an explicit [E, H] tensor:
//                            s_e,h = leaky_relu(p_j,h + q_i,h), m_e = rot_ij h_j   (.scored(s))
//   OutsidePairScoreGAT      attention on the invariant pair score of the two ends:
//                            s_e,h = a_h Re(sum_{c in h} conj(h_i[c]) rot_ij h_j[c])
//                            (graph::pair_products, one fused pass, then .scored(s))
//   OutsideEdgeTensorProduct order 0, 1 and 2 features (s, v1, v2) times the edge's unit
//                            direction u_ij (order 1): messages conj(u) v1 (order 0), s u and
//                            conj(u) v2 (order 1), v1 u (order 2), each gated by
//                            sigmoid(w |r_ij| + b) (edges.conditioned_x_j(...).weighted(g))
#pragma once

#include <cvgnn/core/core.h>
#include <cvgnn/graph/conditioned_aggregation.h>
#include <cvgnn/nn/nn.h>

#include <cmath>
#include <complex>
#include <vector>

template <class R>
class OutsideScoredGAT : public cvgnn::nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  OutsideScoredGAT(const cvgnn::graph::RotationOrders& in,
                   const cvgnn::graph::RotationOrders& per_head, int64_t heads,
                   cvgnn::core::Generator& gen)
      : cvgnn::nn::MessagePassing<R>(cvgnn::nn::Aggregation::kSoftmax, in,
                                     per_head.repeated(heads)),
        linear(in, per_head.repeated(heads), gen),
        heads_(heads) {
    this->register_module("linear", linear);
    const int64_t per = per_head.dim(), width = per * heads;
    const double bound = 1.0 / std::sqrt(double(per));
    attention = this->register_parameter(
        "attention", cvgnn::core::Tensor<R>::uniform({width, 2 * heads}, gen, -bound, bound));
    cvgnn::core::Tensor<R> mask({width, 2 * heads});
    for (int64_t c = 0; c < width; ++c) {
      mask[c * 2 * heads + c / per] = R(1);
      mask[c * 2 * heads + heads + c / per] = R(1);
    }
    head_mask_ = cvgnn::core::Variable<R>(mask);
  }
  cvgnn::core::Variable<C> forward(const cvgnn::core::Variable<C>& x,
                                   const cvgnn::graph::Graph& graph) const override {
    return this->propagate(graph, linear.forward(x), this->out_orders());
  }
  cvgnn::nn::EquivariantLinear<R> linear;
  cvgnn::core::Variable<R> attention;  // [H C_head, 2H]

 protected:
  cvgnn::nn::Message<C> message(const cvgnn::nn::EdgeInputs<C>& edges) const override {
    namespace core = cvgnn::core;
    const auto logits = core::matmul(core::abs(edges.x()), attention * head_mask_);  // [N, 2H]
    const auto source = core::slice_columns(logits, 0, heads_);
    const auto target = core::slice_columns(logits, heads_, 2 * heads_);
    const auto scores =
        core::leaky_relu(edges.gather_source(source) + edges.gather_target(target), R(0.2));
    return edges.rotated_x_j().scored(scores);
  }

 private:
  int64_t heads_;
  cvgnn::core::Variable<R> head_mask_;
};

template <class R>
class OutsidePairScoreGAT : public cvgnn::nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  OutsidePairScoreGAT(const cvgnn::graph::RotationOrders& in,
                      const cvgnn::graph::RotationOrders& per_head, int64_t heads,
                      cvgnn::core::Generator& gen)
      : cvgnn::nn::MessagePassing<R>(cvgnn::nn::Aggregation::kSoftmax, in,
                                     per_head.repeated(heads)),
        linear(in, per_head.repeated(heads), gen),
        heads_(heads) {
    this->register_module("linear", linear);
    scale = this->register_parameter("scale",
                                     cvgnn::core::Tensor<R>::uniform({1, heads}, gen, -1, 1));
  }
  cvgnn::core::Variable<C> forward(const cvgnn::core::Variable<C>& x,
                                   const cvgnn::graph::Graph& graph) const override {
    return this->propagate(graph, linear.forward(x), this->out_orders());
  }
  cvgnn::nn::EquivariantLinear<R> linear;
  cvgnn::core::Variable<R> scale;  // a_h, [1, H]

 protected:
  cvgnn::nn::Message<C> message(const cvgnn::nn::EdgeInputs<C>& edges) const override {
    namespace core = cvgnn::core;
    // conj(h_i) rot_ij h_j summed per head is invariant: both ends have the same orders.
    const auto pairs = cvgnn::graph::pair_products(edges.x(), edges.x(), edges.graph(),
                                                   edges.orders(), heads_);
    return edges.rotated_x_j().scored(core::real(pairs) * scale);
  }

 private:
  int64_t heads_;
};

template <class R>
class OutsideEdgeTensorProduct : public cvgnn::nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  // `m` channels of each of orders 0, 1 and 2 in; out: m of order 0, 2m of order 1, m of
  // order 2 (the four products in that order of orders).
  OutsideEdgeTensorProduct(int64_t m, cvgnn::core::Generator& gen)
      : cvgnn::nn::MessagePassing<R>(cvgnn::nn::Aggregation::kMean, orders_in(m), orders_out(m)),
        m_(m) {
    gate_weight = this->register_parameter(
        "gate_weight", cvgnn::core::Tensor<R>::uniform({1, 4 * m}, gen, -1, 1));
    gate_bias = this->register_parameter("gate_bias",
                                         cvgnn::core::Tensor<R>::uniform({1, 4 * m}, gen, -1, 1));
  }
  static cvgnn::graph::RotationOrders orders_in(int64_t m) {
    return cvgnn::graph::RotationOrders({{m, 0}, {m, 1}, {m, 2}});
  }
  static cvgnn::graph::RotationOrders orders_out(int64_t m) {
    return cvgnn::graph::RotationOrders({{m, 0}, {2 * m, 1}, {m, 2}});
  }
  cvgnn::core::Variable<C> forward(const cvgnn::core::Variable<C>& x,
                                   const cvgnn::graph::Graph& graph) const override {
    namespace core = cvgnn::core;
    // The products' inputs side by side: v1 (times conj u), s (times u), v2 (times conj u),
    // v1 (times u), so that the outputs come out in the order 0, 1, 1, 2.
    const auto s = core::slice_columns(x, 0, m_), v1 = core::slice_columns(x, m_, 2 * m_),
               v2 = core::slice_columns(x, 2 * m_, 3 * m_);
    return this->propagate(graph, core::concat(std::vector<core::Variable<C>>{v1, s, v2, v1}, 1),
                           cvgnn::graph::RotationOrders({{m_, 1}, {m_, 0}, {m_, 2}, {m_, 1}}));
  }
  cvgnn::core::Variable<R> gate_weight, gate_bias;  // [1, 4m] each

 protected:
  cvgnn::nn::Message<C> message(const cvgnn::nn::EdgeInputs<C>& edges) const override {
    namespace core = cvgnn::core;
    const cvgnn::graph::Graph& g = edges.graph();
    const cvgnn::graph::RotationOrders powers({{m_, -1}, {m_, 1}, {m_, -1}, {m_, 1}});
    // |r_ij| is order 0: the gates are invariant. [E, 1] * [1, 4m] + [1, 4m] -> [E, 4m].
    const core::Variable<R> length(cast(*cvgnn::graph::edge_attribute_length(g, 0)));
    const auto gates = core::sigmoid(length * gate_weight + gate_bias);
    return edges.conditioned_x_j(cvgnn::graph::unit_attribute_powers(g, 0, powers))
        .weighted(gates);
  }

 private:
  static cvgnn::core::Tensor<R> cast(const cvgnn::core::Tensor<double>& t) {
    cvgnn::core::Tensor<R> out(t.shape());
    for (int64_t k = 0; k < t.numel(); ++k) out[k] = R(t[k]);
    return out;
  }
  int64_t m_;
};
