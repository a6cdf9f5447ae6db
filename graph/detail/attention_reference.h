// Internal (not installed): the scalar reference of the attention kernels (softmax_kernels.h,
// attention_kernels.h), for the kernel-reference test (tests/kernels/attention_sweep.cpp): one
// real at a time, without vector types. A CSR is given by its arrays: ptr (per node), other (the
// other end of each slot) and edge (each slot's edge id); per-edge rows are in edge order.
//
// Where a kernel keeps each head's arithmetic in its own lane and sums in an order that does not
// depend on the vector width, the reference sums in that order and the kernel owes it its bits:
// slot order (parts = 1), or even and odd slots apart and then added (parts = 2, the kernels'
// two running sums). The one exception is additive_softmax's total per node, which at some
// widths sums a chunk of slots per vector and folds the chunk's lanes by halving: the reference
// sums in slot order and the test allows rounding there.
#pragma once

#include <algorithm>
#include <complex>
#include <cstdint>
#include <limits>
#include <vector>

#include "cvgnn/core/fast_math.h"

namespace cvgnn::graph::detail::reference {

// sum_k term(k) over the slots [begin, end), in `parts` running sums (1: slot order; 2: even and
// odd slots from `begin`, then the even sum plus the odd one).
template <class R, class Term>
R slot_sum(int64_t begin, int64_t end, int parts, Term term) {
  R even = 0, odd = 0;
  for (int64_t k = begin; k < end; ++k) {
    if (parts == 2 && (k - begin) % 2 == 1)
      odd += term(k);
    else
      even += term(k);
  }
  return parts == 2 ? even + odd : even;
}

// max(x, 0) + slope min(x, 0).
template <class R>
R leaky_relu(R x, R slope) {
  return std::max(x, R(0)) + slope * std::min(x, R(0));
}

// alpha[edge[k] * heads + h] = exp(score(k, i, h) - m) / sum_{k' of i} exp(score(k', i, h) - m)
// over the slots k of node i, m their maximum (0 if every score is -inf), the sum in slot order;
// 0 where the sum is 0.
template <class R, class Score>
void edge_softmax(int64_t nodes, const int64_t* ptr, const int64_t* edge, int64_t heads,
                  Score score, R* alpha) {
  for (int64_t i = 0; i < nodes; ++i)
    for (int64_t h = 0; h < heads; ++h) {
      R top = -std::numeric_limits<R>::infinity();
      for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) top = std::max(top, score(k, i, h));
      if (top == -std::numeric_limits<R>::infinity()) top = 0;
      R total = 0;
      for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k)
        total += core::detail::real_exp(score(k, i, h) - top);
      const R scale = total > 0 ? R(1) / total : R(0);
      for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k)
        alpha[edge[k] * heads + h] = core::detail::real_exp(score(k, i, h) - top) * scale;
    }
}

// additive_attention's alpha: the softmax over incoming edges of leaky_relu(a_j + b_i), a and b
// rows `ld` apart, shifted as additive_softmax_block shifts it: by the bound
// max(leaky_relu(lo + b_i), leaky_relu(hi + b_i)) (and 0 when slope > 1 and the interval holds
// 0), lo and hi the extremes of a per head, while every a is finite and every bound finite; by
// the node's maximum where not, or where some head's total falls below 1e-20.
template <class R>
void additive_softmax(int64_t nodes, const int64_t* ptr, const int64_t* other, const int64_t* edge,
                      const R* a, const R* b, int64_t ld, int64_t heads, R slope, R* alpha) {
  constexpr R inf = std::numeric_limits<R>::infinity();
  std::vector<R> lo(size_t(heads), inf), hi(size_t(heads), -inf), shift(static_cast<size_t>(heads)),
      total(static_cast<size_t>(heads));
  for (int64_t j = 0; j < nodes; ++j)
    for (int64_t h = 0; h < heads; ++h) {
      lo[size_t(h)] = std::min(lo[size_t(h)], a[j * ld + h]);
      hi[size_t(h)] = std::max(hi[size_t(h)], a[j * ld + h]);
    }
  bool bounded = true;
  for (int64_t h = 0; h < heads; ++h) bounded = bounded && lo[size_t(h)] > -inf;
  const auto score = [&](int64_t k, int64_t i, int64_t h) {
    return leaky_relu(a[other[k] * ld + h] + b[i * ld + h], slope);
  };
  for (int64_t i = 0; i < nodes; ++i) {
    bool by_bound = bounded;
    for (int64_t h = 0; h < heads && bounded; ++h) {
      const R l = lo[size_t(h)] + b[i * ld + h], u = hi[size_t(h)] + b[i * ld + h];
      R s = std::max(leaky_relu(l, slope), leaky_relu(u, slope));
      if (slope > R(1) && l < 0 && u > 0) s = std::max(s, R(0));
      shift[size_t(h)] = s;
      by_bound = by_bound && s - s == 0;
    }
    const auto exact = [&] {
      for (int64_t h = 0; h < heads; ++h) {
        R top = -inf;
        for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) top = std::max(top, score(k, i, h));
        shift[size_t(h)] = top == -inf ? R(0) : top;
      }
    };
    if (!by_bound) exact();
    const auto totals = [&] {
      bool small = false;
      for (int64_t h = 0; h < heads; ++h) {
        total[size_t(h)] = slot_sum<R>(ptr[i], ptr[i + 1], 1, [&](int64_t k) {
          return core::detail::real_exp(score(k, i, h) - shift[size_t(h)]);
        });
        small = small || total[size_t(h)] < R(1e-20);
      }
      return small && ptr[i] < ptr[i + 1];
    };
    if (totals()) {
      exact();
      totals();
    }
    for (int64_t h = 0; h < heads; ++h) {
      const R t = total[size_t(h)], scale = t > 0 ? R(1) / t : R(0);
      for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k)
        alpha[edge[k] * heads + h] =
            core::detail::real_exp(score(k, i, h) - shift[size_t(h)]) * scale;
    }
  }
}

