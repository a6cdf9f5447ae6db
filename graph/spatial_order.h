// spatial_order: a node numbering that puts nodes that are close in the plane close in memory.
// Message passing reads one neighbour row per edge; with nodes numbered at random (positions
// drawn in any order) those reads miss the caches once rows no longer fit in them, and a large
// graph's aggregation runs at memory latency instead of bandwidth. Numbering nodes along a
// Z-order (Morton) curve over cells of the communication radius keeps most neighbours within a
// few cache-resident rows. Renumber once, before building the graph; a GNN is permutation
// equivariant, so outputs are the same rows in the new order.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

// order[k] = the original index of the node that goes to row k: nodes sorted by the Z-order
// index of their cell (cells of side `cell`, e.g. the radius), ties by original index.
// positions: [N, 2]. Throws core::Error for a wrong shape, cell <= 0 or NaN, or a non-finite
// position (naming its row).
std::vector<int64_t> spatial_order(const core::Tensor<double>& positions, double cell);

// A refinement of a numbering for the graph kernels' branch predictor: order[k] = the index (in
// `graph`'s numbering) of the node that goes to row k, where each window of `window` consecutive
// rows holds the same nodes as before, sorted by their number of incoming edges (stable). A
// kernel's loop over a row's edges then runs the same number of times for row after row, and
// its exit is predicted. rotated_mean and mean_aggregate already visit the rows of large
// graphs in such an order (docs/graph.md); a numbering that has it too still shortens a large
// graph's forward (its output rows are then written in order). Apply it after spatial_order
// (the windows keep most of its locality), then build the graph again from the renumbered
// nodes. Throws core::Error for window < 1.
std::vector<int64_t> degree_window_order(const Graph& graph, int64_t window = 1024);

// rows of `t` (any rank >= 1) taken in `order`: out[k] = t[order[k]]. Throws core::Error if an
// index is out of range.
template <class T>
core::Tensor<T> permute_rows(const core::Tensor<T>& t, std::span<const int64_t> order);

// The inverse permutation: inverse[order[k]] = k (maps results back to the original numbering).
// Throws core::Error if `order` is not a permutation of 0 .. n-1.
std::vector<int64_t> inverse_permutation(std::span<const int64_t> order);

}  // namespace cvgnn::graph
