// Swarm metrics: velocity variance (the paper's figure of merit), episode cost, minimum pairwise
// distance, connected components, and mean/std summaries over test episodes.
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
