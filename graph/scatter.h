// Differentiable scatters and gathers of rows: node tensors [N, ...] and edge tensors [E, ...]
// (rows along the first axis), for T in {float, double, complex<float>, complex<double>}.
//
//   gather(x, index)               out[k] = x[index[k]]
//   gather_source(x, G)            out[e] = x[src[e]]   (gather(x, G.src()), the same values)
//   gather_target(x, G)            out[e] = x[dst[e]]   (gather(x, G.dst()))
//   scatter_sum(src, index, N)     out[i] = sum over k with index[k] = i of src[k]
//   scatter_mean(src, index, N)    the same / max(count_i, 1): 0 for nodes with no entry
//   edge_sum(e, G)_i   = sum_{edges k = j -> i} e_k                        (in CSR order)
//   edge_mean(e, G)_i  = (1 / max(count_i, 1)) * sum_{edges k = j -> i} e_k
// edge_sum and edge_mean stream the graph's CSR by destination, and their backward writes each
// edge's gradient row once (deterministic, no atomics). The graph's gathers sum their gradient
// over each node's outgoing (gather_source) or incoming (gather_target) edges through the CSR,
// in parallel, the same bits as gather's serial scatter-add (each node's rows in edge order).
// Counts are real and every output has exactly N rows (SPEC.md section 4); gradients follow SPEC.md
// section 3. The per-node maxima and minima are in extremes.h.
#pragma once

#include <cstdint>

#include "cvgnn/core/index.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

template <class T>
core::Variable<T> gather(const core::Variable<T>& x, const core::Index& index);

template <class T>
core::Variable<T> gather_source(const core::Variable<T>& x, const Graph& graph);
template <class T>
core::Variable<T> gather_target(const core::Variable<T>& x, const Graph& graph);

template <class T>
core::Variable<T> scatter_sum(const core::Variable<T>& src, const core::Index& index,
                              int64_t num_nodes);

template <class T>
core::Variable<T> scatter_mean(const core::Variable<T>& src, const core::Index& index,
                               int64_t num_nodes);

// out_i = sum over incoming edges of edge_values[e] (in CSR order); [E, ...] -> [N, ...].
template <class T>
core::Variable<T> edge_sum(const core::Variable<T>& edge_values, const Graph& graph);

// edge_values has E rows, in the graph's edge order.
template <class T>
core::Variable<T> edge_mean(const core::Variable<T>& edge_values, const Graph& graph);

}  // namespace cvgnn::graph
