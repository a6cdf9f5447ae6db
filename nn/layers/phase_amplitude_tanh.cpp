#include "cvgnn/nn/layers/phase_amplitude_tanh.h"

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/thread_pool.h"

#include <algorithm>
#include <cmath>
#include <memory>

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

// The kernels below work on the interleaved (re, im) storage of the complex tensors with real
// arithmetic and without branches, so that the compiler vectorises them. |c| is computed as
// sqrt(re^2 + im^2) (no hypot overflow guard: activations are nowhere near 1e19).

// The per-channel parameters repeated over a block of whole rows at least 64 elements long, so
// that the kernels below run one long contiguous inner loop (which vectorises with full-width
// vectors) instead of a loop of `channels` iterations per row (8 for the paper's 2 x 8 model).
template <class R>
struct ChannelPattern {
  int64_t period;            // elements per block: a multiple of channels, >= 64
  std::vector<R> b, ur, ui;  // bias and u = exp(i theta) at each position of a block
  ChannelPattern(int64_t channels, const R* bias, const R* theta)
      : period(channels * ((64 + channels - 1) / channels)), b(period), ur(period), ui(period) {
    for (int64_t j = 0; j < period; ++j) {
      const int64_t k = j % channels;
      b[j] = bias[k];
      ur[j] = std::cos(theta[k]);
      ui[j] = std::sin(theta[k]);
    }
  }
};

// Elements per stage of the kernels below. Each element's arithmetic is one long chain of
// dependent operations (sqrt, tanh's two polynomials, two divisions: ~100 cycles of latency), and
// in one loop over the whole computation the out-of-order core holds only about two vectors'
// chains at a time. Split into stages over kStage elements (|c| for all, then tanh for all, ...)
// each loop runs kStage / lanes independent short chains side by side, which the core overlaps,
// with every element's operations, and so its bits, unchanged.
constexpr int64_t kStage = 64;

// y = u t s with t = tanh(r + b), r = |c|, s = c / r (sigma(0) = 0), on n <= kStage elements
// of interleaved storage (b, ur, ui: their pattern positions); with keep_amplitude, t is stored.
template <bool keep_amplitude, class R>
inline void forward_stage(int64_t n, const R* __restrict b, const R* __restrict ur,
                          const R* __restrict ui, const R* __restrict x, R* __restrict amplitude,
                          R* __restrict y) {
  alignas(64) R r2_at[kStage], r_at[kStage], t_at[kStage];
  for (int64_t j = 0; j < n; ++j) {
    const R zr = x[2 * j], zi = x[2 * j + 1];
    r2_at[j] = zr * zr + zi * zi;
    r_at[j] = std::sqrt(r2_at[j]);
  }
  for (int64_t j = 0; j < n; ++j) t_at[j] = core::detail::real_tanh(r_at[j] + b[j]);
  if constexpr (keep_amplitude) std::copy(t_at, t_at + n, amplitude);
  for (int64_t j = 0; j < n; ++j) {
    const R zr = x[2 * j], zi = x[2 * j + 1];
    const R scale = r2_at[j] > R(0) ? t_at[j] / r_at[j] : R(0);
    const R sr = zr * scale, si = zi * scale;
    y[2 * j] = ur[j] * sr - ui[j] * si;
    y[2 * j + 1] = ur[j] * si + ui[j] * sr;
  }
}

// forward_stage over m elements, in whole stages (a constant trip count: no remainder loops)
// where the pattern allows.
template <bool keep_amplitude, class R>
void forward_kernel(int64_t m, const ChannelPattern<R>& p, const R* __restrict xs,
                    R* __restrict amplitude, R* __restrict ys) {
  for (int64_t start = 0; start < m; start += p.period) {
    const int64_t len = std::min(p.period, m - start);
    for (int64_t at = 0; at < len; at += kStage) {
      const int64_t n = std::min(kStage, len - at);
      R* kept = keep_amplitude ? amplitude + start + at : nullptr;
      const R *b = p.b.data() + at, *ur = p.ur.data() + at, *ui = p.ui.data() + at;
      const R* x = xs + 2 * (start + at);
      R* y = ys + 2 * (start + at);
      if (n == kStage)
        forward_stage<keep_amplitude, R>(kStage, b, ur, ui, x, kept, y);
      else
        forward_stage<keep_amplitude, R>(n, b, ur, ui, x, kept, y);
    }
  }
}

