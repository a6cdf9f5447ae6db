// InvariantGatedConv: messages gated by a learned function of the edge's invariants, with its
// nonlinearity before the aggregation (EGNN's edge MLP, PaiNN's filters), on channels of any
// rotation order:
//   h         = x W                                          (EquivariantLinear, in -> out)
//   s_e       = [ |x_i|, |x_j|, Re(conj(x_i) rot_ij^k x_j), b(l_ij) ]   per channel, order 0
//   g_e       = MLP(s_e)                                     [E, C_out] (SiLU hidden layers)
//   y_i       = mean (or sum) over e = j -> i of g_e * rot_ij^k h_j
// |.| and Re(conj(x_i) rot x_j) (the pair products of x with itself, graph::pair_products with
// one head per channel) are invariant, so the gates are too. b(l) is a radial basis of the
// relative position's length (radial_basis.h) when the layer is built with use_lengths, read
// from edge attribute column attribute_column. The gated sum is one fused pass
// (graph::conditioned_aggregate with one real weight per edge and channel).
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/layers/invariant_mlp.h"
#include "cvgnn/nn/layers/radial_basis.h"

namespace cvgnn::nn {

struct GatedConvOptions {
  std::vector<int64_t> hidden = {32};  // the gate network's hidden widths
  bool use_lengths = false;            // add b(l_ij) to the invariants
  int64_t attribute_column = 0;        // r_ij among the graph's edge attributes (use_lengths)
  RadialBasis radial;                  // b (use_lengths)
  Aggregation aggregation = Aggregation::kMean;  // kMean or kSum
};

template <class R>
class InvariantGatedConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  InvariantGatedConv(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
                     GatedConvOptions options = {});
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  const GatedConvOptions& options() const { return options_; }
  // The invariants s_e [E, 3 C_in (+ B)] the gates are made from.
  core::Variable<R> edge_invariants(const core::Variable<C>& x, const graph::Graph& graph) const;

  EquivariantLinear<R> linear;  // W
  InvariantMLP<R> gate;         // s_e -> g_e

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;

 private:
  GatedConvOptions options_;
};

extern template class InvariantGatedConv<float>;
extern template class InvariantGatedConv<double>;

}  // namespace cvgnn::nn
