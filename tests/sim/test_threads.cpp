// Training and evaluation give bit-identical results at 1 and 2 threads, on problems large enough
// that the kernels split into several blocks; --threads and CVGNN_NUM_THREADS are validated.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "cvgnn/core/thread_pool.h"
#include "cvgnn/app/command_line.h"
#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/eval/evaluation.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/env/swarm.h"
#include "support/sim_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;
using namespace cvgnn::app;

namespace {

// Minibatches of 32 graphs of 100 agents (3200 nodes, width 16): every GEMM, aggregation and
// activation of the forward and backward pass runs in several blocks.
DaggerConfig split_config(const std::string& arch) {
  DaggerConfig c = testing::tiny_dagger_config(arch);
  c.env.num_agents = 100;
  c.width = 16;
  c.episodes = 2;
  c.steps = 16;
  c.updates_per_episode = 3;
  c.batch_size = 32;
  c.buffer_capacity = 64;
  c.checkpoint_every = DaggerConfig{}.checkpoint_every;
  c.seed = 5;
  c.learning_rate = 0.01;
  return c;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}
bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof(double)) == 0;
}

void require_same_runs(const EvaluationRun& a, const EvaluationRun& b) {
  REQUIRE(a.results.size() == b.results.size());
  for (size_t k = 0; k < a.results.size(); ++k) {
    INFO("episode " << k);
    REQUIRE(same_bits(a.results[k].velocity_variance, b.results[k].velocity_variance));
    REQUIRE(a.results[k].near_collisions == b.results[k].near_collisions);
    REQUIRE(same_bits(a.results[k].cost, b.results[k].cost));
  }
  REQUIRE(same_bits(a.summary.cost.mean, b.summary.cost.mean));
  REQUIRE(same_bits(a.summary.cost.std, b.summary.cost.std));
  REQUIRE(same_bits(a.summary.final_variance.mean, b.summary.final_variance.mean));
  REQUIRE(same_bits(a.summary.variance.mean, b.summary.variance.mean));
  REQUIRE(same_bits(a.summary.variance.std, b.summary.variance.std));
}

bool same_bits(const std::vector<cdouble>& a, const std::vector<cdouble>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(cdouble)) == 0);
}
template <class T>
bool same_bits(const core::Tensor<T>& a, const core::Tensor<T>& b) {
  return a.shape() == b.shape() &&
         (a.numel() == 0 || std::memcmp(a.data(), b.data(), a.numel() * sizeof(T)) == 0);
}

}  // namespace

