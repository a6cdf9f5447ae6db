// Swarm: reset reproducibility and rejection conditions, ZOH dynamics, frame noise, errors.
#include "cvgnn/sim/env/swarm.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/frames.h"
#include "support/sim_support.h"

using namespace cvgnn::sim;
using Catch::Contains;
using cvgnn::core::Error;

namespace {

bool same_state(const SwarmState& a, const SwarmState& b) {
  return a.positions == b.positions && a.velocities == b.velocities && a.thetas == b.thetas;
}

// Minimum degree at `radius` and minimum pairwise distance, by brute force.
std::pair<int64_t, double> degree_and_spacing(const SwarmState& s, double radius) {
  int64_t min_degree = std::numeric_limits<int64_t>::max();
  double min_distance = std::numeric_limits<double>::infinity();
  for (int64_t i = 0; i < s.size(); ++i) {
    int64_t degree = 0;
    for (int64_t j = 0; j < s.size(); ++j) {
      if (i == j) continue;
      double d = std::abs(s.positions[i] - s.positions[j]);
      degree += d < radius;
      min_distance = std::min(min_distance, d);
    }
    min_degree = std::min(min_degree, degree);
  }
  return {min_degree, min_distance};
}

}  // namespace

TEST_CASE("reset reproduces bit for bit from the seed", "[sim][swarm]") {
  Swarm a, b;
  for (uint64_t seed : {0ULL, 1ULL, 42ULL, 123456789ULL}) {
    a.reset(seed);
    b.reset(seed);
    REQUIRE(same_state(a.state(), b.state()));
    REQUIRE(a.reset_attempts() == b.reset_attempts());
    // The frame noise comes from the same stream, so whole episodes repeat too.
    std::vector<cdouble> u(a.num_agents(), cdouble(1.0, -2.0));
    for (int t = 0; t < 5; ++t) {
      a.step(u);
      b.step(u);
    }
    REQUIRE(same_state(a.state(), b.state()));
  }
  a.reset(7);
  b.reset(8);
  CHECK_FALSE(a.state().positions == b.state().positions);
  // A reset after other use starts over: history does not leak into the episode.
  Swarm c;
  c.reset(99);
  c.step(std::vector<cdouble>(100));
  c.reset(7);
  CHECK(same_state(c.state(), a.state()));
}

TEST_CASE("reset satisfies the rejection conditions of the reference", "[sim][swarm][property]") {
  SwarmConfig config;  // N = 100, degree >= 2 within 1.0, spacing >= 0.1, disk radius 100^(1/4)
  Swarm swarm(config);
  CVGNN_PROPERTY_GENERATOR(gen, 201);
  int64_t total_attempts = 0;
  for (int episode = 0; episode < 25; ++episode) {
    const uint64_t seed = gen.next_u64();
    INFO("episode seed " << seed);
    swarm.reset(seed);
    const SwarmState& s = swarm.state();
    REQUIRE(s.size() == 100);
    auto [min_degree, min_distance] = degree_and_spacing(s, 1.0);
    REQUIRE(min_degree >= 2);
    REQUIRE(min_distance >= 0.1);
    cdouble mean_velocity = 0;
    for (int64_t i = 0; i < s.size(); ++i) {
      REQUIRE(std::abs(s.positions[i]) <= std::pow(100.0, 0.25) + 1e-12);
      REQUIRE(std::abs(s.velocities[i].real()) <= 2 * config.vmax);
      REQUIRE(std::abs(s.velocities[i].imag()) <= 2 * config.vmax);
      REQUIRE(s.thetas[i] > -std::numbers::pi);
      REQUIRE(s.thetas[i] <= std::numbers::pi);
      mean_velocity += s.velocities[i];
    }
    mean_velocity /= 100.0;
    // Each axis: mean of 100 U(-3,3) (std 0.17) plus a common bias in [-3, 3].
    REQUIRE(std::abs(mean_velocity.real()) < 3.0 + 0.9);
    total_attempts += swarm.reset_attempts();
  }
  // Rejection really happens at N = 100 (acceptance is under 1%).
  CHECK(total_attempts > 25 * 10);
}

