// Rollouts under the expert, the decentralized controller and policy callbacks.
#include "cvgnn/sim/eval/rollout.h"

#include <sys/stat.h>

#include <cmath>
#include <filesystem>

#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/eval/evaluation.h"
#include "cvgnn/sim/env/frames.h"
#include "support/sim_support.h"

using namespace cvgnn::sim;
using Catch::Contains;
using cvgnn::core::Error;
namespace fs = std::filesystem;

namespace {

// The decentralized controller written as a policy over the observation alone: with D = R,
// sum_j grad V(T_ij) = -2 F2 + 2 F3, so u^(i) = -F1 + 2 F2 - 2 F3 in the agent's frame.
std::vector<cdouble> feature_policy(const Observation& obs) {
  std::vector<cdouble> u(obs.num_agents);
  for (int64_t i = 0; i < obs.num_agents; ++i)
    u[i] = -obs.features.at({i, 0}) + 2.0 * obs.features.at({i, 1}) - 2.0 * obs.features.at({i, 2});
  return u;
}

}  // namespace

TEST_CASE("the expert flocks: velocity variance collapses", "[sim][rollout]") {
  SwarmConfig config;
  RolloutOptions options;
  options.record_trajectory = true;
  const NominalController expert(config);
  const RolloutResult r = rollout(config, 21, expert, options);
  REQUIRE(r.velocity_variance.size() == 200);
  REQUIRE(r.min_distance.size() == 200);
  REQUIRE(r.components.size() == 200);
  REQUIRE(r.trajectory.states.size() == 201);
  REQUIRE(r.trajectory.actions.size() == 200);
  const double initial = velocity_variance(r.trajectory.states[0].velocities);
  CHECK(initial > 1.0);  // U(-3, 3) per axis: about 6
  CHECK(r.velocity_variance.back() < 1e-3 * initial);
  CHECK(r.cost == Approx(episode_cost(r.velocity_variance)));
  CHECK(r.reset_attempts >= 1);
  for (size_t t = 0; t < 200; ++t) {
    REQUIRE(r.min_distance[t] == min_pairwise_distance(r.trajectory.states[t + 1].positions));
    REQUIRE(r.min_distance[t] > config.distance_floor);
  }
  // The recorded trajectory is the ZOH integration of the recorded actions.
  for (size_t t = 0; t < 200; ++t)
    for (int64_t i = 0; i < 100; ++i) {
      const cdouble p = r.trajectory.states[t].positions[i],
                    v = r.trajectory.states[t].velocities[i];
      const cdouble u = r.trajectory.actions[t][i];
      REQUIRE(std::abs(u) <= config.u_max * (1 + 1e-15));
      REQUIRE(r.trajectory.states[t + 1].positions[i] == p + v * 0.01 + 0.5 * 0.01 * 0.01 * u);
    }
}

TEST_CASE("rollouts reproduce bit for bit from the seed", "[sim][rollout]") {
  SwarmConfig config;
  const NominalController decentralized(config, ControllerMode::kDecentralized);
  RolloutOptions options;
  options.steps = 80;
  const RolloutResult a = rollout(config, 5, decentralized, options);
  const RolloutResult b = rollout(config, 5, decentralized, options);
  CHECK(a.velocity_variance == b.velocity_variance);
  CHECK(a.min_distance == b.min_distance);
  CHECK(a.components == b.components);
  const RolloutResult c = rollout(config, 6, decentralized, options);
  CHECK(a.cost != c.cost);
}

TEST_CASE("a policy on features alone reproduces the decentralized controller", "[sim][rollout]") {
  SwarmConfig config;
  RolloutOptions options;
  options.steps = 60;
  const RolloutResult by_policy = rollout(config, 9, Policy(feature_policy), options);
  const RolloutResult by_controller =
      rollout(config, 9, NominalController(config, ControllerMode::kDecentralized), options);
  CHECK(by_policy.saturated == by_controller.saturated);
  CHECK(by_policy.components == by_controller.components);
  for (size_t t = 0; t < by_policy.velocity_variance.size(); ++t)
    REQUIRE(by_policy.velocity_variance[t] ==
            Approx(by_controller.velocity_variance[t]).epsilon(1e-8));
  // The decentralized controller splays out compared to the expert (the paper's point).
  const RolloutResult expert = rollout(config, 9, NominalController(config), options);
  CHECK(expert.cost < by_controller.cost);
}

