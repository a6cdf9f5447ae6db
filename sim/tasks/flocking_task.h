// FlockingTask: the paper's flocking swarm (sim/env/) as a Task. The expert is the centralized
// nominal controller; the engineered observation is observe()'s three features F1, F2, F3
// (SPEC.md section 5), bit for bit; the raw one is [1, v_i^(i)] per agent and
// [T_ij, rot_ij v_j^(j)] per edge. The error is the velocity variance.
#pragma once

#include <memory>

#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

class FlockingTask : public Task {
 public:
  explicit FlockingTask(const SwarmConfig& config = {},
                        ObservationMode mode = ObservationMode::kEngineered);

  std::string name() const override { return "flocking"; }
  int64_t num_agents() const override { return config_.num_agents; }
  double dt() const override { return config_.dt; }
  ObservationMode observation_mode() const override { return mode_; }
  graph::RotationOrders feature_orders() const override;
  graph::RotationOrders edge_attribute_orders() const override;
  double action_scale() const override { return 10.0; }  // DaggerConfig's
  std::string error_name() const override { return "velocity variance"; }
  double view_radius() const override { return config_.comm_radius; }

  void reset(uint64_t seed) override { swarm_.reset(seed); }
  const SwarmState& state() const override { return swarm_.state(); }
  int64_t steps_taken() const override { return swarm_.steps_taken(); }
  TaskObservation observe() const override;
  std::vector<cdouble> expert_actions() const override;
  void step(std::span<const cdouble> local_actions) override;
  void step_with_expert() override { swarm_.step(expert_(swarm_.state()).global); }
  double error() const override;
  std::unique_ptr<Task> clone() const override { return std::make_unique<FlockingTask>(*this); }

  const SwarmConfig& config() const { return config_; }
  Swarm& swarm() { return swarm_; }

 private:
  SwarmConfig config_;
  ObservationMode mode_;
  Swarm swarm_;
  NominalController expert_;
};

}  // namespace cvgnn::sim
