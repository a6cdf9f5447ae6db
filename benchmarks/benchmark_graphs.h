// The seeded graphs the model benchmarks share (bench_nn, bench_compare and through it the
// PyTorch comparison): n positions uniform in a disk, edges for distance < 1, frame angles
// U(0, 2 pi) giving rot_ij and phi_ij. 100 nodes in a disk of radius sqrt(10) have about 1000
// directed edges; `paper_graph_batch` collates graphs of seeds 0 .. count-1. With
// `relative_positions`, edge attribute 0 is r_ij = (p_j - p_i) e^{-i theta_i}, the relative
// position in the receiver's frame (order 1), as the edge-conditioned layers read it.
#pragma once

#include <cmath>
#include <numbers>
#include <utility>
#include <vector>

#include "cvgnn/graph/graph_batch.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/spatial_order.h"

namespace cvgnn::benchmarks {

// With `spatially_ordered`, nodes are renumbered by graph::spatial_order before the graph is
// built (what a user does for a large graph: neighbours then sit close in memory).
inline graph::Graph disk_graph(uint64_t seed, int64_t n, double disk_radius,
                               bool spatially_ordered = false, bool relative_positions = false) {
  core::Generator gen(seed);
  core::Tensor<double> pos(core::Shape{n, 2});
  std::vector<double> theta(n);
  for (int64_t i = 0; i < n; ++i) {
    const double rho = disk_radius * std::sqrt(gen.uniform()),
                 phi = 2 * std::numbers::pi * gen.uniform();
    pos[2 * i] = rho * std::cos(phi);
    pos[2 * i + 1] = rho * std::sin(phi);
    theta[i] = 2 * std::numbers::pi * gen.uniform();
  }
  if (spatially_ordered) {
    const std::vector<int64_t> order = graph::spatial_order(pos, 1.0);
    pos = graph::permute_rows(pos, order);
    std::vector<double> moved(n);
    for (int64_t k = 0; k < n; ++k) moved[k] = theta[order[k]];
    theta = std::move(moved);
  }
  graph::Graph g = graph::Graph::from_orientations(n, graph::radius_graph(pos, 1.0), theta);
  if (!relative_positions) return g;
  core::Tensor<core::cdouble> r(core::Shape{g.num_edges(), 1});
  for (int64_t e = 0; e < g.num_edges(); ++e) {
    const int64_t i = g.dst()[e], j = g.src()[e];
    const core::cdouble d(pos[2 * j] - pos[2 * i], pos[2 * j + 1] - pos[2 * i + 1]);
    r[e] = d * std::polar(1.0, -theta[i]);
  }
  return g.with_edge_attributes(std::move(r), graph::RotationOrders::parse("1x1"));
}

// The scaled cases: n nodes (default 100 000) at the paper graphs' density (100 per disk of
// radius sqrt(10), so a disk of radius 100 sqrt(n / 100 000); about 10 n edges), by default
// numbered by graph::spatial_order.
inline graph::Graph scaled_graph(bool spatially_ordered = true, int64_t n = 100000) {
  return disk_graph(7, n, 100.0 * std::sqrt(double(n) / 100000.0), spatially_ordered);
}

// One 100-node graph (count = 1, seed 0) or `count` of them collated into one disjoint graph.
inline graph::Graph paper_graph_batch(int64_t count, bool relative_positions = false) {
  if (count == 1) return disk_graph(0, 100, std::sqrt(10.0), false, relative_positions);
  std::vector<graph::Graph> parts;
  for (int64_t b = 0; b < count; ++b)
    parts.push_back(disk_graph(b, 100, std::sqrt(10.0), false, relative_positions));
  return graph::GraphBatch(parts).graph();
}

}  // namespace cvgnn::benchmarks
