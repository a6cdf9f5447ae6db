#include "cvgnn/nn/layers/norm_gate.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

using core::Node;
using core::Tensor;
using core::Variable;

namespace {

// sigmoid with exp of a non-positive number only (no overflow for large |x|); branch-free so
// the loops below vectorise (core::detail::real_exp is a vectorisable exp for float).
template <class R>
R stable_sigmoid(R x) {
  const R e = core::detail::real_exp(-std::abs(x));
  const R numerator = x >= R(0) ? R(1) : e;
  return numerator / (R(1) + e);
}

// The gates run over tiles of whole rows, up to 64 gates each (channels dividing 64; else one row
// a tile), with w and b repeated across the tile: one long contiguous inner loop that
// vectorises, where a loop over a row's few channels did not (it was a scalar exp and division
// per gate, an eighth of a GCN training step).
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

// The backward pass of gate_rows (see norm_gate): input gradient (if kInput) and per-channel
// sums, kept per tile position and folded into channels at the end (a fixed order: the result
// does not depend on anything but the shapes).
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

// y = p z with p = sigmoid(w |z| + b), fused into one pass over the interleaved (re, im) storage
// (one node instead of abs, mul, add, sigmoid, to_complex and mul; |z| = sqrt(re^2 + im^2),
// without hypot's overflow guard: features are nowhere near 1e19). The gates p are kept for
// backward.
template <class R>
Variable<std::complex<R>> norm_gate(const Variable<std::complex<R>>& z, const Variable<R>& scale,
                                    const Variable<R>& bias) {
  using C = std::complex<R>;
  const Tensor<C>& x = z.value();
  const int64_t n = x.dim(0), channels = x.dim(1);
  const R* w = scale.value().data();
  const R* b = bias.value().data();
  const R* xs = reinterpret_cast<const R*>(x.data());
  auto out = Tensor<C>::uninitialized(x.shape());
  R* ys = reinterpret_cast<R*>(out.data());
  auto gates = std::make_shared<Tensor<R>>(Tensor<R>::uninitialized(x.shape()));
  R* p = gates->data();
  gate_rows(xs, w, b, p, ys, n, channels);
  Node<C>* pz = z.node();
  Node<R>*pw = scale.node(), *pb = bias.node();
  // With g = dL/dy (PyTorch's convention), r = |z|, s = p (1 - p) and q = Re(conj(g) z):
  //   dL/dw_c = sum_i s r q,   dL/db_c = sum_i s q,   grad_z = p g + (s w / r) q z
  // (the last term -> 0 as z -> 0, since q = O(r)).
  return core::make_result<C>(
      std::move(out),
      [pz, pw, pb, gates](Node<C>& self) {
        const int64_t n = pz->value.dim(0), channels = pz->value.dim(1);
        const R* xs = reinterpret_cast<const R*>(pz->value.data());
        const R* gs = reinterpret_cast<const R*>(self.grad.data());
        const R* p = gates->data();
        const R* w = pw->value.data();
        const bool want_z = pz->requires_grad;
        auto gz = Tensor<C>::uninitialized(want_z ? pz->value.shape() : core::Shape{0});
        R* gzs = reinterpret_cast<R*>(gz.data());
        Tensor<R> gw(core::Shape{channels}), gb(core::Shape{channels});
        if (want_z)
          gate_rows_backward<true>(xs, gs, p, w, gzs, gw.data(), gb.data(), n, channels);
        else
          gate_rows_backward<false>(xs, gs, p, w, gzs, gw.data(), gb.data(), n, channels);
        if (want_z) pz->accumulate_grad(std::move(gz));
        core::send_grad(pw, std::move(gw));
        core::send_grad(pb, std::move(gb));
      },
      z, scale, bias);
}

}  // namespace

template <class R>
NormGate<R>::NormGate(graph::RotationOrders orders) : orders_(std::move(orders)) {
  const int64_t c = orders_.dim();
  scale = this->register_parameter("scale", core::Tensor<R>::full({c}, R(1)));
  bias = this->register_parameter("bias", core::Tensor<R>(core::Shape{c}));
}

template <class R>
core::Variable<std::complex<R>> NormGate<R>::forward(const core::Variable<C>& z) const {
  if (z.value().rank() != 2 || z.dim(1) != orders_.dim())
    throw core::Error("NormGate: expects input [N, " + std::to_string(orders_.dim()) + "], got " +
                      z.shape().to_string());
  return norm_gate(z, scale, bias);
}

template <class R>
core::Variable<std::complex<R>> NormGate<R>::forward(const core::Variable<C>& z,
                                                     const graph::Graph& graph) const {
  this->check_input(z, graph, "NormGate");
  return forward(z);
}

template class NormGate<float>;
template class NormGate<double>;

}  // namespace cvgnn::nn
