// OrderProduct: products of complex channels, which add rotation orders (SPEC.md section 6).
// For a of orders k_a and b of orders k_b (per node):
//   outer:        y[c_a * C_b + c_b] = a[c_a] * b[c_b]          order k_a + k_b
//   elementwise:  y[c] = a[c] * b[c]                            order k_a(c) + k_b(c)
// and with conjugate_right, b is conjugated first (order -k_b): Re and Im of a_c conj(b_c) for
// equal orders are then invariant. The result's orders (out_orders()) follow from the inputs'
// at construction, so the next layer's EquivariantLinear can check its input.
//
// As a graph stage the layer takes x = [a | b] (channels of a, then of b) and returns the
// product; the one-argument constructor builds the stage that multiplies x with itself (x ⊗ x).
#pragma once

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

enum class ProductKind { kOuter, kElementwise };

template <class R>
class OrderProduct : public GraphLayer<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  OrderProduct(graph::RotationOrders left, graph::RotationOrders right,
               ProductKind kind = ProductKind::kOuter, bool conjugate_right = false);
  // The stage x -> x ⊗ x (or x ⊙ x) on channels of the given orders.
  explicit OrderProduct(graph::RotationOrders self_orders, ProductKind kind = ProductKind::kOuter,
                        bool conjugate_right = false);

  core::Variable<C> forward(const core::Variable<C>& a, const core::Variable<C>& b) const;
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  int64_t in_channels() const override;
  int64_t out_channels() const override { return out_.dim(); }
  bool uses_neighbours() const override { return false; }
  const graph::RotationOrders& out_orders() const { return out_; }

 private:
  graph::RotationOrders left_, right_, out_;
  ProductKind kind_;
  bool conjugate_right_;
  bool self_ = false;
};

extern template class OrderProduct<float>;
extern template class OrderProduct<double>;

}  // namespace cvgnn::nn
