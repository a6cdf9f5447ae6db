#include "cvgnn/graph/frames.h"

#include <cmath>
#include <numbers>
#include <string>

#include "cvgnn/core/error.h"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;

void check_delta(std::span<const double> delta, int64_t n, const char* op) {
  if (int64_t(delta.size()) != n)
    throw Error(std::string(op) + ": " + std::to_string(delta.size()) +
                " perturbation angles for " + std::to_string(n) + " nodes");
  for (size_t i = 0; i < delta.size(); ++i)
    if (!std::isfinite(delta[i]))
      throw Error(std::string(op) + ": perturbation angle of node " + std::to_string(i) +
                  " is not finite");
}

}  // namespace

template <class T>
core::Tensor<T> perturb_node_features(const core::Tensor<T>& g, std::span<const double> delta) {
  static_assert(core::is_complex_v<T>, "frame perturbations act on complex features");
  if (g.rank() < 1)
    throw Error("perturb_node_features: features of shape " + g.shape().to_string() +
                " have no node axis");
  const int64_t n = g.dim(0);
  check_delta(delta, n, "perturb_node_features");
  core::Tensor<T> out = g;
  const int64_t row = n == 0 ? 0 : g.numel() / n;
  for (int64_t i = 0; i < n; ++i) {
    const T s(std::polar(1.0, -delta[i]));
    for (int64_t c = 0; c < row; ++c) out[i * row + c] *= s;
  }
  return out;
}

template <class T>
core::Tensor<T> perturb_node_features(const core::Tensor<T>& g, std::span<const double> delta,
                                      const RotationOrders& orders) {
  if (g.rank() < 1)
    throw Error("perturb_node_features: features of shape " + g.shape().to_string() +
                " have no node axis");
  const int64_t n = g.dim(0);
  check_delta(delta, n, "perturb_node_features");
  const int64_t row = n == 0 ? orders.dim() : g.numel() / n;
  if (row != orders.dim())
    throw Error("perturb_node_features: features of shape " + g.shape().to_string() + " have " +
                std::to_string(row) + " channels per row but the rotation orders " +
                orders.to_string() + " describe " + std::to_string(orders.dim()));
  if constexpr (!core::is_complex_v<T>) {
    if (!orders.is_invariant())
      throw Error("perturb_node_features: real features can only have rotation order 0, not " +
                  orders.to_string());
    return g;
  } else {
    core::Tensor<T> out = g;
    for (int64_t i = 0; i < n; ++i) {
      T* p = out.data() + i * row;
      for (const OrderBlock& b : orders.blocks()) {
        if (b.order != 0) {
          const T s(std::polar(1.0, -double(b.order) * delta[i]));
          for (int64_t c = 0; c < b.multiplicity; ++c) p[c] *= s;
        }
        p += b.multiplicity;
      }
    }
    return out;
  }
}

Graph perturb_graph(const Graph& graph, std::span<const double> delta) {
  check_delta(delta, graph.num_nodes(), "perturb_graph");
  const int64_t e = graph.num_edges();
  const core::Index &src = graph.src(), &dst = graph.dst();
  std::vector<cdouble> rotations;
  std::vector<double> angles;
  if (e > 0 && graph.has_rotations()) {
    rotations.resize(e);
    for (int64_t k = 0; k < e; ++k)
      rotations[k] = std::polar(1.0, delta[src[k]] - delta[dst[k]]) * graph.rotations()[k];
  }
  if (e > 0 && graph.has_angles()) {
    angles.resize(e);
    for (int64_t k = 0; k < e; ++k)
      angles[k] = wrap_angle(graph.angles()[k] + delta[src[k]] - delta[dst[k]]);
  }
  Graph out = graph.with_edge_frames(std::move(rotations), std::move(angles));
  if (!graph.has_edge_attributes()) return out;
  // Attributes live in the receiver's frame: channel c of order k on edge j -> i picks up
  // exp(-i k delta_i), the node-feature rule with the destination's angle.
  const RotationOrders& orders = graph.edge_attribute_orders();
  std::vector<double> delta_dst(static_cast<size_t>(e));
  for (int64_t k = 0; k < e; ++k) delta_dst[size_t(k)] = delta[dst[k]];
  return out.with_edge_attributes(perturb_node_features(graph.edge_attributes(), delta_dst, orders),
                                  orders);
}

std::vector<double> random_perturbation(int64_t num_nodes, core::Generator& gen) {
  if (num_nodes < 0)
    throw Error("random_perturbation: num_nodes = " + std::to_string(num_nodes) + " is negative");
  std::vector<double> delta(num_nodes);
  for (double& d : delta) d = gen.uniform(0.0, 2.0 * std::numbers::pi);
  return delta;
}

Graph random_graph(int64_t num_nodes, core::Generator& gen, const RandomGraphOptions& options) {
  if (num_nodes < 0)
    throw Error("random_graph: num_nodes = " + std::to_string(num_nodes) + " is negative");
  std::vector<int64_t> connected;
  for (int64_t i = 0; i < num_nodes; ++i)
    if (!(gen.uniform() < options.isolated_fraction)) connected.push_back(i);
  const uint64_t m = connected.size();
  EdgeList edges;
  const bool can_have_edges = m >= 2 || (m == 1 && options.self_loops);
  if (can_have_edges) {
    const auto max_edges = static_cast<uint64_t>(2.0 * options.mean_in_degree * double(m));
    const uint64_t e = gen.below(max_edges + 1);
    edges.src.reserve(e);
    edges.dst.reserve(e);
    while (edges.size() < int64_t(e)) {
      if (edges.size() > 0 && gen.uniform() < options.repeat_fraction) {
        const uint64_t k = gen.below(edges.size());
        edges.src.push_back(edges.src[k]);
        edges.dst.push_back(edges.dst[k]);
        continue;
      }
      const int64_t s = connected[gen.below(m)], d = connected[gen.below(m)];
      if (s == d && !options.self_loops) continue;
      edges.src.push_back(s);
      edges.dst.push_back(d);
    }
  }
  const int64_t e = edges.size();
  std::vector<double> phi(e);
  for (double& p : phi) p = std::numbers::pi - 2.0 * std::numbers::pi * gen.uniform();
  std::vector<cdouble> rotations;
  if (options.rotations) {
    rotations.resize(e);
    for (int64_t k = 0; k < e; ++k) rotations[k] = std::polar(1.0, phi[k]);
  }
  if (!options.angles) phi.clear();
  return Graph(num_nodes, edges, std::move(rotations), std::move(phi));
}

template core::Tensor<core::cfloat> perturb_node_features(const core::Tensor<core::cfloat>&,
                                                          std::span<const double>);
template core::Tensor<core::cdouble> perturb_node_features(const core::Tensor<core::cdouble>&,
                                                           std::span<const double>);
#define CVGNN_INSTANTIATE(T)                                                                      \
  template core::Tensor<T> perturb_node_features(const core::Tensor<T>&, std::span<const double>, \
                                                 const RotationOrders&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