// Backward of y = u t(|c| + b) c / |c| on n <= kStage elements, written for the vectoriser:
// restrict pointers, no branches (the r = 0 case selects 0 instead of branching), and the bias and
// phase sums accumulated per pattern position (gb, gt; folded to channels by the caller). With
// h = t / r, s = c / r, t' = 1 - t^2, G = conj(u) g (the gradient reaching h(r) c) and
// conj(G) c = P + iQ:
//   dy/db = u t' s:      Re(conj(g) u t' s) = t' P / r,
//   dy/dtheta = i y:     Re(conj(g) i y) = Re(i h conj(G) c) = -h Q,
//   y = u h(r) c:        d(hc)/dc = h + h' r / 2 = (h + t') / 2 =: d,
//                        d(hc)/dconj(c) = h' c^2 / (2r) = a c^2, a = (t' - h) / (2 r^2)
//                        (h' = (t' r - t) / r^2 = (t' - h) / r),
//   grad_c = conj(G) a c^2 + G d,  conj(G) c^2 = (P + iQ) c.
// At c = 0 every term is 0 (1 / r, and d, select 0: sigma is flat there). Without want_c, gc is
// unused. Stage 1 (sqrt and division) runs apart from the rest, as in forward_stage.
template <bool want_c, class R>
inline void backward_stage(int64_t n, const R* __restrict ur, const R* __restrict ui,
                           const R* __restrict x, const R* __restrict g, const R* __restrict tb,
                           R* __restrict gc, R* __restrict gb, R* __restrict gt) {
  alignas(64) R inv_r_at[kStage];
  for (int64_t j = 0; j < n; ++j) {
    const R zr = x[2 * j], zi = x[2 * j + 1];
    const R r2 = zr * zr + zi * zi;
    inv_r_at[j] = r2 > R(0) ? R(1) / std::sqrt(r2) : R(0);
  }
  for (int64_t j = 0; j < n; ++j) {
    const R zr = x[2 * j], zi = x[2 * j + 1];
    const R gr = g[2 * j], gi = g[2 * j + 1];
    const R inv_r = inv_r_at[j], tk = tb[j];
    const R dt = R(1) - tk * tk, h = tk * inv_r;
    const R Gr = gr * ur[j] + gi * ui[j], Gi = gi * ur[j] - gr * ui[j];
    const R P = Gr * zr + Gi * zi, Q = Gr * zi - Gi * zr;
    gb[j] += dt * (P * inv_r);
    gt[j] -= h * Q;
    if constexpr (want_c) {
      const R d = inv_r > R(0) ? R(0.5) * (h + dt) : R(0);
      const R a = R(0.5) * (dt - h) * (inv_r * inv_r);
      gc[2 * j] = a * (P * zr - Q * zi) + d * Gr;
      gc[2 * j + 1] = a * (P * zi + Q * zr) + d * Gi;
    }
  }
}

// backward_stage over m elements, in whole stages where the pattern allows (as forward_kernel).
template <bool want_c, class R>
void backward_kernel(int64_t m, const ChannelPattern<R>& p, const R* __restrict xs,
                     const R* __restrict gs, const R* __restrict t, R* __restrict gc,
                     R* __restrict gb, R* __restrict gt) {
  for (int64_t start = 0; start < m; start += p.period) {
    const int64_t len = std::min(p.period, m - start);
    for (int64_t at = 0; at < len; at += kStage) {
      const int64_t n = std::min(kStage, len - at);
      const R *ur = p.ur.data() + at, *ui = p.ui.data() + at;
      const R *x = xs + 2 * (start + at), *g = gs + 2 * (start + at), *tb = t + start + at;
      R* gc_at = want_c ? gc + 2 * (start + at) : nullptr;
      if (n == kStage)
        backward_stage<want_c, R>(kStage, ur, ui, x, g, tb, gc_at, gb + at, gt + at);
      else
        backward_stage<want_c, R>(n, ur, ui, x, g, tb, gc_at, gb + at, gt + at);
    }
  }
}

