#include "cvgnn/nn/phase_amplitude_tanh.h"

#include <cmath>

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {
// |z| without hypot's overflow guard: activations are far from the range where x^2 overflows,
// and hypot costs more than the rest of the op.
template <class R>
R modulus(std::complex<R> z) {
  return std::sqrt(z.real() * z.real() + z.imag() * z.imag());
}
}  // namespace

template <class R>
Variable<std::complex<R>> phase_amplitude_tanh(const Variable<std::complex<R>>& c,
                                               const Variable<R>& bias, const Variable<R>& phase) {
  using C = std::complex<R>;
  const Tensor<C>& x = c.value();
  if (x.rank() != 2 || bias.shape() != core::Shape{x.dim(1)} || phase.shape() != bias.shape())
    throw core::Error("phase_amplitude_tanh: input of shape " + x.shape().to_string() +
                      " needs bias and phase of shape [" +
                      (x.rank() == 2 ? std::to_string(x.dim(1)) : std::string("C")) + "], got " +
                      bias.shape().to_string() + " and " + phase.shape().to_string());
  const int64_t n = x.dim(0), channels = x.dim(1);
  const Tensor<R>&b = bias.value(), &th = phase.value();
  std::vector<C> rotation(channels);
  for (int64_t k = 0; k < channels; ++k) rotation[k] = std::polar(R(1), th[k]);
  Tensor<C> out(x.shape());
  // t = tanh(|c| + b) is kept for backward: tanh dominates the cost of this op.
  auto amplitude = std::make_shared<std::vector<R>>(x.numel());
  for (int64_t i = 0; i < n; ++i)
    for (int64_t k = 0; k < channels; ++k) {
      const int64_t at = i * channels + k;
      const C z = x[at];
      const R r = modulus(z);
      const R t = std::tanh(r + b[k]);
      (*amplitude)[at] = t;
      out[at] = r == 0 ? C(0) : rotation[k] * (t / r) * z;
    }
  Node<C>* pc = c.node();
  Node<R>*pb = bias.node(), *pt = phase.node();
  return core::make_result<C>(
      std::move(out),
      [pc, pb, pt, rotation = std::move(rotation), amplitude](Node<C>& self) {
        const Tensor<C>&g = self.grad, &x = pc->value, &y = self.value;
        const int64_t n = x.dim(0), channels = x.dim(1);
        Tensor<C> gc(pc->requires_grad ? x.shape() : core::Shape{0});
        Tensor<R> gb(core::Shape{channels}), gt(core::Shape{channels});
        for (int64_t i = 0; i < n; ++i)
          for (int64_t k = 0; k < channels; ++k) {
            const int64_t at = i * channels + k;
            const C z = x[at];
            const R r = modulus(z);
            if (r == 0) continue;  // sigma is flat (defined 0) at c = 0
            const R t = (*amplitude)[at], dt = R(1) - t * t;
            const C s = z / r;
            // y = u t(r + b) s with u = exp(i theta): dy/db = u t' s, dy/dtheta = i y.
            gb[k] += std::real(std::conj(g[at]) * rotation[k] * dt * s);
            gt[k] += std::real(std::conj(g[at]) * C(0, 1) * y[at]);
            if (pc->requires_grad) {
              // y = u h(r) z with h = t / r. With G = g conj(u) (the gradient reaching h(r) z):
              //   d(hz)/dz = h + h' r / 2,  d(hz)/dconj(z) = h' z^2 / (2r),
              //   grad_z = conj(G) h' z^2 / (2r) + G (h + h' r / 2),  h' = (t' r - t) / r^2.
              const C G = g[at] * std::conj(rotation[k]);
              const R h = t / r, dh = (dt * r - t) / (r * r);
              gc[at] = std::conj(G) * dh * z * z / (R(2) * r) + G * (h + dh * r / R(2));
            }
          }
        if (pc->requires_grad) pc->accumulate_grad(std::move(gc));
        core::send_grad(pb, std::move(gb));
        core::send_grad(pt, std::move(gt));
      },
      c, bias, phase);
}

template <class R>
PhaseAmplitudeTanh<R>::PhaseAmplitudeTanh(int64_t channels) {
  if (channels <= 0) throw core::Error("PhaseAmplitudeTanh: channels must be positive");
  bias = this->register_parameter("bias", Tensor<R>::zeros({channels}));
  phase = this->register_parameter("phase", Tensor<R>::zeros({channels}));
}

template Variable<std::complex<float>> phase_amplitude_tanh(const Variable<std::complex<float>>&,
                                                            const Variable<float>&, const Variable<float>&);
template Variable<std::complex<double>> phase_amplitude_tanh(const Variable<std::complex<double>>&,
                                                             const Variable<double>&, const Variable<double>&);
template class PhaseAmplitudeTanh<float>;
template class PhaseAmplitudeTanh<double>;

}  // namespace cvgnn::nn
