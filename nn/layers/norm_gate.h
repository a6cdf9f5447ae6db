// NormGate: an equivariant nonlinearity for complex channels of any rotation order. Each
// channel is scaled by a gate computed from its modulus (order 0):
//   y_c = sigmoid(w_c |z_c| + b_c) * z_c,      learnable real w (starts at 1) and b (at 0).
// A real positive scale keeps the phase, so y_c has z_c's order; y(0) = 0 and the gradient is
// finite everywhere (no division by |z|).
#pragma once

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

template <class R>
class NormGate : public GraphLayer<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  explicit NormGate(graph::RotationOrders orders);
  core::Variable<C> forward(const core::Variable<C>& z) const;
  core::Variable<C> forward(const core::Variable<C>& z, const graph::Graph& graph) const override;
  int64_t in_channels() const override { return orders_.dim(); }
  int64_t out_channels() const override { return orders_.dim(); }
  bool uses_neighbours() const override { return false; }
  const graph::RotationOrders& orders() const { return orders_; }

  core::Variable<R> scale;  // w, [C]
  core::Variable<R> bias;   // b, [C]

 private:
  graph::RotationOrders orders_;
};

extern template class NormGate<float>;
extern template class NormGate<double>;

}  // namespace cvgnn::nn
