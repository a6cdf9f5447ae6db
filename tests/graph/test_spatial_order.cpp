// spatial_order: a permutation, local (neighbours end up near each other in memory), and harmless
// (a graph built from the reordered points is the same graph relabelled, so message passing gives
// the same rows in the new order).
#include "cvgnn/graph/spatial_order.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/radius_graph.h"
#include "support/graph_support.h"

using Catch::Contains;
using cvgnn::core::cdouble;
using cvgnn::core::Error;
using cvgnn::core::Generator;
using cvgnn::core::Tensor;
using cvgnn::core::Variable;
using namespace cvgnn::graph;

namespace {

Tensor<double> random_points(int64_t n, double side, Generator& gen) {
  Tensor<double> p(cvgnn::core::Shape{n, 2});
  for (int64_t i = 0; i < 2 * n; ++i) p[i] = side * gen.uniform();
  return p;
}

// Mean |i - j| over the edges of the radius graph: how far apart neighbour rows are in memory.
double mean_row_distance(const Tensor<double>& p, double r) {
  const EdgeList e = radius_graph(p, r);
  double sum = 0;
  for (int64_t k = 0; k < e.size(); ++k) sum += std::abs(double(e.src[k] - e.dst[k]));
  return e.size() ? sum / double(e.size()) : 0.0;
}

}  // namespace

TEST_CASE("spatial_order is a permutation and permute_rows / inverse_permutation undo it",
          "[spatial_order]") {
  CVGNN_PROPERTY_GENERATOR(gen, 71);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : int64_t(gen.below(300));
    Tensor<double> p = random_points(n, 0.1 + 20 * gen.uniform(), gen);
    if (n > 4 && trial % 5 == 0) {  // duplicated and negative points
      p[2] = p[0];
      p[3] = p[1];
      p[4] = -3.5;
    }
    const double cell = 0.05 + 2 * gen.uniform();
    INFO("trial " << trial << ": n = " << n << ", cell = " << cell);
    const std::vector<int64_t> order = spatial_order(p, cell);
    REQUIRE(int64_t(order.size()) == n);
    const std::vector<int64_t> inverse = inverse_permutation(order);  // throws if not one
    const Tensor<double> moved = permute_rows(p, order);
    const Tensor<double> back = permute_rows(moved, inverse);
    CHECK(back.to_vector() == p.to_vector());
    // Nodes of one cell are contiguous: once a cell is left it never comes back.
    double min_x = n ? p[0] : 0, min_y = n ? p[1] : 0;
    for (int64_t i = 0; i < n; ++i) {
      min_x = std::min(min_x, p[2 * i]);
      min_y = std::min(min_y, p[2 * i + 1]);
    }
    std::vector<std::pair<int64_t, int64_t>> seen;
    for (int64_t k = 0; k < n; ++k) {
      const std::pair<int64_t, int64_t> c{int64_t((moved[2 * k] - min_x) / cell),
                                          int64_t((moved[2 * k + 1] - min_y) / cell)};
      if (!seen.empty() && seen.back() == c) continue;
      CHECK(std::find(seen.begin(), seen.end(), c) == seen.end());
      seen.push_back(c);
    }
  }
}

TEST_CASE("spatial_order puts radius-graph neighbours close in memory", "[spatial_order]") {
  CVGNN_PROPERTY_GENERATOR(gen, 72);
  // 20 000 points at about 3 per unit cell, radius 1: in random order neighbours are n / 3
  // rows apart on average; along the Z-order curve a few hundred.
  const int64_t n = 20000;
  const Tensor<double> p = random_points(n, std::sqrt(n / 3.0), gen);
  const double random_distance = mean_row_distance(p, 1.0);
  const Tensor<double> ordered = permute_rows(p, spatial_order(p, 1.0));
  const double ordered_distance = mean_row_distance(ordered, 1.0);
  INFO("mean row distance: random order " << random_distance << ", spatial order "
                                          << ordered_distance);
  CHECK(random_distance > 0.25 * n);
  CHECK(ordered_distance < 0.02 * n);
}

