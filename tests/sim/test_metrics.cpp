// Metrics: velocity variance, minimum pairwise distance, connected components, summaries.
#include "cvgnn/sim/env/metrics.h"

#include <cmath>
#include <limits>

#include "support/sim_support.h"

using namespace cvgnn::sim;
using Catch::Contains;

TEST_CASE("velocity variance", "[sim][metrics][property]") {
  CHECK(velocity_variance(std::vector<cdouble>{}) == 0.0);
  CHECK(velocity_variance(std::vector<cdouble>{{1, 2}}) == 0.0);
  // Two agents +-(1, 1) about a mean: |v - mean|^2 = 2 for each.
  CHECK(velocity_variance(std::vector<cdouble>{{4, 6}, {2, 4}}) == Approx(2.0));
  CVGNN_PROPERTY_GENERATOR(gen, 501);
  for (int trial = 0; trial < 100; ++trial) {
    const int n = 1 + static_cast<int>(gen.below(100));
    std::vector<cdouble> v(n), shifted(n);
    const cdouble offset(gen.uniform(-50, 50), gen.uniform(-50, 50));
    for (int i = 0; i < n; ++i)
      shifted[i] = (v[i] = {gen.uniform(-3, 3), gen.uniform(-3, 3)}) + offset;
    double pairwise = 0;  // (1/N) sum |v_i - mean|^2 = (1/(2N^2)) sum_ij |v_i - v_j|^2
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) pairwise += std::norm(v[i] - v[j]) / (2.0 * n * n);
    REQUIRE(velocity_variance(v) == Approx(pairwise).epsilon(1e-12).margin(1e-14));
    REQUIRE(velocity_variance(shifted) == Approx(velocity_variance(v)).epsilon(1e-9).margin(1e-12));
  }
  CHECK(episode_cost(std::vector<double>{1.0, 2.5, 0.5}) == 4.0);
}

TEST_CASE("min pairwise distance equals brute force", "[sim][metrics][property]") {
  CHECK(std::isinf(min_pairwise_distance(std::vector<cdouble>{})));
  CHECK(std::isinf(min_pairwise_distance(std::vector<cdouble>{{1, 1}})));
  CHECK(min_pairwise_distance(std::vector<cdouble>{{1, 1}, {1, 1}, {1, 1}}) == 0.0);
  CHECK(min_pairwise_distance(std::vector<cdouble>{{0, 0}, {3, 4}}) == 5.0);
  CHECK(min_pairwise_distance(std::vector<cdouble>{{0, 0}, {1e5, 0}, {1e5 + 1e-7, 0}}) ==
        Approx(1e-7));
  CHECK(min_pairwise_distance(std::vector<cdouble>{{-1e300, 0}, {1e300, 0}, {1e300, 3e299}}) ==
        Approx(3e299));
  CHECK(min_edge_length(std::vector<cdouble>{{0, 0}, {3, 4}}, cvgnn::graph::EdgeList{}) ==
        INFINITY);
  CHECK(min_edge_length(std::vector<cdouble>{{0, 0}, {3, 4}, {3, 5}},
                        cvgnn::graph::EdgeList{{0, 1}, {1, 2}}) == 1.0);
  CVGNN_PROPERTY_GENERATOR(gen, 502);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 2 + static_cast<int>(gen.below(300));
    std::vector<cdouble> p(n);
    const double spread = std::exp(gen.uniform(-5, 5));
    for (int i = 0; i < n; ++i) {
      p[i] = {gen.uniform(0, spread), gen.uniform(0, spread)};
      if (gen.uniform() < 0.3) p[i] *= 1e-3;                      // a dense cluster near the origin
      if (i > 0 && gen.uniform() < 0.02) p[i] = p[gen.below(i)];  // a duplicate now and then
    }
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) best = std::min(best, std::abs(p[i] - p[j]));
    INFO("trial " << trial << " n " << n);
    REQUIRE(min_pairwise_distance(p) == Approx(best).epsilon(1e-15).margin(0));
  }
}

TEST_CASE("connected components", "[sim][metrics][property]") {
  using cvgnn::graph::EdgeList;
  CHECK(connected_components(0, EdgeList{}) == 0);
  CHECK(connected_components(5, EdgeList{}) == 5);
  CHECK(connected_components(5, EdgeList{{0, 1, 3}, {1, 2, 4}}) == 2);
  CHECK(connected_components(4, EdgeList{{0, 0, 0}, {1, 1, 1}}) == 3);  // multi-edges
  CHECK_THROWS_WITH(connected_components(3, EdgeList{{0, 3}, {1, 0}}), Contains("edge 1"));
  // Against a label-propagation reference on random graphs.
  CVGNN_PROPERTY_GENERATOR(gen, 503);
  for (int trial = 0; trial < 100; ++trial) {
    const int n = static_cast<int>(gen.below(60));
    EdgeList e;
    const int m = n == 0 ? 0 : static_cast<int>(gen.below(n + 1));
    for (int k = 0; k < m; ++k) {
      e.src.push_back(gen.below(n));
      e.dst.push_back(gen.below(n));
    }
    std::vector<int> label(n);
    for (int i = 0; i < n; ++i) label[i] = i;
    for (bool changed = true; changed;) {
      changed = false;
      for (int k = 0; k < m; ++k) {
        int& a = label[e.src[k]];
        int& b = label[e.dst[k]];
        if (a != b) {
          a = b = std::min(a, b);
          changed = true;
        }
      }
    }
    int distinct = 0;
    for (int i = 0; i < n; ++i) distinct += label[i] == i;
    REQUIRE(connected_components(n, e) == distinct);
  }
}

TEST_CASE("mean_std and per-step summaries", "[sim][metrics]") {
  MeanStd ms = mean_std(std::vector<double>{1, 2, 3, 4});
  CHECK(ms.mean == 2.5);
  CHECK(ms.std == Approx(std::sqrt(1.25)));
  CHECK(mean_std(std::vector<double>{}).mean == 0.0);
  SeriesSummary s = summarize_series({{1, 10}, {3, 30}});
  CHECK(s.mean == std::vector<double>{2, 20});
  CHECK(s.std == std::vector<double>{1, 10});
  CHECK_THROWS_WITH(summarize_series({{1, 2}, {3}}), Contains("episode 1"));
}
