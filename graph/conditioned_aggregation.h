// Fused, differentiable edge-conditioned messages over a Graph's CSR: the rotated aggregation
// of rotated_aggregation.h with each edge's message multiplied by per-edge quantities of known
// rotation order, and the invariant pair products that score attention, without an [E, C]
// message tensor. Node tensors [N, C] complex (any row shape with C elements), edge tensors
// [E, H] in the graph's edge order, H dividing C and head(c) = c / (C / H).
//
// The edge attribute factor. For column d of the graph's edge attributes, r_e (of rotation
// order o in the receiver's frame, Graph::edge_attribute_orders), and a power p,
//   Y_p(r) = r^p (p >= 0),  conj(r)^{-p} (p < 0),
// the planar counterpart of a spherical harmonic: of order p o, and the pure phase e^{i p phi}
// of the relative position's angle when r is its unit vector. `attribute_powers` gives each
// channel its power as rotation orders (dim C; "4x0+4x1+4x-1": channels 4-7 times r, 8-11 times
// conj(r)); dim 0 means no attribute.
//
//   conditioned_aggregate(x, G, orders, reduction, w, powers, d)
//       out_i[c] = reduce_{e = j -> i} w[e, head(c)] Y_{p_c}(r_e) rot_ij^{k_c} x_j[c]
//       w: [E, H] real (order-0 gates) or complex (per-edge complex weights), or undefined (1).
//       Channel c of the result has order k_c + p_c o (conditioned_orders). kSum or kMean
//       (divides by max(count_i, 1)).
//   pair_products(q, p, G, orders, H, powers, d)
//       z[e, h] = sum_{c in head h} conj(q_i[c]) Y_{p_c}(r_e) rot_ij^{k_c} p_j[c]   [E, H] complex
//       for e = j -> i, orders: p's. It is invariant when q's channel orders are
//       conditioned_orders(orders, powers, o): then Re z and |z| are attention logits built from
//       Re(conj(W h_i) rot_ij^k (V h_j)) without an [E, C] tensor.
//
// Gradients (SPEC.md section 3) go to x, q, p and w; the edge attributes are a constant of the
// graph. Each pass streams the CSR by destination or its transpose and writes every gradient row
// once (no atomics), so results are the same bits at every thread count. A node without incoming
// edges gets 0.
#pragma once

#include <cstdint>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// The channel orders of conditioned_aggregate's result: k_c + p_c * attribute_order (powers of
// dim 0: the orders themselves). Throws core::Error unless powers has dim 0 or orders.dim().
RotationOrders conditioned_orders(const RotationOrders& orders,
                                  const RotationOrders& attribute_powers, int attribute_order);

// T = complex<float> or complex<double>; W = real_t<T> or T. Throws core::Error naming the
// problem for: x not [N, C] with C = orders.dim(), weights not [E, H] (or [E]) with H dividing
// C, powers of another dim than 0 or C, nonzero powers on a graph without edge attributes or with
// `attribute_column` out of range, and orders != 0 on a graph without rotations.
template <class T, class W>
core::Variable<T> conditioned_aggregate(const core::Variable<T>& x, const Graph& graph,
                                        const RotationOrders& orders, Reduction reduction,
                                        const core::Variable<W>& edge_weights,
                                        const RotationOrders& attribute_powers = {},
                                        int64_t attribute_column = 0);

// T = complex<float> or complex<double>; q and p [N, C] of the same shape, C = orders.dim(),
// heads >= 1 dividing C. Errors as conditioned_aggregate's.
template <class T>
core::Variable<T> pair_products(const core::Variable<T>& q, const core::Variable<T>& p,
                                const Graph& graph, const RotationOrders& orders, int64_t heads,
                                const RotationOrders& attribute_powers = {},
                                int64_t attribute_column = 0);

}  // namespace cvgnn::graph
