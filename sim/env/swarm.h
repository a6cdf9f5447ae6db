// Swarm: N holonomic double integrators in the plane with rotating body frames (SPEC.md
// section 5). Global positions and velocities are the simulator's truth, hidden from agents;
// observation.h turns them into what each agent senses.
#pragma once

#include <complex>
#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/core/random.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

using cdouble = std::complex<double>;

struct SwarmState {
  std::vector<cdouble> positions;   // p_i, global frame, x + i*y
  std::vector<cdouble> velocities;  // v_i, global frame
  std::vector<double> thetas;       // body-frame angles in (-pi, pi]

  int64_t size() const { return static_cast<int64_t>(positions.size()); }
};

class Swarm {
 public:
  explicit Swarm(const SwarmConfig& config = {});

  // Draws a fresh episode from `seed` alone: positions, velocities and frames by rejection
  // sampling (SwarmConfig's reset_* fields), then the per-step frame noise from the same stream,
  // so an episode seed reproduces the whole episode bit for bit. Throws core::Error at once
  // when SwarmConfig::check_reset_feasible refuses the configuration, after max_reset_attempts
  // rejected configurations, or when vmax is so large that a drawn velocity is not finite.
  void reset(uint64_t seed);

  // One zero-order-hold step with global accelerations u (one per agent):
  // p += v*dt + u*dt^2/2, v += u*dt, then every frame rotates by Normal(0, sigma_frame).
  // A non-finite u throws core::Error naming the step and agent; u is not clipped here.
  void step(std::span<const cdouble> accelerations);

  // Replaces the state (tests, replays); sizes must match N and values be finite. The frame
  // noise continues from the current stream.
  void set_state(SwarmState state);

  const SwarmState& state() const { return state_; }
  const SwarmConfig& config() const { return config_; }
  int64_t num_agents() const { return config_.num_agents; }
  // Steps taken since the last reset (or set_state).
  int64_t steps_taken() const { return steps_; }
  // Whole configurations drawn by the last reset (1 = the first one was accepted).
  int64_t reset_attempts() const { return reset_attempts_; }
  uint64_t seed() const { return seed_; }
  // The stream the next steps draw their frame noise from (N normals per step, agent order):
  // a copy lets a process that holds part of the swarm draw the same noise.
  const core::Generator& generator() const { return gen_; }

 private:
  SwarmConfig config_;
  SwarmState state_;
  core::Generator gen_;
  uint64_t seed_ = 0;
  int64_t steps_ = 0;
  int64_t reset_attempts_ = 0;
};

}  // namespace cvgnn::sim
