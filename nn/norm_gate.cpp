#include "cvgnn/nn/norm_gate.h"

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

template <class R>
NormGate<R>::NormGate(graph::RotationOrders orders) : orders_(std::move(orders)) {
  const int64_t c = orders_.dim();
  scale = this->register_parameter("scale", core::Tensor<R>::full({c}, R(1)));
  bias = this->register_parameter("bias", core::Tensor<R>(core::Shape{c}));
}

template <class R>
core::Variable<std::complex<R>> NormGate<R>::forward(const core::Variable<C>& z) const {
  if (z.value().rank() != 2 || z.dim(1) != orders_.dim())
    throw core::Error("NormGate: expects input [N, " + std::to_string(orders_.dim()) + "], got " +
                      z.shape().to_string());
  return z * core::to_complex(core::sigmoid(core::abs(z) * scale + bias));
}

template <class R>
core::Variable<std::complex<R>> NormGate<R>::forward(const core::Variable<C>& z,
                                                     const graph::Graph& graph) const {
  this->check_input(z, graph, "NormGate");
  return forward(z);
}

template class NormGate<float>;
template class NormGate<double>;

}  // namespace cvgnn::nn
