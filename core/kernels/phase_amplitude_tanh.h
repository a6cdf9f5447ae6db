// Internal (not installed): the elementwise kernels of the phase-amplitude tanh
// (nn/layers/phase_amplitude_tanh.cpp), y = exp(i theta) tanh(|c| + b) c / |c| per channel, and
// its backward. They work on the interleaved (re, im) storage of the complex tensors with real
// arithmetic and without branches, so that the compiler vectorises them. |c| is computed as
// sqrt(re^2 + im^2) (no hypot overflow guard: activations are nowhere near 1e19). Every element's
// arithmetic is the same in every layout (kernels::reference::phase_amplitude_tanh).
//
// Each complex product is written with additions only, x + (-y) z for x - y z (the same bits),
// the negated factor read from memory: GCC 12 vectorises a pair of lanes x - y z, x' + y' z' as
// a multiply-add-subtract, fused even under -ffp-contract=off, and then a lane's bits would
// depend on whether its loop was vectorised.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/kernels/simd.h"

namespace cvgnn::core::kernels {
CVGNN_KERNELS_BEGIN
namespace phase_amplitude_tanh {

// The per-channel parameters repeated over a block of whole rows at least 64 elements long, so
// that the kernels below run one long contiguous inner loop (which vectorises with full-width
// vectors) instead of a loop of `channels` iterations per row (8 for the paper's 2 x 8 model).
template <class R>
struct ChannelPattern {
  int64_t period;  // elements per block: a multiple of channels, >= 64
  // Bias, u = exp(i theta) and -Im u at each position of a block.
  std::vector<R> b, ur, ui, minus_ui;
  ChannelPattern(int64_t channels, const R* bias, const R* theta)
      : period(channels * ((64 + channels - 1) / channels)),
        b(period),
        ur(period),
        ui(period),
        minus_ui(period) {
    for (int64_t j = 0; j < period; ++j) {
      const int64_t k = j % channels;
      b[j] = bias[k];
      ur[j] = std::cos(theta[k]);
      ui[j] = std::sin(theta[k]);
      minus_ui[j] = -ui[j];
    }
  }
};

// Elements per stage of the kernels below. Each element's arithmetic is one long chain of
// dependent operations (sqrt, tanh's two polynomials, two divisions), and in one loop over the
// whole computation the out-of-order core holds only about two vectors' chains at a time. Split
// into stages over kStage elements (|c| for all, then tanh for all, ...) each loop runs
// kStage / lanes independent short chains side by side, which the core overlaps, with every
// element's operations, and so its bits, unchanged.
constexpr int64_t kStage = 64;

// y = u t s with t = tanh(r + b), r = |c|, s = c / r (sigma(0) = 0), on n <= kStage elements
// of interleaved storage (b, ur, ui: their pattern positions); with keep_amplitude, t is stored.
template <bool keep_amplitude, class R>
inline void forward_stage(int64_t n, const R* __restrict b, const R* __restrict ur,
                          const R* __restrict ui, const R* __restrict minus_ui,
                          const R* __restrict x, R* __restrict amplitude, R* __restrict y) {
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
    y[2 * j] = ur[j] * sr + minus_ui[j] * si;
    y[2 * j + 1] = ur[j] * si + ui[j] * sr;
  }
}

// forward_stage over m elements (starting at a row), in whole stages (a constant trip count: no
// remainder loops) where the pattern allows; amplitude is used with keep_amplitude only.
template <bool keep_amplitude, class R>
void forward(int64_t m, const ChannelPattern<R>& p, const R* __restrict xs, R* __restrict amplitude,
             R* __restrict ys) {
  for (int64_t start = 0; start < m; start += p.period) {
    const int64_t len = std::min(p.period, m - start);
    for (int64_t at = 0; at < len; at += kStage) {
      const int64_t n = std::min(kStage, len - at);
      R* kept = keep_amplitude ? amplitude + start + at : nullptr;
      const R *b = p.b.data() + at, *ur = p.ur.data() + at, *ui = p.ui.data() + at;
      const R* minus_ui = p.minus_ui.data() + at;
      const R* x = xs + 2 * (start + at);
      R* y = ys + 2 * (start + at);
      if (n == kStage)
        forward_stage<keep_amplitude, R>(kStage, b, ur, ui, minus_ui, x, kept, y);
      else
        forward_stage<keep_amplitude, R>(n, b, ur, ui, minus_ui, x, kept, y);
    }
  }
}

// Backward of y = u t(|c| + b) c / |c| on n <= kStage elements, written for the vectoriser:
// restrict pointers, no branches (the r = 0 case selects 0 instead of branching), and the bias and
// phase sums accumulated per pattern position (gb, gt; folded to channels by the caller). With
// h = t / r, s = c / r, t' = 1 - t^2, G = conj(u) g (the gradient reaching h(r) c) and
// conj(G) c = P + iQ (and Q' = -Q, formed as its own difference):
//   dy/db = u t' s:      Re(conj(g) u t' s) = t' P / r,
//   dy/dtheta = i y:     Re(conj(g) i y) = Re(i h conj(G) c) = -h Q,
//   y = u h(r) c:        d(hc)/dc = h + h' r / 2 = (h + t') / 2 =: d,
//                        d(hc)/dconj(c) = h' c^2 / (2r) = a c^2, a = (t' - h) / (2 r^2)
//                        (h' = (t' r - t) / r^2 = (t' - h) / r),
//   grad_c = conj(G) a c^2 + G d,  conj(G) c^2 = (P + iQ) c = (P zr + Q' zi) + i (P zi + Q zr).
// At c = 0 every term is 0 (1 / r, and d, select 0: sigma is flat there). Without want_c, gc is
// unused. Stage 1 (sqrt and division) runs apart from the rest, as in forward_stage.
template <bool want_c, class R>
inline void backward_stage(int64_t n, const R* __restrict ur, const R* __restrict ui,
                           const R* __restrict minus_ui, const R* __restrict x,
                           const R* __restrict g, const R* __restrict tb, R* __restrict gc,
                           R* __restrict gb, R* __restrict gt) {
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
    const R Gr = gr * ur[j] + gi * ui[j], Gi = gi * ur[j] + gr * minus_ui[j];
    const R P = Gr * zr + Gi * zi, Q = Gr * zi - Gi * zr;
    gb[j] += dt * (P * inv_r);
    gt[j] -= h * Q;
    if constexpr (want_c) {
      const R minus_q = Gi * zr - Gr * zi;
      const R d = inv_r > R(0) ? R(0.5) * (h + dt) : R(0);
      const R a = R(0.5) * (dt - h) * (inv_r * inv_r);
      gc[2 * j] = a * (P * zr + minus_q * zi) + d * Gr;
      gc[2 * j + 1] = a * (P * zi + Q * zr) + d * Gi;
    }
  }
}