TEST_CASE("reset positions are uniform in the disk without rejection", "[sim][swarm][property]") {
  SwarmConfig config;
  config.num_agents = 2000;
  config.reset_min_degree = 0;
  config.reset_min_distance = 0.0;
  Swarm swarm(config);
  swarm.reset(5);
  CHECK(swarm.reset_attempts() == 1);
  // Uniform in a disk of radius a: E|p|^2 = a^2/2 = sqrt(N)/2, P(|p| < a/2) = 1/4.
  double mean_r2 = 0, inner = 0, mean_x = 0;
  for (const cdouble& p : swarm.state().positions) {
    mean_r2 += std::norm(p) / 2000.0;
    inner += std::abs(p) < 0.5 * config.disk_radius();
    mean_x += p.real() / 2000.0;
  }
  const double a2 = std::sqrt(2000.0);
  CHECK(std::abs(mean_r2 - a2 / 2) < 0.05 * a2);
  CHECK(std::abs(inner / 2000.0 - 0.25) < 0.04);
  CHECK(std::abs(mean_x) < 0.15 * config.disk_radius());
}

TEST_CASE("per-agent rejection works at N = 1000 where whole-configuration rejection cannot",
          "[sim][swarm]") {
  SwarmConfig config;
  config.num_agents = 1000;
  config.max_reset_attempts = 2000;
  Swarm whole(config);
  // About 158 close pairs per configuration: refused before the first draw.
  CHECK_THROWS_WITH(whole.reset(1), Contains("whole-configuration") && Contains("kPerAgent") &&
                                        Contains("choose_reset_for_size"));
  config.reset_rejection = ResetRejection::kPerAgent;
  Swarm per_agent(config);
  per_agent.reset(1);
  auto [min_degree, min_distance] = degree_and_spacing(per_agent.state(), 1.0);
  CHECK(min_degree >= 2);
  CHECK(min_distance >= 0.1);
  // At the N = 100 density a large swarm always has a few lonely agents; the repair rounds
  // redraw them until none is left, reproducibly.
  config.num_agents = 3000;
  config.reset_disk_radius = std::pow(100.0, 0.25) * std::sqrt(30.0);
  Swarm sparse(config), again(config);
  sparse.reset(4);
  again.reset(4);
  CHECK(sparse.reset_attempts() > 1);
  CHECK(same_state(sparse.state(), again.state()));
  auto [sparse_degree, sparse_distance] = degree_and_spacing(sparse.state(), 1.0);
  CHECK(sparse_degree >= 2);
  CHECK(sparse_distance >= 0.1);
}

TEST_CASE("a reset that cannot succeed fails at once, one that may runs its attempts",
          "[sim][swarm][errors]") {
  SwarmConfig config;
  config.num_agents = 1'000'000;
  CHECK_THROWS_WITH(config.check_reset_feasible(),
                    Contains("whole-configuration") && Contains("1000000 agents"));
  Swarm hopeless(config);  // a valid configuration; only its reset is refused
  CHECK_THROWS_WITH(hopeless.reset(1), Contains("choose_reset_for_size"));
  config.choose_reset_for_size();
  CHECK_NOTHROW(config.check_reset_feasible());
  // Spacing disks covering more than half of the disk jam random placement.
  config.num_agents = 100'000;
  config.reset_disk_radius = 5.0;
  CHECK_THROWS_WITH(config.check_reset_feasible(),
                    Contains("per-agent") && Contains("jamming limit"));
  // N = 200 succeeds in about exp(14) attempts: allowed, and with 10 attempts it runs them out.
  SwarmConfig likely;
  likely.num_agents = 200;
  CHECK_NOTHROW(likely.check_reset_feasible());
  likely.max_reset_attempts = 10;
  Swarm few(likely);
  CHECK_THROWS_WITH(few.reset(1), Contains("after 10 attempts"));
  // The paper's N = 100 and the spacing-free resets are never refused.
  CHECK_NOTHROW(SwarmConfig{}.check_reset_feasible());
  SwarmConfig unspaced;
  unspaced.num_agents = 1'000'000;
  unspaced.reset_min_distance = 0.0;
  CHECK_NOTHROW(unspaced.check_reset_feasible());
}

