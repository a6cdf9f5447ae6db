#include "cvgnn/nn/layers/norm_gate.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "cvgnn/core/kernels/norm_gate.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

namespace kernel = core::kernels::norm_gate;

// y = p z with p = sigmoid(w |z| + b), fused into one pass over the interleaved (re, im) storage
// (one node instead of abs, mul, add, sigmoid, to_complex and mul; |z| = sqrt(re^2 + im^2),
// without hypot's overflow guard: features are nowhere near 1e19). The gates p are kept for
// backward.
template <class R>
Variable<std::complex<R>> norm_gate(const Variable<std::complex<R>>& z, const Variable<R>& scale,
                                    const Variable<R>& bias) {
  using C = std::complex<R>;
  const Tensor<C>& x = z.value();
  const int64_t n = x.dim(0), channels = x.dim(1);
  const R* w = scale.value().data();
  const R* b = bias.value().data();
  const R* xs = reinterpret_cast<const R*>(x.data());
  auto out = Tensor<C>::uninitialized(x.shape());
  R* ys = reinterpret_cast<R*>(out.data());
  auto gates = std::make_shared<Tensor<R>>(Tensor<R>::uninitialized(x.shape()));
  R* p = gates->data();
  kernel::gate_rows(xs, w, b, p, ys, n, channels);
  Node<C>* pz = z.node();
  Node<R>*pw = scale.node(), *pb = bias.node();
  // With g = dL/dy (PyTorch's convention), r = |z|, s = p (1 - p) and q = Re(conj(g) z):
  //   dL/dw_c = sum_i s r q,   dL/db_c = sum_i s q,   grad_z = p g + (s w / r) q z
  // (the last term -> 0 as z -> 0, since q = O(r)).
  return core::make_result<C>(
      std::move(out),
      [pz, pw, pb, gates](Node<C>& self) {
        const int64_t n = pz->value.dim(0), channels = pz->value.dim(1);
        const R* xs = reinterpret_cast<const R*>(pz->value.data());
        const R* gs = reinterpret_cast<const R*>(self.grad.data());
        const R* p = gates->data();
        const R* w = pw->value.data();
        const bool want_z = pz->requires_grad;
        auto gz = Tensor<C>::uninitialized(want_z ? pz->value.shape() : core::Shape{0});
        R* gzs = reinterpret_cast<R*>(gz.data());
        Tensor<R> gw(core::Shape{channels}), gb(core::Shape{channels});
        if (want_z)
          kernel::gate_rows_backward<true>(xs, gs, p, w, gzs, gw.data(), gb.data(), n, channels);
        else
          kernel::gate_rows_backward<false>(xs, gs, p, w, gzs, gw.data(), gb.data(), n, channels);
        if (want_z) pz->accumulate_grad(std::move(gz));
        core::send_grad(pw, std::move(gw));
        core::send_grad(pb, std::move(gb));
      },
      z, scale, bias);
}

}  // namespace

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
  return norm_gate(z, scale, bias);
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
