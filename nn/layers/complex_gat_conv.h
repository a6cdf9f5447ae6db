// ComplexGATConv: multi-head graph attention on complex channels typed by rotation order, with
// attention scores built from order-0 quantities only, so the layer stays equivariant:
//   h     = x W                                          [N, H * C_head] (EquivariantLinear)
//   s_e,h = LeakyReLU( a_src,h . |h_j,h| + a_dst,h . |h_i,h| )     per edge e = j -> i, head h
//   alpha = softmax of s over the incoming edges of each node, per head
//   y_i,h = sum_{j -> i} alpha_e,h rot_ij^k h_j,h         (concatenated over heads, or averaged)
// |h| is invariant under any frame change, so the scores are too (the moduli play the part of
// GAT's projections a^T W x). The scores cost O(N H C + E H); the weighted rotated sum is one
// fused CSR pass. A node without incoming edges gets 0. With self_loops, each node also attends
// to itself (the graph gets one i -> i edge per node, rotation 1, at every forward).
#pragma once

#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"

namespace cvgnn::nn {

struct GATOptions {
  int64_t heads = 1;
  bool concat = true;  // concatenate heads (else average them)
  double negative_slope = 0.2;
  bool self_loops = false;
  bool bias = false;  // on order-0 outputs
};

template <class R>
class ComplexGATConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  // out_per_head: the orders of one head's output; the layer returns heads copies of it
  // (concat) or one (average).
  ComplexGATConv(graph::RotationOrders in, graph::RotationOrders out_per_head, core::Generator& gen,
                 GATOptions options = {});
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  const GATOptions& options() const { return options_; }

  EquivariantLinear<R> linear;
  core::Variable<R> attention_source;  // a_src, [H * C_head]
  core::Variable<R> attention_target;  // a_dst, [H * C_head]

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;
  core::Variable<C> update(const core::Variable<C>& aggregated, const core::Variable<C>& h,
                           const graph::Graph& graph) const override;

 private:
  GATOptions options_;
  graph::RotationOrders head_orders_, all_heads_;
  core::Variable<C> bias_, bias_mask_;
};

extern template class ComplexGATConv<float>;
extern template class ComplexGATConv<double>;

}  // namespace cvgnn::nn