TEST_CASE("the memory estimate of a swarm grows with agents and neighbours", "[sim][swarm]") {
  SwarmConfig config;
  config.num_agents = 100'000;
  config.choose_reset_for_size();
  // At the N = 100 density an agent has about 10 neighbours within R = 1.
  CHECK(config.expected_degree() > 9.0);
  CHECK(config.expected_degree() < 12.0);
  CHECK(config.memory_bytes() == 100'000 * (1024.0 + 192.0 * config.expected_degree()));
  config.comm_radius = 1e6;  // every pair
  CHECK(config.expected_degree() == 100'000.0);
}

TEST_CASE("step is the zero-order-hold double integrator", "[sim][swarm][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 202);
  SwarmConfig config;
  config.num_agents = 10;
  config.sigma_frame = 0.0;
  Swarm swarm(config);
  SwarmState s = cvgnn::testing::random_state(gen, 10, 3.0);
  swarm.set_state(s);
  std::vector<cdouble> u(10);
  for (auto& a : u) a = {gen.uniform(-50, 50), gen.uniform(-50, 50)};
  swarm.step(u);
  for (int i = 0; i < 10; ++i) {
    const double dt = config.dt;
    REQUIRE(swarm.state().positions[i] ==
            s.positions[i] + s.velocities[i] * dt + 0.5 * dt * dt * u[i]);
    REQUIRE(swarm.state().velocities[i] == s.velocities[i] + u[i] * dt);
    REQUIRE(swarm.state().thetas[i] == s.thetas[i]);  // sigma_frame = 0: frames stay
  }
  CHECK(swarm.steps_taken() == 1);
}

TEST_CASE("zero acceleration moves every agent in a straight line", "[sim][swarm]") {
  Swarm swarm;
  swarm.reset(11);
  const SwarmState start = swarm.state();
  const std::vector<cdouble> zero(swarm.num_agents());
  for (int t = 1; t <= 300; ++t) {
    swarm.step(zero);
    for (int64_t i = 0; i < swarm.num_agents(); ++i) {
      REQUIRE(swarm.state().velocities[i] == start.velocities[i]);
      const cdouble expected = start.positions[i] + (t * 0.01) * start.velocities[i];
      REQUIRE(std::abs(swarm.state().positions[i] - expected) < 1e-12);
    }
  }
  // Frames kept rotating meanwhile.
  CHECK_FALSE(swarm.state().thetas == start.thetas);
}

TEST_CASE("frames rotate by Normal(0, sigma_frame) each step", "[sim][swarm][property]") {
  SwarmConfig config;
  config.sigma_frame = 0.05;
  Swarm swarm(config);
  swarm.reset(3);
  double sum = 0, sum_sq = 0;
  int64_t count = 0;
  for (int t = 0; t < 60; ++t) {
    std::vector<double> before = swarm.state().thetas;
    swarm.step(std::vector<cdouble>(100));
    for (int64_t i = 0; i < 100; ++i) {
      const double delta = wrap_angle(swarm.state().thetas[i] - before[i]);
      REQUIRE(swarm.state().thetas[i] > -std::numbers::pi);
      REQUIRE(swarm.state().thetas[i] <= std::numbers::pi);
      sum += delta;
      sum_sq += delta * delta;
      ++count;
    }
  }
  const double mean = sum / count, sd = std::sqrt(sum_sq / count - mean * mean);
  CHECK(std::abs(mean) < 4 * 0.05 / std::sqrt(6000.0));
  CHECK(std::abs(sd - 0.05) < 0.05 * 0.05);
}

TEST_CASE("wrap_angle and frame conversions", "[sim][frames][property]") {
  constexpr double pi = std::numbers::pi;
  CHECK(wrap_angle(pi) == pi);
  CHECK(wrap_angle(-pi) == pi);
  CHECK(wrap_angle(3 * pi) == pi);
  CHECK(wrap_angle(0.0) == 0.0);
  CVGNN_PROPERTY_GENERATOR(gen, 203);
  for (int trial = 0; trial < 1000; ++trial) {
    const double a = gen.uniform(-100, 100);
    const double w = wrap_angle(a);
    REQUIRE(w > -pi);
    REQUIRE(w <= pi);
    REQUIRE(std::abs(std::remainder(w - a, 2 * pi)) < 1e-12);
  }
  SwarmState s = cvgnn::testing::random_state(gen, 20, 1.0);
  std::vector<cdouble> local = to_agent_frames(s.velocities, s.thetas);
  std::vector<cdouble> back = to_global_frame(local, s.thetas);
  for (int i = 0; i < 20; ++i) {
    REQUIRE(cvgnn::testing::close(back[i], s.velocities[i], 1e-14));
    REQUIRE(cvgnn::testing::close(local[i], std::exp(cdouble(0, -s.thetas[i])) * s.velocities[i],
                                  1e-14));
  }
  CHECK_THROWS_WITH(to_agent_frames(local, std::vector<double>(3)),
                    Contains("20") && Contains("3"));
}

TEST_CASE("swarm misuse throws", "[sim][swarm][errors]") {
  SwarmConfig bad;
  bad.num_agents = 0;
  CHECK_THROWS_WITH(Swarm(bad), Contains("num_agents"));
  bad = {};
  bad.dt = 0;
  CHECK_THROWS_WITH(Swarm(bad), Contains("dt"));
  bad = {};
  bad.distance_floor = 1.5;
  CHECK_THROWS_WITH(Swarm(bad), Contains("distance_floor"));
  bad = {};
  bad.num_agents = 2;
  CHECK_THROWS_WITH(Swarm(bad), Contains("reset_min_degree"));
  bad = {};
  bad.u_max = 0;
  CHECK_THROWS_WITH(Swarm(bad), Contains("u_max"));
  bad = {};
  bad.sigma_frame = NAN;
  CHECK_THROWS_WITH(Swarm(bad), Contains("sigma_frame"));

  Swarm swarm;
  CHECK_THROWS_WITH(swarm.step(std::vector<cdouble>(100)), Contains("reset"));
  swarm.reset(1);
  CHECK_THROWS_WITH(swarm.step(std::vector<cdouble>(99)), Contains("99") && Contains("100"));
  std::vector<cdouble> u(100);
  u[17] = {0.0, NAN};
  CHECK_THROWS_WITH(swarm.step(u), Contains("agent 17") && Contains("step 0") &&
                                       Contains("not finite") && Contains("must be finite"));
  u[17] = {INFINITY, 0.0};  // reported as given, not as the NaN arithmetic would make of it
  CHECK_THROWS_WITH(swarm.step(u), Contains("(inf,0)"));
  u[17] = {0.0, NAN};
  // A rejected step leaves the state untouched.
  SwarmState before = swarm.state();
  CHECK_THROWS_AS(swarm.step(u), Error);
  CHECK(same_state(before, swarm.state()));
  SwarmState edge_of_range = before;
  edge_of_range.positions[17] = {1.79e308, 0.0};
  edge_of_range.velocities[17] = {1e308, 0.0};
  swarm.set_state(edge_of_range);
  CHECK_THROWS_WITH(swarm.step(std::vector<cdouble>(100)),
                    Contains("agent 17") && Contains("infinity"));
  SwarmState short_state = before;
  short_state.thetas.pop_back();
  CHECK_THROWS_WITH(swarm.set_state(short_state), Contains("set_state"));
  SwarmState nan_state = before;
  nan_state.velocities[4] = {INFINITY, 0};
  CHECK_THROWS_WITH(swarm.set_state(nan_state), Contains("agent 4"));
}
