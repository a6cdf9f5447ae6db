#include "cvgnn/nn/layers/equivariant_linear.h"

#include <map>

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

template <class R>
core::Tensor<std::complex<R>> order_zero_mask(const graph::RotationOrders& orders) {
  const std::vector<int> k = orders.channel_orders();
  core::Tensor<std::complex<R>> mask(core::Shape{orders.dim()});
  for (int64_t c = 0; c < orders.dim(); ++c)
    if (k[c] == 0) mask[c] = std::complex<R>(1);
  return mask;
}

template <class R>
EquivariantLinear<R>::EquivariantLinear(graph::RotationOrders in, graph::RotationOrders out,
                                        core::Generator& gen, bool with_bias, ComplexInit init)
    : in_(std::move(in)), out_(std::move(out)) {
  const std::vector<int> ki = in_.channel_orders(), ko = out_.channel_orders();
  std::map<int, int64_t> fan_in;
  for (int k : ki) ++fan_in[k];
  for (int k : ko)
    if (!fan_in.count(k))
      throw core::Error("EquivariantLinear: output order " + std::to_string(k) +
                        " has no input channel of that order (in " + in_.to_string() + ", out " +
                        out_.to_string() + ")");
  const int64_t ci = in_.dim(), co = out_.dim();
  core::Tensor<C> w(core::Shape{ci, co}), m(core::Shape{ci, co});
  bool masked = false;
  for (int64_t o = 0; o < co; ++o) {
    // One column at a time with the fan-in of its order.
    const core::Tensor<C> column = complex_weight<R>(fan_in[ko[o]], 1, init, gen);
    int64_t next = 0;
    for (int64_t c = 0; c < ci; ++c) {
      if (ki[c] == ko[o]) {
        w[c * co + o] = column[next++];
        m[c * co + o] = C(1);
      } else {
        masked = true;
      }
    }
  }
  weight = this->register_parameter("weight", std::move(w));
  if (masked) mask_ = core::Variable<C>(std::move(m));
  if (with_bias) {
    bias = this->register_parameter("bias", core::Tensor<C>(core::Shape{co}));
    if (!out_.is_invariant()) bias_mask_ = core::Variable<C>(order_zero_mask<R>(out_));
  }
}

template <class R>
core::Variable<std::complex<R>> EquivariantLinear<R>::forward(const core::Variable<C>& x) const {
  if (x.value().rank() != 2 || x.dim(1) != in_.dim())
    throw core::Error("EquivariantLinear: expects input [N, " + std::to_string(in_.dim()) +
                      "] (orders " + in_.to_string() + "), got " + x.shape().to_string());
  core::Variable<C> y = core::matmul(x, mask_.defined() ? weight * mask_ : weight);
  if (bias.defined()) y = y + (bias_mask_.defined() ? bias * bias_mask_ : bias);
  return y;
}

template <class R>
core::Variable<std::complex<R>> EquivariantLinear<R>::forward(const core::Variable<C>& x,
                                                              const graph::Graph& graph) const {
  this->check_input(x, graph, "EquivariantLinear");
  return forward(x);
}

template core::Tensor<std::complex<float>> order_zero_mask<float>(const graph::RotationOrders&);
template core::Tensor<std::complex<double>> order_zero_mask<double>(const graph::RotationOrders&);
template class EquivariantLinear<float>;
template class EquivariantLinear<double>;

}  // namespace cvgnn::nn
