// Internal (not installed): the scalar reference of rotated_aggregate's kernels
// (rotated_kernels.h, rotated_weight_gradient.h): plain loops over one real at a time, without
// vector types, for the kernel-reference sweep (tests/kernels/rotated_sweep.cpp).
//
// The row passes (multi-head, packed-head and per-segment) add each lane's terms in slot order,
// with the same roundings as the kernels, so the kernels owe these their bits at every layout
// and width. Of the weight gradients, the packed-head kernel sums each head's reals in a
// pairwise tree whose shape depends only on the head's width, and one complex channel per head
// is one scalar expression: both are reproduced here bit for bit. The others add across vector
// lanes in trees whose shape depends on the vector width; weight_gradient below sums in channel
// order and the sweep compares it within a relative tolerance.
//
// A segment (`segments` below) is anything with begin, channels, order, head and power members,
// as rotated_kernels.h's Segment: channels [begin, begin + channels) of one rotation order and
// one head, power[e] = rot_e^|order| (unread for order 0).
#pragma once

#include <cmath>
#include <complex>
#include <cstdint>
#include <vector>

namespace cvgnn::graph::detail::reference {

using cdouble = std::complex<double>;

// The rotation a slot of edge e applies: power[e], conjugated when `conj`.
inline cdouble rotation(const cdouble* power, int64_t e, bool conj) {
  return conj ? std::conj(power[e]) : power[e];
}

// Real c of the product of a + i b with a complex row x of interleaved reals: the real part
// a Re x - b Im x (c even) or the imaginary part a Im x + b Re x (c odd). One real per loop: GCC
// pairs a real part's loop body with its imaginary part's into one fused multiply-add-subtract
// even with -ffp-contract=off, which would round differently from the kernels.
template <class R>
R complex_term(R a, R b, const R* x, int64_t c) {
  return c % 2 == 0 ? a * x[c] - b * x[c + 1] : a * x[c] + b * x[c - 1];
}

// try_multi_head's passes (multi_head_csr, packed_head_csr): S = heads heads of one order over
// complex rows of `stride` interleaved reals, head h on reals [h len, (h + 1) len):
//   out_row(r)[head h] = R(row_scale(r)) * sum_k (a_k w[e, h]) in_row(other[k])[head h],
// a_k = complex<R>(rot_e (conjugated when conj) * slot_scale(k)), its parts times w[e, h] in R.
// With sums, also sums[r * ld + h] = sum_k slot_values[e * heads + h] (OutgoingSum).
template <class R, class SlotScale, class RowScale>
void multi_head_rows(int64_t rows, const int64_t* ptr, const int64_t* other, const int64_t* edge,
                     bool conj, const cdouble* power, const R* weight, int64_t heads,
                     SlotScale slot_scale, RowScale row_scale, const R* in, R* out, int64_t stride,
                     const R* slot_values = nullptr, R* sums = nullptr, int64_t ld = 0) {
  const int64_t len = stride / heads;
  for (int64_t r = 0; r < rows; ++r) {
    const R s = R(row_scale(r));
    for (int64_t h = 0; h < heads; ++h) {
      for (int64_t c = h * len; c < (h + 1) * len; ++c) {
        R sum = 0;
        for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
          const int64_t e = edge[k];
          const std::complex<R> a(rotation(power, e, conj) * double(slot_scale(k)));
          const R w = weight[e * heads + h];
          sum += complex_term(a.real() * w, a.imag() * w, in + other[k] * stride, c);
        }
        out[r * stride + c] = sum * s;
      }
      if (sums) {
        R sum = 0;
        for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) sum += slot_values[edge[k] * heads + h];
        sums[r * ld + h] = sum;
      }
    }
  }
}