// Elements per parallel block: a whole number of pattern periods, about 32k elements (complex
// values), fixed by the pattern alone so the split does not depend on the thread count.
template <class R>
int64_t block_elements(const ChannelPattern<R>& p) {
  const int64_t target = int64_t(1) << 15;
  return p.period * ((target + p.period - 1) / p.period);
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
  // No channels: nothing to act on and no gradient to send (the channel pattern below would
  // divide by the channel count).
  if (channels == 0)
    return core::make_result<C>(
        Tensor<C>(x.shape()), [](Node<C>&) {}, c, bias, phase);
  const R* b = bias.value().data();
  const R* th = phase.value().data();
  auto pattern = std::make_shared<const ChannelPattern<R>>(channels, b, th);
  const R* xs = reinterpret_cast<const R*>(x.data());
  auto out = Tensor<C>::uninitialized(x.shape());
  R* ys = reinterpret_cast<R*>(out.data());
  // t = tanh(|c| + b) is kept for backward (a Tensor, so it comes from the caching allocator).
  std::shared_ptr<Tensor<R>> amplitude;
  const bool keep = core::grad_enabled();
  if (keep) amplitude = std::make_shared<Tensor<R>>(Tensor<R>::uninitialized(x.shape()));
  core::parallel_for(n * channels, block_elements(*pattern), [&](int64_t begin, int64_t end) {
    if (keep)
      forward_kernel<true, R>(end - begin, *pattern, xs + 2 * begin, amplitude->data() + begin,
                              ys + 2 * begin);
    else
      forward_kernel<false, R>(end - begin, *pattern, xs + 2 * begin, nullptr, ys + 2 * begin);
  });
  Node<C>* pc = c.node();
  Node<R>*pb = bias.node(), *pt = phase.node();
  return core::make_result<C>(
      std::move(out),
      [pc, pb, pt, pattern, amplitude](Node<C>& self) {
        const int64_t m = pc->value.numel(), channels = pc->value.dim(1);
        const R* xs = reinterpret_cast<const R*>(pc->value.data());
        const R* gs = reinterpret_cast<const R*>(self.grad.data());
        const bool want_c = pc->requires_grad;
        auto gc = Tensor<C>::uninitialized(want_c ? pc->value.shape() : core::Shape{0});
        // Per block, the bias and phase gradients by position in the pattern; the blocks' sums
        // are added in block order. Each block's sums start on a cache line of their own
        // (64-byte aligned tensors, rows padded to whole lines): blocks next to each other run
        // at the same time on two threads, and a line shared by their sums would move between
        // the cores on every pass over the pattern.
        const int64_t grain = block_elements(*pattern), period = pattern->period;
        constexpr int64_t kLine = 64 / sizeof(R);
        const int64_t blocks = core::block_count(m, grain);
        const int64_t stride = (period + kLine - 1) / kLine * kLine;
        Tensor<R> gb_at(core::Shape{blocks, stride}), gt_at(core::Shape{blocks, stride});
        core::parallel_for_blocks(m, grain, [&](int64_t b, int64_t begin, int64_t end) {
          R* gb_b = gb_at.data() + b * stride;
          R* gt_b = gt_at.data() + b * stride;
          const R* t = amplitude->data() + begin;
          if (want_c)
            backward_kernel<true, R>(end - begin, *pattern, xs + 2 * begin, gs + 2 * begin, t,
                                     reinterpret_cast<R*>(gc.data()) + 2 * begin, gb_b, gt_b);
          else
            backward_kernel<false, R>(end - begin, *pattern, xs + 2 * begin, gs + 2 * begin, t,
                                      nullptr, gb_b, gt_b);
        });
        Tensor<R> gb(core::Shape{channels}), gt(core::Shape{channels});
        for (int64_t b = 0; b < blocks; ++b)
          for (int64_t j = 0; j < period; ++j) {
            gb[j % channels] += gb_at[b * stride + j];
            gt[j % channels] += gt_at[b * stride + j];
          }
        if (want_c) pc->accumulate_grad(std::move(gc));
        core::send_grad(pb, std::move(gb));
        core::send_grad(pt, std::move(gt));
      },
      c, bias, phase);
}

template <class R>
core::RowMap<std::complex<R>> phase_amplitude_tanh_map(const Variable<R>& bias,
                                                       const Variable<R>& phase) {
  using C = std::complex<R>;
  if (bias.value().rank() != 1 || phase.shape() != bias.shape())
    throw core::Error("phase_amplitude_tanh_map: bias and phase must be [C], got " +
                      bias.shape().to_string() + " and " + phase.shape().to_string());
  const int64_t channels = bias.numel();
  if (channels == 0) return [](const C*, C*, int64_t) {};
  // The pattern holds copies of b and exp(i theta): the map keeps the values of now.
  auto pattern = std::make_shared<const ChannelPattern<R>>(channels, bias.value().data(),
                                                           phase.value().data());
  return [pattern, channels](const C* in, C* out, int64_t rows) {
    forward_kernel<false, R>(rows * channels, *pattern, reinterpret_cast<const R*>(in), nullptr,
                             reinterpret_cast<R*>(out));
  };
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
template core::RowMap<std::complex<float>> phase_amplitude_tanh_map(const Variable<float>&,
                                                                    const Variable<float>&);
template core::RowMap<std::complex<double>> phase_amplitude_tanh_map(const Variable<double>&,
                                                                     const Variable<double>&);
template class PhaseAmplitudeTanh<float>;
template class PhaseAmplitudeTanh<double>;

}  // namespace cvgnn::nn
