// Internal (not installed): the scalar reference of the edge-conditioned kernels
// (conditioned_kernels.h): plain loops over one real at a time, without vector types, for the
// kernel-reference sweep (tests/kernels/conditioned_sweep.cpp).
//
// The row passes add each lane's terms in slot order with the kernels' roundings (the slot's
// coefficient in double, cast to R, then a Re x - b Im x and a Im x + b Re x), so the kernels owe
// these their bits at every width. The edge dots sum across vector lanes in trees whose shape
// depends on the width; edge_dots below sums in channel order and the sweep compares it within a
// relative tolerance.
//
// With one head per channel the kernels take other passes (conditioned_kernels.h, "one weight
// per channel"): per_channel_rows and per_channel_dots below are their references, both bit
// for bit (every lane of those passes is a scalar expression in slot order).
//
// A segment (`segments` below) is anything with begin, channels, head and factor members, as
// conditioned_kernels.h's ConditionedSegment.
#pragma once

#include <complex>
#include <cstdint>
#include <type_traits>
#include <vector>

namespace cvgnn::graph::detail::reference {

using cdouble = std::complex<double>;

inline cdouble product(cdouble a, cdouble b) {
  return {a.real() * b.real() + (-a.imag()) * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// The coefficient of slot k (edge e) in segment `seg`: factor[e] w[e, head] s_k, either factor
// conjugated; W real or complex, weight null for none.
template <class W, class Segment>
cdouble conditioned_coefficient(const Segment& seg, int64_t e, const W* weight, int64_t heads,
                                bool conj_factor, bool conj_weight, double slot_scale) {
  cdouble a(slot_scale, 0.0);
  if (seg.factor) a = product(a, conj_factor ? std::conj(seg.factor[e]) : seg.factor[e]);
  if (weight) {
    const cdouble w(weight[e * heads + seg.head]);
    if constexpr (std::is_same_v<W, float> || std::is_same_v<W, double>)
      a *= w.real();
    else
      a = product(a, conj_weight ? std::conj(w) : w);
  }
  return a;
}

// conditioned_rows: out_row(r)[seg] = R(row_scale[r]) sum_k coefficient_seg(k) in_row(other[k])
// on complex rows of `channels` interleaved as reals.
template <class R, class W, class Segment>
void conditioned_rows(const std::vector<Segment>& segments, int64_t heads, int64_t rows,
                      const int64_t* ptr, const int64_t* other, const int64_t* edge,
                      const W* weight, bool conj_factor, bool conj_weight, const double* slot_scale,
                      const double* row_scale, const R* in, R* out, int64_t channels) {
  const int64_t stride = 2 * channels;
  for (int64_t r = 0; r < rows; ++r) {
    const R s = R(row_scale ? row_scale[r] : 1.0);
    for (const Segment& seg : segments) {
      for (int64_t c = 2 * seg.begin; c < 2 * (seg.begin + seg.channels); ++c) {
        R sum = 0;
        for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
          const std::complex<R> a(conditioned_coefficient(seg, edge[k], weight, heads, conj_factor,
                                                          conj_weight,
                                                          slot_scale ? slot_scale[k] : 1.0));
          const R* x = in + other[k] * stride;
          sum += c % 2 == 0 ? a.real() * x[c] + (-a.imag()) * x[c + 1]
                            : a.real() * x[c] + a.imag() * x[c - 1];
        }
        out[r * stride + c] = sum * s;
      }
    }
  }
}

// edge_dots: per slot k of row r (edge e, source j = other[k]) and head h,
//   weight gradient: out[e, h] = s_r sum_seg conj(t_e) sum_c a_r[c] conj(b_j[c])   (Re for real)
//   pair product:    out[e, h] = sum_seg t_e conj(sum_c a_r[c] conj(b_j[c]))
// in channel order, in double.
template <class R, class W, class Segment>
void edge_dots(const std::vector<Segment>& segments, int64_t heads, int64_t rows,
               const int64_t* ptr, const int64_t* other, const int64_t* edge, bool pair_product,
               const double* row_scale, const std::complex<R>* a, const std::complex<R>* b, W* out,
               int64_t channels) {
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
      const int64_t e = edge[k], j = other[k];
      std::vector<cdouble> acc(static_cast<size_t>(heads));
      for (const Segment& seg : segments) {
        cdouble d = 0;
        for (int64_t c = seg.begin; c < seg.begin + seg.channels; ++c)
          d += cdouble(a[r * channels + c]) * std::conj(cdouble(b[j * channels + c]));
        const cdouble t = seg.factor ? seg.factor[e] : cdouble(1.0);
        acc[size_t(seg.head)] += pair_product ? t * std::conj(d) : std::conj(t) * d;
      }
      for (int64_t h = 0; h < heads; ++h) {
        const cdouble v = acc[size_t(h)] * (row_scale ? row_scale[r] : 1.0);
        if constexpr (std::is_same_v<W, float> || std::is_same_v<W, double>)
          out[e * heads + h] = W(v.real());
        else
          out[e * heads + h] = W(v);
      }
    }
  }
}

