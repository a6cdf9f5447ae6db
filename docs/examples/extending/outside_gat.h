// A graph attention layer written from outside the library (docs/extending.md, "A GAT of your
// own"): the complex GAT of cvgnn::nn::ComplexGATConv, built only from installed headers.
//
//   h = W x (equivariant linear),  y_i = sum_{j -> i} softmax_j(leaky_relu(p_j + q_i)) rot_ij h_j
//
// per head, with the order-0 logits p_n[h] = sum_{c in h} a_src[c] |h_n[c]| and
// q_n[h] = sum_{c in h} a_dst[c] |h_n[c]|. The logits of all heads are one matrix product
// |h| (A * M): A holds a_src in columns [0, H) and a_dst in [H, 2H), and the fixed mask M keeps
// each channel to its own head. The message is the lazy rotated source with additive scores,
// which the library aggregates in its fused attention kernel.
#pragma once

#include <cvgnn/core/core.h>
#include <cvgnn/nn/nn.h>

#include <cmath>
#include <complex>

template <class R>
class OutsideGATConv : public cvgnn::nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  OutsideGATConv(const cvgnn::graph::RotationOrders& in,
                 const cvgnn::graph::RotationOrders& per_head, int64_t heads,
                 cvgnn::core::Generator& gen, double negative_slope = 0.2)
      : cvgnn::nn::MessagePassing<R>(cvgnn::nn::Aggregation::kSoftmax, in,
                                     per_head.repeated(heads)),
        linear(in, per_head.repeated(heads), gen),
        heads_(heads),
        negative_slope_(negative_slope) {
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
    // |h| is order 0, so the logits are invariant; [N, 2H] as scored_additive takes them.
    const auto logits = cvgnn::core::matmul(cvgnn::core::abs(edges.x()), attention * head_mask_);
    return edges.rotated_x_j().scored_additive(logits, negative_slope_);
  }

 private:
  int64_t heads_;
  double negative_slope_;
  cvgnn::core::Variable<R> head_mask_;
};
