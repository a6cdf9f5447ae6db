// ComplexGCNConv: Kipf and Welling's graph convolution with symmetric normalisation and self
// loops, on complex channels typed by rotation order:
//   h   = x W                                   (EquivariantLinear: equal orders only)
//   y_i = h_i / d_i + sum_{j -> i} rot_ij^k h_j / sqrt(d_i d_j) (+ b on order 0),
//   d_i = in-degree of i + 1 (its self loop).
// The self loop is handled in closed form, so the graph needs no extra edges; the edge term is
// one fused weighted rotated sum (its weights named as a constant of the graph, so its per-edge
// coefficients are built once per graph), the self term one op. Written on MessagePassing (sum
// aggregation of a lazy, weighted rotated message).
#pragma once

#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"

namespace cvgnn::nn {

template <class R>
class ComplexGCNConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  ComplexGCNConv(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
                 bool bias = false);
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;

  EquivariantLinear<R> linear;

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;
  core::Variable<C> update(const core::Variable<C>& aggregated, const core::Variable<C>& h,
                           const graph::Graph& graph) const override;

 private:
  core::Variable<C> bias_;  // [C_out] on order-0 outputs, or undefined
  core::Variable<C> bias_mask_;
};

extern template class ComplexGCNConv<float>;
extern template class ComplexGCNConv<double>;

}  // namespace cvgnn::nn
