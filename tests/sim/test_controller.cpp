// The nominal controller: equals the O(N^2) definition, is rotation equivariant, ignores body
// frames in the global frame, clips by norm, and survives coincident agents.
#include "cvgnn/sim/env/nominal_controller.h"

#include <cmath>
#include <numbers>

#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/observation.h"
#include "support/sim_support.h"

using namespace cvgnn::sim;
namespace graph = cvgnn::graph;
using Catch::Contains;
using cvgnn::testing::close;
using cvgnn::testing::random_state;

namespace {

// SPEC.md section 5 written literally: u_i = -sum_j (v_i - v_j) - sum_{|r_ij| < D} grad V(r_ij),
// over all j != i (centralized) or neighbours |r_ij| < R (decentralized); no clip.
std::vector<cdouble> reference_actions(const SwarmState& s, double R, double D, bool centralized) {
  std::vector<cdouble> u(s.size());
  for (int64_t i = 0; i < s.size(); ++i)
    for (int64_t j = 0; j < s.size(); ++j) {
      if (i == j) continue;
      const cdouble r = s.positions[i] - s.positions[j];
      if (!centralized && !(std::norm(r) < R * R)) continue;
      u[i] -= s.velocities[i] - s.velocities[j];
      if (std::norm(r) < D * D) u[i] -= flocking_potential_gradient(r);
    }
  return u;
}

SwarmConfig unclipped(int64_t n) {
  SwarmConfig c;
  c.num_agents = n;
  c.u_max = INFINITY;
  return c;
}

}  // namespace

TEST_CASE("controllers equal the O(N^2) definition", "[sim][controller][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 301);
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t n = 3 + static_cast<int64_t>(gen.below(80));
    SwarmConfig c = unclipped(n);
    c.comm_radius = gen.uniform(0.5, 2.0);
    c.interaction_distance = gen.uniform(0.0, 2.5);  // both D <= R and D > R
    const SwarmState s = random_state(gen, n, std::sqrt(static_cast<double>(n)) * 0.7);
    INFO("trial " << trial << " n " << n << " R " << c.comm_radius << " D "
                  << c.interaction_distance);
    for (bool centralized : {true, false}) {
      NominalController ctl(
          c, centralized ? ControllerMode::kCentralized : ControllerMode::kDecentralized);
      const NominalActions a = ctl(s);
      const std::vector<cdouble> ref =
          reference_actions(s, c.comm_radius, c.interaction_distance, centralized);
      for (int64_t i = 0; i < n; ++i) REQUIRE(close(a.global[i], ref[i], 1e-9));
      CHECK(a.saturated == 0);
      // Passing the communication graph gives the same actions.
      const graph::EdgeList comm = graph::radius_graph(s.positions, c.comm_radius);
      const NominalActions b = ctl.compute(s, &comm);
      for (int64_t i = 0; i < n; ++i) REQUIRE(close(b.global[i], a.global[i], 1e-12));
      // Reusing an output from another state gives the same actions.
      NominalActions reused = ctl(random_state(gen, n, 1.0));
      ctl.compute(s, nullptr, reused);
      CHECK(reused.global == a.global);
      CHECK(reused.local == a.local);
      CHECK(reused.saturated == a.saturated);
      CHECK(reused.near_collisions == a.near_collisions);
    }
  }
}

TEST_CASE("rotating the world rotates the actions", "[sim][controller][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 302);
  for (int trial = 0; trial < 40; ++trial) {
    SwarmConfig c;  // clipped at u_max = 100: the norm clip is equivariant too
    c.num_agents = 50;
    const SwarmState s = random_state(gen, 50, 4.0);
    const double alpha = gen.uniform(-4, 4);
    const cdouble turn = std::polar(1.0, alpha);
    SwarmState rotated = s;
    for (int64_t i = 0; i < 50; ++i) {
      rotated.positions[i] *= turn;
      rotated.velocities[i] *= turn;
      rotated.thetas[i] = wrap_angle(s.thetas[i] + alpha);
    }
    INFO("trial " << trial << " alpha " << alpha);
    for (auto mode : {ControllerMode::kCentralized, ControllerMode::kDecentralized}) {
      NominalController ctl(c, mode);
      const NominalActions a = ctl(s), b = ctl(rotated);
      for (int64_t i = 0; i < 50; ++i) {
        REQUIRE(close(b.global[i], turn * a.global[i], 1e-9));
        REQUIRE(close(b.local[i], a.local[i], 1e-9));  // frames turned with the world
      }
    }
  }
}

