// Internal (not installed): the input checks the rotated and edge-conditioned aggregations
// share (rotated_aggregation.cpp, attention_aggregate.cpp, conditioned_aggregation.cpp): node
// features against their rotation orders and the graph, and per-edge weights against the heads.
#pragma once

#include <cstdint>
#include <string>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph::detail {

inline void check_orders_fit(const RotationOrders& orders, int64_t channels, const char* op,
                             const char* what) {
  if (orders.dim() != channels)
    throw core::Error(std::string(op) + ": the rotation orders " + orders.to_string() +
                      " describe " + std::to_string(orders.dim()) + " channels but " + what +
                      " has " + std::to_string(channels) + " per row");
}

template <class T>
void check_orders_dtype(const RotationOrders& orders, const Graph& graph, const char* op) {
  if (!core::is_complex_v<T> && !orders.is_invariant())
    throw core::Error(std::string(op) + ": real features can only have rotation order 0, not " +
                      orders.to_string() + " (use a complex dtype)");
  if (!orders.is_invariant() && !graph.has_rotations())
    throw core::Error(std::string(op) + ": channels of order != 0 (" + orders.to_string() +
                      ") need the graph's edge rotations, and it has none");
}

// Checks node features `what` [N, ...] against the graph and their orders; returns the channels.
template <class T>
int64_t check_node_features(const core::Tensor<T>& xv, const Graph& graph,
                            const RotationOrders& orders, const char* op, const char* what = "x") {
  check_rows(xv.shape(), graph.num_nodes(), op, what);
  const int64_t channels = row_size(xv.shape());
  check_orders_fit(orders, channels, op, what);
  check_orders_dtype<T>(orders, graph, op);
  return channels;
}

// The heads H of per-edge weights [E, H] (or [E]: one head), checked against the graph and the
// C channels they weigh (H must divide C).
inline int64_t check_edge_weights(const core::Shape& ws, const Graph& graph, int64_t channels,
                                  const char* op) {
  if ((ws.rank() != 1 && ws.rank() != 2) || ws[0] != graph.num_edges())
    throw core::Error(std::string(op) + ": edge_weights of shape " + ws.to_string() + " must be [" +
                      std::to_string(graph.num_edges()) + ", H] (one row per edge)");
  const int64_t heads = ws.rank() == 2 ? ws[1] : 1;
  if (heads < 1 || channels % heads != 0)
    throw core::Error(std::string(op) + ": edge_weights has " + std::to_string(heads) +
                      " heads, which must divide the " + std::to_string(channels) +
                      " channels of x");
  return heads;
}

}  // namespace cvgnn::graph::detail
