// Fused, differentiable edge-conditioned messages over a Graph's CSR: the rotated aggregation
// of rotated_aggregation.h with each edge's message multiplied by per-edge quantities of known
// rotation order, and the invariant pair products that score attention, without an [E, C]
// message tensor. Node tensors [N, C] complex (any row shape with C elements), edge tensors
// [E, H] in the graph's edge order, H dividing C and head(c) = c / (C / H).
//
// The edge attribute factor. For an edge attribute r_e (a constant of the graph of rotation order o
// in the receiver's frame, such as a column of Graph::edge_attributes or the unit relative
// position) and a power p,
//   Y_p(r) = r^p (p >= 0),  conj(r)^{-p} (p < 0),
// the planar counterpart of a spherical harmonic: of order p o, and the pure phase e^{i p phi}
// of the relative position's angle when r is its unit vector. EdgeAttributePowers gives each
// channel its power as rotation orders (dim C; "4x0+4x1+4x-1": channels 4-7 times r, 8-11 times
// conj(r)); no powers means no attribute.
//
//   conditioned_aggregate(x, G, orders, reduction, w, {r, powers})
//       out_i[c] = reduce_{e = j -> i} w[e, head(c)] Y_{p_c}(r_e) rot_ij^{k_c} x_j[c]
//       w: [E, H] real (order-0 gates) or complex (per-edge complex weights), or undefined (1).
//       Channel c of the result has order k_c + p_c o (conditioned_orders). kSum or kMean
//       (divides by max(count_i, 1)).
//   pair_products(q, p, G, orders, H, {r, powers})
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
#include <memory>
#include <string>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// An edge attribute and the power of it each channel takes.
struct EdgeAttributePowers {
  // r_e, [E] or [E, 1], in the receiver's frame; no gradient flows to it.
  std::shared_ptr<const core::Tensor<core::cdouble>> attribute;
  // Y_{p_c} for channel c (dim C), or dim 0 for no attribute factor.
  RotationOrders powers;
  // For an attribute that is a constant of the graph (the same values whenever the key is used
  // with the graph, as unit_attribute_powers' are): a Graph::memo key under which the per-edge
  // factors rot^k Y_p(r) are kept, instead of being rebuilt on every call (the same bits).
  std::string constant_key;
  // The attribute's rotation order o (the unit relative position's is 1): channel c of the
  // product has order k_c + p_c o.
  int order = 1;
};

// Column `column` of the graph's edge attributes [E], its unit vectors r / |r| (0 where r = 0)
// and its lengths |r| as [E, 1], each computed once per graph and kept in Graph::memo. Throw
// core::Error if the graph has no edge attributes or the column is out of range.
std::shared_ptr<const core::Tensor<core::cdouble>> edge_attribute_column(const Graph& graph,
                                                                         int64_t column);
std::shared_ptr<const core::Tensor<core::cdouble>> unit_edge_attribute(const Graph& graph,
                                                                       int64_t column);
std::shared_ptr<const core::Tensor<double>> edge_attribute_length(const Graph& graph,
                                                                  int64_t column);
// The powers of a column's unit vectors (unit_edge_attribute), with a constant key and the
// column's order: what the planar tensor-product layers condition on (Y_p of the relative
// position's direction).
EdgeAttributePowers unit_attribute_powers(const Graph& graph, int64_t column,
                                          RotationOrders powers);

// The channel orders of conditioned_aggregate's result: k_c + p_c * attribute_order (powers of
// dim 0: the orders themselves). Throws core::Error unless powers has dim 0 or orders.dim().
RotationOrders conditioned_orders(const RotationOrders& orders,
                                  const RotationOrders& attribute_powers, int attribute_order);
// The same for an attribute's powers and order.
RotationOrders conditioned_orders(const RotationOrders& orders,
                                  const EdgeAttributePowers& attribute);

// T = complex<float> or complex<double>; W = real_t<T> or T. Throws core::Error naming the
// problem for: x not [N, C] with C = orders.dim(), weights not [E, H] (or [E]) with H dividing
// C, powers of another dim than 0 or C, nonzero powers without an attribute of E rows, and
// orders != 0 on a graph without rotations.
template <class T, class W>
core::Variable<T> conditioned_aggregate(const core::Variable<T>& x, const Graph& graph,
                                        const RotationOrders& orders, Reduction reduction,
                                        const core::Variable<W>& edge_weights,
                                        const EdgeAttributePowers& attribute = {});

// T = complex<float> or complex<double>; q and p [N, C] of the same shape, C = orders.dim(),
// heads >= 1 dividing C. Errors as conditioned_aggregate's.
template <class T>
core::Variable<T> pair_products(const core::Variable<T>& q, const core::Variable<T>& p,
                                const Graph& graph, const RotationOrders& orders, int64_t heads,
                                const EdgeAttributePowers& attribute = {});

}  // namespace cvgnn::graph
