// Evaluation on a test set: the same seeded episodes for every controller, run in parallel
// threads (results do not depend on the thread count), summarised per step, and written as a
// per-step CSV and a summary.json (atomically).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "cvgnn/sim/eval/controller_names.h"
#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

// The test set: seeds first_seed, first_seed + 1, ... (a test set is a list of seeds).
std::vector<uint64_t> test_seeds(uint64_t first_seed, int64_t episodes);

// Makes a policy for one worker thread (each thread gets its own; it may share read-only
// weights). Empty: use `controller`.
using PolicyFactory = std::function<Policy()>;

struct EvaluationRun {
  std::string name;  // "nominal", "decentralized" or the model's description
  SwarmConfig env;
  std::vector<uint64_t> seeds;
  RolloutOptions options;
  std::vector<RolloutResult> results;  // in seed order
  EvaluationSummary summary;
};

// Runs every seed under the given actor, the episodes side by side on the library's thread pool
// with `threads` threads (the library's count, core::num_threads(), when threads <= 0; restored
// afterwards). Results do not depend on the thread count.
EvaluationRun evaluate_controller(const std::string& name, const SwarmConfig& env,
                                  ControllerMode mode, const std::vector<uint64_t>& seeds,
                                  const RolloutOptions& options, int threads);
// The same with a controller built for `env` (e.g. the L-hop oracle, which needs its hop count),
// shared by the threads.
EvaluationRun evaluate_controller(const std::string& name, const SwarmConfig& env,
                                  const NominalController& controller,
                                  const std::vector<uint64_t>& seeds, const RolloutOptions& options,
                                  int threads);
// The controller `name` names (controller_names.h: "nominal", "decentralized" or "oracle:L"), the
// run named by it; core::Error for any other name.
EvaluationRun evaluate_named_controller(const std::string& name, const SwarmConfig& env,
                                        const std::vector<uint64_t>& seeds,
                                        const RolloutOptions& options, int threads);
EvaluationRun evaluate_policy(const std::string& name, const SwarmConfig& env,
                              const PolicyFactory& make_policy, const std::vector<uint64_t>& seeds,
                              const RolloutOptions& options, int threads);

// dir/variance.csv (step, time, mean, std, then one column per episode) and dir/summary.json
// (variance_mean, variance_std, final_variance_mean/std, cost_mean/std, episodes, steps,
// near_collisions, config; and when the rollouts recorded them: component_floor_mean/std,
// components_at_reset_mean and isolated_at_reset_mean of the communication graph at the reset,
// components_final_mean after the last step). `extra` is merged into the JSON's "config". The
// config records the environment (with "interaction_distance" and "reset_degree_radius"), the
// reset used ("reset": "whole-configuration" or "per-agent", and "reset_disk_radius") and the
// seeds as exact integers. A non-finite number anywhere in the summary throws core::Error naming
// it, before anything is written.
void write_evaluation(const EvaluationRun& run, const std::string& dir,
                      const std::vector<std::pair<std::string, std::string>>& extra = {});

// One rollout's trajectory as CSV: step, time, agent, x, y, vx, vy, theta (TrajectoryCsvWriter's
// format and atomicity).
void write_trajectory(const Trajectory& trajectory, double dt, const std::string& path);

}  // namespace cvgnn::sim
