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

namespace {

// Union-find over the edges: parent[] such that root(x) names x's component; the component count.
struct Components {
  std::vector<int64_t> parent;
  int64_t count = 0;
  int64_t root(int64_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];  // path halving
    return x;
  }
};

// core::Error naming the first edge with an end outside [0, num_nodes).
void check_edges(const char* what, int64_t num_nodes, const graph::EdgeList& edges) {
  if (num_nodes < 0) throw core::Error(std::string(what) + ": negative node count");
  for (int64_t k = 0; k < edges.size(); ++k) {
    const int64_t a = edges.src[k], b = edges.dst[k];
    if (a < 0 || a >= num_nodes || b < 0 || b >= num_nodes)
      throw core::Error(std::string(what) + ": edge " + std::to_string(k) + " (" +
                        std::to_string(a) + " -> " + std::to_string(b) + ") is out of range for " +
                        std::to_string(num_nodes) + " nodes");
  }
}

// The edges must be in range (check_edges).
Components union_find(int64_t num_nodes, const graph::EdgeList& edges) {
  Components c;
  c.parent.resize(num_nodes);
  std::iota(c.parent.begin(), c.parent.end(), 0);
  c.count = num_nodes;
  for (int64_t k = 0; k < edges.size(); ++k) {
    const int64_t ra = c.root(edges.src[k]), rb = c.root(edges.dst[k]);
    if (ra != rb) {
      c.parent[ra] = rb;
      --c.count;
    }
  }
  return c;
}

// The nodes without an edge to another node; the edges must be in range (checked by the caller).
int64_t count_isolated(int64_t num_nodes, const graph::EdgeList& edges) {
  std::vector<char> linked(num_nodes, 0);
  for (int64_t k = 0; k < edges.size(); ++k)
    if (edges.src[k] != edges.dst[k]) linked[edges.src[k]] = linked[edges.dst[k]] = 1;
  return num_nodes - std::count(linked.begin(), linked.end(), char(1));
}

}  // namespace

int64_t connected_components(int64_t num_nodes, const graph::EdgeList& edges) {
  check_edges("connected_components", num_nodes, edges);
  return union_find(num_nodes, edges).count;
}

int64_t isolated_agents(int64_t num_nodes, const graph::EdgeList& edges) {
  check_edges("isolated_agents", num_nodes, edges);
  return count_isolated(num_nodes, edges);
}

ComponentStats component_stats(std::span<const cdouble> velocities, const graph::EdgeList& edges) {
  const int64_t n = static_cast<int64_t>(velocities.size());
  check_edges("component_stats", n, edges);
  Components c = union_find(n, edges);
  ComponentStats out;
  out.components = c.count;
  out.isolated = count_isolated(n, edges);
  if (n == 0) return out;
  // Per component (indexed by its root): the velocity sum and the agent count.
  std::vector<cdouble> sum(n);
  std::vector<int64_t> count(n, 0);
  cdouble total = 0;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t r = c.root(i);
    sum[r] += velocities[i];
    ++count[r];
    total += velocities[i];
  }
  const double nd = static_cast<double>(n);
  const cdouble mean = total / nd;
  double between = 0;  // sum_c n_c |vbar_c - vbar|^2
  for (int64_t r = 0; r < n; ++r)
    if (count[r] > 0) {
      const double nc = static_cast<double>(count[r]);
      between += nc * std::norm(sum[r] / nc - mean);
    }
  out.floor = c.count == 1 ? 0.0 : between / nd;
  return out;
}

ComponentStats component_stats(std::span<const cdouble> positions,
                               std::span<const cdouble> velocities, double radius) {
  if (positions.size() != velocities.size())
    throw core::Error("component_stats: " + std::to_string(positions.size()) + " positions but " +
                      std::to_string(velocities.size()) + " velocities");
  thread_local graph::EdgeList edges;
  graph::radius_graph(positions, radius, edges);
  return component_stats(velocities, edges);
}

double component_floor(std::span<const cdouble> positions, std::span<const cdouble> velocities,
                       double radius) {
  return component_stats(positions, velocities, radius).floor;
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
