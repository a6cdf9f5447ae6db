// FormationTask: distance-only formation control (Cao, Yu and Anderson 2011; the paper's
// reference CAO2011776). N double-integrator agents must take a target shape known only as
// distances d_ij over the edges of a rigid target graph, which is also the communication
// graph. Each episode jitters the target shape (a patch of a triangular lattice, so the graph
// is rigid) and starts the agents near it. The expert is Cao et al.'s gradient law on the
// squared-distance errors e_ij = |r_ij|^2 - d_ij^2 with velocity damping, r_ij = p_i - p_j:
//   u_i = -gain * sum_{j in N(i)} e_ij r_ij - damping * v_i,   |u_i| clipped to u_max,
// which uses only what agent i senses in its own frame (T_ij, its own velocity) and the
// per-edge target distances: it is frame-independent. The error is the formation error
// (1/M) sum over the M target edges of (|r_ij| - d_ij)^2; an episode succeeds when every edge is
// within `tolerance` of its target at the end.
//
// Engineered observation: [v_i^(i), sum_j e_ij T_ij, sum_j T_ij] (order 1 each). Raw: the raw
// observation with d_ij (order 0) as an extra edge attribute.
#pragma once

#include <memory>

#include "cvgnn/core/random.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

struct FormationConfig {
  int64_t num_agents = 12;
  double spacing = 1.0;        // the target lattice's spacing
  double shape_jitter = 0.15;  // target points move by Uniform(-j, j) per axis each episode
  double reset_noise = 0.3;    // initial positions: target + Normal(0, this) per axis
  double reset_speed = 0.3;    // initial velocities: Normal(0, this) per axis
  double gain = 1.0;           // the gradient law's gain
  double damping = 3.0;        // the velocity damping
  double u_max = 10.0;         // actuator limit
  double dt = 0.05;
  double sigma_frame = 0.1;  // frame noise per step [rad]
  double tolerance = 0.1;    // success: every | |r_ij| - d_ij | below this at the end
  void validate() const;     // throws core::Error naming the first bad field
};

class FormationTask : public Task {
 public:
  explicit FormationTask(const FormationConfig& config = {},
                         ObservationMode mode = ObservationMode::kEngineered);

  std::string name() const override { return "formation"; }
  int64_t num_agents() const override { return config_.num_agents; }
  double dt() const override { return config_.dt; }
  ObservationMode observation_mode() const override { return mode_; }
  graph::RotationOrders feature_orders() const override;
  graph::RotationOrders edge_attribute_orders() const override;
  double action_scale() const override { return 2.0; }
  std::string error_name() const override { return "formation error"; }
  double view_radius() const override { return 1.01 * config_.spacing; }

  void reset(uint64_t seed) override;
  const SwarmState& state() const override { return state_; }
  int64_t steps_taken() const override { return steps_; }
  TaskObservation observe() const override;
  std::vector<cdouble> expert_actions() const override;
  void step(std::span<const cdouble> local_actions) override;
  double error() const override;
  // "max_edge_error" (the largest | |r_ij| - d_ij |) and "success" (1 if it is < tolerance).
  std::map<std::string, double> episode_metrics() const override;
  std::unique_ptr<Task> clone() const override { return std::make_unique<FormationTask>(*this); }

  const FormationConfig& config() const { return config_; }
  // The target graph (both directions, sorted by (dst, src)) and each edge's target distance.
  const graph::EdgeList& target_edges() const { return edges_; }
  const std::vector<double>& target_distances() const { return distances_; }
  // Replaces the state and the target distances (tests); sizes must match.
  void set_state(SwarmState state, std::vector<double> distances);

 private:
  FormationConfig config_;
  ObservationMode mode_;
  std::vector<cdouble> lattice_;  // the undistorted target shape
  graph::EdgeList edges_;
  std::vector<double> distances_;
  SwarmState state_;
  core::Generator gen_;
  int64_t steps_ = 0;
};

}  // namespace cvgnn::sim
