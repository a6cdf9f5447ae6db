// What the agents know at one step: the communication graph, edge rotations and angles, and the
// per-agent features of SPEC.md section 5, all in each agent's own frame. The global state enters
// only through measure(), which models sensing (relative positions in the agent's frame) and
// communication (neighbours' velocities in their own frames, plus the frame-to-frame rotation);
// local_features() then works from those measurements alone, as an agent would.
#pragma once

#include <complex>
#include <cstdint>
#include <vector>

#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

// Per-agent and per-edge measurements; edge k is edges.src[k] = j -> edges.dst[k] = i.
struct LocalMeasurements {
  std::vector<cdouble> own_velocity;        // [N] v_i^(i), from the agent's own odometry
  std::vector<cdouble> relative_position;   // [E] T_ij = exp(-i*theta_i) * (p_i - p_j), sensed by i
  std::vector<cdouble> neighbour_velocity;  // [E] v_j^(j), as j broadcasts it
  std::vector<cdouble> rot;                 // [E] exp(i*(theta_j - theta_i)): frame j -> frame i
  std::vector<double> phi;                  // [E] wrap(theta_j - theta_i) in (-pi, pi]
};

// Sensing and communication over `edges` (normally the communication graph of `state`).
LocalMeasurements measure(const SwarmState& state, const graph::EdgeList& edges);
// The same into `out`, reusing its capacity.
void measure(const SwarmState& state, const graph::EdgeList& edges, LocalMeasurements& out);

struct LocalFeatures {
  // [N, 3]: F1 = sum_j (v_i^(i) - rot_ij * v_j^(j)), F2 = sum_j T_ij/|T_ij|^4,
  // F3 = sum_j T_ij/|T_ij|^2 (sums over incoming edges; 0 for an isolated agent).
  core::Tensor<cdouble> complex_features;
  // [N, 6]: Re F1, Im F1, Re F2, Im F2, Re F3, Im F3 (the real baseline's input).
  core::Tensor<double> real_features;
  // Edges with |T_ij| below the floor (raised to it, direction kept), each pair counted once.
  int64_t near_collisions = 0;
};

// Features from measurements alone. |T_ij| below `distance_floor` is raised to the floor so the
// features stay finite; coincident agents get T_ij = +-floor along their own x axis.
LocalFeatures local_features(const LocalMeasurements& m, const graph::EdgeList& edges,
                             int64_t num_agents, double distance_floor);

struct Observation {
  int64_t step = 0;  // steps taken when this was observed
  int64_t num_agents = 0;
  graph::EdgeList edges;               // j -> i iff |p_i - p_j| < R, sorted by (dst, src)
  std::vector<cdouble> rot;            // [E] exp(i*(theta_j - theta_i))
  std::vector<double> phi;             // [E] wrap(theta_j - theta_i) in (-pi, pi]
  core::Tensor<cdouble> features;      // [N, 3] F1, F2, F3
  core::Tensor<double> features_real;  // [N, 6]
  int64_t near_collisions = 0;         // neighbour pairs closer than distance_floor
};

// The observation of `state` under `config` (communication radius, distance floor). The GNN's
// input graph is graph::Graph(obs.num_agents, obs.edges, obs.rot, obs.phi).
Observation observe(const SwarmState& state, const SwarmConfig& config, int64_t step = 0);
// The same into `out`, reusing its buffers (what the rollout loop does every step).
void observe(const SwarmState& state, const SwarmConfig& config, int64_t step, Observation& out);

}  // namespace cvgnn::sim
