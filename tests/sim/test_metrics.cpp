// Metrics: velocity variance, minimum pairwise distance, connected components, the component
// floor and isolated agents, summaries.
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

namespace {

// The component floor by definition, from the pairwise distances alone: components by label
// propagation over every pair closer than R, then (1/N) sum_i |vbar_c(i) - vbar|^2 per agent.
struct ReferenceComponents {
  int64_t components = 0, isolated = 0;
  double floor = 0;
};
ReferenceComponents reference_components(const std::vector<cdouble>& p,
                                         const std::vector<cdouble>& v, double R) {
  const size_t n = p.size();
  auto linked = [&](size_t a, size_t b) { return a != b && std::norm(p[a] - p[b]) < R * R; };
  std::vector<size_t> label(n);
  for (size_t i = 0; i < n; ++i) label[i] = i;
  for (bool changed = true; changed;) {
    changed = false;
    for (size_t a = 0; a < n; ++a)
      for (size_t b = 0; b < n; ++b)
        if (linked(a, b) && label[a] != label[b]) {
          label[a] = label[b] = std::min(label[a], label[b]);
          changed = true;
        }
  }
  ReferenceComponents out;
  cdouble vbar = 0;
  for (size_t i = 0; i < n; ++i) vbar += v[i] / static_cast<double>(n);
  for (size_t i = 0; i < n; ++i) {
    out.components += label[i] == i;
    bool alone = true;
    for (size_t j = 0; j < n; ++j) alone = alone && !linked(i, j);
    out.isolated += alone;
    cdouble component_mean = 0;
    double count = 0;
    for (size_t j = 0; j < n; ++j)
      if (label[j] == label[i]) {
        component_mean += v[j];
        ++count;
      }
    out.floor += std::norm(component_mean / count - vbar) / static_cast<double>(n);
  }
  return out;
}

}  // namespace

TEST_CASE("the component floor and isolated agents equal their definition",
          "[sim][metrics][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 504);
  for (int trial = 0; trial < 200; ++trial) {
    // Clusters of random sizes at random places, so that components of every size occur; now
    // and then every agent alone (a huge square) or all together (a tiny one).
    const int64_t n = static_cast<int64_t>(gen.below(60));
    const int kind = static_cast<int>(gen.below(5));
    const double side = kind == 0 ? 1e4 : kind == 1 ? 0.5 : std::exp(gen.uniform(0, 3));
    std::vector<cdouble> p, v;
    for (int64_t i = 0; i < n; ++i) {
      const cdouble centre(std::floor(gen.uniform(0, 4)) * 5.0, 0.0);
      p.push_back((kind >= 2 ? centre : 0.0) + cdouble(gen.uniform(0, side), gen.uniform(0, side)));
      v.push_back({gen.uniform(-3, 3) + centre.real(), gen.uniform(-3, 3)});
    }
    const double R = gen.uniform(0.3, 1.5);
    INFO("trial " << trial << " n " << n << " kind " << kind << " R " << R);
    const ReferenceComponents ref = reference_components(p, v, R);
    const ComponentStats got = component_stats(p, v, R);
    CHECK(got.components == ref.components);
    CHECK(got.isolated == ref.isolated);
    REQUIRE(got.floor == Approx(ref.floor).epsilon(1e-12).margin(1e-14));
    CHECK(component_floor(p, v, R) == got.floor);
    const cvgnn::graph::EdgeList edges = cvgnn::graph::radius_graph(p, R);
    CHECK(isolated_agents(n, edges) == ref.isolated);
    CHECK(got.components == connected_components(n, edges));
    // The floor is the part of the variance between components: never above the variance.
    CHECK(got.floor <= velocity_variance(v) * (1 + 1e-12) + 1e-15);
    if (ref.components == 1) CHECK(got.floor == 0.0);  // one component: exactly 0
    if (ref.isolated == n) {  // every agent alone: the floor is the whole variance
      CHECK(got.floor == Approx(velocity_variance(v)).epsilon(1e-12).margin(1e-15));
      CHECK(got.components == n);
    }
  }
}

TEST_CASE("the component floor: small cases and errors", "[sim][metrics]") {
  using cvgnn::graph::EdgeList;
  const std::vector<cdouble> none;
  const ComponentStats empty = component_stats(none, none, 1.0);
  CHECK(empty.components == 0);
  CHECK(empty.isolated == 0);
  CHECK(empty.floor == 0.0);
  const std::vector<cdouble> one_p{{1, 2}}, one_v{{3, 4}};
  const ComponentStats one = component_stats(one_p, one_v, 1.0);
  CHECK(one.components == 1);
  CHECK(one.isolated == 1);
  CHECK(one.floor == 0.0);
  // Two pairs far apart moving at (1, 0) and (-1, 0) on average: floor 1; one alone, a pair:
  // means 3 and 0, overall 1, so (|3 - 1|^2 + 2 |0 - 1|^2) / 3 = 2.
  const std::vector<cdouble> pairs_p{{0, 0}, {0.5, 0}, {10, 0}, {10.5, 0}};
  const std::vector<cdouble> pairs_v{{2, 0}, {0, 0}, {-1, 1}, {-1, -1}};
  const ComponentStats pairs = component_stats(pairs_p, pairs_v, 1.0);
  CHECK(pairs.components == 2);
  CHECK(pairs.isolated == 0);
  CHECK(pairs.floor == 1.0);
  CHECK(component_floor(std::vector<cdouble>{{0, 0}, {5, 0}, {5.5, 0}},
                        std::vector<cdouble>{{3, 0}, {1, 0}, {-1, 0}}, 1.0) == Approx(2.0));
  // From an edge list: self loops do not make a neighbour, multi-edges count once.
  const std::vector<cdouble> v3{{1, 0}, {2, 0}, {3, 0}};
  const ComponentStats loops = component_stats(v3, EdgeList{{0, 1, 1, 2}, {0, 2, 2, 2}});
  CHECK(loops.components == 2);
  CHECK(loops.isolated == 1);
  CHECK(isolated_agents(3, EdgeList{{0, 1, 1}, {0, 2, 2}}) == 1);  // 0 -> 0, 1 -> 2 twice
  CHECK(isolated_agents(3, EdgeList{{0, 1, 1}, {0, 1, 1}}) == 3);  // self loops only
  CHECK(isolated_agents(0, EdgeList{}) == 0);
  CHECK_THROWS_WITH(component_stats(v3, EdgeList{{0, 3}, {1, 0}}),
                    Contains("component_stats: edge 1"));
  CHECK_THROWS_WITH(isolated_agents(3, EdgeList{{5}, {0}}), Contains("isolated_agents: edge 0"));
  CHECK_THROWS_WITH(component_stats(v3, std::vector<cdouble>{{0, 0}}, 1.0),
                    Contains("3 positions but 1 velocities"));
}
