#include "cvgnn/nn/norm_gate.h"

#include <cmath>
#include <memory>

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

// sigmoid with exp of a non-positive number only (no overflow for large |x|).
template <class R>
R stable_sigmoid(R x) {
  const R e = std::exp(-std::abs(x));
  return x >= R(0) ? R(1) / (R(1) + e) : e / (R(1) + e);
}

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
  for (int64_t i = 0; i < n; ++i)
    for (int64_t c = 0; c < channels; ++c) {
      const int64_t k = i * channels + c;
      const R zr = xs[2 * k], zi = xs[2 * k + 1];
      const R gate = stable_sigmoid(w[c] * std::sqrt(zr * zr + zi * zi) + b[c]);
      p[k] = gate;
      ys[2 * k] = gate * zr;
      ys[2 * k + 1] = gate * zi;
    }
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
        for (int64_t i = 0; i < n; ++i)
          for (int64_t c = 0; c < channels; ++c) {
            const int64_t k = i * channels + c;
            const R zr = xs[2 * k], zi = xs[2 * k + 1], gr = gs[2 * k], gi = gs[2 * k + 1];
            const R r2 = zr * zr + zi * zi, r = std::sqrt(r2);
            const R s = p[k] * (R(1) - p[k]), q = gr * zr + gi * zi;
            gw[c] += s * r * q;
            gb[c] += s * q;
            if (want_z) {
              const R t = r2 > R(0) ? s * w[c] * q / r : R(0);
              gzs[2 * k] = p[k] * gr + t * zr;
              gzs[2 * k + 1] = p[k] * gi + t * zi;
            }
          }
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
