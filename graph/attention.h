// Differentiable attention over a Graph's incoming edges, for building layers such as graph
// attention (PyG's softmax aggregation, GAT's scores), on real scores and logits and on node
// features [N, C] (rows along the first axis; edge tensors [E, H] in the graph's edge order).
//
//   edge_softmax(s, G)        alpha_e = exp(s_e - max_i) / sum_{e' -> i} exp(s_e' - max_i), per
//                             head
//   additive_attention(a, b, G, slope)   alpha = edge_softmax(leaky_relu(a_j + b_i)) per edge
//       e = j -> i and head, from per-node logits (GAT's scores), without building the scores;
//       additive_attention([a b], G, slope) takes both in one [N, 2H] tensor
//   attention_aggregate(x, [a b], G, orders, slope)   rotated_aggregate (rotated_aggregation.h)
//       weighted by it, one op
//
// The kernels stream the CSR by destination forward and the transposed CSR backward; every
// gradient row is written once (deterministic, no atomics). Gradients follow SPEC.md section 3.
#pragma once

#include <type_traits>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// Softmax over each node's incoming edges, per head: scores [E, H] (or [E]) real, result of the
// same shape. Stable for every finite input (the node's maximum is subtracted first); a score of
// -inf gets weight 0 (a node whose scores are all -inf gets all 0). NaN or +inf -> core::Error.
// Backward: grad_s_e = alpha_e (g_e - sum_{e' -> i} alpha_e' g_e').
template <class R>
core::Variable<R> edge_softmax(const core::Variable<R>& scores, const Graph& graph);

// GAT's attention weights from per-node logits, in one kernel:
//   s[e, h] = leaky_relu(source_logits[j, h] + target_logits[i, h], negative_slope)
//   alpha = edge_softmax(s, G)                                  for every edge e = j -> i,
// i.e. edge_softmax(leaky_relu(gather(a, src) + gather(b, dst))) without the [E, H] scores and
// their five nodes. source_logits and target_logits: [N, H] real (order 0; for an equivariant
// layer, built from invariants such as |h|); result [E, H] in edge order. NaN or +inf in a logit,
// or a non-finite slope -> core::Error. Gradients to both logits, with leaky_relu' = slope at 0
// (as PyTorch).
template <class R>
core::Variable<R> additive_attention(const core::Variable<R>& source_logits,
                                     const core::Variable<R>& target_logits, const Graph& graph,
                                     std::type_identity_t<R> negative_slope);
// The same with both terms in one tensor, logits [N, 2H]: columns [0, H) are the source terms a,
// [H, 2H) the target terms b (one op's output, such as ComplexGATConv's per-head logits, used
// without slicing it; its gradient is one [N, 2H] tensor).
template <class R>
core::Variable<R> additive_attention(const core::Variable<R>& logits, const Graph& graph,
                                     std::type_identity_t<R> negative_slope);

// rotated_aggregate(x, G, orders, kSum, additive_attention(logits, G, negative_slope)) as one op
// (a GAT layer's aggregation; what nn::aggregate runs for Message::scored_additive with paired
// logits): the same values, and the same gradients up to rounding, with the softmax's backward
// folded into the aggregation's weight gradient: no [E, H] gradient of the weights is written,
// and the softmax's per-node sum is taken as Re <g_i, out_i> per head instead of over the edges.
// x: [N, C], logits: [N, 2H] with H dividing C, orders: dim C. Errors as the two ops'.
template <class T>
core::Variable<T> attention_aggregate(const core::Variable<T>& x,
                                      const core::Variable<core::real_t<T>>& logits,
                                      const Graph& graph, const RotationOrders& orders,
                                      std::type_identity_t<core::real_t<T>> negative_slope);

}  // namespace cvgnn::graph
