// Graph transforms for layers such as GCN (PyG's add_self_loops, gcn_norm, degree):
//   add_self_loops(G)        one edge i -> i per node, appended after G's edges
//   gcn_normalization(G)     w_e = 1 / sqrt(d_src * d_dst) per edge, d = in-degree
//   in_degree_tensor(G)      the in-degree of every node as [N, 1]
#pragma once

#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

// G with one self loop i -> i per node appended (edge ids E .. E + N - 1, in node order), as PyG's
// add_self_loops does (it also appends; it never removes existing loops, neither does this).
// A loop's rotation is 1 and its angle 0 (rot_ii = exp(i(theta_i - theta_i))); rotations and
// angles are present in the result when they are in G (a graph without edges counts as having
// both). Edge attributes get a row per loop: `fill` ([D], the attributes' dim) or zeros when
// `fill` is empty. Throws core::Error for a fill of another shape, a non-empty fill for a graph
// without edge attributes, or a non-finite fill.
Graph add_self_loops(const Graph& graph, const core::Tensor<core::cdouble>& fill = {});

// [E, 1]: w_e = 1 / sqrt(d_src(e) * d_dst(e)) with d the in-degree (edges counted with
// multiplicity), and 0 where a degree is 0: PyG's gcn_norm without its implicit self loops (call
// add_self_loops first for Kipf & Welling's A + I). With it, a GCN layer is
// rotated_aggregate(x W, G, orders, Reduction::kSum, Variable<double>(gcn_normalization(G))).
core::Tensor<double> gcn_normalization(const Graph& graph);

// [N, 1]: incoming edges per node (a node without any: 0).
core::Tensor<double> in_degree_tensor(const Graph& graph);

}  // namespace cvgnn::graph
