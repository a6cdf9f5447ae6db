// The nominal controller: equals the O(N^2) definition, is rotation equivariant, ignores body
// frames in the global frame, clips by norm, and survives coincident agents. The L-hop oracle:
// its neighbourhood means against a brute-force definition, the centralized law when L reaches
// the whole swarm, the same bits at any thread count.
#include "cvgnn/sim/env/nominal_controller.h"

#include <cmath>
#include <cstring>
#include <numbers>

#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/metrics.h"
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

// m_i^L by definition, from the pairwise distances alone: S_0 = {i}, S_k = S_{k-1} plus every
// agent within R (strictly) of an agent of S_{k-1}; the mean of v over S_L.
std::vector<cdouble> reference_l_hop_means(const SwarmState& s, double R, int hops) {
  const int64_t n = s.size();
  std::vector<cdouble> mean(n);
  for (int64_t i = 0; i < n; ++i) {
    std::vector<bool> in(n, false);
    in[i] = true;
    for (int k = 0; k < hops; ++k) {
      std::vector<bool> next = in;
      for (int64_t a = 0; a < n; ++a)
        for (int64_t b = 0; b < n; ++b)
          if (in[a] && a != b && std::norm(s.positions[a] - s.positions[b]) < R * R) next[b] = true;
      in = next;
    }
    cdouble sum = 0;
    int64_t count = 0;
    for (int64_t j = 0; j < n; ++j)
      if (in[j]) {
        sum += s.velocities[j];
        ++count;
      }
    mean[i] = sum / static_cast<double>(count);
  }
  return mean;
}

// A small swarm of hand-built pieces: a path (neighbours at spacing 0.55..0.95, so only
// consecutive agents are within R = 1), a second component far away (a path or a random
// cluster), and isolated agents; random velocities and frames.
SwarmState hand_built_swarm(cvgnn::core::Generator& gen, int64_t& isolated_first) {
  SwarmState s;
  const auto add = [&](cdouble p) {
    s.positions.push_back(p);
    s.velocities.push_back({gen.uniform(-3, 3), gen.uniform(-3, 3)});
    s.thetas.push_back(gen.uniform(-std::numbers::pi, std::numbers::pi));
  };
  const int64_t path = 1 + static_cast<int64_t>(gen.below(12));
  const double spacing = gen.uniform(0.55, 0.95);
  for (int64_t k = 0; k < path; ++k)
    add({spacing * static_cast<double>(k), gen.uniform(-0.02, 0.02)});
  const int64_t second = static_cast<int64_t>(gen.below(10));
  const bool cluster = gen.uniform() < 0.5;
  for (int64_t k = 0; k < second; ++k)
    add(cluster
            ? cdouble(50 + gen.uniform(0, 1.5), gen.uniform(0, 1.5))
            : cdouble(50 + spacing * static_cast<double>(k), 0.01 * static_cast<double>(k % 2)));
  isolated_first = s.size();
  const int64_t isolated = static_cast<int64_t>(gen.below(4));
  for (int64_t k = 0; k < isolated; ++k) add({-100.0 - 10.0 * static_cast<double>(k), 30.0});
  // Shuffled, so that the pieces are not in index order.
  for (int64_t k = s.size(); k > 1; --k) {
    const int64_t j = static_cast<int64_t>(gen.below(static_cast<uint64_t>(k)));
    std::swap(s.positions[k - 1], s.positions[j]);
    std::swap(s.velocities[k - 1], s.velocities[j]);
    std::swap(s.thetas[k - 1], s.thetas[j]);
  }
  return s;
}

