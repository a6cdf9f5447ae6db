#include "cvgnn/graph/graph_transforms.h"

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "cvgnn/core/error.h"

namespace cvgnn::graph {

using core::cdouble;
using core::Error;
using core::Shape;
using core::Tensor;

Graph add_self_loops(const Graph& graph, const Tensor<cdouble>& fill) {
  const int64_t n = graph.num_nodes(), e = graph.num_edges();
  const bool attributes = graph.has_edge_attributes();
  const int64_t d = graph.edge_attribute_orders().dim();
  const bool filled = fill.numel() > 0;
  if (filled && !attributes)
    throw Error("add_self_loops: a fill value of shape " + fill.shape().to_string() +
                " was given but the graph has no edge attributes");
  if (filled && (fill.rank() != 1 || fill.dim(0) != d))
    throw Error("add_self_loops: the fill value of shape " + fill.shape().to_string() +
                " must be [" + std::to_string(d) + "] (one entry per edge attribute channel)");
  if (filled && !fill.all_finite()) throw Error("add_self_loops: the fill value is not finite");

  EdgeList edges;
  edges.src.reserve(size_t(e + n));
  edges.dst.reserve(size_t(e + n));
  edges.src.assign(graph.src().begin(), graph.src().end());
  edges.dst.assign(graph.dst().begin(), graph.dst().end());
  for (int64_t i = 0; i < n; ++i) {
    edges.src.push_back(i);
    edges.dst.push_back(i);
  }
  std::vector<cdouble> rotations;
  std::vector<double> angles;
  if (graph.has_rotations()) {
    rotations.reserve(size_t(e + n));
    rotations.assign(graph.rotations().begin(), graph.rotations().end());
    rotations.resize(size_t(e + n), cdouble(1.0, 0.0));
  }
  if (graph.has_angles()) {
    angles.reserve(size_t(e + n));
    angles.assign(graph.angles().begin(), graph.angles().end());
    angles.resize(size_t(e + n), 0.0);
  }
  Graph out(n, std::move(edges), std::move(rotations), std::move(angles));
  if (!attributes) return out;
  Tensor<cdouble> values(Shape{e + n, d});
  const Tensor<cdouble>& old = graph.edge_attributes();
  std::copy_n(old.data(), old.numel(), values.data());
  if (filled)
    for (int64_t i = 0; i < n; ++i) std::copy_n(fill.data(), d, values.data() + (e + i) * d);
  return out.with_edge_attributes(std::move(values), graph.edge_attribute_orders());
}

Tensor<double> gcn_normalization(const Graph& graph) {
  const std::vector<double>& degree = graph.in_degree();
  std::vector<double> inv_sqrt(degree.size());
  for (size_t i = 0; i < degree.size(); ++i)
    inv_sqrt[i] = degree[i] > 0 ? 1.0 / std::sqrt(degree[i]) : 0.0;
  Tensor<double> w(Shape{graph.num_edges(), 1});
  const int64_t *src = graph.src().data(), *dst = graph.dst().data();
  for (int64_t k = 0; k < graph.num_edges(); ++k) w[k] = inv_sqrt[src[k]] * inv_sqrt[dst[k]];
  return w;
}

Tensor<double> in_degree_tensor(const Graph& graph) {
  return Tensor<double>(Shape{graph.num_nodes(), 1}, graph.in_degree());
}

}  // namespace cvgnn::graph