// segmented_csr's per-segment passes (and its one-segment coefficient table): for each segment,
//   out_row(r)[segment] = R(row_scale(r)) * sum_k c_k in_row(other[k])[segment],
// with, for complex rows of order != 0, c_k = rot_e^|k| (conjugated when conjugate != (order < 0))
// times slot_scale(k) w[e, head] in double, rounded to complex<R>; else (order 0, real rows) the
// real c_k = R(slot_scale(k)) w[e, head] in R on every real. weight null: unweighted. kComplex:
// rows of interleaved complex channels; stride: reals per row.
template <class R, bool kComplex, class Segments, class SlotScale, class RowScale>
void segmented_rows(const Segments& segments, int64_t heads, int64_t rows, const int64_t* ptr,
                    const int64_t* other, const int64_t* edge, bool conjugate, const R* weight,
                    SlotScale slot_scale, RowScale row_scale, const R* in, R* out, int64_t stride) {
  constexpr int64_t lanes = kComplex ? 2 : 1;
  for (int64_t r = 0; r < rows; ++r) {
    const R s = R(row_scale(r));
    for (const auto& seg : segments) {
      const int64_t first = lanes * seg.begin, last = lanes * (seg.begin + seg.channels);
      if (!kComplex || seg.order == 0) {
        for (int64_t c = first; c < last; ++c) {
          R sum = 0;
          for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
            R w = R(slot_scale(k));
            if (weight) w *= weight[edge[k] * heads + seg.head];
            sum += w * in[other[k] * stride + c];
          }
          out[r * stride + c] = sum * s;
        }
        continue;
      }
      const bool conj = conjugate != (seg.order < 0);
      for (int64_t c = first; c < last; ++c) {
        R sum = 0;
        for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
          const int64_t e = edge[k];
          double scale = slot_scale(k);
          if (weight) scale *= double(weight[e * heads + seg.head]);
          const cdouble coefficient = rotation(seg.power, e, conj) * scale;
          sum +=
              complex_term(R(coefficient.real()), R(coefficient.imag()), in + other[k] * stride, c);
        }
        out[r * stride + c] = sum * s;
      }
    }
  }
}

// The weight gradient's CSR: in-CSR slots of `nodes` destinations (ptr, source `other`, edge id
// `edge`); row_scale null: 1.
struct InSlots {
  int64_t nodes;
  const int64_t *ptr, *other, *edge;
};

// The sum of values[0 .. n) (n a power of two) in a pairwise tree: halves summed first, the
// lower half on the left.
template <class R>
R pairwise_sum(const R* values, int64_t n) {
  if (n == 1) return values[0];
  return pairwise_sum(values, n / 2) + pairwise_sum(values + n / 2, n / 2);
}

// packed_head_weight_gradient: one order, `heads` heads of n = stride / heads reals (n a power
// of two), grad_w[e, h] = (pairwise sum over the head's reals of t) * s_i, where for each
// complex channel (g0, g1), (x0, x1) and a = rot_e (conjugated when conj), in R,
//   t_re = a_re (g0 x0) + a_im ((-g0) x1),   t_im = a_re (g1 x1) + a_im (g1 x0).
template <class R>
void packed_head_weight_gradient(InSlots in, const double* row_scale, const cdouble* power,
                                 bool conj, int64_t heads, const R* g, const R* x, R* grad_w,
                                 int64_t stride) {
  const int64_t n = stride / heads;
  std::vector<R> t(static_cast<size_t>(n));
  for (int64_t i = 0; i < in.nodes; ++i) {
    const R s = row_scale ? R(row_scale[i]) : R(1);
    for (int64_t k = in.ptr[i]; k < in.ptr[i + 1]; ++k) {
      const int64_t e = in.edge[k];
      const cdouble a = rotation(power, e, conj);
      const R a_re = R(a.real()), a_im = R(a.imag());
      for (int64_t h = 0; h < heads; ++h) {
        const R* gh = g + i * stride + h * n;
        const R* xh = x + in.other[k] * stride + h * n;
        for (int64_t c = 0; c < n; ++c)
          t[size_t(c)] = c % 2 == 0 ? a_re * (gh[c] * xh[c]) + a_im * ((-gh[c]) * xh[c + 1])
                                    : a_re * (gh[c] * xh[c]) + a_im * (gh[c] * xh[c - 1]);
        grad_w[e * heads + h] = pairwise_sum(t.data(), n) * s;
      }
    }
  }
}

