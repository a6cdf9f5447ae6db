// Internal (not installed): the scalar reference of the CSR row kernels (csr_kernels.h). The
// same sums in the same slot order, one real at a time and without vector types, so the kernels
// owe it their bits at every layout and width (tests/kernels/csr_rows_sweep.cpp).
#pragma once

#include <cstdint>

namespace cvgnn::graph::detail::reference {

// out_row(o)[c] = scale(o) * sum_{k in [ptr[r], ptr[r+1])} weight(k) * in_row(other[k])[c] for
// c < len, with o = rows ? rows[r] : r; rows `stride` reals apart (stride < 0: len).
template <class R, class Weight, class Scale>
void csr_real_weighted(int64_t count, const int64_t* ptr, const int64_t* other, Weight weight,
                       Scale scale, const R* in, R* out, int64_t len, int64_t stride = -1,
                       const int64_t* rows = nullptr) {
  if (stride < 0) stride = len;
  for (int64_t r = 0; r < count; ++r) {
    const int64_t o = rows ? rows[r] : r;
    const R s = R(scale(o));
    for (int64_t c = 0; c < len; ++c) {
      R sum = 0;
      for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) sum += R(weight(k)) * in[other[k] * stride + c];
      out[o * stride + c] = sum * s;
    }
  }
}

// The complex form on `channels` interleaved complex columns, a complex coefficient(k) per slot
// (cast to R): for w = a + i b, Re += a Re x - b Im x and Im += a Im x + b Re x.
template <class R, class Coefficient, class Scale>
void csr_complex_weighted(int64_t count, const int64_t* ptr, const int64_t* other,
                          Coefficient coefficient, Scale scale, const R* in, R* out,
                          int64_t channels, int64_t stride = -1, const int64_t* rows = nullptr) {
  if (stride < 0) stride = 2 * channels;
  for (int64_t r = 0; r < count; ++r) {
    const int64_t o = rows ? rows[r] : r;
    const R s = R(scale(o));
    for (int64_t c = 0; c < 2 * channels; c += 2) {
      R re = 0, im = 0;
      for (int64_t k = ptr[r]; k < ptr[r + 1]; ++k) {
        const auto w = coefficient(k);
        const R a = R(w.real()), b = R(w.imag());
        const R* x = in + other[k] * stride + c;
        // a Re x + (-b) Im x: the same bits as a Re x - b Im x, and no subtract beside an add for
        // GCC 12 to pair into a fused multiply-add-subtract (which it does even with
        // -ffp-contract=off).
        re += a * x[0] + (-b) * x[1];
        im += a * x[1] + b * x[0];
      }
      out[o * stride + c] = re * s;
      out[o * stride + c + 1] = im * s;
    }
  }
}

}  // namespace cvgnn::graph::detail::reference