TEST_CASE("the controller and the features: several blocks, any thread count, any edge order",
          "[threads][sim]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 7101);
  // 5000 agents (three blocks of 2048) at about 10 neighbours each, some closer than the floor.
  const int64_t n = 5000;
  const SwarmState state = cvgnn::testing::random_state(gen, n, 40.0, 0.0);
  SwarmConfig config;
  config.num_agents = n;
  config.distance_floor = 0.05;
  for (ControllerMode mode : {ControllerMode::kCentralized, ControllerMode::kDecentralized}) {
    INFO("mode " << (mode == ControllerMode::kCentralized ? "centralized" : "decentralized"));
    const NominalController controller(config, mode);
    core::set_num_threads(1);
    const NominalActions one = controller.compute(state, nullptr);
    const Observation obs_one = observe(state, config, 0);
    REQUIRE(obs_one.edges.size() > 8 * n);
    // The O(N^2) definition (SPEC.md section 5, before clipping) at agents spread over every
    // block, including each block's first and last.
    const double D = config.interaction_distance, R = config.comm_radius;
    for (int64_t i : {int64_t(0), int64_t(2047), int64_t(2048), int64_t(4095), int64_t(4096),
                      int64_t(4999), int64_t(gen.below(n))}) {
      cdouble u = 0;
      for (int64_t j = 0; j < n; ++j) {
        const cdouble r = state.positions[i] - state.positions[j];
        if (i == j || (mode == ControllerMode::kDecentralized && !(std::norm(r) < R * R))) continue;
        u -= state.velocities[i] - state.velocities[j];
        if (std::norm(r) < D * D) {
          const double f = config.distance_floor;
          const cdouble rf = std::norm(r) < f * f ? r * (f / std::abs(r)) : r;
          u -= flocking_potential_gradient(rf);
        }
      }
      INFO("agent " << i);
      CHECK(std::abs(clip_norm(u, config.u_max) - one.global[i]) <=
            1e-9 * std::max(1.0, std::abs(u)));
    }
    for (int threads : {2, 3}) {
      INFO("threads " << threads);
      core::set_num_threads(threads);
      const NominalActions other = controller.compute(state, nullptr);
      CHECK(same_bits(one.global, other.global));
      CHECK(same_bits(one.local, other.local));
      CHECK(one.saturated == other.saturated);
      CHECK(one.near_collisions == other.near_collisions);
      const Observation obs = observe(state, config, 0);
      CHECK(obs.edges == obs_one.edges);
      CHECK(same_bits(obs.rot, obs_one.rot));
      CHECK(same_bits(obs.features, obs_one.features));
      CHECK(same_bits(obs.features_real, obs_one.features_real));
      CHECK(obs.near_collisions == obs_one.near_collisions);
    }
    // The communication graph in another order (a caller's own edge list): the same actions up
    // to the order of each agent's sum, at 1 and 2 threads alike.
    graph::EdgeList shuffled;
    std::vector<int64_t> order(size_t(obs_one.edges.size()));
    for (size_t k = 0; k < order.size(); ++k) order[k] = int64_t(k);
    for (size_t k = order.size(); k > 1; --k) std::swap(order[k - 1], order[gen.below(k)]);
    for (int64_t k : order) {
      shuffled.src.push_back(obs_one.edges.src[size_t(k)]);
      shuffled.dst.push_back(obs_one.edges.dst[size_t(k)]);
    }
    core::set_num_threads(1);
    const NominalActions shuffled_one = controller.compute(state, &shuffled);
    core::set_num_threads(2);
    const NominalActions shuffled_two = controller.compute(state, &shuffled);
    CHECK(same_bits(shuffled_one.global, shuffled_two.global));
    double worst = 0;
    for (int64_t i = 0; i < n; ++i)
      worst = std::max(worst, std::abs(shuffled_one.global[i] - one.global[i]) /
                                  std::max(1.0, std::abs(one.global[i])));
    CHECK(worst <= 1e-12);
    const LocalFeatures f_one =
        local_features(measure(state, shuffled), shuffled, n, config.distance_floor);
    core::set_num_threads(1);
    const LocalFeatures f_two =
        local_features(measure(state, shuffled), shuffled, n, config.distance_floor);
    CHECK(same_bits(f_one.complex_features, f_two.complex_features));
    CHECK(f_one.near_collisions == obs_one.near_collisions);
    double worst_feature = 0;
    for (int64_t k = 0; k < 3 * n; ++k)
      worst_feature =
          std::max(worst_feature, std::abs(f_one.complex_features[k] - obs_one.features[k]) /
                                      std::max(1.0, std::abs(obs_one.features[k])));
    CHECK(worst_feature <= 1e-12);
    if (mode == ControllerMode::kDecentralized) {
      graph::EdgeList bad = shuffled;
      bad.dst[7] = n;
      CHECK_THROWS_WITH(controller.compute(state, &bad),
                        Catch::Contains("communication edge 7") &&
                            Catch::Contains("out of range for 5000 agents"));
    }
  }
}

TEST_CASE("DAgger training gives bit-identical weights at 1 and 2 threads", "[threads][training]") {
  cvgnn::testing::ThreadCountGuard guard;
  for (const std::string arch : {"invariant", "baseline"}) {
    INFO(arch);
    std::vector<std::vector<double>> weights;
    for (int threads : {1, 2}) {
      core::set_num_threads(threads);
      DaggerTrainer trainer(split_config(arch));
      trainer.train();
      const auto flat = trainer.flat_parameters();
      weights.emplace_back(flat.begin(), flat.end());
    }
    REQUIRE(!weights[0].empty());
    REQUIRE(same_bits(weights[0], weights[1]));
  }
}

TEST_CASE("evaluation summaries are bit-identical at 1 and 2 threads", "[threads][evaluation]") {
  cvgnn::testing::ThreadCountGuard guard;
  core::set_num_threads(1);
  DaggerConfig c = split_config("invariant");
  c.episodes = 1;
  DaggerTrainer trainer(c);
  trainer.train();
  const cvgnn::testing::ScratchDirectory scratch;
  const std::string path = (scratch / "model.json").string();
  trainer.save_model(path);
  const GnnPolicy policy = GnnPolicy::load(path);
  RolloutOptions options;
  options.steps = 12;
  const auto seeds = test_seeds(11, 5);
  const auto factory = [&] { return policy.as_policy(); };
  // Explicit thread counts, and the library's count (threads <= 0).
  const auto one = evaluate_policy("m", c.env, factory, seeds, options, 1);
  const auto two = evaluate_policy("m", c.env, factory, seeds, options, 2);
  core::set_num_threads(3);
  const auto three = evaluate_policy("m", c.env, factory, seeds, options, 0);
  REQUIRE(core::num_threads() == 3);  // restored after the evaluation
  require_same_runs(one, two);
  require_same_runs(one, three);
  // One episode: its kernels themselves run on the pool.
  const auto single_one = evaluate_policy("m", c.env, factory, {seeds[0]}, options, 1);
  const auto single_two = evaluate_policy("m", c.env, factory, {seeds[0]}, options, 2);
  require_same_runs(single_one, single_two);
  const auto nominal_one =
      evaluate_controller("n", c.env, ControllerMode::kCentralized, seeds, options, 1);
  const auto nominal_two =
      evaluate_controller("n", c.env, ControllerMode::kCentralized, seeds, options, 2);
  require_same_runs(nominal_one, nominal_two);
}