bool same_bits(const std::vector<cdouble>& a, const std::vector<cdouble>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(cdouble)) == 0);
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
    for (const NominalController& ctl : {NominalController(c, ControllerMode::kCentralized),
                                         NominalController(c, ControllerMode::kDecentralized),
                                         NominalController(c, ControllerMode::kLHopOracle, 2)}) {
      INFO("mode " << int(ctl.mode()));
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
    for (const NominalController& ctl : {NominalController(c, ControllerMode::kCentralized),
                                         NominalController(c, ControllerMode::kDecentralized),
                                         NominalController(c, ControllerMode::kLHopOracle, 3)}) {
      INFO("mode " << int(ctl.mode()));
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

TEST_CASE("the L-hop oracle's neighbourhood means equal their definition",
          "[sim][controller][oracle][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 311);
  const double R = 1.0;
  for (int trial = 0; trial < 150; ++trial) {
    int64_t isolated_first = 0;
    // Hand-built pieces, or (every fourth trial) a random swarm in a square.
    const bool random = trial % 4 == 3;
    const int64_t random_n = 2 + static_cast<int64_t>(gen.below(40));
    const SwarmState s = random ? random_state(gen, random_n, gen.uniform(1.0, 6.0))
                                : hand_built_swarm(gen, isolated_first);
    const int64_t n = s.size();
    INFO("trial " << trial << " n " << n << (random ? " random" : " hand-built"));
    const graph::EdgeList edges = graph::radius_graph(s.positions, R);
    CHECK(l_hop_mean_velocities(s.velocities, edges, 0) == s.velocities);
    SwarmConfig c = unclipped(n);
    c.reset_min_degree = 0;  // (validate() needs it below N; the swarm is not reset here)
    SwarmConfig no_potential = c;
    no_potential.interaction_distance = 0.0;
    for (int hops = 1; hops <= 4; ++hops) {
      INFO("hops " << hops);
      const std::vector<cdouble> ref = reference_l_hop_means(s, R, hops);
      const std::vector<cdouble> got = l_hop_mean_velocities(s.velocities, edges, hops);
      for (int64_t i = 0; i < n; ++i) REQUIRE(close(got[i], ref[i], 1e-12));
      // The whole law: -N (v_i - m_i^L) and the potential over every pair closer than D.
      const double nd = static_cast<double>(n);
      const NominalActions a = NominalController(c, ControllerMode::kLHopOracle, hops)(s);
      const NominalActions align =
          NominalController(no_potential, ControllerMode::kLHopOracle, hops)(s);
      for (int64_t i = 0; i < n; ++i) {
        INFO("agent " << i);
        cdouble u = -nd * (s.velocities[i] - ref[i]);
        REQUIRE(close(align.global[i], u, 1e-12));
        for (int64_t j = 0; j < n; ++j) {
          const cdouble r = s.positions[i] - s.positions[j];
          if (j != i && std::norm(r) < c.interaction_distance * c.interaction_distance)
            u -= flocking_potential_gradient(r);
        }
        REQUIRE(close(a.global[i], u, 1e-9));
        REQUIRE(close(a.local[i], std::polar(1.0, -s.thetas[i]) * a.global[i], 1e-12));
      }
      // An isolated agent has nothing to align with: no alignment at all.
      if (!random)
        for (int64_t i = 0; i < n; ++i)
          if (std::abs(s.positions[i].real()) >= 100.0) CHECK(align.global[i] == cdouble(0, 0));
    }
    if (!random) CHECK(isolated_agents(n, edges) >= n - isolated_first);
  }
}

TEST_CASE("the L-hop oracle reaching the whole swarm is the centralized controller",
          "[sim][controller][oracle][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 312);
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t n = 3 + static_cast<int64_t>(gen.below(80));
    SwarmConfig c;  // clipped at u_max = 100: the same clip
    c.num_agents = n;
    if (trial % 2) c.interaction_distance = gen.uniform(0.0, 2.5);  // D <= R and D > R
    SwarmState s;
    do {
      s = random_state(gen, n, 0.25 * std::sqrt(static_cast<double>(n)) + 0.3);
    } while (connected_components(n, graph::radius_graph(s.positions, c.comm_radius)) != 1);
    INFO("trial " << trial << " n " << n << " D " << c.interaction_distance);
    const NominalActions central = NominalController(c)(s);
    double vmax = 0;
    for (const cdouble& v : s.velocities) vmax = std::max(vmax, std::abs(v));
    const double scale = static_cast<double>(n) * vmax;
    for (int hops : {int(n), int(n) + 3, 1000}) {
      INFO("hops " << hops);
      const NominalActions oracle = NominalController(c, ControllerMode::kLHopOracle, hops)(s);
      for (int64_t i = 0; i < n; ++i) {
        INFO("agent " << i);
        const double tol = 1e-12 * std::max(std::abs(central.global[i]), scale);
        REQUIRE(std::abs(oracle.global[i] - central.global[i]) <= tol);
        REQUIRE(std::abs(oracle.local[i] - central.local[i]) <= tol);
      }
      CHECK(oracle.saturated == central.saturated);
      CHECK(oracle.near_collisions == central.near_collisions);
    }
  }
}

TEST_CASE("the L-hop oracle: same bits at 1 and 2 threads, several blocks",
          "[sim][controller][oracle][threads]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 313);
  // 3000 agents at about 10 neighbours each: twelve blocks of 256 agents.
  const int64_t n = 3000;
  const SwarmState s = random_state(gen, n, 30.0, 0.0);
  SwarmConfig c;
  c.num_agents = n;
  c.distance_floor = 0.05;
  for (int hops : {1, 3}) {
    INFO("hops " << hops);
    const NominalController oracle(c, ControllerMode::kLHopOracle, hops);
    cvgnn::core::set_num_threads(1);
    const NominalActions one = oracle(s);
    const graph::EdgeList edges = graph::radius_graph(s.positions, c.comm_radius);
    const std::vector<cdouble> means_one = l_hop_mean_velocities(s.velocities, edges, hops);
    cvgnn::core::set_num_threads(2);
    const NominalActions two = oracle(s);
    CHECK(same_bits(one.global, two.global));
    CHECK(same_bits(one.local, two.local));
    CHECK(one.saturated == two.saturated);
    CHECK(one.near_collisions == two.near_collisions);
    CHECK(same_bits(means_one, l_hop_mean_velocities(s.velocities, edges, hops)));
    CHECK(one.saturated > 0);
  }
}

TEST_CASE("the L-hop oracle checks its hop count", "[sim][controller][oracle][errors]") {
  const SwarmConfig c;
  CHECK_THROWS_WITH(NominalController(c, ControllerMode::kLHopOracle),
                    Contains("L-hop oracle needs hops >= 1, got 0"));
  CHECK_THROWS_WITH(NominalController(c, ControllerMode::kLHopOracle, -2),
                    Contains("needs hops >= 1, got -2"));
  CHECK_THROWS_WITH(NominalController(c, ControllerMode::kCentralized, 3),
                    Contains("hops = 3 is for the L-hop oracle"));
  CHECK_NOTHROW(NominalController(c, ControllerMode::kDecentralized, 0));
  const NominalController oracle(c, ControllerMode::kLHopOracle, 2);
  CHECK(oracle.hops() == 2);
  CHECK(oracle.mode() == ControllerMode::kLHopOracle);
  CHECK(NominalController(c).hops() == 0);
  CHECK_THROWS_WITH(l_hop_mean_velocities(std::vector<cdouble>(3), graph::EdgeList{}, -1),
                    Contains("hops = -1 is negative"));
  CHECK_THROWS_WITH(
      l_hop_mean_velocities(std::vector<cdouble>(3), graph::EdgeList{{0, 3}, {1, 0}}, 1),
      Contains("l_hop_mean_velocities"));
  CHECK(l_hop_mean_velocities(std::vector<cdouble>{}, graph::EdgeList{}, 2).empty());
}
