// Observations: features computed from local measurements equal the global computation
// expressed in each agent's frame, and transform under frame perturbations as SPEC.md section 1
// says.
#include "cvgnn/sim/env/observation.h"

#include <cmath>
#include <numbers>

#include "cvgnn/graph/graph.h"
#include "cvgnn/sim/env/frames.h"
#include "support/sim_support.h"

using namespace cvgnn::sim;
namespace graph = cvgnn::graph;
using Catch::Contains;
using cvgnn::testing::close;
using cvgnn::testing::random_state;

namespace {

// The same features from the global state: sums over all j with |p_i - p_j| < R, then rotated
// into agent i's frame once.
std::vector<std::array<cdouble, 3>> global_features(const SwarmState& s, double R) {
  std::vector<std::array<cdouble, 3>> f(s.size());
  for (int64_t i = 0; i < s.size(); ++i) {
    cdouble f1 = 0, f2 = 0, f3 = 0;
    for (int64_t j = 0; j < s.size(); ++j) {
      const cdouble r = s.positions[i] - s.positions[j];
      if (i == j || !(std::norm(r) < R * R)) continue;
      f1 += s.velocities[i] - s.velocities[j];
      f2 += r / (std::norm(r) * std::norm(r));
      f3 += r / std::norm(r);
    }
    const cdouble to_frame = std::polar(1.0, -s.thetas[i]);
    f[i] = {to_frame * f1, to_frame * f2, to_frame * f3};
  }
  return f;
}

}  // namespace

TEST_CASE("local features equal the global computation in each frame",
          "[sim][observation][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 401);
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t n = 1 + static_cast<int64_t>(gen.below(120));
    SwarmConfig c;
    c.num_agents = n;
    c.comm_radius = gen.uniform(0.3, 1.5);
    const SwarmState s = random_state(gen, n, std::sqrt(static_cast<double>(n)) * 0.6);
    INFO("trial " << trial << " n " << n << " R " << c.comm_radius);
    const Observation obs = observe(s, c, 4);
    CHECK(obs.step == 4);
    REQUIRE(obs.num_agents == n);
    REQUIRE(obs.edges == graph::radius_graph(s.positions, c.comm_radius));
    REQUIRE(obs.features.shape() == cvgnn::core::Shape{n, 3});
    REQUIRE(obs.features_real.shape() == cvgnn::core::Shape{n, 6});
    const auto expected = global_features(s, c.comm_radius);
    for (int64_t i = 0; i < n; ++i)
      for (int q = 0; q < 3; ++q) {
        const cdouble got = obs.features.at({i, q});
        // Relative to the feature's own scale: F2 ~ 1/|r|^3 can be large.
        REQUIRE(std::abs(got - expected[i][q]) <= 1e-10 * (1.0 + std::abs(expected[i][q])));
        REQUIRE(obs.features_real.at({i, 2 * q}) == got.real());
        REQUIRE(obs.features_real.at({i, 2 * q + 1}) == got.imag());
      }
  }
}

TEST_CASE("edge rotations map frame j to frame i; angles are wrapped",
          "[sim][observation][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 402);
  SwarmConfig c;
  c.num_agents = 80;
  const SwarmState s = random_state(gen, 80, 4.0);
  const Observation obs = observe(s, c);
  REQUIRE(obs.edges.size() > 50);
  REQUIRE(static_cast<int64_t>(obs.rot.size()) == obs.edges.size());
  REQUIRE(static_cast<int64_t>(obs.phi.size()) == obs.edges.size());
  const std::vector<cdouble> local_v = to_agent_frames(s.velocities, s.thetas);
  for (int64_t k = 0; k < obs.edges.size(); ++k) {
    const int64_t i = obs.edges.dst[k], j = obs.edges.src[k];
    // w^(i) = rot_ij * w^(j) for the neighbour's velocity.
    REQUIRE(close(obs.rot[k] * local_v[j], std::polar(1.0, -s.thetas[i]) * s.velocities[j], 1e-13));
    REQUIRE(close(obs.rot[k], std::exp(cdouble(0, s.thetas[j] - s.thetas[i])), 1e-13));
    REQUIRE(obs.phi[k] > -std::numbers::pi);
    REQUIRE(obs.phi[k] <= std::numbers::pi);
    REQUIRE(close(std::polar(1.0, obs.phi[k]), obs.rot[k], 1e-14));
  }
  // The observation is directly the GNN's input graph (graph::Graph validates rot against phi).
  const graph::Graph g(obs.num_agents, obs.edges, obs.rot, obs.phi);
  CHECK(g.num_edges() == obs.edges.size());
  CHECK(g.rotations() == obs.rot);
}

