// Episodes: reset from a seed, then at every step observe, act, integrate, and record metrics.
// The actor is the nominal controller or any policy callback (the trained GNN plugs in here).
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <vector>

#include "cvgnn/sim/metrics.h"
#include "cvgnn/sim/nominal_controller.h"
#include "cvgnn/sim/observation.h"
#include "cvgnn/sim/swarm.h"
#include "cvgnn/sim/swarm_config.h"

namespace cvgnn::sim {

// A decentralized policy: from the observation, one acceleration per agent in that agent's own
// frame. Non-finite outputs are an error naming the step and agent.
using Policy = std::function<std::vector<cdouble>(const Observation& observation)>;

struct RolloutOptions {
  int64_t steps = 200;
  bool record_trajectory = false;
  // The actuator limit |u| <= u_max applies to every actor, learned or not.
  bool clip_policy_actions = true;
  // min_pairwise_distance costs a few radius graphs per step; off for the cheapest rollouts.
  bool record_min_distance = true;
};

struct Trajectory {
  std::vector<SwarmState> states;             // steps + 1: after reset, then after each step
  std::vector<std::vector<cdouble>> actions;  // steps: the global accelerations applied
};

struct RolloutResult {
  uint64_t seed = 0;
  int64_t reset_attempts = 0;
  // One entry per step, measured after the step.
  std::vector<double> velocity_variance;
  std::vector<double> min_distance;      // empty unless record_min_distance
  std::vector<int64_t> components;       // of the communication graph
  std::vector<int64_t> near_collisions;  // neighbour pairs closer than distance_floor
  std::vector<int64_t> saturated;        // agents whose action was clipped at this step
  double cost = 0.0;                     // episode_cost(velocity_variance)
  int64_t total_near_collisions = 0;
  Trajectory trajectory;  // empty unless record_trajectory
};

RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const Policy& policy,
                      const RolloutOptions& options = {});
RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const NominalController& controller,
                      const RolloutOptions& options = {});

// Summary of a test set (one rollout per seed).
struct EvaluationSummary {
  int64_t episodes = 0;
  SeriesSummary variance;  // per-step mean and std of the velocity variance across episodes
  MeanStd cost;            // episode cost across episodes
  MeanStd final_variance;  // variance after the last step
  int64_t near_collisions = 0;
};
EvaluationSummary summarize(const std::vector<RolloutResult>& results);

}  // namespace cvgnn::sim
