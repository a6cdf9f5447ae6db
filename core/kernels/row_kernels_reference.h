// Internal (not installed): the scalar reference of the row-local kernels of core/kernels/ (the
// row-invariant product, the attention logits per head, the phase-amplitude tanh and the norm
// gate). The same arithmetic in the same order, one real at a time and without vector types or
// layouts, so the kernels owe it their bits at every layout and width
// (tests/kernels/row_kernels_sweep.cpp). Where a kernel promises an order of summation (partial
// sums per pattern position, four interleaved copies), the reference sums in that order. Compiled
// without contraction, as the kernels are.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/fast_math.h"

namespace cvgnn::core::kernels::reference {

// ---- the row-invariant product (row_invariant_product_kernels.h) ----------------------------

// One term x w: x [rows, depth] (leading dimension ldx), w [depth, cols] row-major.
template <class T>
struct ProductTerm {
  const T* x;
  int64_t ldx;
  const T* w;
  int64_t depth;
};

// out[i, j] (i < rows, j < cols, leading dimension ldo) = the sum over the terms in order and
// over k in order, from zero, of x[i, k] w[k, j]: a multiply, then an add; for complex
// x = a + i b and w = u + i v, re <- (re + a u) + b (-v), im <- (im + a v) + b u.
template <class T>
void row_invariant_product(T* out, int64_t ldo, int64_t rows, int64_t cols,
                           const std::vector<ProductTerm<T>>& terms) {
  using R = real_t<T>;
  for (int64_t i = 0; i < rows; ++i)
    for (int64_t j = 0; j < cols; ++j) {
      R re = 0, im = 0;
      for (const ProductTerm<T>& t : terms)
        for (int64_t k = 0; k < t.depth; ++k) {
          const T x = t.x[i * t.ldx + k], w = t.w[k * cols + j];
          if constexpr (is_complex_v<T>) {
            const R a = x.real(), b = x.imag(), u = w.real(), v = w.imag();
            re = re + a * u;
            re = re + b * -v;
            im = im + a * v;
            im = im + b * u;
          } else {
            re = re + x * w;
          }
        }
      if constexpr (is_complex_v<T>)
        out[i * ldo + j] = T(re, im);
      else
        out[i * ldo + j] = re;
    }
}

// out[k, j] (k < depth, j < cols, leading dimension ldo) += s, s the sum over r < rows in order,
// from zero, of conj(x[r, k]) g[r, j] (x [rows, depth], g [rows, cols]); for complex x = a + i b
// and g = u + i v, re <- (re + a u) + b v, im <- (im + a v) + b (-u).
template <class T>
void add_adjoint_product(T* out, int64_t ldo, const T* x, int64_t ldx, int64_t depth, const T* g,
                         int64_t ldg, int64_t cols, int64_t rows) {
  using R = real_t<T>;
  for (int64_t k = 0; k < depth; ++k)
    for (int64_t j = 0; j < cols; ++j) {
      R re = 0, im = 0;
      for (int64_t r = 0; r < rows; ++r) {
        const T xv = x[r * ldx + k], gv = g[r * ldg + j];
        if constexpr (is_complex_v<T>) {
          const R a = xv.real(), b = xv.imag(), u = gv.real(), v = gv.imag();
          re = re + a * u;
          re = re + b * v;
          im = im + a * v;
          im = im + b * -u;
        } else {
          re = re + xv * gv;
        }
      }
      if constexpr (is_complex_v<T>)
        out[k * ldo + j] += T(re, im);
      else
        out[k * ldo + j] += re;
    }
}

// ---- the attention logits per head (head_logits.h) -----------------------------------------

// out[i, h] = sum over the channels c of head h in order of a_src[c] m[i, c], out[i, H + h] the
// same with a_dst.
template <class R>
void head_dots(const R* m, const R* as, const R* ad, int64_t n, int64_t width, int64_t heads,
               R* out) {
  const int64_t per_head = width / heads;
  for (int64_t i = 0; i < n; ++i)
    for (int64_t h = 0; h < heads; ++h) {
      R p = 0, q = 0;
      for (int64_t c = h * per_head; c < (h + 1) * per_head; ++c) {
        p += as[c] * m[i * width + c];
        q += ad[c] * m[i * width + c];
      }
      out[i * 2 * heads + h] = p;
      out[i * 2 * heads + heads + h] = q;
    }
}

// ga_src[c] += sum_i g[i, h(c)] m[i, c] and ga_dst[c] += sum_i g[i, H + h(c)] m[i, c], each as
// four partial sums (over the rows i = 0, 1, 2, 3 mod 4, in order, from zero) added in that
// order; u[i, c] = g[i, h(c)] a_src[c] + g[i, H + h(c)] a_dst[c] (if u is not null).
template <class R>
void head_gradients(const R* g, const R* m, const R* as, const R* ad, int64_t n, int64_t width,
                    int64_t heads, R* ga_src, R* ga_dst, R* u) {
  const int64_t per_head = width / heads;
  for (int64_t c = 0; c < width; ++c) {
    const int64_t h = c / per_head;
    R src[4] = {}, dst[4] = {};
    for (int64_t i = 0; i < n; ++i) {
      src[i % 4] += g[i * 2 * heads + h] * m[i * width + c];
      dst[i % 4] += g[i * 2 * heads + heads + h] * m[i * width + c];
      if (u) u[i * width + c] = g[i * 2 * heads + h] * as[c] + g[i * 2 * heads + heads + h] * ad[c];
    }
    for (int k = 0; k < 4; ++k) {
      ga_src[c] += src[k];
      ga_dst[c] += dst[k];
    }
  }
}

// out = (u / |h|) h per complex value (|h| = m; 0 where m = 0), on interleaved storage.
template <class R>
void scale_by_phase(const R* u, const R* m, const R* z, R* out, int64_t count) {
  for (int64_t k = 0; k < count; ++k) {
    const R t = u[k] / (m[k] > 0 ? m[k] : R(1));
    out[2 * k] = t * z[2 * k];
    out[2 * k + 1] = t * z[2 * k + 1];
  }
}

// ---- the phase-amplitude tanh (phase_amplitude_tanh.h) --------------------------------------

// The factors of exp(i theta) per channel, and -sin theta: the reference, like the kernel, adds
// x + (-y) z for x - y z (the same bits), so that no compiler forms a fused multiply-add-subtract
// of a lane pair (phase_amplitude_tanh.h says why).
template <class R>
struct PhaseFactors {
  std::vector<R> cos, sin, minus_sin;
  PhaseFactors(int64_t channels, const R* theta) {
    for (int64_t c = 0; c < channels; ++c) {
      cos.push_back(std::cos(theta[c]));
      sin.push_back(std::sin(theta[c]));
      minus_sin.push_back(-sin.back());
    }
  }
};

// m elements (whole rows of `channels`, interleaved): with r = sqrt(re^2 + im^2),
// t = tanh(r + b[c]), y = exp(i theta[c]) t c / r (0 at r = 0); amplitude[e] = t if not null.
template <class R>
void phase_amplitude_tanh(int64_t m, int64_t channels, const R* bias, const R* theta, const R* x,
                          R* amplitude, R* y) {
  const PhaseFactors<R> u(channels, theta);
  for (int64_t e = 0; e < m; ++e) {
    const int64_t c = e % channels;
    const R zr = x[2 * e], zi = x[2 * e + 1];
    const R r2 = zr * zr + zi * zi, r = std::sqrt(r2);
    const R t = core::detail::real_tanh(r + bias[c]);
    if (amplitude) amplitude[e] = t;
    const R scale = r2 > R(0) ? t / r : R(0);
    const R sr = zr * scale, si = zi * scale;
    y[2 * e] = u.cos[size_t(c)] * sr + u.minus_sin[size_t(c)] * si;
    y[2 * e + 1] = u.cos[size_t(c)] * si + u.sin[size_t(c)] * sr;
  }
}

// Its backward (phase_amplitude_tanh.h derives it): gc (if not null) the input gradient, and the
// bias and phase gradients of element e added to gb[e mod period] and gt[e mod period], in
// element order.
template <class R>
void phase_amplitude_tanh_backward(int64_t m, int64_t channels, int64_t period, const R* theta,
                                   const R* x, const R* g, const R* t, R* gc, R* gb, R* gt) {
  const PhaseFactors<R> u(channels, theta);
  for (int64_t e = 0; e < m; ++e) {
    const size_t c = size_t(e % channels);
    const int64_t j = e % period;
    const R zr = x[2 * e], zi = x[2 * e + 1], gr = g[2 * e], gi = g[2 * e + 1];
    const R r2 = zr * zr + zi * zi;
    const R inv_r = r2 > R(0) ? R(1) / std::sqrt(r2) : R(0);
    const R dt = R(1) - t[e] * t[e], h = t[e] * inv_r;
    const R Gr = gr * u.cos[c] + gi * u.sin[c], Gi = gi * u.cos[c] + gr * u.minus_sin[c];
    const R P = Gr * zr + Gi * zi, Q = Gr * zi - Gi * zr, minus_q = Gi * zr - Gr * zi;
    gb[j] += dt * (P * inv_r);
    gt[j] -= h * Q;
    if (gc) {
      const R d = inv_r > R(0) ? R(0.5) * (h + dt) : R(0);
      const R a = R(0.5) * (dt - h) * (inv_r * inv_r);
      gc[2 * e] = a * (P * zr + minus_q * zi) + d * Gr;
      gc[2 * e + 1] = a * (P * zi + Q * zr) + d * Gi;
    }
  }
}

// ---- the norm gate (norm_gate.h) ------------------------------------------------------------

template <class R>
R stable_sigmoid(R x) {
  const R e = core::detail::real_exp(-std::abs(x));
  return (x >= R(0) ? R(1) : e) / (R(1) + e);
}

// n rows of `channels`: p = sigmoid(w[c] |z| + b[c]), y = p z.
template <class R>
void norm_gate(const R* x, const R* w, const R* b, R* p, R* y, int64_t n, int64_t channels) {
  for (int64_t e = 0; e < n * channels; ++e) {
    const int64_t c = e % channels;
    const R zr = x[2 * e], zi = x[2 * e + 1];
    p[e] = stable_sigmoid(w[c] * std::sqrt(zr * zr + zi * zi) + b[c]);
    y[2 * e] = p[e] * zr;
    y[2 * e + 1] = p[e] * zi;
  }
}

// Its backward: with r = |z|, s = p (1 - p), q = Re(conj(g) z), gz = p g + (s w / r) q z (if gz
// is not null); gw[c] += sum s r q and gb[c] += sum s q, summed per position of a tile of
// 64 / channels rows (channels dividing 64; else 1 row), rows in order, and the positions then
// added in order.
template <class R>
void norm_gate_backward(const R* x, const R* g, const R* p, const R* w, R* gz, R* gw, R* gb,
                        int64_t n, int64_t channels) {
  const int64_t tile_rows = channels <= 64 && 64 % channels == 0 ? 64 / channels : 1;
  std::vector<R> gwt(size_t(tile_rows * channels)), gbt(size_t(tile_rows * channels));
  for (int64_t e = 0; e < n * channels; ++e) {
    const int64_t c = e % channels, at = (e / channels % tile_rows) * channels + c;
    const R zr = x[2 * e], zi = x[2 * e + 1], gr = g[2 * e], gi = g[2 * e + 1];
    const R r2 = zr * zr + zi * zi, r = std::sqrt(r2);
    const R s = p[e] * (R(1) - p[e]), q = gr * zr + gi * zi;
    gwt[size_t(at)] += s * r * q;
    gbt[size_t(at)] += s * q;
    if (gz) {
      const R t = s * w[c] * q / (r2 > R(0) ? r : R(1));
      gz[2 * e] = p[e] * gr + t * zr;
      gz[2 * e + 1] = p[e] * gi + t * zi;
    }
  }
  for (int64_t at = 0; at < tile_rows * channels; ++at) {
    gw[at % channels] += gwt[size_t(at)];
    gb[at % channels] += gbt[size_t(at)];
  }
}

}  // namespace cvgnn::core::kernels::reference
