// The nominal flocking controller (SPEC.md section 5), with r_ij = p_i - p_j:
//   u_i = -sum_j (v_i - v_j) - sum_{j : |r_ij| < D} grad V(r_ij),  then |u_i| clipped to u_max.
// Centralized (the expert that labels training data): j ranges over every other agent.
// Decentralized: j ranges over the communication neighbours (|r_ij| < R) only.
// L-hop oracle (SPEC.md section 8): the centralized law with the global mean velocity replaced by
// the mean over agent i's L-hop neighbourhood in the communication graph,
//   u_i = -N (v_i - m_i^L) - sum_{j : |r_ij| < D} grad V(r_ij),  then |u_i| clipped to u_max,
// m_i^L the mean velocity of the agents at most L hops from i (i included); same gain N and the
// same potential term (every pair closer than D) as the centralized law.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/potential.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

enum class ControllerMode { kCentralized, kDecentralized, kLHopOracle };

struct NominalActions {
  std::vector<cdouble> global;  // u_i in the global frame, clipped
  std::vector<cdouble> local;   // u_i^(i) = exp(-i*theta_i) * u_i, each agent's own frame
  int64_t saturated = 0;        // agents whose |u| was clipped to u_max
  int64_t near_collisions = 0;  // interacting pairs closer than distance_floor
};

// u * min(1, u_max/|u|): same direction, norm at most u_max up to one rounding (per-axis
// clipping would break rotation equivariance). u_max = +inf returns u.
cdouble clip_norm(cdouble u, double u_max);

// m_i^L for every agent i: the mean velocity over the agents at most `hops` hops from i in the
// graph `edges` on velocities.size() nodes (i itself included; breadth first over i's incoming
// edges, which for a radius graph are its neighbours). hops = 0 gives v_i; an agent without
// neighbours gets its own velocity. Each agent's sum runs in breadth-first order, so the result
// does not depend on the thread count. Throws core::Error for hops < 0 or an edge out of range.
std::vector<cdouble> l_hop_mean_velocities(std::span<const cdouble> velocities,
                                           const graph::EdgeList& edges, int hops);

class NominalController {
 public:
  // kCentralized or kDecentralized (kLHopOracle needs its hop count: the constructor below).
  explicit NominalController(const SwarmConfig& config,
                             ControllerMode mode = ControllerMode::kCentralized,
                             Potential potential = flocking_potential());
  // With a hop count: kLHopOracle needs hops >= 1, the other modes hops = 0; core::Error
  // otherwise. The oracle costs, per agent, a breadth-first search of its L-hop neighbourhood.
  NominalController(const SwarmConfig& config, ControllerMode mode, int hops,
                    Potential potential = flocking_potential());

  NominalActions operator()(const SwarmState& state) const { return compute(state, nullptr); }
  // `comm_edges`, when given, must be radius_graph(state.positions, comm_radius) (the rollout
  // has it already); it saves the neighbour search.
  NominalActions compute(const SwarmState& state, const graph::EdgeList* comm_edges) const;
  // The same into `out`, reusing its buffers.
  void compute(const SwarmState& state, const graph::EdgeList* comm_edges,
               NominalActions& out) const;

  ControllerMode mode() const { return mode_; }
  int hops() const { return hops_; }  // L of the oracle, 0 for the other modes
  const Potential& potential() const { return potential_; }

 private:
  SwarmConfig config_;
  ControllerMode mode_;
  int hops_ = 0;
  Potential potential_;
};

}  // namespace cvgnn::sim
