// Fused, differentiable aggregations for equivariant message passing, for building layers such
// as graph attention and GCN (PyG's sum / mean / max / softmax aggregations), on node tensors
// [N, C] and edge tensors [E, C] (rows along the first axis, in the graph's edge order).
//
//   rotated_aggregate(x, G, orders, reduction, w)
//       out_i[c] = reduce_{e = j -> i} w[e, head(c)] * rot_ij^{k_c} * x_j[c]
//       with k_c the rotation order of channel c and head(c) = c / (C / H): each channel block of
//       order k is brought into i's frame by rot_ij^k (SPEC.md section 6), and weighted per edge
//       and head (attention coefficients, GCN normalisation). kSum or kMean (divides by
//       max(count_i, 1), not by the sum of the weights).
//   edge_softmax(s, G)        alpha_e = exp(s_e - max_i) / sum_{e' -> i} exp(s_e' - max_i), per
//   head
//   additive_attention(a, b, G, slope)   alpha = edge_softmax(leaky_relu(a_j + b_i)) per edge
//   e = j -> i and head, from per-node logits (GAT's scores), without building the scores;
//   additive_attention([a b], G, slope) takes both in one [N, 2H] tensor
//   attention_aggregate(x, [a b], G, orders, slope)   rotated_aggregate weighted by it, one op
//   edge_sum / edge_max / edge_min (e, G)   per-node reductions of edge rows over incoming
//   edges scatter_max / scatter_min (src, index, N)   the same over any index, like scatter_sum
//   rotate_edges(e, G, orders)   out[e, c] = rot_e^{k_c} * e[e, c]
//
// Like the aggregations of message_passing.h, the fused kernels stream the CSR by destination
// forward and the transposed CSR backward; every gradient row is written once (deterministic, no
// atomics) and no E x C message tensor is built. Every output has exactly N rows, and a node
// without incoming edges gets 0. Gradients follow SPEC.md section 3.
#pragma once

#include <cstdint>
#include <string_view>
#include <type_traits>

#include "cvgnn/core/index.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

enum class Reduction { kSum, kMean };

// x: [N, C] (any row shape with C elements); orders: dim C; a real T requires
// orders.is_invariant(), and a channel of order k != 0 needs the graph's rotations.
// edge_weights: [E, H] (or [E] for H = 1) real, H dividing C, or undefined (all weights 1).
// Gradients go to x and, if it requires grad, to the weights:
//   grad_w[e, h] = s_i * Re(sum_{c in head h} g_i[c] * conj(rot_ij^{k_c} x_j[c])),
// with s_i = 1 (kSum) or 1 / max(count_i, 1) (kMean).
// Uniform order 1 (or 0) without weights runs the rotated_mean (mean_aggregate) kernels.
// constant_weights_key: for weights that are a constant of the graph (no gradient, the same
// values whenever the key is used with this graph, such as a GCN layer's normalisation from
// Graph::memo), a Graph::memo key under which the per-edge coefficients w_e rot_e^k the kernels
// build from them are kept, instead of being rebuilt on every call (the same bits either way).
// A key with weights that require grad, or without weights, is a core::Error.
template <class T>
core::Variable<T> rotated_aggregate(const core::Variable<T>& x, const Graph& graph,
                                    const RotationOrders& orders,
                                    Reduction reduction = Reduction::kSum,
                                    const core::Variable<core::real_t<T>>& edge_weights = {},
                                    std::string_view constant_weights_key = {});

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

// out_i = sum over incoming edges of edge_values[e] (in CSR order); [E, ...] -> [N, ...].
template <class T>
core::Variable<T> edge_sum(const core::Variable<T>& edge_values, const Graph& graph);

// Per column, the largest (smallest) value over incoming edges; 0 for a node without one. The
// gradient goes to the first arg-max in edge order, as torch_scatter does. A NaN wins (the first
// NaN of a column), as torch.max propagates NaN. Real R only.
template <class R>
core::Variable<R> edge_max(const core::Variable<R>& edge_values, const Graph& graph);
template <class R>
core::Variable<R> edge_min(const core::Variable<R>& edge_values, const Graph& graph);

// The same over any index: out[i] = max over k with index[k] = i of src[k] (0 if none).
template <class R>
core::Variable<R> scatter_max(const core::Variable<R>& src, const core::Index& index,
                              int64_t num_nodes);
template <class R>
core::Variable<R> scatter_min(const core::Variable<R>& src, const core::Index& index,
                              int64_t num_nodes);

// out[e, c] = rot_e^{k_c} * edge_values[e, c]: edge rows of channels in the source's frame,
// brought into the receiver's frame. Real T requires invariant orders (then it is the identity).
// Backward: conj(rot_e^{k_c}) * g.
template <class T>
core::Variable<T> rotate_edges(const core::Variable<T>& edge_values, const Graph& graph,
                               const RotationOrders& orders);

}  // namespace cvgnn::graph
