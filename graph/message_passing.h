// Differentiable message-passing primitives on node tensors [N, ...] and edge tensors [E, ...]
// (rows along the first axis), for T in {float, double, complex<float>, complex<double>}.
//
// Generic building blocks:
//   gather(x, index)                    out[k] = x[index[k]]
//   scatter_sum(src, index, N)          out[i] = sum over k with index[k] = i of src[k]
//   scatter_mean(src, index, N)         the same / max(count_i, 1): 0 for nodes with no entry
// Fused aggregations over a Graph's CSR (incoming edges j -> i of node i), which never build the
// E x C message tensor and whose backward passes walk the transposed CSR, writing each gradient
// row once (deterministic, no atomics):
//   rotated_mean(x, G)_i  = (1 / max(count_i, 1)) * sum_{j -> i} rot_ij * x_j   (complex x only)
//   mean_aggregate(x, G)_i = (1 / max(count_i, 1)) * sum_{j -> i} x_j
//   edge_mean(e, G)_i      = (1 / max(count_i, 1)) * sum_{edges k = j -> i} e_k
// Counts are real and every output has exactly N rows (SPEC.md section 4). Rotations are held in
// double and cast to the tensor's precision. Gradients follow SPEC.md section 3, so the backward
// of rotated_mean is grad_x_j = sum_{j -> i} conj(rot_ij) * g_i / max(count_i, 1).
#pragma once

#include <cstdint>

#include "cvgnn/core/index.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/aggregations.h"  // the order-aware aggregations, edge softmax, max / min
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

template <class T>
core::Variable<T> gather(const core::Variable<T>& x, const core::Index& index);

template <class T>
core::Variable<T> scatter_sum(const core::Variable<T>& src, const core::Index& index,
                              int64_t num_nodes);

template <class T>
core::Variable<T> scatter_mean(const core::Variable<T>& src, const core::Index& index,
                               int64_t num_nodes);

// T = complex<float> or complex<double>; x has N rows. Throws if the graph has no rotations.
template <class T>
core::Variable<T> rotated_mean(const core::Variable<T>& x, const Graph& graph);

template <class T>
core::Variable<T> mean_aggregate(const core::Variable<T>& x, const Graph& graph);

// edge_values has E rows, in the graph's edge order.
template <class T>
core::Variable<T> edge_mean(const core::Variable<T>& edge_values, const Graph& graph);

}  // namespace cvgnn::graph