TEST_CASE("frame perturbations transform features, rotations and angles",
          "[sim][observation][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 403);
  SwarmConfig c;
  c.num_agents = 70;
  for (int trial = 0; trial < 20; ++trial) {
    const SwarmState s = random_state(gen, 70, 4.0);
    SwarmState p = s;
    std::vector<double> delta(70);
    for (int64_t i = 0; i < 70; ++i)
      p.thetas[i] = wrap_angle(s.thetas[i] + (delta[i] = gen.uniform(-7, 7)));
    const Observation a = observe(s, c), b = observe(p, c);
    REQUIRE(a.edges == b.edges);
    for (int64_t i = 0; i < 70; ++i)
      for (int q = 0; q < 3; ++q)
        REQUIRE(
            std::abs(b.features.at({i, q}) - std::polar(1.0, -delta[i]) * a.features.at({i, q})) <=
            1e-10 * (1.0 + std::abs(a.features.at({i, q}))));
    for (int64_t k = 0; k < a.edges.size(); ++k) {
      const int64_t i = a.edges.dst[k], j = a.edges.src[k];
      REQUIRE(close(b.rot[k], std::polar(1.0, delta[j] - delta[i]) * a.rot[k], 1e-12));
      // phi' = wrap(phi + delta_j - delta_i), compared on the circle.
      REQUIRE(std::abs(std::remainder(b.phi[k] - (a.phi[k] + delta[j] - delta[i]),
                                      2 * std::numbers::pi)) < 1e-12);
    }
  }
}

TEST_CASE("observing into a used observation equals a fresh one", "[sim][observation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 404);
  SwarmConfig c;
  c.num_agents = 60;
  Observation reused = observe(random_state(gen, 60, 2.0), c, 9);  // dense: many edges
  for (int trial = 0; trial < 5; ++trial) {
    const SwarmState s = random_state(gen, 60, 6.0);
    observe(s, c, trial, reused);
    const Observation fresh = observe(s, c, trial);
    REQUIRE(reused.step == trial);
    REQUIRE(reused.edges == fresh.edges);
    REQUIRE(reused.rot == fresh.rot);
    REQUIRE(reused.phi == fresh.phi);
    REQUIRE(reused.features.to_vector() == fresh.features.to_vector());
    REQUIRE(reused.features_real.to_vector() == fresh.features_real.to_vector());
    REQUIRE(reused.near_collisions == fresh.near_collisions);
  }
}

TEST_CASE("near-collisions give finite features and are counted", "[sim][observation]") {
  SwarmConfig c;
  c.num_agents = 4;
  // Agents 0 and 1 coincide, 2 is 1e-6 from 0, 3 is isolated.
  SwarmState s{
      {{0, 0}, {0, 0}, {1e-6, 0}, {5, 5}}, {{1, 0}, {0, 1}, {0, 0}, {2, 2}}, {0.1, 0.2, 0.3, 0.4}};
  const Observation obs = observe(s, c);
  CHECK(obs.near_collisions == 3);  // pairs (0,1), (0,2), (1,2)
  for (int64_t k = 0; k < obs.features.numel(); ++k) {
    REQUIRE(std::isfinite(obs.features[k].real()));
    REQUIRE(std::isfinite(obs.features[k].imag()));
  }
  // The floor bounds each |T/|T|^4| term by 1/floor^3.
  CHECK(std::abs(obs.features.at({0, 1})) <= 2.0 / std::pow(c.distance_floor, 3) * (1 + 1e-12));
  CHECK(std::abs(obs.features.at({2, 1})) > 1e5);
  for (int q = 0; q < 3; ++q) CHECK(obs.features.at({3, q}) == cdouble(0, 0));
}

TEST_CASE("measurement misuse throws", "[sim][observation][errors]") {
  SwarmState s{{{0, 0}, {0.5, 0}}, {{0, 0}, {0, 0}}, {0, 0}};
  graph::EdgeList bad{{0, 5}, {1, 0}};
  CHECK_THROWS_WITH(measure(s, bad), Contains("edge 1") && Contains("out of range"));
  graph::EdgeList uneven{{0}, {1, 0}};
  CHECK_THROWS_WITH(measure(s, uneven), Contains("sources"));
  LocalMeasurements m = measure(s, graph::radius_graph(s.positions, 1.0));
  CHECK_THROWS_WITH(local_features(m, graph::EdgeList{}, 2, 0.01), Contains("do not match"));
  // Measurements of one edge list, features asked for another of the same size that names an
  // agent the swarm does not have: an error, not a write past the features.
  CHECK_THROWS_WITH(local_features(m, graph::EdgeList{{0, 1}, {1, 7}}, 2, 0.01),
                    Contains("edge 1 (1 -> 7) is out of range for 2 agents"));
}
