// Episodes: reset from a seed, then at every step observe, act, integrate, and record metrics.
// The actor is the nominal controller or any policy callback (the trained GNN plugs in here).
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"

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
  // Keep the per-step series (velocity_variance, min_distance, components, near_collisions,
  // saturated) in the result. Off for very long rollouts: the result then holds only the cost,
  // the totals and final_variance, and memory no longer grows with the step count.
  bool record_series = true;
  // Called with the state after the reset (step 0) and after every step t = 1..steps, before
  // the next step, e.g. to stream the trajectory to disk (TrajectoryCsvWriter) instead of
  // keeping it in memory (record_trajectory).
  std::function<void(int64_t step, const SwarmState& state)> on_state;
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
  double final_variance = 0.0;           // after the last step (after the reset for 0 steps)
  int64_t total_near_collisions = 0;
  // The communication graph of the reset state: its components, isolated agents and component
  // floor (metrics.h). Always recorded by rollout(); empty from rollouts that do not record it
  // (the domain-decomposed rollouts of distributed/).
  std::optional<ComponentStats> reset_components;
  // The same of the state after the last step: its floor is what this episode would end at if
  // each of its final components aligned perfectly (SPEC.md section 8's floor at the last step).
  std::optional<ComponentStats> final_components;
  Trajectory trajectory;  // empty unless record_trajectory
};

// A velocity variance or cost that overflows (velocities beyond about 1e154) is an error naming
// the step and the agent furthest from the mean velocity, never an inf in the result.
RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const Policy& policy,
                      const RolloutOptions& options = {});
RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const NominalController& controller,
                      const RolloutOptions& options = {});

// A trajectory as CSV (step, time, agent, x, y, vx, vy, theta; one row per agent and state),
// written as it is produced: rows go to a new temporary file beside `path` (created exclusively,
// so concurrent writers never share it), commit() flushes it to disk and renames it onto `path`.
// A writer destroyed without commit() (an error during the rollout) removes the temporary file,
// so `path` is always either untouched or the complete new trajectory. An existing `path` that is
// not a regular file (a directory, a device such as /dev/full) is refused, never replaced.
class TrajectoryCsvWriter {
 public:
  TrajectoryCsvWriter(std::string path, double dt);
  ~TrajectoryCsvWriter();
  TrajectoryCsvWriter(const TrajectoryCsvWriter&) = delete;
  TrajectoryCsvWriter& operator=(const TrajectoryCsvWriter&) = delete;

  void write(int64_t step, const SwarmState& state);
  // As an on_state callback (the writer must outlive the rollout).
  std::function<void(int64_t, const SwarmState&)> callback();
  void commit();

  const std::string& path() const { return path_; }

 private:
  void fail(const std::string& what);
  std::string path_, temp_path_;
  double dt_;
  std::FILE* file_ = nullptr;
  std::string row_buffer_;
  bool committed_ = false;
};

// Across the episodes of a test set: the communication graph at the reset.
struct ResetComponentsSummary {
  MeanStd floor;       // the component floor
  MeanStd components;  // connected components
  MeanStd isolated;    // isolated agents
};

// Summary of a test set (one rollout per seed).
struct EvaluationSummary {
  int64_t episodes = 0;
  SeriesSummary variance;  // per-step mean and std of the velocity variance across episodes
  MeanStd cost;            // episode cost across episodes
  MeanStd final_variance;  // variance after the last step
  int64_t near_collisions = 0;
  // When every rollout recorded it (RolloutResult::reset_components).
  std::optional<ResetComponentsSummary> reset_components;
  // Components after the last step, when every rollout recorded its series of components.
  std::optional<MeanStd> components_final;
  // The component floor after the last step (RolloutResult::final_components).
  std::optional<MeanStd> component_floor_final;
};
EvaluationSummary summarize(const std::vector<RolloutResult>& results);

}  // namespace cvgnn::sim