// One complex channel per head of one order (one_channel_weight_gradient_block and the general
// loop's one-channel case): with p = g0 x0 + g1 x1 and q = g1 x0 - g0 x1,
//   grad_w[e, h] = 0 + s_i (a_re p + a_im q).
template <class R>
void one_channel_weight_gradient(InSlots in, const double* row_scale, const cdouble* power,
                                 bool conj, int64_t heads, const R* g, const R* x, R* grad_w) {
  for (int64_t i = 0; i < in.nodes; ++i) {
    const R s = row_scale ? R(row_scale[i]) : R(1);
    for (int64_t k = in.ptr[i]; k < in.ptr[i + 1]; ++k) {
      const int64_t e = in.edge[k];
      const cdouble a = rotation(power, e, conj);
      const R a_re = R(a.real()), a_im = R(a.imag());
      for (int64_t h = 0; h < heads; ++h) {
        const R g0 = g[2 * (i * heads + h)], g1 = g[2 * (i * heads + h) + 1];
        const R x0 = x[2 * (in.other[k] * heads + h)], x1 = x[2 * (in.other[k] * heads + h) + 1];
        const R p = g0 * x0 + g1 * x1, q = g1 * x0 - g0 * x1;
        grad_w[e * heads + h] = R(0) + s * (a_re * p + a_im * q);
      }
    }
  }
}

// Every weight gradient, summed in channel order:
//   grad_w[e, h] = s_i sum_{segments of head h} Re(sum_c g_i[c] conj(a x_j[c])),
// a = rot_e^|k| (conjugated for k < 0), 1 for order 0 and real rows. `bound` (if not null)
// receives s_i sum |g_i[c]| |x_j[c]| per entry (parts summed), the scale of the rounding error
// of any order of summation.
template <class R, bool kComplex, class Segments>
void weight_gradient(const Segments& segments, int64_t heads, InSlots in, const double* row_scale,
                     const R* g, const R* x, R* grad_w, int64_t stride, R* bound = nullptr) {
  constexpr int64_t lanes = kComplex ? 2 : 1;
  for (int64_t i = 0; i < in.nodes; ++i) {
    const R s = row_scale ? R(row_scale[i]) : R(1);
    for (int64_t k = in.ptr[i]; k < in.ptr[i + 1]; ++k) {
      const int64_t e = in.edge[k];
      const R* gi = g + i * stride;
      const R* xj = x + in.other[k] * stride;
      for (int64_t h = 0; h < heads; ++h) {
        grad_w[e * heads + h] = 0;
        if (bound) bound[e * heads + h] = 0;
      }
      for (const auto& seg : segments) {
        cdouble a(1.0, 0.0);
        if (kComplex && seg.order != 0) a = rotation(seg.power, e, seg.order < 0);
        const R a_re = R(a.real()), a_im = R(a.imag());
        R sum = 0, size = 0;
        for (int64_t c = lanes * seg.begin; c < lanes * (seg.begin + seg.channels); c += lanes) {
          if constexpr (kComplex) {
            const R p = gi[c] * xj[c] + gi[c + 1] * xj[c + 1];
            const R q = gi[c + 1] * xj[c] - gi[c] * xj[c + 1];
            sum += a_re * p + a_im * q;
            size +=
                (std::abs(gi[c]) + std::abs(gi[c + 1])) * (std::abs(xj[c]) + std::abs(xj[c + 1]));
          } else {
            sum += gi[c] * xj[c];
            size += std::abs(gi[c] * xj[c]);
          }
        }
        grad_w[e * heads + seg.head] += s * sum;
        if (bound) bound[e * heads + seg.head] += std::abs(s) * size;
      }
    }
  }
}

}  // namespace cvgnn::graph::detail::reference
