// Fused, differentiable aggregations of node features over a Graph's CSR (incoming edges j -> i
// of node i), each neighbour's channels brought into i's frame: node tensors [N, C] (any row
// shape with C elements), edge weights [E, H] in the graph's edge order.
//
//   rotated_mean(x, G)_i   = (1 / max(count_i, 1)) * sum_{j -> i} rot_ij * x_j   (complex x only)
//   mean_aggregate(x, G)_i = (1 / max(count_i, 1)) * sum_{j -> i} x_j
//   rotated_aggregate(x, G, orders, reduction, w)
//       out_i[c] = reduce_{e = j -> i} w[e, head(c)] * rot_ij^{k_c} * x_j[c]
//       with k_c the rotation order of channel c and head(c) = c / (C / H): each channel block of
//       order k is brought into i's frame by rot_ij^k (SPEC.md section 6), and weighted per edge
//       and head (attention coefficients, GCN normalisation). kSum or kMean (divides by
//       max(count_i, 1), not by the sum of the weights).
//   rotate_edges(e, G, orders)   out[e, c] = rot_e^{k_c} * e[e, c]
//
// The kernels stream the CSR by destination forward and the transposed CSR backward; every
// gradient row is written once (deterministic, no atomics) and no E x C message tensor is built.
// Counts are real and every output has exactly N rows (SPEC.md section 4); a node without
// incoming edges gets 0. Rotations are held in double and cast to the tensor's precision.
// Gradients follow SPEC.md section 3, so the backward of rotated_mean is
// grad_x_j = sum_{j -> i} conj(rot_ij) * g_i / max(count_i, 1).
#pragma once

#include <string_view>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// T = complex<float> or complex<double>; x has N rows. Throws if the graph has no rotations.
template <class T>
core::Variable<T> rotated_mean(const core::Variable<T>& x, const Graph& graph);

template <class T>
core::Variable<T> mean_aggregate(const core::Variable<T>& x, const Graph& graph);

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

// out[e, c] = rot_e^{k_c} * edge_values[e, c]: edge rows of channels in the source's frame,
// brought into the receiver's frame. Real T requires invariant orders (then it is the identity).
// Backward: conj(rot_e^{k_c}) * g.
template <class T>
core::Variable<T> rotate_edges(const core::Variable<T>& edge_values, const Graph& graph,
                               const RotationOrders& orders);

}  // namespace cvgnn::graph
