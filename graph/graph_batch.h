// GraphBatch: many graphs collated into one disjoint graph, as PyG's Batch does. Graph b's nodes
// become rows ptr[b] .. ptr[b+1]-1 of the batch (ptr = prefix sums of node counts, ptr[0] = 0),
// its edges keep their order and are offset by ptr[b], and batch[v] is the graph of node v.
// Empty graphs and isolated nodes are fine. Aggregations on the batched graph equal the
// per-graph ones, since no edge crosses graphs.
//
// The batch has edge rotations (angles) when every member has them; otherwise it has none. Edge
// attributes are collated in edge order (rows edge_ptr[b] .. edge_ptr[b+1]-1 are graph b's):
// every member must have them with the same orders, or none may (otherwise core::Error).
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/core/index.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"

namespace cvgnn::graph {

class GraphBatch {
 public:
  GraphBatch();  // no graphs
  explicit GraphBatch(const std::vector<Graph>& graphs);

  const Graph& graph() const { return graph_; }  // the disjoint union
  int64_t num_graphs() const { return int64_t(ptr_.size()) - 1; }
  int64_t num_nodes() const { return graph_.num_nodes(); }
  int64_t num_edges() const { return graph_.num_edges(); }

  const std::vector<int64_t>& ptr() const { return ptr_; }            // [B + 1] node offsets
  const std::vector<int64_t>& edge_ptr() const { return edge_ptr_; }  // [B + 1] edge offsets
  const core::Index& batch() const { return batch_; }                 // [N] graph id per node
  int64_t graph_num_nodes(int64_t b) const { return ptr_.at(b + 1) - ptr_.at(b); }

  // Node tensors [n_b, ...] stacked into [N, ...] (each part must have its graph's row count).
  template <class T>
  core::Tensor<T> collate_nodes(const std::vector<core::Tensor<T>>& parts) const;
  // [N, ...] back to one [n_b, ...] per graph; the Variable form is differentiable.
  template <class T>
  std::vector<core::Tensor<T>> split_nodes(const core::Tensor<T>& nodes) const;
  template <class T>
  std::vector<core::Variable<T>> split_nodes(const core::Variable<T>& nodes) const;
  // [E, ...] back to one [e_b, ...] per graph.
  template <class T>
  std::vector<core::Tensor<T>> split_edges(const core::Tensor<T>& edges) const;

 private:
  Graph graph_;
  std::vector<int64_t> ptr_, edge_ptr_;
  core::Index batch_;
};

}  // namespace cvgnn::graph
