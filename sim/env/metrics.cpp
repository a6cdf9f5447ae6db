#include "cvgnn/sim/env/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

double velocity_variance(std::span<const cdouble> velocities) {
  if (velocities.empty()) return 0.0;
  const double n = static_cast<double>(velocities.size());
  cdouble mean = 0;
  for (const cdouble& v : velocities) mean += v;
  mean /= n;
  double total = 0;
  for (const cdouble& v : velocities) total += std::norm(v - mean);
  return total / n;
}

double episode_cost(std::span<const double> variance_per_step) {
  return std::accumulate(variance_per_step.begin(), variance_per_step.end(), 0.0);
}

double min_edge_length(std::span<const cdouble> positions, const graph::EdgeList& edges) {
  double best2 = std::numeric_limits<double>::infinity();
  for (int64_t k = 0; k < edges.size(); ++k)
    best2 = std::min(best2, std::norm(positions[edges.dst[k]] - positions[edges.src[k]]));
  if (std::isfinite(best2) || edges.size() == 0) return std::sqrt(best2);
  // Squares overflowed (coordinates beyond 1e154): hypot per edge instead.
  double best = std::numeric_limits<double>::infinity();
  for (int64_t k = 0; k < edges.size(); ++k)
    best = std::min(best, std::abs(positions[edges.dst[k]] - positions[edges.src[k]]));
  return best;
}

double min_pairwise_distance(std::span<const cdouble> positions) {
  const int64_t n = static_cast<int64_t>(positions.size());
  if (n < 2) return std::numeric_limits<double>::infinity();
  double xmin = positions[0].real(), xmax = xmin, ymin = positions[0].imag(), ymax = ymin;
  for (const cdouble& p : positions) {
    xmin = std::min(xmin, p.real());
    xmax = std::max(xmax, p.real());
    ymin = std::min(ymin, p.imag());
    ymax = std::max(ymax, p.imag());
  }
  const double extent = std::max(xmax - xmin, ymax - ymin);
  if (extent == 0.0) return 0.0;  // all points coincide
  if (!std::isfinite(extent)) {   // coordinates near the double range: plain O(N^2)
    double best = std::numeric_limits<double>::infinity();
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = i + 1; j < n; ++j)
        best = std::min(best, std::abs(positions[i] - positions[j]));
    return best;
  }
  // Uniform points have their closest pair near extent/N; start there and double. The closest
  // pair found within radius r is the global one, since any closer pair is also within r.
  double r = std::max(extent / static_cast<double>(n), std::numeric_limits<double>::min());
  thread_local graph::EdgeList edges;
  for (;;) {
    graph::radius_graph(positions, r, edges);
    if (edges.size() > 0) return min_edge_length(positions, edges);
    r *= 2.0;
  }
}

int64_t connected_components(int64_t num_nodes, const graph::EdgeList& edges) {
  if (num_nodes < 0) throw core::Error("connected_components: negative node count");
  std::vector<int64_t> parent(num_nodes);
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](int64_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];  // path halving
    return x;
  };
  int64_t components = num_nodes;
  for (int64_t k = 0; k < edges.size(); ++k) {
    const int64_t a = edges.src[k], b = edges.dst[k];
    if (a < 0 || a >= num_nodes || b < 0 || b >= num_nodes)
      throw core::Error("connected_components: edge " + std::to_string(k) + " (" +
                        std::to_string(a) + " -> " + std::to_string(b) + ") is out of range for " +
                        std::to_string(num_nodes) + " nodes");
    const int64_t ra = root(a), rb = root(b);
    if (ra != rb) {
      parent[ra] = rb;
      --components;
    }
  }
  return components;
}

MeanStd mean_std(std::span<const double> values) {
  MeanStd out;
  if (values.empty()) return out;
  const double n = static_cast<double>(values.size());
  out.mean = std::accumulate(values.begin(), values.end(), 0.0) / n;
  double sq = 0;
  for (double v : values) sq += (v - out.mean) * (v - out.mean);
  out.std = std::sqrt(sq / n);
  return out;
}

SeriesSummary summarize_series(const std::vector<std::vector<double>>& series) {
  SeriesSummary out;
  if (series.empty()) return out;
  const size_t steps = series.front().size();
  for (size_t e = 0; e < series.size(); ++e)
    if (series[e].size() != steps)
      throw core::Error("summarize_series: episode " + std::to_string(e) + " has " +
                        std::to_string(series[e].size()) + " steps, episode 0 has " +
                        std::to_string(steps));
  out.mean.resize(steps);
  out.std.resize(steps);
  std::vector<double> column(series.size());
  for (size_t t = 0; t < steps; ++t) {
    for (size_t e = 0; e < series.size(); ++e) column[e] = series[e][t];
    MeanStd ms = mean_std(column);
    out.mean[t] = ms.mean;
    out.std[t] = ms.std;
  }
  return out;
}

}  // namespace cvgnn::sim
