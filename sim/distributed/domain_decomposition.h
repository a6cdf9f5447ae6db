// The swarm over MPI ranks by spatial domain decomposition, as LAMMPS decomposes a box of atoms
// (docs/distributed.md): `mpirun -n K cvgnn eval --agents 1000000 ...`.
//
// The plane is cut into K slabs along x; rank r owns the agents whose x lies in its slab. Every
// step each rank receives, as ghosts, the agents within the actor's halo of its slab, computes
// the actions of the agents it owns from its owned and ghost agents, integrates them, and
// agents that crossed a cut move to their new owner with the next exchange. The only global
// quantities are reductions: the sum of all velocities (the centralized controller's alignment
// term and the velocity variance, SPEC.md section 5) and the counts of the metrics.
//
// Why the results equal the single-process rollout: each rank orders its owned and ghost agents
// by global id, so the radius graph lists every owned agent's neighbours in the same order as the
// whole swarm's graph does, and every per-agent sum (features, controller, GNN aggregation) is
// added in the same order. The halo is what the actor needs: the nominal controller reads
// neighbours within max(R, D); an L-layer GNN reads L hops of neighbours, whose features read
// one hop more, so it needs ghosts within (L + 1) R (features exchanged instead of states would
// need L R). Only the reductions add in another order, which changes results by rounding.
//
// Serial parts (every rank does them for the whole swarm): the reset (rejection sampling is
// sequential; then each rank keeps its slab) and the frame noise, one stream of N normals per
// step in agent order (each rank draws them all and applies its own).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/distributed/mpi_context.h"
#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

// K slabs along x: slab r is [cuts[r-1], cuts[r]) with cuts[-1] = -inf and cuts[K-1] = +inf.
struct Decomposition {
  std::vector<double> cuts;  // K - 1 non-decreasing values

  int ranks() const { return static_cast<int>(cuts.size()) + 1; }
  int owner(double x) const;
  // Slab r widened by `halo` on both sides: [lo, hi).
  std::pair<double, double> extended(int rank, double halo) const;
  // Cuts at the x quantiles of `positions`, so each slab starts with about N / K agents.
  static Decomposition balanced(const std::vector<cdouble>& positions, int ranks);
};

// One rank's agents at one step: the owned agents and the ghosts, in increasing global id.
struct LocalSwarm {
  int64_t num_agents = 0;    // N, the whole swarm
  std::vector<int64_t> ids;  // global ids, increasing
  SwarmState state;          // positions, velocities and frames of ids
  std::vector<char> owned;   // 1 where this rank owns the agent
  Observation observation;   // of `state`; exact at every agent with all its neighbours here
  cdouble velocity_sum = 0;  // sum over all N agents (an ordered allreduce)
  int64_t owned_count() const;
};

// An actor over a local swarm: the global-frame action of every owned agent (in id order) into
// `u`, and how many of them it clipped.
struct DistributedActor {
  std::string name;
  double halo = 0;  // ghosts within this distance of the slab are needed
  std::function<void(const LocalSwarm&, std::vector<cdouble>& u, int64_t& saturated)> act;
};

// The nominal controller (halo max(R, D)); the centralized one's alignment term
// -sum_j (v_i - v_j) = -(N v_i - sum_j v_j) uses the global velocity sum.
DistributedActor distributed_nominal(const SwarmConfig& config, ControllerMode mode);
// A GNN policy (halo (L + 1) R for its L message-passing layers); the policy must outlive the
// actor. Actions are clipped to u_max when `clip`.
DistributedActor distributed_policy(const GnnPolicy& policy, const SwarmConfig& config,
                                    bool clip = true);

struct DistributedStats {
  int64_t steps = 0;                      // exchanges = steps + 1
  int64_t bytes_sent = 0;                 // by this rank, over the whole rollout
  int64_t max_owned = 0, max_ghosts = 0;  // on this rank, over the steps
  int64_t migrations = 0;                 // agents that arrived at this rank as its new owner
  double seconds = 0;                     // wall time of the steps (without the reset)
};

// The rollout of `actor` from `seed` over `context`'s ranks (collective). The result's per-step
// velocity variance, saturated and near-collision counts, cost and final variance are global
// (the same on every rank); components, min_distance and the trajectory's actions are not
// recorded. With record_trajectory or on_state, every step's whole state is gathered to every
// rank (small swarms only: tests). `decomposition`: the cuts (empty: balanced at the reset).
RolloutResult distributed_rollout(const SwarmConfig& config, uint64_t seed,
                                  const DistributedActor& actor, const RolloutOptions& options,
                                  const MpiContext& context, Decomposition decomposition = {},
                                  DistributedStats* stats = nullptr);

}  // namespace cvgnn::sim
