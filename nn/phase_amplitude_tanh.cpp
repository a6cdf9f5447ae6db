#include "cvgnn/nn/phase_amplitude_tanh.h"

#include "cvgnn/core/fast_math.h"

#include <algorithm>
#include <cmath>
#include <memory>

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

// y = u t s with t = tanh(r + b), r = |c|, s = c / r (sigma(0) = 0), in one pass over the
// interleaved storage; with keep_amplitude, t is stored for backward.
template <bool keep_amplitude, class R>
void forward_kernel(int64_t n, int64_t channels, const R* __restrict xs, const R* __restrict b,
                    const R* __restrict u, R* __restrict amplitude, R* __restrict ys) {
  for (int64_t i = 0; i < n; ++i) {
    const int64_t row = i * channels;
    for (int64_t k = 0; k < channels; ++k) {
      const int64_t at = row + k;
      const R zr = xs[2 * at], zi = xs[2 * at + 1];
      const R r2 = zr * zr + zi * zi;
      const R r = std::sqrt(r2);
      const R t = core::detail::real_tanh(r + b[k]);
      if constexpr (keep_amplitude) amplitude[at] = t;
      const R scale = r2 > R(0) ? t / r : R(0);
      const R sr = zr * scale, si = zi * scale;
      ys[2 * at] = u[2 * k] * sr - u[2 * k + 1] * si;
      ys[2 * at + 1] = u[2 * k] * si + u[2 * k + 1] * sr;
    }
  }
}

// Backward of y = u t(|c| + b) c / |c| for one [n, channels] block, written for the vectoriser:
// restrict pointers, no branches (the r = 0 case selects 0 instead of branching), and the bias
// and phase sums accumulated in per-channel arrays that the inner loop walks contiguously.
//   dy/db = u t' s (s = c / r),  dy/dtheta = i y,
//   y = u h(r) c with h = t / r: with G = g conj(u) (the gradient reaching h(r) c),
//   d(hc)/dc = h + h' r / 2,  d(hc)/dconj(c) = h' c^2 / (2r),
//   grad_c = conj(G) h' c^2 / (2r) + G (h + h' r / 2),  h' = (t' r - t) / r^2.
// At c = 0 every term is 0 through inv_r = 0 (sigma is flat there). gc may be null.
template <class R>
void backward_kernel(int64_t n, int64_t channels, const R* __restrict xs, const R* __restrict ys,
                     const R* __restrict gs, const R* __restrict u, const R* __restrict t,
                     R* __restrict gc, R* __restrict gb, R* __restrict gt) {
  for (int64_t i = 0; i < n; ++i) {
    const int64_t row = i * channels;
    for (int64_t k = 0; k < channels; ++k) {
      const int64_t at = row + k;
      const R zr = xs[2 * at], zi = xs[2 * at + 1];
      const R gr = gs[2 * at], gi = gs[2 * at + 1];
      const R ur = u[2 * k], ui = u[2 * k + 1];
      const R r2 = zr * zr + zi * zi;
      const R r = std::sqrt(r2);
      const R inv_r = r2 > R(0) ? R(1) / r : R(0);
      const R tk = t[at], dt = R(1) - tk * tk;
      const R sr = zr * inv_r, si = zi * inv_r;
      const R wr = ur * sr - ui * si, wi = ur * si + ui * sr;  // u s
      gb[k] += dt * (gr * wr + gi * wi);                       // Re(conj(g) u t' s)
      gt[k] += gi * ys[2 * at] - gr * ys[2 * at + 1];          // Re(conj(g) i y)
    }
  }
  if (!gc) return;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t row = i * channels;
    for (int64_t k = 0; k < channels; ++k) {
      const int64_t at = row + k;
      const R zr = xs[2 * at], zi = xs[2 * at + 1];
      const R gr = gs[2 * at], gi = gs[2 * at + 1];
      const R ur = u[2 * k], ui = u[2 * k + 1];
      const R r2 = zr * zr + zi * zi;
      const R r = std::sqrt(r2);
      const R inv_r = r2 > R(0) ? R(1) / r : R(0);
      const R tk = t[at], dt = R(1) - tk * tk;
      const R Gr = gr * ur + gi * ui, Gi = gi * ur - gr * ui;
      const R h = tk * inv_r, dh = (dt * r - tk) * inv_r * inv_r;
      const R a = dh * inv_r * R(0.5), d = h + dh * r * R(0.5);
      const R qr = zr * zr - zi * zi, qi = R(2) * zr * zi;  // c^2
      gc[2 * at] = a * (Gr * qr + Gi * qi) + d * Gr;
      gc[2 * at + 1] = a * (Gr * qi - Gi * qr) + d * Gi;
    }
  }
}

}  // namespace

// The kernels below work on the interleaved (re, im) storage of the complex tensors with real
// arithmetic and without branches, so that the compiler vectorises them. |c| is computed as
// sqrt(re^2 + im^2) (no hypot overflow guard: activations are nowhere near 1e19).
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
  const R* b = bias.value().data();
  const R* th = phase.value().data();
  // u_k = exp(i theta_k), as separate real and imaginary parts.
  auto rotation = std::make_shared<std::vector<R>>(2 * channels);
  for (int64_t k = 0; k < channels; ++k) {
    (*rotation)[2 * k] = std::cos(th[k]);
    (*rotation)[2 * k + 1] = std::sin(th[k]);
  }
  const R* xs = reinterpret_cast<const R*>(x.data());
  auto out = Tensor<C>::uninitialized(x.shape());
  R* ys = reinterpret_cast<R*>(out.data());
  // t = tanh(|c| + b) is kept for backward (a Tensor, so it comes from the caching allocator).
  std::shared_ptr<Tensor<R>> amplitude;
  if (core::grad_enabled()) {
    amplitude = std::make_shared<Tensor<R>>(Tensor<R>::uninitialized(x.shape()));
    forward_kernel<true, R>(n, channels, xs, b, rotation->data(), amplitude->data(), ys);
  } else {
    forward_kernel<false, R>(n, channels, xs, b, rotation->data(), nullptr, ys);
  }
  Node<C>* pc = c.node();
  Node<R>*pb = bias.node(), *pt = phase.node();
  return core::make_result<C>(
      std::move(out),
      [pc, pb, pt, rotation, amplitude](Node<C>& self) {
        const int64_t n = pc->value.dim(0), channels = pc->value.dim(1);
        const R* xs = reinterpret_cast<const R*>(pc->value.data());
        const R* ys = reinterpret_cast<const R*>(self.value.data());
        const R* gs = reinterpret_cast<const R*>(self.grad.data());
        const R* u = rotation->data();
        const R* t = amplitude->data();
        const bool want_c = pc->requires_grad;
        auto gc = Tensor<C>::uninitialized(want_c ? pc->value.shape() : core::Shape{0});
        Tensor<R> gb(core::Shape{channels}), gt(core::Shape{channels});
        backward_kernel(n, channels, xs, ys, gs, u, t,
                        want_c ? reinterpret_cast<R*>(gc.data()) : nullptr, gb.data(), gt.data());
        if (want_c) pc->accumulate_grad(std::move(gc));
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
                                                            const Variable<float>&,
                                                            const Variable<float>&);
template Variable<std::complex<double>> phase_amplitude_tanh(const Variable<std::complex<double>>&,
                                                             const Variable<double>&,
                                                             const Variable<double>&);
template class PhaseAmplitudeTanh<float>;
template class PhaseAmplitudeTanh<double>;

}  // namespace cvgnn::nn