TEST_CASE("a graph built from reordered points is the same graph relabelled", "[spatial_order]") {
  CVGNN_PROPERTY_GENERATOR(gen, 73);
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t n = int64_t(gen.below(150));
    const Tensor<double> p = random_points(n, 1 + 6 * gen.uniform(), gen);
    std::vector<double> theta(n);
    for (double& t : theta) t = 6.283185307179586 * gen.uniform();
    const std::vector<int64_t> order = spatial_order(p, 1.0);
    const std::vector<int64_t> inverse = inverse_permutation(order);
    std::vector<double> theta_moved(n);
    for (int64_t k = 0; k < n; ++k) theta_moved[k] = theta[order[k]];
    const Graph g = Graph::from_orientations(n, radius_graph(p, 1.0), theta);
    const Graph h =
        Graph::from_orientations(n, radius_graph(permute_rows(p, order), 1.0), theta_moved);
    REQUIRE(g.num_edges() == h.num_edges());
    const Tensor<cdouble> x = Tensor<cdouble>::randn({n, 3}, gen);
    const Tensor<cdouble> a = rotated_mean(Variable<cdouble>(x), g).value();
    const Tensor<cdouble> b = rotated_mean(Variable<cdouble>(permute_rows(x, order)), h).value();
    const Tensor<cdouble> b_back = permute_rows(b, inverse);
    double worst = 0;
    for (int64_t i = 0; i < a.numel(); ++i) worst = std::max(worst, std::abs(a[i] - b_back[i]));
    CHECK(worst < 1e-12);
  }
}

TEST_CASE("degree_window_order sorts each window by in-degree and keeps its nodes",
          "[spatial_order]") {
  CVGNN_PROPERTY_GENERATOR(gen, 74);
  for (int trial = 0; trial < 150; ++trial) {
    // Empty graphs, isolated nodes (sparse points), dense ones; windows from 1 past n.
    const int64_t n = trial < 3 ? trial : int64_t(gen.below(400));
    const Tensor<double> p = random_points(n, 0.5 + 15 * gen.uniform(), gen);
    const Graph g(n, radius_graph(p, 1.0));
    const int64_t window = trial % 4 == 0 ? 1 + int64_t(gen.below(uint64_t(n + 5))) : 1024;
    INFO("trial " << trial << ": n = " << n << ", window = " << window);
    const std::vector<int64_t> order = degree_window_order(g, window);
    REQUIRE(int64_t(order.size()) == n);
    inverse_permutation(order);  // throws if not a permutation
    const std::vector<double>& degree = g.in_degree();
    bool same_nodes = true, sorted = true, stable = true;
    for (int64_t begin = 0; begin < n; begin += window) {
      const int64_t end = std::min(n, begin + window);
      for (int64_t k = begin; k < end; ++k) {
        same_nodes = same_nodes && order[k] >= begin && order[k] < end;
        if (k + 1 < end) {
          const double d0 = degree[order[k]], d1 = degree[order[k + 1]];
          sorted = sorted && d0 <= d1;
          stable = stable && (d0 != d1 || order[k] < order[k + 1]);
        }
      }
    }
    CHECK(same_nodes);
    CHECK(sorted);
    CHECK(stable);
  }
  CHECK_THROWS_WITH(degree_window_order(Graph(), 0), Contains("window = 0 must be at least 1"));
}

TEST_CASE("spatial_order, permute_rows and inverse_permutation reject bad input",
          "[spatial_order][errors]") {
  const Tensor<double> p = Tensor<double>::zeros({3, 2});
  CHECK_THROWS_WITH(spatial_order(Tensor<double>::zeros({3, 3}), 1.0), Contains("[N, 2]"));
  CHECK_THROWS_WITH(spatial_order(p, 0.0), Contains("cell size"));
  CHECK_THROWS_WITH(spatial_order(p, std::nan("")), Contains("cell size"));
  Tensor<double> bad = p;
  bad[3] = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(spatial_order(bad, 1.0), Contains("position 1"));
  const std::vector<int64_t> out_of_range{0, 3};
  CHECK_THROWS_WITH(permute_rows(p, out_of_range), Contains("order[1] = 3"));
  const std::vector<int64_t> repeated{0, 0, 1};
  CHECK_THROWS_WITH(inverse_permutation(repeated), Contains("not a permutation"));
}
