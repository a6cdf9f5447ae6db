#include "cvgnn/sim/env/nominal_controller.h"

#include <cmath>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/sim/env/frames.h"

namespace cvgnn::sim {

namespace {

// |u| without hypot's cost; hypot only when the square overflows.
double magnitude(cdouble u) {
  const double n2 = std::norm(u);
  return std::isfinite(n2) ? std::sqrt(n2) : std::abs(u);
}

// Agents per parallel block (core::parallel_for): every agent's action is written by one block.
constexpr int64_t kAgentGrain = 2048;
// The oracle's blocks are smaller: each agent costs a breadth-first search of its neighbourhood.
constexpr int64_t kOracleAgentGrain = 256;

// graph::incoming_edges, its error naming the edge list.
graph::IncomingEdges controller_incoming_edges(const graph::EdgeList& edges, int64_t n,
                                               const char* what) {
  try {
    return graph::incoming_edges(edges, n, "agents");
  } catch (const core::Error& e) {
    throw core::Error(std::string("NominalController: ") + what + " " + e.what());
  }
}

// Per-thread scratch of the breadth-first searches: an agent is visited in the current search iff
// mark[agent] == stamp; the stamp grows by one per search (64 bits: it never wraps).
struct HopSearch {
  std::vector<uint64_t> mark;
  uint64_t stamp = 0;
  std::vector<int64_t> queue;
};

// m_i^L: the mean of v over the agents at most `hops` hops from i (i included), breadth first
// over the incoming edges in their order.
cdouble l_hop_mean(int64_t i, int hops, std::span<const cdouble> v, const graph::EdgeList& edges,
                   const graph::IncomingEdges& in, HopSearch& search) {
  if (search.mark.size() != v.size()) search.mark.assign(v.size(), 0);
  const uint64_t stamp = ++search.stamp;
  std::vector<int64_t>& queue = search.queue;
  queue.clear();
  queue.push_back(i);
  search.mark[size_t(i)] = stamp;
  cdouble sum = v[size_t(i)];
  size_t level_begin = 0;
  for (int h = 0; h < hops && level_begin < queue.size(); ++h) {
    const size_t level_end = queue.size();
    for (size_t q = level_begin; q < level_end; ++q) {
      const int64_t x = queue[q];
      for (int64_t s = in.ptr[size_t(x)]; s < in.ptr[size_t(x) + 1]; ++s) {
        const int64_t j = edges.src[size_t(in.edge(s))];
        if (search.mark[size_t(j)] == stamp) continue;
        search.mark[size_t(j)] = stamp;
        queue.push_back(j);
        sum += v[size_t(j)];
      }
    }
    level_begin = level_end;
  }
  return sum / static_cast<double>(queue.size());
}

}  // namespace

std::vector<cdouble> l_hop_mean_velocities(std::span<const cdouble> velocities,
                                           const graph::EdgeList& edges, int hops) {
  if (hops < 0)
    throw core::Error("l_hop_mean_velocities: hops = " + std::to_string(hops) +
                      " is negative (need >= 0)");
  const int64_t n = static_cast<int64_t>(velocities.size());
  graph::IncomingEdges in;
  try {
    in = graph::incoming_edges(edges, n, "agents");
  } catch (const core::Error& e) {
    throw core::Error(std::string("l_hop_mean_velocities: ") + e.what());
  }
  std::vector<cdouble> mean(static_cast<size_t>(n));
  core::parallel_for(n, kOracleAgentGrain, [&](int64_t begin, int64_t end) {
    thread_local HopSearch search;
    for (int64_t i = begin; i < end; ++i)
      mean[size_t(i)] = l_hop_mean(i, hops, velocities, edges, in, search);
  });
  return mean;
}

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
    : NominalController(config, mode, 0, std::move(potential)) {}

NominalController::NominalController(const SwarmConfig& config, ControllerMode mode, int hops,
                                     Potential potential)
    : config_(config), mode_(mode), hops_(hops), potential_(std::move(potential)) {
  config_.validate();
  if (mode_ == ControllerMode::kLHopOracle && hops_ < 1)
    throw core::Error("NominalController: the L-hop oracle needs hops >= 1, got " +
                      std::to_string(hops_));
  if (mode_ != ControllerMode::kLHopOracle && hops_ != 0)
    throw core::Error("NominalController: hops = " + std::to_string(hops_) +
                      " is for the L-hop oracle (ControllerMode::kLHopOracle) only");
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
  const bool oracle = mode_ == ControllerMode::kLHopOracle;
  // The potential acts between every pair closer than D (centralized and oracle) or between
  // neighbours only (decentralized).
  const bool all_pairs = mode_ != ControllerMode::kDecentralized;
  std::vector<cdouble>& u = out.global;
  u.assign(n, cdouble(0.0, 0.0));
  out.saturated = 0;
  out.near_collisions = 0;

  // The communication graph, when this call needs it: always for the decentralized variant and
  // the oracle, and for the centralized one when D <= R (every pair closer than D is then a
  // neighbour pair).
  const bool pairs_from_comm = !all_pairs || d <= config_.comm_radius;
  const bool needs_comm = !centralized || (d > 0.0 && pairs_from_comm);
  // Per-thread scratch: rebuilt every step, so reusing it saves fresh (page-faulting) memory.
  thread_local struct { graph::EdgeList comm, near_d; } scratch;
  if (needs_comm && !comm_edges)
    graph::radius_graph(state.positions, config_.comm_radius, scratch.comm);
  const graph::EdgeList& comm = comm_edges ? *comm_edges : scratch.comm;

  // Alignment. Centralized: sum_{j != i} (v_i - v_j) = N*v_i - sum_j v_j, O(N) instead of O(N^2).
  // Decentralized: the sum over i's neighbours, per node (below). Oracle: N*(v_i - m_i^L), m_i^L
  // from a breadth-first search per node (below).
  cdouble total = 0;
  if (centralized)
    for (const cdouble& v : state.velocities) total += v;
  const graph::IncomingEdges comm_in =
      centralized ? graph::IncomingEdges{} : controller_incoming_edges(comm, n, "communication");

  // Potential over pairs closer than D: every such pair (centralized, oracle) or those among the
  // neighbours (decentralized). With D <= R both are subsets of the communication graph.
  const bool potential = d > 0.0 && n > 1;
  if (potential && !pairs_from_comm) graph::radius_graph(state.positions, d, scratch.near_d);
  const graph::EdgeList* pairs = pairs_from_comm ? &comm : &scratch.near_d;
  const graph::IncomingEdges pairs_in = !potential ? graph::IncomingEdges{}
                                        : pairs == &comm && !centralized
                                            ? comm_in
                                            : controller_incoming_edges(*pairs, n, "potential");

  // Per block of agents: alignment, then the potential's terms, each agent's in edge order (as
  // one serial pass over the edges would add them); returns the block's near collisions.
  const auto block = [&](int64_t begin, int64_t end) -> int64_t {
    thread_local HopSearch search;
    for (int64_t i = begin; i < end; ++i) {
      if (centralized) {
        u[i] = -(static_cast<double>(n) * state.velocities[i] - total);
        continue;
      }
      if (oracle) {
        const cdouble mean = l_hop_mean(i, hops_, state.velocities, comm, comm_in, search);
        u[i] = -(static_cast<double>(n) * (state.velocities[i] - mean));
        continue;
      }
      for (int64_t s = comm_in.ptr[size_t(i)]; s < comm_in.ptr[size_t(i) + 1]; ++s)
        u[i] -= state.velocities[i] - state.velocities[comm.src[size_t(comm_in.edge(s))]];
    }
    if (!potential) return 0;
    thread_local std::vector<cdouble> r, grad;
    thread_local std::vector<int64_t> receiver;
    r.clear();
    receiver.clear();
    int64_t near = 0;
    for (int64_t i = begin; i < end; ++i)
      for (int64_t s = pairs_in.ptr[size_t(i)]; s < pairs_in.ptr[size_t(i) + 1]; ++s) {
        const int64_t j = pairs->src[size_t(pairs_in.edge(s))];
        cdouble rij = state.positions[i] - state.positions[j];
        const double dist2 = std::norm(rij);
        if (!(dist2 < d * d)) continue;
        if (dist2 < floor * floor) {
          // Raise to the floor, keeping the direction; coincident agents are pushed apart along
          // the x axis, in opposite directions so the pair stays antisymmetric.
          rij =
              dist2 > 0.0 ? rij * (floor / std::sqrt(dist2)) : cdouble(i > j ? floor : -floor, 0.0);
          if (i < j) ++near;
        }
        r.push_back(rij);
        receiver.push_back(i);
      }
    grad.resize(r.size());
    potential_.gradient(r, grad);
    for (size_t k = 0; k < r.size(); ++k) u[receiver[k]] -= grad[k];
    return near;
  };
  const auto add = [](int64_t a, int64_t b) { return a + b; };
  out.near_collisions =
      core::parallel_reduce(n, oracle ? kOracleAgentGrain : kAgentGrain, int64_t(0), block, add);

  out.local.resize(n);
  out.saturated = core::parallel_reduce(
      n, kAgentGrain, int64_t(0),
      [&](int64_t begin, int64_t end) {
        int64_t saturated = 0;
        for (int64_t i = begin; i < end; ++i) {
          if (!std::isfinite(u[i].real()) || !std::isfinite(u[i].imag()))
            throw core::Error("NominalController: the action of agent " + std::to_string(i) +
                              " is not finite (potential '" + potential_.name() + "')");
          if (magnitude(u[i]) > config_.u_max) ++saturated;
          u[i] = clip_norm(u[i], config_.u_max);
          out.local[i] = std::polar(1.0, -state.thetas[i]) * u[i];
        }
        return saturated;
      },
      add);
}

}  // namespace cvgnn::sim
