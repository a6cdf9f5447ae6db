#include "cvgnn/sim/nominal_controller.h"

#include <cmath>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/frames.h"

namespace cvgnn::sim {

namespace {

// |u| without hypot's cost; hypot only when the square overflows.
double magnitude(cdouble u) {
  const double n2 = std::norm(u);
  return std::isfinite(n2) ? std::sqrt(n2) : std::abs(u);
}

}  // namespace

cdouble clip_norm(cdouble u, double u_max) {
  const double norm = magnitude(u);
  if (!(norm > u_max)) return u;
  cdouble clipped = u * (u_max / norm);
  // Rounding can leave |clipped| an ulp above u_max; shrink until the limit holds exactly.
  while (magnitude(clipped) > u_max) clipped *= 1.0 - 0x1.0p-52;
  return clipped;
}

NominalController::NominalController(const SwarmConfig& config, ControllerMode mode,
                                     Potential potential)
    : config_(config), mode_(mode), potential_(std::move(potential)) {
  config_.validate();
}

NominalActions NominalController::compute(const SwarmState& state,
                                          const graph::EdgeList* comm_edges) const {
  NominalActions out;
  compute(state, comm_edges, out);
  return out;
}

void NominalController::compute(const SwarmState& state, const graph::EdgeList* comm_edges,
                                NominalActions& out) const {
  const int64_t n = state.size();
  if (n != config_.num_agents || static_cast<int64_t>(state.velocities.size()) != n ||
      static_cast<int64_t>(state.thetas.size()) != n)
    throw core::Error("NominalController: state has " + std::to_string(n) + " agents, config " +
                      std::to_string(config_.num_agents));
  const double d = config_.interaction_distance, floor = config_.distance_floor;
  const bool centralized = mode_ == ControllerMode::kCentralized;
  std::vector<cdouble>& u = out.global;
  u.assign(n, cdouble(0.0, 0.0));
  out.saturated = 0;
  out.near_collisions = 0;

  // The communication graph, when this call needs it: always for the decentralized variant, and
  // for the centralized one when D <= R (every pair closer than D is then a neighbour pair).
  const bool needs_comm = !centralized || (d > 0.0 && d <= config_.comm_radius);
  // Per-thread scratch: rebuilt every step, so reusing it saves fresh (page-faulting) memory.
  thread_local struct {
    graph::EdgeList comm, near_d;
    std::vector<cdouble> r, grad;
    std::vector<int64_t> receiver;
  } scratch;
  if (needs_comm && !comm_edges)
    graph::radius_graph(state.positions, config_.comm_radius, scratch.comm);
  const graph::EdgeList& comm = comm_edges ? *comm_edges : scratch.comm;

  // Alignment. Centralized: sum_{j != i} (v_i - v_j) = N*v_i - sum_j v_j, O(N) instead of O(N^2).
  if (centralized) {
    cdouble total = 0;
    for (const cdouble& v : state.velocities) total += v;
    for (int64_t i = 0; i < n; ++i) u[i] = -(static_cast<double>(n) * state.velocities[i] - total);
  } else {
    for (int64_t k = 0; k < comm.size(); ++k)
      u[comm.dst[k]] -= state.velocities[comm.dst[k]] - state.velocities[comm.src[k]];
  }

  // Potential over pairs closer than D: every such pair (centralized) or those among the
  // neighbours (decentralized). With D <= R both are subsets of the communication graph.
  if (d > 0.0 && n > 1) {
    if (!needs_comm) graph::radius_graph(state.positions, d, scratch.near_d);
    const graph::EdgeList* pairs = needs_comm ? &comm : &scratch.near_d;
    std::vector<cdouble>& r = scratch.r;
    std::vector<int64_t>& receiver = scratch.receiver;
    r.clear();
    receiver.clear();
    for (int64_t k = 0; k < pairs->size(); ++k) {
      const int64_t i = pairs->dst[k], j = pairs->src[k];
      cdouble rij = state.positions[i] - state.positions[j];
      const double dist2 = std::norm(rij);
      if (!(dist2 < d * d)) continue;
      if (dist2 < floor * floor) {
        // Raise to the floor, keeping the direction; coincident agents are pushed apart along
        // the x axis, in opposite directions so the pair stays antisymmetric.
        rij = dist2 > 0.0 ? rij * (floor / std::sqrt(dist2)) : cdouble(i > j ? floor : -floor, 0.0);
        if (i < j) ++out.near_collisions;
      }
      r.push_back(rij);
      receiver.push_back(i);
    }
    std::vector<cdouble>& grad = scratch.grad;
    grad.resize(r.size());
    potential_.gradient(r, grad);
    for (size_t k = 0; k < r.size(); ++k) u[receiver[k]] -= grad[k];
  }

  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(u[i].real()) || !std::isfinite(u[i].imag()))
      throw core::Error("NominalController: the action of agent " + std::to_string(i) +
                        " is not finite (potential '" + potential_.name() + "')");
    if (magnitude(u[i]) > config_.u_max) ++out.saturated;
    u[i] = clip_norm(u[i], config_.u_max);
  }
  out.local.resize(n);
  for (int64_t i = 0; i < n; ++i) out.local[i] = std::polar(1.0, -state.thetas[i]) * u[i];
}

}  // namespace cvgnn::sim
