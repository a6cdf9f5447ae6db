// PairAttentionConv: multi-head attention whose scores are invariant pair products of the two
// ends of an edge (the SE(3)-Transformer's and Equiformer's dot-product attention, in the
// plane), on channels of any rotation order:
//   q, k, v  = x W_q, x W_k, x W_v                  [N, H D] each (one EquivariantLinear)
//   s_e,h    = Re( sum_{c in head h} conj(q_i[c]) rot_ij^{k_c} k_j[c] ) / sqrt(D)   order 0
//   alpha    = softmax of s over the incoming edges of each node, per head
//   y_i      = sum_{e = j -> i} alpha_e,h rot_ij^{k_c} v_j[c]     (heads concatenated)
// The scores are one fused pass over the edges (graph::pair_products) and the weighted sum the
// fused softmax aggregation: no [E, C] tensor. A node without incoming edges gets 0.
#pragma once

#include <cstdint>

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"

namespace cvgnn::nn {

template <class R>
class PairAttentionConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  // out_per_head: the orders of one head (D channels); the layer returns `heads` copies of them.
  // Throws core::Error for heads < 1 or a head without channels.
  PairAttentionConv(graph::RotationOrders in, graph::RotationOrders out_per_head, int64_t heads,
                    core::Generator& gen);
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  int64_t heads() const { return heads_; }
  const graph::RotationOrders& head_orders() const { return head_orders_; }
  // The attention logits s [E, H] of the layer's input x.
  core::Variable<R> scores(const core::Variable<C>& x, const graph::Graph& graph) const;

  EquivariantLinear<R> linear;  // x -> [q | k | v]

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;

 private:
  int64_t heads_;
  graph::RotationOrders head_orders_;
};

extern template class PairAttentionConv<float>;
extern template class PairAttentionConv<double>;

}  // namespace cvgnn::nn