TEST_CASE("zero policy rollout moves agents in straight lines", "[sim][rollout]") {
  SwarmConfig config;
  RolloutOptions options;
  options.steps = 50;
  options.record_trajectory = true;
  const RolloutResult r = rollout(
      config, 13, [](const Observation& o) { return std::vector<cdouble>(o.num_agents); }, options);
  const SwarmState& s0 = r.trajectory.states[0];
  for (size_t t = 0; t <= 50; ++t)
    for (int64_t i = 0; i < 100; ++i) {
      REQUIRE(r.trajectory.states[t].velocities[i] == s0.velocities[i]);
      REQUIRE(std::abs(r.trajectory.states[t].positions[i] -
                       (s0.positions[i] + (0.01 * t) * s0.velocities[i])) < 1e-12);
    }
  // Constant velocities: the variance never changes.
  for (double v : r.velocity_variance) REQUIRE(v == Approx(velocity_variance(s0.velocities)));
}

TEST_CASE("policy actions are in agent frames and clipped at u_max", "[sim][rollout]") {
  SwarmConfig config;
  RolloutOptions options;
  options.steps = 3;
  options.record_trajectory = true;
  // Every agent pushes along its own x axis with |u| = 1000: globally exp(i*theta_i) * 100.
  const RolloutResult r = rollout(
      config, 17, [](const Observation& o) { return std::vector<cdouble>(o.num_agents, 1000.0); },
      options);
  for (size_t t = 0; t < 3; ++t) {
    CHECK(r.saturated[t] == 100);
    for (int64_t i = 0; i < 100; ++i)
      REQUIRE(cvgnn::testing::close(r.trajectory.actions[t][i],
                                    std::polar(config.u_max, r.trajectory.states[t].thetas[i]),
                                    1e-12));
  }
  options.clip_policy_actions = false;
  const RolloutResult unclipped = rollout(
      config, 17, [](const Observation& o) { return std::vector<cdouble>(o.num_agents, 1000.0); },
      options);
  CHECK(std::abs(unclipped.trajectory.actions[0][0]) == Approx(1000.0));
}

TEST_CASE("non-finite or misshapen policy output is an error naming step and agent",
          "[sim][rollout][errors]") {
  SwarmConfig config;
  RolloutOptions options;
  options.steps = 10;
  auto nan_at_step_5 = [](const Observation& o) {
    std::vector<cdouble> u(o.num_agents);
    if (o.step == 5) u[42] = {NAN, 0.0};
    return u;
  };
  CHECK_THROWS_WITH(rollout(config, 1, nan_at_step_5, options),
                    Contains("agent 42") && Contains("step 5") && Contains("not finite"));
  auto inf_policy = [](const Observation& o) {
    return std::vector<cdouble>(o.num_agents, {0.0, INFINITY});
  };
  CHECK_THROWS_WITH(rollout(config, 1, inf_policy, options),
                    Contains("agent 0") && Contains("step 0"));
  auto short_policy = [](const Observation& o) { return std::vector<cdouble>(o.num_agents - 1); };
  CHECK_THROWS_WITH(rollout(config, 1, short_policy, options),
                    Contains("99 actions") && Contains("100 agents"));
  CHECK_THROWS_WITH(rollout(config, 1, Policy{}, options), Contains("empty policy"));
  options.steps = -1;
  CHECK_THROWS_AS(rollout(config, 1, NominalController(config), options), Error);
}

TEST_CASE("summaries over a test set", "[sim][rollout]") {
  SwarmConfig config;
  RolloutOptions options;
  options.steps = 40;
  options.record_min_distance = false;
  const NominalController expert(config);
  std::vector<RolloutResult> results;
  for (uint64_t seed : {1, 2, 3}) results.push_back(rollout(config, seed, expert, options));
  CHECK(results[0].min_distance.empty());
  const EvaluationSummary s = summarize(results);
  CHECK(s.episodes == 3);
  REQUIRE(s.variance.mean.size() == 40);
  CHECK(s.variance.mean[7] ==
        Approx((results[0].velocity_variance[7] + results[1].velocity_variance[7] +
                results[2].velocity_variance[7]) /
               3));
  CHECK(s.cost.mean == Approx((results[0].cost + results[1].cost + results[2].cost) / 3));
  CHECK(s.cost.std > 0.0);
  CHECK(s.final_variance.mean == Approx(s.variance.mean.back()));
}

