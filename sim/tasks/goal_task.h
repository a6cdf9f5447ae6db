// GoalTask: flocking to a goal known only to a few informed agents. The swarm is the flocking
// task's; each episode also draws a goal g at goal_distance from the swarm's centroid and a set
// of informed agents (informed_fraction of them, at least one). An informed agent measures the
// goal's bearing b_i = exp(-i theta_i) (g - p_i) / |g - p_i| in its own frame (order 1); the
// others see 0 and must learn the way through the graph. The expert adds to the centralized
// nominal law a drive of the swarm's mean velocity vbar toward `speed` along the centroid's
// bearing to the goal, ghat = (g - c) / |g - c|:
//   u_i = clip(nominal_i + drive_gain * (speed * ghat - vbar), u_max)
// (nominal_i unclipped; one clip of the sum). Frame-independent: it is computed from global
// quantities and rotated into each agent's frame. The error is the goal velocity error
// (1/N) sum_i |v_i - speed * ghat|^2: the velocity variance plus the mean's distance from the
// goal velocity; "progress" is the fraction of the initial distance to the goal covered.
//
// Engineered observation: [F1, F2, F3, b_i] (order 1); raw: the raw observation with b_i as an
// extra node feature.
#pragma once

#include <memory>

#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

struct GoalConfig {
  SwarmConfig swarm = [] {
    SwarmConfig c;
    c.num_agents = 50;
    return c;
  }();
  double goal_distance = 20.0;     // from the centroid at the reset
  double informed_fraction = 0.1;  // of the agents, rounded, at least one
  double speed = 2.0;              // the goal velocity's magnitude
  double drive_gain = 5.0;
  void validate() const;  // throws core::Error naming the first bad field
};

class GoalTask : public Task {
 public:
  explicit GoalTask(const GoalConfig& config = {},
                    ObservationMode mode = ObservationMode::kEngineered);

  std::string name() const override { return "goal"; }
  int64_t num_agents() const override { return config_.swarm.num_agents; }
  double dt() const override { return config_.swarm.dt; }
  ObservationMode observation_mode() const override { return mode_; }
  graph::RotationOrders feature_orders() const override;
  graph::RotationOrders edge_attribute_orders() const override;
  double action_scale() const override { return 10.0; }
  std::string error_name() const override { return "goal velocity error"; }
  double view_radius() const override { return config_.swarm.comm_radius; }

  // The swarm's reset from `seed`, then the goal and the informed agents from a stream of
  // their own (so the swarm is the flocking task's episode of the same seed).
  void reset(uint64_t seed) override;
  const SwarmState& state() const override { return swarm_.state(); }
  int64_t steps_taken() const override { return swarm_.steps_taken(); }
  TaskObservation observe() const override;
  std::vector<cdouble> expert_actions() const override;
  void step(std::span<const cdouble> local_actions) override;
  double error() const override;
  // "velocity_variance", "progress" and "goal_distance" (of the centroid).
  std::map<std::string, double> episode_metrics() const override;
  std::unique_ptr<Task> clone() const override { return std::make_unique<GoalTask>(*this); }

  const GoalConfig& config() const { return config_; }
  cdouble goal() const { return goal_; }
  const std::vector<char>& informed() const { return informed_; }
  // Replaces the swarm's state, the goal and the informed set (tests).
  void set_state(SwarmState state, cdouble goal, std::vector<char> informed);

 private:
  // The goal's bearing per agent in its own frame (0 for an uninformed agent), [N, 1].
  core::Tensor<cdouble> bearings() const;
  cdouble centroid() const;

  GoalConfig config_;
  ObservationMode mode_;
  Swarm swarm_;
  NominalController nominal_;  // unclipped (u_max = inf)
  cdouble goal_ = 0.0;
  double initial_distance_ = 0.0;
  std::vector<char> informed_;
};

}  // namespace cvgnn::sim
