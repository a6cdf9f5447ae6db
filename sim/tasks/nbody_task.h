// NBodyTask: planar charged N-body dynamics, the planar analogue of EGNN's N-body benchmark and
// the paper's third quasi-linear example. N particles of unit mass and charges q_i = +-1 (half
// each) move under a softened Coulomb-like law with a smooth cutoff c, r_ij = p_i - p_j:
//   a_i = strength * q_i * sum_{j : |r_ij| < c} q_j r_ij / (|r_ij|^2 + eps^2)^(3/2) * w(|r_ij|),
//   w(l) = (1 - (l / c)^2)^2,
// like charges repelling. The task is supervised: the state follows these dynamics (the
// actions are ignored), and the learner predicts each particle's acceleration a_i^(i) in its
// own (randomly rotating) frame from what it senses; the error of a prediction is its mean
// squared error (prediction_error), and error() is the mean |a_i|^2, the error of predicting 0.
// The interaction graph (|r_ij| < c) is the communication graph.
//
// Engineered observation: [v_i^(i), G_2, G_4] with
//   G_p = q_i sum_j q_j w(|T_ij|) T_ij / (|T_ij|^2 + eps^2)^(p/2)
// (the target lies between the two powers); raw: the raw observation with q_i (order 0) as an
// extra node feature and q_j (order 0) as an extra edge attribute.
#pragma once

#include <memory>

#include "cvgnn/core/random.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

struct NBodyConfig {
  int64_t num_agents = 10;
  double disk_radius = 1.5;  // reset positions uniform in this disk
  double speed = 0.5;        // reset velocities Normal(0, speed) per axis
  double strength = 1.0;
  double softening = 0.25;  // eps
  double cutoff = 2.0;      // c
  double dt = 0.01;
  double sigma_frame = 0.1;
  void validate() const;  // throws core::Error naming the first bad field
};

class NBodyTask : public Task {
 public:
  explicit NBodyTask(const NBodyConfig& config = {},
                     ObservationMode mode = ObservationMode::kEngineered);

  std::string name() const override { return "nbody"; }
  int64_t num_agents() const override { return config_.num_agents; }
  double dt() const override { return config_.dt; }
  ObservationMode observation_mode() const override { return mode_; }
  graph::RotationOrders feature_orders() const override;
  graph::RotationOrders edge_attribute_orders() const override;
  double action_scale() const override { return 1.0; }
  bool supervised() const override { return true; }
  std::string error_name() const override { return "acceleration MSE"; }
  double view_radius() const override { return config_.cutoff; }

  void reset(uint64_t seed) override;
  const SwarmState& state() const override { return state_; }
  int64_t steps_taken() const override { return steps_; }
  TaskObservation observe() const override;
  // The true accelerations in each particle's frame.
  std::vector<cdouble> expert_actions() const override;
  void step(std::span<const cdouble> local_actions) override;
  double error() const override;
  std::unique_ptr<Task> clone() const override { return std::make_unique<NBodyTask>(*this); }

  const NBodyConfig& config() const { return config_; }
  const std::vector<double>& charges() const { return charges_; }
  // The accelerations in the global frame.
  std::vector<cdouble> accelerations() const;
  void set_state(SwarmState state, std::vector<double> charges);  // tests

 private:
  double envelope(double length) const;

  NBodyConfig config_;
  ObservationMode mode_;
  SwarmState state_;
  std::vector<double> charges_;
  core::Generator gen_;
  int64_t steps_ = 0;
};

}  // namespace cvgnn::sim