TEST_CASE("a streamed trajectory CSV equals the in-memory one", "[sim][rollout][stream]") {
  SwarmConfig config;
  config.num_agents = 20;
  const NominalController expert(config);
  const cvgnn::testing::ScratchDirectory scratch;
  const fs::path& dir = scratch.path();
  const std::string in_memory = (dir / "memory.csv").string();
  const std::string streamed = (dir / "streamed.csv").string();

  RolloutOptions keep;
  keep.steps = 30;
  keep.record_trajectory = true;
  const RolloutResult kept = rollout(config, 8, expert, keep);
  write_trajectory(kept.trajectory, config.dt, in_memory);

  RolloutOptions stream;
  stream.steps = 30;
  stream.record_series = false;
  TrajectoryCsvWriter writer(streamed, config.dt);
  stream.on_state = writer.callback();
  const RolloutResult light = rollout(config, 8, expert, stream);
  writer.commit();

  const std::string text = cvgnn::core::read_file(in_memory);
  CHECK(cvgnn::core::read_file(streamed) == text);
  CHECK(std::count(text.begin(), text.end(), '\n') == 1 + 31 * 20);
  CHECK(text.rfind("step,time,agent,x,y,vx,vy,theta\n0,0,0,", 0) == 0);
  // Without the series the totals are the same numbers.
  CHECK(light.velocity_variance.empty());
  CHECK(light.components.empty());
  CHECK(light.cost == kept.cost);
  CHECK(light.final_variance == kept.velocity_variance.back());
  CHECK(light.total_near_collisions == kept.total_near_collisions);
  CHECK(kept.final_variance == kept.velocity_variance.back());
}

TEST_CASE("a trajectory writer replaces its file atomically or not at all",
          "[sim][rollout][stream]") {
  const cvgnn::testing::ScratchDirectory scratch;
  const fs::path& dir = scratch.path();
  const std::string path = (dir / "t.csv").string();
  cvgnn::core::write_file_atomically(path, "old contents\n");
  SwarmConfig config;
  config.num_agents = 10;
  Swarm swarm(config);
  swarm.reset(1);
  {
    // An error mid-rollout: the writer goes away without commit().
    TrajectoryCsvWriter writer(path, config.dt);
    writer.write(0, swarm.state());
    CHECK(cvgnn::core::read_file(path) == "old contents\n");
  }
  CHECK(cvgnn::core::read_file(path) == "old contents\n");
  int64_t files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) files += entry.is_regular_file();
  CHECK(files == 1);  // no temporary left behind
  {
    TrajectoryCsvWriter writer(path, config.dt);
    writer.write(0, swarm.state());
    writer.commit();
    CHECK_THROWS_WITH(writer.write(1, swarm.state()), Contains("committed"));
  }
  CHECK(cvgnn::core::read_file(path).rfind("step,time", 0) == 0);
  // Never a special file (a FIFO here, standing for device nodes) or a directory.
  const fs::path fifo = dir / "fifo";
  REQUIRE(::mkfifo(fifo.c_str(), 0600) == 0);
  CHECK_THROWS_WITH(TrajectoryCsvWriter(fifo.string(), 0.01), Contains("not a regular file"));
  CHECK_THROWS_WITH(TrajectoryCsvWriter(dir.string(), 0.01), Contains("not a regular file"));
  CHECK_THROWS_WITH(TrajectoryCsvWriter((dir / "missing" / "t.csv").string(), 0.01),
                    Contains("cannot create"));
}

TEST_CASE("overflowing velocities are an error naming the step and agent, never an inf",
          "[sim][rollout][errors]") {
  SwarmConfig config;
  config.num_agents = 10;
  config.vmax = 1e160;  // the squared speeds overflow
  const NominalController expert(config);
  CHECK_THROWS_WITH(rollout(config, 3, expert),
                    Contains("velocity variance at the reset") && Contains("agent"));
  config.vmax = 1e308;  // the drawn velocities themselves overflow
  Swarm swarm(config);
  CHECK_THROWS_WITH(swarm.reset(3), Contains("vmax") && Contains("not finite"));
  // A summary with an overflowing mean is refused before anything is written.
  config.vmax = 3.0;
  EvaluationRun run;
  run.name = "x";
  run.env = config;
  run.options.steps = 1;
  run.seeds = {1, 2};
  RolloutResult a, b;
  a.velocity_variance = {1e308};
  b.velocity_variance = {1e308};
  a.cost = b.cost = 1e308;
  run.results = {a, b};
  run.summary = summarize(run.results);
  const cvgnn::testing::ScratchDirectory scratch;
  const fs::path dir = scratch / "evaluation";
  CHECK_THROWS_WITH(write_evaluation(run, dir.string()), Contains("not finite"));
  CHECK(!fs::exists(dir / "summary.json"));
}
