// Internal (not installed): the row kernels of the attention logits per head
// (nn/layers/complex_gat_conv.cpp's head_logits): for rows m = |h| of `width` channels in
// `heads` heads of equal size,
//   forward:   p[i, h] = sum_{c in h} a_src[c] m[i, c],  q[i, h] = sum_{c in h} a_dst[c] m[i, c],
//   backward:  grad a_src[c] += sum_i g_p[i, h(c)] m[i, c] (a_dst with g_q), and
//              grad h = u sgn(h), u[i, c] = g_p[i, h(c)] a_src[c] + g_q[i, h(c)] a_dst[c].
// P: channels per head at compile time (1, 2, 4 or 8: the inner loops unroll), 0 to read it at
// run time; the sums are the same for every P (kernels::reference::head_dots ... state them).
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/core/kernels/simd.h"

namespace cvgnn::core::kernels {
CVGNN_KERNELS_BEGIN
namespace head_logits {

// out[i, 0..H) = p[i, :], out[i, H..2H) = q[i, :], each summed over its head's channels in order.
template <class R, int P>
void head_dots(const R* __restrict m, const R* __restrict as, const R* __restrict ad, int64_t n,
               int64_t width, int64_t heads, R* __restrict out) {
  const int64_t per_head = P > 0 ? P : width / heads;
  for (int64_t i = 0; i < n; ++i) {
    const R* mi = m + i * width;
    for (int64_t hd = 0; hd < heads; ++hd) {
      R u = 0, v = 0;
      for (int64_t c = hd * per_head; c < (hd + 1) * per_head; ++c) {
        u += as[c] * mi[c];
        v += ad[c] * mi[c];
      }
      out[i * 2 * heads + hd] = u;
      out[i * 2 * heads + heads + hd] = v;
    }
  }
}

// Rows add into kCopies copies of the gradient sums in turn (row i into copy i mod kCopies),
// which are then added to ga_src and ga_dst in copy order: with one copy, each row's
// read-add-write of the sums (in memory, their length being a run-time value) waited on the row
// before.
constexpr int64_t kCopies = 4;

// The backward's first pass: per row i and channel c of head h(c), with gp = g[i, h(c)] and
// gq = g[i, H + h(c)],
//   ga_src[c] += gp m[i, c],  ga_dst[c] += gq m[i, c],  u[i, c] = gp a_src[c] + gq a_dst[c]
// (u may be null). gp and gq stay scalars broadcast over their head's channels (spread into a
// buffer first, each vector load of the spread waited for its scalar stores to retire).
template <class R, int P>
void accumulate_gradients(const R* __restrict g, const R* __restrict m, const R* __restrict as,
                          const R* __restrict ad, int64_t n, int64_t width, int64_t heads,
                          R* __restrict ga_src, R* __restrict ga_dst, R* __restrict u) {
  const int64_t per_head = P > 0 ? P : width / heads;
  std::vector<R> copies(static_cast<size_t>(kCopies * 2 * width), R(0));
  for (int64_t i = 0; i < n; ++i) {
    R* __restrict cs = copies.data() + (i % kCopies) * 2 * width;
    R* __restrict cd = cs + width;
    const R* gi = g + i * 2 * heads;
    const R* mi = m + i * width;
    R* ui = u ? u + i * width : nullptr;
    for (int64_t hd = 0; hd < heads; ++hd) {
      const R gp = gi[hd], gq = gi[heads + hd];
      const int64_t c0 = hd * per_head;
      for (int64_t c = c0; c < c0 + per_head; ++c) {
        cs[c] += gp * mi[c];
        cd[c] += gq * mi[c];
      }
      if (ui)
        for (int64_t c = c0; c < c0 + per_head; ++c) ui[c] = gp * as[c] + gq * ad[c];
    }
  }
  for (int64_t k = 0; k < kCopies; ++k)
    for (int64_t c = 0; c < width; ++c) {
      ga_src[c] += copies[k * 2 * width + c];
      ga_dst[c] += copies[k * 2 * width + width + c];
    }
}

// The second pass: grad h = u sgn(h) = (u / |h|) h, 0 at h = 0 (as core::abs: there h = 0, so
// the quotient by 1 instead of |h| gives it), one flat vector loop over the interleaved storage
// of `count` complex values z.
template <class R>
void scale_by_phase(const R* __restrict u, const R* __restrict m, const R* __restrict z,
                    R* __restrict out, int64_t count) {
  for (int64_t k = 0; k < count; ++k) {
    const R t = u[k] / (m[k] > 0 ? m[k] : R(1));
    out[2 * k] = t * z[2 * k];
    out[2 * k + 1] = t * z[2 * k + 1];
  }
}

}  // namespace head_logits
CVGNN_KERNELS_END
}  // namespace cvgnn::core::kernels
