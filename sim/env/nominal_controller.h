// The nominal flocking controller (SPEC.md section 5), with r_ij = p_i - p_j:
//   u_i = -sum_j (v_i - v_j) - sum_{j : |r_ij| < D} grad V(r_ij),  then |u_i| clipped to u_max.
// Centralized (the expert that labels training data): j ranges over every other agent.
// Decentralized: j ranges over the communication neighbours (|r_ij| < R) only.
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/potential.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

enum class ControllerMode { kCentralized, kDecentralized };

struct NominalActions {
  std::vector<cdouble> global;  // u_i in the global frame, clipped
  std::vector<cdouble> local;   // u_i^(i) = exp(-i*theta_i) * u_i, each agent's own frame
  int64_t saturated = 0;        // agents whose |u| was clipped to u_max
  int64_t near_collisions = 0;  // interacting pairs closer than distance_floor
};

// u * min(1, u_max/|u|): same direction, norm at most u_max up to one rounding (per-axis
// clipping would break rotation equivariance). u_max = +inf returns u.
cdouble clip_norm(cdouble u, double u_max);

class NominalController {
 public:
  explicit NominalController(const SwarmConfig& config,
                             ControllerMode mode = ControllerMode::kCentralized,
                             Potential potential = flocking_potential());

  NominalActions operator()(const SwarmState& state) const { return compute(state, nullptr); }
  // `comm_edges`, when given, must be radius_graph(state.positions, comm_radius) (the rollout
  // has it already); it saves the neighbour search.
  NominalActions compute(const SwarmState& state, const graph::EdgeList* comm_edges) const;
  // The same into `out`, reusing its buffers.
  void compute(const SwarmState& state, const graph::EdgeList* comm_edges,
               NominalActions& out) const;

  ControllerMode mode() const { return mode_; }
  const Potential& potential() const { return potential_; }

 private:
  SwarmConfig config_;
  ControllerMode mode_;
  Potential potential_;
};

}  // namespace cvgnn::sim