// backward_stage over m elements (starting at a row), in whole stages where the pattern allows
// (as forward): gb[j] and gt[j] (j < period) gain the sums of the elements at pattern position
// j, in element order; t: the forward's kept amplitude.
template <bool want_c, class R>
void backward(int64_t m, const ChannelPattern<R>& p, const R* __restrict xs, const R* __restrict gs,
              const R* __restrict t, R* __restrict gc, R* __restrict gb, R* __restrict gt) {
  for (int64_t start = 0; start < m; start += p.period) {
    const int64_t len = std::min(p.period, m - start);
    for (int64_t at = 0; at < len; at += kStage) {
      const int64_t n = std::min(kStage, len - at);
      const R *ur = p.ur.data() + at, *ui = p.ui.data() + at, *mi = p.minus_ui.data() + at;
      const R *x = xs + 2 * (start + at), *g = gs + 2 * (start + at), *tb = t + start + at;
      R* gc_at = want_c ? gc + 2 * (start + at) : nullptr;
      if (n == kStage)
        backward_stage<want_c, R>(kStage, ur, ui, mi, x, g, tb, gc_at, gb + at, gt + at);
      else
        backward_stage<want_c, R>(n, ur, ui, mi, x, g, tb, gc_at, gb + at, gt + at);
    }
  }
}

}  // namespace phase_amplitude_tanh
CVGNN_KERNELS_END
}  // namespace cvgnn::core::kernels
