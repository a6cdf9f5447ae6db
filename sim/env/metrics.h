// Swarm metrics: velocity variance (the paper's figure of merit), episode cost, minimum pairwise
// distance, connected components and the component floor, and mean/std summaries over test
// episodes.
#pragma once

#include <complex>
#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/graph/radius_graph.h"

namespace cvgnn::sim {

using cdouble = std::complex<double>;

// (1/N) * sum_i |v_i - mean(v)|^2; 0 for N = 0.
double velocity_variance(std::span<const cdouble> velocities);

// Sum of the per-step velocity variances of one episode.
double episode_cost(std::span<const double> variance_per_step);

// min_{i != j} |p_i - p_j| in expected O(N) (a radius graph whose radius doubles until it holds a
// pair); +inf for fewer than two points.
double min_pairwise_distance(std::span<const cdouble> positions);

// min |p_src - p_dst| over the edges; +inf for an edge list without edges.
double min_edge_length(std::span<const cdouble> positions, const graph::EdgeList& edges);

// Connected components of the undirected graph on num_nodes nodes (isolated nodes count).
int64_t connected_components(int64_t num_nodes, const graph::EdgeList& edges);

// The nodes without an edge to another node (degree 0; self loops do not count), i.e. the
// components of one node.
int64_t isolated_agents(int64_t num_nodes, const graph::EdgeList& edges);

// The communication graph's components and what they allow (SPEC.md section 8).
struct ComponentStats {
  int64_t components = 0;  // connected components (isolated agents count)
  int64_t isolated = 0;    // agents without a neighbour
  // The velocity variance between components, (1/N) sum_i |vbar_c(i) - vbar|^2 with c(i) agent
  // i's component, vbar_c its mean velocity and vbar the swarm's: the velocity variance of the
  // swarm if every component moved at its own mean velocity (0 for one component or N = 0).
  double floor = 0.0;
};
// Of the undirected graph `edges` on velocities.size() nodes (core::Error for an edge out of
// range).
ComponentStats component_stats(std::span<const cdouble> velocities, const graph::EdgeList& edges);
// Of the radius graph of `positions` (edge iff |p_i - p_j| < radius): the component floor, and the
// components and isolated agents. positions and velocities must have the same size.
ComponentStats component_stats(std::span<const cdouble> positions,
                               std::span<const cdouble> velocities, double radius);
double component_floor(std::span<const cdouble> positions, std::span<const cdouble> velocities,
                       double radius);

struct MeanStd {
  double mean = 0.0;
  double std = 0.0;  // population standard deviation (divides by the count, like numpy.std)
};
MeanStd mean_std(std::span<const double> values);

// Per-step mean and std across episodes: series[e][t] is episode e at step t; all episodes must
// have the same length.
struct SeriesSummary {
  std::vector<double> mean, std;
};
SeriesSummary summarize_series(const std::vector<std::vector<double>>& series);

}  // namespace cvgnn::sim