// The softmax backward through leaky_relu, by destination (in-CSR), sums in `parts`:
//   graw_e = alpha_e (g_e - sum_{e' -> i} alpha_e' g_e') leaky_relu'(a_j + b_i),
//   gb[i * ld + h] = sum_{e -> i} graw_e.
template <class R>
void additive_softmax_backward(int64_t nodes, const int64_t* ptr, const int64_t* other,
                               const int64_t* edge, const R* alpha, const R* g, const R* a,
                               const R* b, int64_t ld, int64_t heads, R slope, int parts, R* graw,
                               R* gb) {
  for (int64_t i = 0; i < nodes; ++i)
    for (int64_t h = 0; h < heads; ++h) {
      const auto at = [&](int64_t k) { return edge[k] * heads + h; };
      const R dot = slot_sum<R>(ptr[i], ptr[i + 1], parts,
                                [&](int64_t k) { return alpha[at(k)] * g[at(k)]; });
      gb[i * ld + h] = slot_sum<R>(ptr[i], ptr[i + 1], parts, [&](int64_t k) {
        const R x = a[other[k] * ld + h] + b[i * ld + h];
        const R gr = alpha[at(k)] * (g[at(k)] - dot) * (R(x > 0) + slope * R(x <= 0));
        graw[at(k)] = gr;
        return gr;
      });
    }
}

// out[j * ld + h] = sum over the slots k of row j of rows[edge[k] * heads + h], in `parts`.
template <class R>
void sum_rows(int64_t nodes, const int64_t* ptr, const int64_t* edge, const R* rows, int64_t heads,
              int parts, R* out, int64_t ld) {
  for (int64_t j = 0; j < nodes; ++j)
    for (int64_t h = 0; h < heads; ++h)
      out[j * ld + h] = slot_sum<R>(ptr[j], ptr[j + 1], parts,
                                    [&](int64_t k) { return rows[edge[k] * heads + h]; });
}

// attention_aggregate's sink, given grad_w [E, H] in edge order and D [N, H]: for slot k of
// node i (edge e, source j), in slot order,
//   graw_e = alpha_e (grad_w_e - D_i) leaky_relu'(a_j + b_i),  gb_i = sum_{e -> i} graw_e.
template <class R>
void attention_sink(int64_t nodes, const int64_t* ptr, const int64_t* other, const int64_t* edge,
                    const R* alpha, const R* grad_w, const R* d, const R* a, const R* b, int64_t ld,
                    int64_t heads, R slope, R* graw, R* gb) {
  for (int64_t i = 0; i < nodes; ++i)
    for (int64_t h = 0; h < heads; ++h) {
      R sum = 0;
      for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) {
        const int64_t at = edge[k] * heads + h;
        const R x = a[other[k] * ld + h] + b[i * ld + h];
        const R gr = alpha[at] * (grad_w[at] - d[i * heads + h]) * (R(x > 0) + slope * R(x <= 0));
        graw[at] = gr;
        sum += gr;
      }
      gb[i * ld + h] = sum;
    }
}

