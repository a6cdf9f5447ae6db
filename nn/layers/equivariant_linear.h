// EquivariantLinear: y = x W (+ b) on complex channels typed by rotation order, mixing only
// channels of equal order (SPEC.md section 6): W[c, o] = 0 unless order(c) = order(o), and the
// bias only on order-0 outputs. So y transforms like the outputs' orders whenever x transforms
// like the inputs'. Every output order must occur among the inputs (otherwise that output
// would be identically 0): a mismatch is an error at construction.
//
// Stored as one [C_in, C_out] complex weight whose entries between different orders are held
// at zero by a constant mask (one GEMM per forward; the masked entries get zero gradient).
// Initialised like ComplexLinear, with fan_in = the number of inputs of the output's order.
#pragma once

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/framework/init.h"

namespace cvgnn::nn {

// 1 on the channels of order 0, 0 elsewhere: the mask that keeps a bias on order 0 only.
template <class R>
core::Tensor<std::complex<R>> order_zero_mask(const graph::RotationOrders& orders);

template <class R>
class EquivariantLinear : public GraphLayer<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  EquivariantLinear(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
                    bool bias = false, ComplexInit init = ComplexInit::He);
  core::Variable<C> forward(const core::Variable<C>& x) const;  // [N, C_in] -> [N, C_out]
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  int64_t in_channels() const override { return in_.dim(); }
  int64_t out_channels() const override { return out_.dim(); }
  bool uses_neighbours() const override { return false; }
  const graph::RotationOrders& in_orders() const { return in_; }
  const graph::RotationOrders& out_orders() const { return out_; }

  core::Variable<C> weight;  // [C_in, C_out], zero between different orders
  core::Variable<C> bias;    // [C_out], zero on orders != 0 (undefined without bias)

 private:
  graph::RotationOrders in_, out_;
  core::Variable<C> mask_;       // 1 where orders match (undefined when all do)
  core::Variable<C> bias_mask_;  // 1 on order-0 outputs (undefined when all are order 0)
};

extern template class EquivariantLinear<float>;
extern template class EquivariantLinear<double>;

}  // namespace cvgnn::nn