// The factor of slot k's run as the per-channel passes round it: (s_k t_e) in double, to R.
template <class R>
std::complex<R> run_factor(const cdouble* factor, int64_t e, bool conj, double scale) {
  cdouble a(scale, 0.0);
  if (factor) a = product(a, conj ? std::conj(factor[e]) : factor[e]);
  return std::complex<R>(a);
}

// per_channel_rows: out_row(r)[c] = R(row_scale[r]) sum_k w_k[c] (t_k x_k[c]) with
// u = t x = (tr xr + (-ti) xi, tr xi + ti xr), then w u (real w) or
// (wr ur + (-wi) ui, wr ui + wi ur) (complex w, wi negated when conj_weight).
template <class R, class W, class Segment>
void per_channel_rows(const std::vector<Segment>& segments, int64_t rows, const int64_t* ptr,
                      const int64_t* other, const int64_t* edge, const W* weight, bool conj_factor,
                      bool conj_weight, const double* slot_scale, const double* row_scale,
                      const R* in, R* out, int64_t channels) {
  const int64_t stride = 2 * channels;
  for (int64_t r = 0; r < rows; ++r) {
    const R s = R(row_scale ? row_scale[r] : 1.0);
    for (const Segment& seg : segments)
      for (int64_t c = seg.begin; c < seg.begin + seg.channels; ++c) {
        R re = 0, im = 0;
        for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
          const std::complex<R> t =
              run_factor<R>(seg.factor, edge[k], conj_factor, slot_scale ? slot_scale[k] : 1.0);
          const R tr = t.real(), ti = t.imag();
          const R xr = in[other[k] * stride + 2 * c], xi = in[other[k] * stride + 2 * c + 1];
          const R ur = tr * xr + (-ti) * xi, ui = tr * xi + ti * xr;
          const W w = weight[edge[k] * channels + c];
          if constexpr (std::is_same_v<W, float> || std::is_same_v<W, double>) {
            re += w * ur;
            im += w * ui;
          } else {
            const R wr = w.real(), wi = conj_weight ? -w.imag() : w.imag();
            re += wr * ur + (-wi) * ui;
            im += wr * ui + wi * ur;
          }
        }
        out[r * stride + 2 * c] = re * s;
        out[r * stride + 2 * c + 1] = im * s;
      }
  }
}

// per_channel_dots: per slot k of row r and channel c, from d = a_r[c] conj(b_j[c]) =
// (ar br + ai bi, ai br + (-ar) bi), with t the run factor (conjugated and scaled by row_scale[r]
// for the weight gradient):
//   weight gradient: t d = (tr dr + (-ti) di, tr di + ti dr) (its real part for a real W)
//   pair product:    t conj(d) = (tr dr + ti di, ti dr + (-tr) di)
template <class R, class W, class Segment>
void per_channel_dots(const std::vector<Segment>& segments, int64_t rows, const int64_t* ptr,
                      const int64_t* other, const int64_t* edge, bool pair_product,
                      const double* row_scale, const R* a, const R* b, W* out, int64_t channels) {
  const int64_t stride = 2 * channels;
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
      const int64_t e = edge[k], j = other[k];
      for (const Segment& seg : segments)
        for (int64_t c = seg.begin; c < seg.begin + seg.channels; ++c) {
          const std::complex<R> t =
              run_factor<R>(seg.factor, e, !pair_product, row_scale ? row_scale[r] : 1.0);
          const R tr = t.real(), ti = t.imag();
          const R xr = a[r * stride + 2 * c], xi = a[r * stride + 2 * c + 1];
          const R yr = b[j * stride + 2 * c], yi = b[j * stride + 2 * c + 1];
          const R dr = xr * yr + xi * yi, di = xi * yr + (-xr) * yi;
          if (!pair_product) {
            const R vr = tr * dr + (-ti) * di;
            if constexpr (std::is_same_v<W, float> || std::is_same_v<W, double>)
              out[e * channels + c] = vr;
            else
              out[e * channels + c] = W(vr, tr * di + ti * dr);
          } else if constexpr (!std::is_same_v<W, float> && !std::is_same_v<W, double>) {
            out[e * channels + c] = W(tr * dr + ti * di, ti * dr + (-tr) * di);
          }
        }
    }
}

}  // namespace cvgnn::graph::detail::reference