// d[q] = sum_{r < len} g[q len + r] o[q len + r] for q in [first, last), in order.
template <class R>
void head_dots(const R* g, const R* o, R* d, int64_t first, int64_t last, int64_t len) {
  for (int64_t q = first; q < last; ++q) {
    R sum = 0;
    for (int64_t r = q * len; r < (q + 1) * len; ++r) sum += g[r] * o[r];
    d[q] = sum;
  }
}

// One head of one complex channel, backward by destination (in-CSR; rotation per slot, conj if
// `conj`; ab the paired logits [N, 2]): D_i = g_i . o_i (real parts, then imaginary), and per slot
// e = j -> i: grad_w = Re(g_i conj(rot x_j)) as rot_re (g_re x_re + g_im x_im) + rot_im (g_im x_re
// - g_re x_im), graw_e = alpha_e (grad_w - D_i) leaky_relu'(a_j + b_i); gl[2i + 1] = sum of graw.
template <class R>
void one_channel_attention_backward(int64_t nodes, const int64_t* ptr, const int64_t* other,
                                    const int64_t* edge, const R* ab, R slope,
                                    const std::complex<R>* rotation, bool conj, const R* x,
                                    const R* alpha, const R* g, const R* o, R* graw, R* gl) {
  for (int64_t i = 0; i < nodes; ++i) {
    const R g0 = g[2 * i], g1 = g[2 * i + 1];
    const R d = R(0) + g0 * o[2 * i] + g1 * o[2 * i + 1];
    R sum = 0;
    for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) {
      const int64_t e = edge[k], j = other[k];
      const R c = rotation[k].real(), s = conj ? -rotation[k].imag() : rotation[k].imag();
      const R p = g0 * x[2 * j] + g1 * x[2 * j + 1], q = g1 * x[2 * j] - g0 * x[2 * j + 1];
      const R w = R(0) + (c * p + s * q);
      const R y = ab[2 * j] + ab[2 * i + 1];
      const R gr = alpha[e] * (w - d) * (R(y > 0) + slope * R(y <= 0));
      graw[e] = gr;
      sum += gr;
    }
    gl[2 * i + 1] = sum;
  }
}

// out[2i] + i out[2i + 1] = sum_{k of i} c_k x_{other[k]} on one complex channel, in slot
// order, with c_k = coefficient(k) rounded to R as a + ib: Re += a Re x - b Im x and
// Im += a Im x + b Re x. The real and imaginary sums run in loops of their own: in one loop GCC
// 12 makes the pair a fused multiply-add (vfmaddsub) even under -ffp-contract=off, which rounds
// once where the kernels round twice.
template <class R, class Coefficient>
void one_channel_sum(int64_t nodes, const int64_t* ptr, const int64_t* other,
                     Coefficient coefficient, const R* x, R* out) {
  for (int64_t i = 0; i < nodes; ++i) {
    R re = 0, im = 0;
    for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) {
      const auto c = coefficient(k);
      re += R(c.real()) * x[2 * other[k]] - R(c.imag()) * x[2 * other[k] + 1];
    }
    for (int64_t k = ptr[i]; k < ptr[i + 1]; ++k) {
      const auto c = coefficient(k);
      im += R(c.real()) * x[2 * other[k] + 1] + R(c.imag()) * x[2 * other[k]];
    }
    out[2 * i] = re;
    out[2 * i + 1] = im;
  }
}

// Backward by source (out-CSR): gx_j = sum_{e = j -> i} c_e g_i (one_channel_sum), with
// c_e = rot_e alpha_e (rot_e conjugated if `conj`) formed in double, and gl[2j] = sum_{e from j}
// graw_e in two parts.
template <class R>
void one_channel_attention_source(int64_t nodes, const int64_t* ptr, const int64_t* other,
                                  const int64_t* edge, const std::complex<double>* power, bool conj,
                                  const R* alpha, const R* graw, const R* g, R* gx, R* gl) {
  if (gx)
    one_channel_sum<R>(
        nodes, ptr, other,
        [&](int64_t k) {
          const std::complex<double> rot = conj ? std::conj(power[edge[k]]) : power[edge[k]];
          return rot * double(alpha[edge[k]]);
        },
        g, gx);
  for (int64_t j = 0; j < nodes; ++j)
    gl[2 * j] = slot_sum<R>(ptr[j], ptr[j + 1], 2, [&](int64_t k) { return graw[edge[k]]; });
}

}  // namespace cvgnn::graph::detail::reference
