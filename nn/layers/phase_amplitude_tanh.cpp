#include "cvgnn/nn/layers/phase_amplitude_tanh.h"

#include "cvgnn/core/kernels/phase_amplitude_tanh.h"
#include "cvgnn/core/thread_pool.h"

#include <algorithm>
#include <cmath>
#include <memory>

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

namespace kernel = core::kernels::phase_amplitude_tanh;
using kernel::ChannelPattern;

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
      kernel::forward<true, R>(end - begin, *pattern, xs + 2 * begin, amplitude->data() + begin,
                               ys + 2 * begin);
    else
      kernel::forward<false, R>(end - begin, *pattern, xs + 2 * begin, nullptr, ys + 2 * begin);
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
            kernel::backward<true, R>(end - begin, *pattern, xs + 2 * begin, gs + 2 * begin, t,
                                      reinterpret_cast<R*>(gc.data()) + 2 * begin, gb_b, gt_b);
          else
            kernel::backward<false, R>(end - begin, *pattern, xs + 2 * begin, gs + 2 * begin, t,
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
    kernel::forward<false, R>(rows * channels, *pattern, reinterpret_cast<const R*>(in), nullptr,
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
