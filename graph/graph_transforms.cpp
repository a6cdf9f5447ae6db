#include "cvgnn/graph/graph_transforms.h"

#include <algorithm>
#include <cmath>
#include <memory>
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

  // Without edge attributes the result depends on the topology and frames alone: it is built
  // once per graph (Graph::memo), so that a layer adding loops on every forward (GAT) pays for
  // them once, not on every training step.
  const auto build = [&]() -> Graph {
    // The looped graph's CSRs straight from G's: node i's slots are its old ones, then its loop
    // (edge e + i, the largest id), which is the order the Graph constructor's stable counting sort
    // gives; and its frames need no second validation (G's were checked, a loop's are 1 and 0).
    // Rebuilding and re-checking everything would cost about as much as a GAT layer's forward on
    // the same graphs.
    const Topology& t = graph.topology();
    auto topo = std::make_shared<Topology>();
    topo->num_nodes = n;
    std::vector<int64_t> src(size_t(e + n)), dst(size_t(e + n));
    std::copy_n(t.src.data(), e, src.data());
    std::copy_n(t.dst.data(), e, dst.data());
    for (int64_t i = 0; i < n; ++i) src[size_t(e + i)] = dst[size_t(e + i)] = i;
    topo->src = core::Index(std::move(src));
    topo->dst = core::Index(std::move(dst));
    // ptr' = ptr + i; slots [ptr[i], ptr[i+1]) move up by i and the loop follows them.
    const auto with_loops = [n, e](const std::vector<int64_t>& ptr,
                                   const std::vector<int64_t>& edge,
                                   const std::vector<int64_t>& other, std::vector<int64_t>& ptr2,
                                   std::vector<int64_t>& edge2, std::vector<int64_t>& other2) {
      ptr2.resize(size_t(n) + 1);
      edge2.resize(size_t(e + n));
      other2.resize(size_t(e + n));
      for (int64_t i = 0; i <= n; ++i) ptr2[size_t(i)] = ptr[size_t(i)] + i;
      for (int64_t i = 0; i < n; ++i) {
        const int64_t begin = ptr[size_t(i)], end = ptr[size_t(i) + 1], shift = i;
        std::copy(edge.begin() + begin, edge.begin() + end, edge2.begin() + begin + shift);
        std::copy(other.begin() + begin, other.begin() + end, other2.begin() + begin + shift);
        edge2[size_t(end + shift)] = e + i;
        other2[size_t(end + shift)] = i;
      }
    };
    with_loops(t.in_ptr, t.in_edge, t.in_src, topo->in_ptr, topo->in_edge, topo->in_src);
    with_loops(t.out_ptr, t.out_edge, t.out_dst, topo->out_ptr, topo->out_edge, topo->out_dst);
    topo->in_count.resize(size_t(n));
    topo->inv_in_count.resize(size_t(n));
    for (int64_t i = 0; i < n; ++i) {
      topo->in_count[size_t(i)] = t.in_count[size_t(i)] + 1.0;
      topo->inv_in_count[size_t(i)] = 1.0 / topo->in_count[size_t(i)];
    }
    auto frames = std::make_shared<EdgeFrames>();
    if (graph.has_rotations()) {
      frames->rotations.reserve(size_t(e + n));
      frames->rotations.assign(graph.rotations().begin(), graph.rotations().end());
      frames->rotations.resize(size_t(e + n), cdouble(1.0, 0.0));
      const auto& r = frames->rotations;
      frames->in_rotation.resize(size_t(e + n));
      frames->out_weight.resize(size_t(e + n));
      for (int64_t k = 0; k < e + n; ++k) {
        frames->in_rotation[size_t(k)] = r[size_t(topo->in_edge[size_t(k)])];
        frames->out_weight[size_t(k)] = std::conj(r[size_t(topo->out_edge[size_t(k)])]) *
                                        topo->inv_in_count[size_t(topo->out_dst[size_t(k)])];
      }
    }
    if (graph.has_angles()) {
      frames->angles.reserve(size_t(e + n));
      frames->angles.assign(graph.angles().begin(), graph.angles().end());
      frames->angles.resize(size_t(e + n), 0.0);
    }
    Graph out(std::move(topo), std::move(frames));
    if (!attributes) return out;
    Tensor<cdouble> values(Shape{e + n, d});
    const Tensor<cdouble>& old = graph.edge_attributes();
    std::copy_n(old.data(), old.numel(), values.data());
    if (filled)
      for (int64_t i = 0; i < n; ++i) std::copy_n(fill.data(), d, values.data() + (e + i) * d);
    return out.with_edge_attributes(std::move(values), graph.edge_attribute_orders());
  };
  if (!attributes) return *graph.memo<Graph>("cvgnn.add_self_loops", build);
  return build();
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
