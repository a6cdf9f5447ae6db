// Differentiable per-node maxima and minima of rows, for real R (float, double): over a node's
// incoming edges (edge tensors [E, ...] in the graph's edge order) or over any index, like
// scatter_sum (scatter.h). Every output has exactly N rows, and a node with nothing arriving
// gets 0. Each backward writes every gradient row once (deterministic, no atomics).
#pragma once

#include <cstdint>

#include "cvgnn/core/index.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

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

}  // namespace cvgnn::graph
