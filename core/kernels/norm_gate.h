// Internal (not installed): the elementwise kernels of the norm gate (nn/layers/norm_gate.cpp),
// y = p z with p = sigmoid(w |z| + b) per channel, and its backward, on the interleaved
// (re, im) storage (|z| = sqrt(re^2 + im^2), without hypot's overflow guard: features are
// nowhere near 1e19). Every element's arithmetic is the same in every layout, and the parameter
// gradients are summed in a fixed order (kernels::reference::norm_gate states both).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/kernels/simd.h"

namespace cvgnn::core::kernels {
CVGNN_KERNELS_BEGIN
namespace norm_gate {

// sigmoid with exp of a non-positive number only (no overflow for large |x|); branch-free so
// the loops below vectorise (core::detail::real_exp is a vectorisable exp for float).
template <class R>
inline R stable_sigmoid(R x) {
  const R e = core::detail::real_exp(-std::abs(x));
  const R numerator = x >= R(0) ? R(1) : e;
  return numerator / (R(1) + e);
}

// The gates run over tiles of whole rows, up to 64 gates each (channels dividing 64; else one row
// a tile), with w and b repeated across the tile: one long contiguous inner loop that
// vectorises, where a loop over a row's few channels did not (a scalar exp and division per
// gate).
struct GateTiles {
  int64_t rows_per_tile, tile;
  explicit GateTiles(int64_t channels)
      : rows_per_tile(channels > 0 && channels <= 64 && 64 % channels == 0 ? 64 / channels : 1),
        tile(rows_per_tile * channels) {}
};

template <class R>
std::vector<R> repeat_over_tile(const R* v, int64_t channels, const GateTiles& tiles) {
  std::vector<R> out(size_t(tiles.tile));
  for (int64_t j = 0; j < tiles.tile; ++j) out[size_t(j)] = v[j % channels];
  return out;
}

// n rows of `channels`: p = sigmoid(w |z| + b) (kept for the backward) and y = p z.
template <class R>
void gate_rows(const R* __restrict xs, const R* w, const R* b, R* __restrict p, R* __restrict ys,
               int64_t n, int64_t channels) {
  const GateTiles tiles(channels);
  const std::vector<R> wt = repeat_over_tile(w, channels, tiles);
  const std::vector<R> bt = repeat_over_tile(b, channels, tiles);
  const R* __restrict wv = wt.data();
  const R* __restrict bv = bt.data();
  for (int64_t i = 0; i < n; i += tiles.rows_per_tile) {
    const int64_t len = std::min(tiles.rows_per_tile, n - i) * channels;
    const R* x = xs + 2 * i * channels;
    R* y = ys + 2 * i * channels;
    R* pi = p + i * channels;
    for (int64_t j = 0; j < len; ++j) {
      const R zr = x[2 * j], zi = x[2 * j + 1];
      const R gate = stable_sigmoid(wv[j] * std::sqrt(zr * zr + zi * zi) + bv[j]);
      pi[j] = gate;
      y[2 * j] = gate * zr;
      y[2 * j + 1] = gate * zi;
    }
  }
}

// The backward pass of gate_rows: with g = dL/dy, r = |z|, s = p (1 - p), q = Re(conj(g) z),
//   gw[c] += sum_i s r q,   gb[c] += sum_i s q,   gz = p g + (s w / r) q z  (if kInput),
// the sums kept per tile position (in row order) and folded into channels at the end in
// position order (a fixed order: the result depends on nothing but the shapes).
template <bool kInput, class R>
void gate_rows_backward(const R* __restrict xs, const R* __restrict gs, const R* __restrict p,
                        const R* w, R* __restrict gzs, R* gw, R* gb, int64_t n, int64_t channels) {
  const GateTiles tiles(channels);
  const std::vector<R> wt = repeat_over_tile(w, channels, tiles);
  std::vector<R> gwt(size_t(tiles.tile)), gbt(size_t(tiles.tile));
  const R* __restrict wv = wt.data();
  R* __restrict gwv = gwt.data();
  R* __restrict gbv = gbt.data();
  for (int64_t i = 0; i < n; i += tiles.rows_per_tile) {
    const int64_t len = std::min(tiles.rows_per_tile, n - i) * channels;
    const R* x = xs + 2 * i * channels;
    const R* g = gs + 2 * i * channels;
    const R* pi = p + i * channels;
    R* gz = gzs + (kInput ? 2 * i * channels : 0);
    for (int64_t j = 0; j < len; ++j) {
      const R zr = x[2 * j], zi = x[2 * j + 1], gr = g[2 * j], gi = g[2 * j + 1];
      const R r2 = zr * zr + zi * zi, r = std::sqrt(r2);
      const R s = pi[j] * (R(1) - pi[j]), q = gr * zr + gi * zi;
      gwv[j] += s * r * q;
      gbv[j] += s * q;
      if constexpr (kInput) {
        // r2 > 0 guards 0/0; the select keeps the loop branch-free.
        const R t = s * wv[j] * q / (r2 > R(0) ? r : R(1));
        gz[2 * j] = pi[j] * gr + t * zr;
        gz[2 * j + 1] = pi[j] * gi + t * zi;
      }
    }
  }
  for (int64_t j = 0; j < tiles.tile; ++j) {
    gw[j % channels] += gwv[j];
    gb[j % channels] += gbv[j];
  }
}

}  // namespace norm_gate
CVGNN_KERNELS_END
}  // namespace cvgnn::core::kernels