TEST_CASE("every subcommand takes a validated --threads", "[threads][cli]") {
  const std::vector<std::vector<std::string>> commands = {
      {"train", "--arch", "invariant", "--layers", "2", "--width", "8", "--out", "/tmp/m.json"},
      {"eval", "--controller", "nominal", "--out", "/tmp/cvgnn_threads_eval"},
      {"rollout", "--controller", "nominal", "--out", "/tmp/cvgnn_threads_rollout.csv"},
      {"sweep", "--out", "/tmp/cvgnn_threads_sweep"},
      {"demo"}};
  for (const auto& base : commands) {
    INFO(base[0]);
    auto with = [&](const std::string& value) {
      auto args = base;
      args.push_back("--threads");
      args.push_back(value);
      return parse_command_line(args);
    };
    const ParsedCommand ok = with("3");
    REQUIRE(ok.exit_code == kExitSuccess);
    REQUIRE(ok.threads == 3);
    for (const std::string bad : {"0", "-2", "many", "1025"}) {
      const ParsedCommand p = with(bad);
      INFO(bad << ": " << p.message);
      REQUIRE(p.exit_code == kExitUsage);
      REQUIRE(p.message.find("--threads") != std::string::npos);
    }
  }
  // The default comes from CVGNN_NUM_THREADS, which is checked too.
  const char* saved = std::getenv("CVGNN_NUM_THREADS");
  const std::string saved_value = saved ? saved : "";
  ::setenv("CVGNN_NUM_THREADS", "2", 1);
  REQUIRE(parse_command_line(commands[1]).threads == 2);
  REQUIRE(parse_command_line(commands[1]).eval.threads == 2);
  ::setenv("CVGNN_NUM_THREADS", "zero", 1);
  const ParsedCommand bad = parse_command_line(commands[1]);
  REQUIRE(bad.exit_code == kExitUsage);
  REQUIRE(bad.message.find("CVGNN_NUM_THREADS = 'zero'") != std::string::npos);
  if (saved)
    ::setenv("CVGNN_NUM_THREADS", saved_value.c_str(), 1);
  else
    ::unsetenv("CVGNN_NUM_THREADS");
}

TEST_CASE("Swarm::step: several blocks, the same state at any thread count, the lowest bad agent",
          "[threads][sim][swarm]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 7103);
  // 20 000 agents: three blocks of Swarm::step's 8192.
  const int64_t n = 20000;
  SwarmConfig config;
  config.num_agents = n;
  config.sigma_frame = 0.1;
  SwarmState start;
  for (int64_t i = 0; i < n; ++i) {
    start.positions.push_back({gen.uniform(0, 100), gen.uniform(0, 100)});
    start.velocities.push_back({gen.uniform(-3, 3), gen.uniform(-3, 3)});
    start.thetas.push_back(gen.uniform(-3, 3));
  }
  std::vector<std::vector<cdouble>> pushes(5, std::vector<cdouble>(n));
  for (auto& u : pushes)
    for (cdouble& a : u) a = {gen.normal(), gen.normal()};
  const auto run = [&](int threads) {
    core::set_num_threads(threads);
    Swarm swarm(config);
    swarm.set_state(start);
    for (const auto& u : pushes) swarm.step(u);
    return swarm.state();
  };
  const SwarmState one = run(1);
  // The zero-order hold, at agents in every block.
  for (int64_t i : {int64_t(0), int64_t(8191), int64_t(8192), int64_t(19999)}) {
    cdouble p = start.positions[i], v = start.velocities[i];
    for (const auto& u : pushes) {
      p += v * config.dt + 0.5 * config.dt * config.dt * u[i];
      v += u[i] * config.dt;
    }
    CHECK(std::abs(one.positions[i] - p) <= 1e-12 * std::max(1.0, std::abs(p)));
    CHECK(std::abs(one.velocities[i] - v) <= 1e-12 * std::max(1.0, std::abs(v)));
  }
  for (int threads : {2, 3}) {
    INFO(threads << " threads");
    const SwarmState many = run(threads);
    CHECK(same_bits(one.positions, many.positions));
    CHECK(same_bits(one.velocities, many.velocities));
    CHECK(same_bits(one.thetas, many.thetas));
    // Bad accelerations in the last and the second block: the error names the lower agent, and
    // the rejected step leaves every block's agents where they were.
    Swarm swarm(config);
    swarm.set_state(start);
    std::vector<cdouble> bad(n);
    bad[19000] = {NAN, 0};
    bad[9000] = {0, INFINITY};
    CHECK_THROWS_WITH(swarm.step(bad),
                      Catch::Contains("agent 9000 ") && Catch::Contains("not finite"));
    CHECK(same_bits(swarm.state().positions, start.positions));
    CHECK(same_bits(swarm.state().velocities, start.velocities));
  }
}