TEST_CASE("perturbing body frames leaves global actions unchanged", "[sim][controller][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 303);
  SwarmConfig c;
  c.num_agents = 60;
  for (int trial = 0; trial < 30; ++trial) {
    const SwarmState s = random_state(gen, 60, 4.0);
    SwarmState perturbed = s;
    std::vector<double> delta(60);
    for (int64_t i = 0; i < 60; ++i) {
      delta[i] = gen.uniform(-4, 4);
      perturbed.thetas[i] = wrap_angle(s.thetas[i] + delta[i]);
    }
    for (auto mode : {ControllerMode::kCentralized, ControllerMode::kDecentralized}) {
      NominalController ctl(c, mode);
      const NominalActions a = ctl(s), b = ctl(perturbed);
      REQUIRE(a.global == b.global);
      for (int64_t i = 0; i < 60; ++i)
        REQUIRE(close(b.local[i], std::polar(1.0, -delta[i]) * a.local[i], 1e-12));
    }
  }
}

TEST_CASE("the decentralized controller is computable from local measurements",
          "[sim][controller][property]") {
  // What an agent could run on board: with D = R every neighbour interacts, and
  // u^(i) = -sum_j (v_i^(i) - rot_ij v_j^(j)) - sum_j grad V(T_ij), in its own frame.
  CVGNN_PROPERTY_GENERATOR(gen, 304);
  SwarmConfig c = unclipped(40);
  const Potential v = flocking_potential();
  for (int trial = 0; trial < 30; ++trial) {
    const SwarmState s = random_state(gen, 40, 3.5);
    const graph::EdgeList edges = graph::radius_graph(s.positions, c.comm_radius);
    const LocalMeasurements m = measure(s, edges);
    std::vector<cdouble> local(40);
    for (int64_t k = 0; k < edges.size(); ++k) {
      const int64_t i = edges.dst[k];
      local[i] -= m.own_velocity[i] - m.rot[k] * m.neighbour_velocity[k];
      local[i] -= v.gradient(m.relative_position[k]);
    }
    const NominalActions a = NominalController(c, ControllerMode::kDecentralized)(s);
    for (int64_t i = 0; i < 40; ++i) REQUIRE(close(local[i], a.local[i], 1e-9));
  }
}

TEST_CASE("norm clip preserves direction", "[sim][controller][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 305);
  for (int trial = 0; trial < 2000; ++trial) {
    const cdouble u = std::polar(std::exp(gen.uniform(-5, 8)), gen.uniform(-4, 4));
    const double u_max = std::exp(gen.uniform(-2, 6));
    const cdouble c = clip_norm(u, u_max);
    REQUIRE(std::abs(std::abs(c) - std::min(std::abs(u), u_max)) <= 1e-12 * std::abs(c));
    REQUIRE(std::abs(std::arg(c) - std::arg(u)) < 1e-12);
    REQUIRE(std::abs(c) <= u_max * (1 + 1e-15));
  }
  CHECK(clip_norm({3, 4}, 10.0) == cdouble(3, 4));
  CHECK(clip_norm({30, 40}, 10.0) == cdouble(6, 8));
  CHECK(clip_norm({0, 0}, 1.0) == cdouble(0, 0));
  CHECK(clip_norm({1e300, 1e300}, INFINITY) == cdouble(1e300, 1e300));
  // The controller applies it: saturated agents sit exactly on the limit.
  CVGNN_PROPERTY_GENERATOR(gen2, 306);
  SwarmConfig c;
  c.u_max = 10.0;
  c.num_agents = 80;
  const SwarmState s = random_state(gen2, 80, 3.0);
  const NominalActions a = NominalController(c)(s);
  const NominalActions raw = NominalController(unclipped(80))(s);
  int64_t saturated = 0;
  for (int64_t i = 0; i < 80; ++i) {
    REQUIRE(std::abs(a.global[i]) <= 10.0 * (1 + 1e-15));
    REQUIRE(close(a.global[i], clip_norm(raw.global[i], 10.0), 1e-12));
    saturated += std::abs(raw.global[i]) > 10.0;
  }
  CHECK(a.saturated == saturated);
  CHECK(saturated > 0);
}

TEST_CASE("coincident and nearly coincident agents give finite actions", "[sim][controller]") {
  SwarmConfig c = unclipped(3);
  SwarmState s{{{0, 0}, {0, 0}, {0, 0.5}}, {{0, 0}, {0, 0}, {0, 0}}, {0.3, -1.0, 2.0}};
  for (auto mode : {ControllerMode::kCentralized, ControllerMode::kDecentralized}) {
    const NominalActions a = NominalController(c, mode)(s);
    for (const cdouble& u : a.global) REQUIRE((std::isfinite(u.real()) && std::isfinite(u.imag())));
    CHECK(a.near_collisions == 1);
    // The pair is pushed apart symmetrically: u_0 + u_1 only feels agent 2.
    CHECK(a.global[0].real() == -a.global[1].real());
    CHECK(std::abs(a.global[0]) > 1e6);  // the floor bounds the force, it does not hide it
  }
}

TEST_CASE("controller checks the state size", "[sim][controller][errors]") {
  NominalController ctl{SwarmConfig{}};
  CHECK_THROWS_WITH(ctl(SwarmState{}), Contains("0 agents"));
}
