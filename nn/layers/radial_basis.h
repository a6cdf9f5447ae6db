// Radial bases of edge lengths, the inputs of a layer's radial network (NequIP, DimeNet, SchNet):
// for a length l and cutoff c, with d = l / c,
//   kBessel    b_n(l) = sqrt(2 / c) sin(n pi d) / l                       n = 1 .. B
//   kGaussian  b_n(l) = exp(-(l - mu_n)^2 / (2 s^2)),  mu_n = c (n - 1) / (B - 1), s = c / B
// each times the smooth polynomial cutoff (DimeNet's envelope, p = 6)
//   u(d) = 1 - (p + 1)(p + 2) / 2 d^p + p (p + 2) d^(p + 1) - p (p + 1) / 2 d^(p + 2)   (d < 1)
// and 0 for l >= c, so that an edge's weights and their derivative go to 0 as it leaves the
// cutoff. b_n(0) is the limit sqrt(2 / c) n pi / c. Lengths are order 0: the bases are invariant.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::nn {

enum class RadialBasisKind { kBessel, kGaussian };

struct RadialBasis {
  RadialBasisKind kind = RadialBasisKind::kBessel;
  int64_t count = 8;    // B
  double cutoff = 1.0;  // c

  // Throws core::Error for count < 1 or a cutoff that is not finite and > 0.
  void check() const;
  std::string to_string() const;  // "bessel:8:1" (kind:count:cutoff)
  // Parses to_string()'s form; throws core::Error naming the bad part.
  static RadialBasis parse(const std::string& text);
};

// The polynomial cutoff u(l / c) above.
double radial_cutoff(double length, double cutoff);

// The basis of each length [E] or [E, 1] as [E, B] (lengths >= 0 and finite, else core::Error).
template <class R>
core::Tensor<R> radial_basis(const core::Tensor<double>& lengths, const RadialBasis& basis);

// The basis of the lengths of column `column` of a graph's edge attributes (the relative
// position's), computed once per graph and basis and kept in Graph::memo.
template <class R>
std::shared_ptr<const core::Tensor<R>> edge_radial_basis(const graph::Graph& graph, int64_t column,
                                                         const RadialBasis& basis);

// The widths of a radial network {B, hidden..., outputs} (outputs at least 1), after checking
// the basis.
std::vector<int64_t> radial_network_widths(const RadialBasis& basis,
                                           const std::vector<int64_t>& hidden, int64_t outputs);

// Throws core::Error naming `layer` unless the graph has edge attributes with a column `column`
// of rotation order 1 (a relative position in the receiver's frame).
void check_relative_position(const graph::Graph& graph, int64_t column, const char* layer);

}  // namespace cvgnn::nn
