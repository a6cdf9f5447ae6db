// TensorProductGNN (architecture "tensor_product"): an invariant model with learnable,
// nonlinear messages before the aggregation, for raw local geometry (no engineered features).
// Layer l maps node features h (orders in_l) to
//   h' = SO2TensorProductConv(h) + EquivariantLinear(h)      (messages summed over j -> i)
// then NormGate between layers, none after the last (the linear self term is left out of a layer
// whose output orders its input lacks). The tensor product multiplies each
// neighbour's rotated features by the powers u_ij^a (|a| <= max_power) of the unit relative
// position (edge attribute column 0, order 1) with weights from a radial network of
// |r_ij| (a Bessel basis with a smooth cutoff) and of the order-0 edge attributes; the linear
// map is the agent's own term. Hidden layers carry `width` channels of order 0 and `width` of
// order 1; the output is `out` channels of order 1 (an action in the agent's own frame).
//
// Spec options (all optional): "in_orders" (RotationOrders text, default in x order 1),
// "edge_orders" (the edge attributes' orders, default "1x1": r_ij only), "cutoff" (radial
// cutoff, default 1), "basis" (radial functions, default 8), "max_power" (default 2) and
// "seed" (initial weights, default 0).
#pragma once

#include <memory>
#include <vector>

#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "cvgnn/nn/layers/so2_tensor_product_conv.h"

namespace cvgnn::nn {

template <class R>
class TensorProductGNN : public GraphModel<R> {
 public:
  using C = std::complex<R>;
  // Throws core::Error naming a bad size or option.
  explicit TensorProductGNN(const ModelSpec& spec);
  ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  graph::Graph::FrameParts frame_parts() const override {
    return graph::Graph::FrameParts::kRotations;
  }
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  using GraphModel<R>::forward;

  const graph::RotationOrders& in_orders() const { return in_orders_; }

  std::vector<std::unique_ptr<SO2TensorProductConv<R>>> convs;
  std::vector<std::unique_ptr<EquivariantLinear<R>>> self_terms;  // null where no order matches
  std::vector<std::unique_ptr<NormGate<R>>> gates;                // layers - 1 of them

 private:
  ModelSpec spec_;
  graph::RotationOrders in_orders_, edge_orders_;
};

extern template class TensorProductGNN<float>;
extern template class TensorProductGNN<double>;

}  // namespace cvgnn::nn
