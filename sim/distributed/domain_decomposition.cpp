#include "cvgnn/sim/distributed/domain_decomposition.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/metrics.h"

namespace cvgnn::sim {

int Decomposition::owner(double x) const {
  return static_cast<int>(std::upper_bound(cuts.begin(), cuts.end(), x) - cuts.begin());
}

std::pair<double, double> Decomposition::extended(int rank, double halo) const {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const double lo = rank == 0 ? -inf : cuts[rank - 1] - halo;
  const double hi = rank == ranks() - 1 ? inf : cuts[rank] + halo;
  return {lo, hi};
}

Decomposition Decomposition::balanced(const std::vector<cdouble>& positions, int ranks) {
  if (ranks < 1) throw core::Error("Decomposition::balanced: " + std::to_string(ranks) + " ranks");
  std::vector<double> x(positions.size());
  for (size_t i = 0; i < x.size(); ++i) x[i] = positions[i].real();
  std::sort(x.begin(), x.end());
  Decomposition d;
  for (int r = 1; r < ranks; ++r) {
    const size_t at = x.size() * static_cast<size_t>(r) / static_cast<size_t>(ranks);
    d.cuts.push_back(x.empty() ? 0.0 : x[std::min(at, x.size() - 1)]);
  }
  return d;
}

int64_t LocalSwarm::owned_count() const {
  return std::count(owned.begin(), owned.end(), char(1));
}

namespace {

bool finite(cdouble z) {
  return std::isfinite(z.real()) && std::isfinite(z.imag());
}

// The agents this rank owns, in increasing id.
struct OwnedAgents {
  std::vector<int64_t> ids;
  std::vector<cdouble> positions, velocities;
  std::vector<double> thetas;

  size_t size() const { return ids.size(); }
  void push(int64_t id, cdouble p, cdouble v, double theta) {
    ids.push_back(id);
    positions.push_back(p);
    velocities.push_back(v);
    thetas.push_back(theta);
  }
};

constexpr size_t kAgentBytes = sizeof(int64_t) + 2 * sizeof(cdouble) + sizeof(double);

// Observation of the local state as observe() makes it; near_collisions counts only the pairs
// (i, j), id_i < id_j, whose receiver i this rank owns, so the ranks' counts add up to the whole
// swarm's.
void observe_local(LocalSwarm& local, const SwarmConfig& config, int64_t step) {
  Observation& obs = local.observation;
  obs.step = step;
  obs.num_agents = local.state.size();
  graph::radius_graph(local.state.positions, config.comm_radius, obs.edges);
  thread_local LocalMeasurements m;
  measure(local.state, obs.edges, m);
  LocalFeatures features = local_features(m, obs.edges, obs.num_agents, config.distance_floor);
  obs.rot.assign(m.rot.begin(), m.rot.end());
  obs.phi.assign(m.phi.begin(), m.phi.end());
  obs.features = std::move(features.complex_features);
  obs.features_real = std::move(features.real_features);
  const double floor2 = config.distance_floor * config.distance_floor;
  obs.near_collisions = 0;
  for (int64_t k = 0; k < obs.edges.size(); ++k) {
    const int64_t i = obs.edges.dst[k], j = obs.edges.src[k];
    if (local.owned[i] && i < j && std::norm(m.relative_position[k]) < floor2)
      ++obs.near_collisions;
  }
}

// Sends every owned agent to each rank whose widened slab holds it (its new owner among them)
// and builds the local swarm from what this rank keeps and receives.
void exchange(const OwnedAgents& mine, const Decomposition& d, double halo,
              const MpiContext& context, LocalSwarm& local) {
  const int k = context.size(), me = context.rank();
  std::vector<std::string> to_rank(k);
  std::vector<size_t> kept;
  for (int r = 0; r < k; ++r) {
    const auto [lo, hi] = d.extended(r, halo);
    ByteWriter w;
    for (size_t a = 0; a < mine.size(); ++a) {
      const double x = mine.positions[a].real();
      if (!(x >= lo && x < hi)) continue;
      if (r == me) {
        kept.push_back(a);
        continue;
      }
      w.put(mine.ids[a]);
      w.put(mine.positions[a]);
      w.put(mine.velocities[a]);
      w.put(mine.thetas[a]);
    }
    to_rank[r] = std::move(w.bytes());
  }
  const std::vector<std::string> from = context.alltoall(to_rank);
  OwnedAgents all;
  for (size_t a : kept)
    all.push(mine.ids[a], mine.positions[a], mine.velocities[a], mine.thetas[a]);
  for (int r = 0; r < k; ++r) {
    if (r == me) continue;
    if (from[r].size() % kAgentBytes != 0)
      throw core::Error("domain decomposition: a ghost message of " +
                        std::to_string(from[r].size()) + " bytes from rank " + std::to_string(r));
    ByteReader in(from[r]);
    while (!in.done()) {
      const auto id = in.get<int64_t>();
      const auto p = in.get<cdouble>();
      const auto v = in.get<cdouble>();
      const auto theta = in.get<double>();
      all.push(id, p, v, theta);
    }
  }
  std::vector<size_t> order(all.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(),
            [&](size_t a, size_t b) { return all.ids[a] < all.ids[b]; });
  const size_t n = order.size();
  local.ids.resize(n);
  local.state.positions.resize(n);
  local.state.velocities.resize(n);
  local.state.thetas.resize(n);
  local.owned.resize(n);
  for (size_t q = 0; q < n; ++q) {
    const size_t a = order[q];
    local.ids[q] = all.ids[a];
    local.state.positions[q] = all.positions[a];
    local.state.velocities[q] = all.velocities[a];
    local.state.thetas[q] = all.thetas[a];
    local.owned[q] = d.owner(all.positions[a].real()) == me ? 1 : 0;
  }
}

cdouble global_velocity_sum(const OwnedAgents& mine, const MpiContext& context) {
  cdouble sum = 0;
  for (const cdouble& v : mine.velocities) sum += v;
  double parts[2] = {sum.real(), sum.imag()};
  context.allreduce_sum_ordered(parts);
  return {parts[0], parts[1]};
}

// (1/N) sum_i |v_i - mean(v)|^2 over the whole swarm, two passes as velocity_variance does.
double global_variance(const OwnedAgents& mine, int64_t n, cdouble velocity_sum,
                       const MpiContext& context, int64_t step, uint64_t seed) {
  const cdouble mean = velocity_sum / static_cast<double>(n);
  double total = 0;
  for (const cdouble& v : mine.velocities) total += std::norm(v - mean);
  total = context.allreduce_sum(total);
  const double variance = total / static_cast<double>(n);
  if (!std::isfinite(variance))
    throw core::Error(
        "distributed rollout (seed " + std::to_string(seed) + "): the velocity variance " +
        (step == 0 ? std::string("at the reset") : "after step " + std::to_string(step)) +
        " is not finite (reduce the reset velocity range vmax)");
  return variance;
}

SwarmState gather_state(const OwnedAgents& mine, int64_t n, const MpiContext& context) {
  ByteWriter w;
  for (size_t a = 0; a < mine.size(); ++a) {
    w.put(mine.ids[a]);
    w.put(mine.positions[a]);
    w.put(mine.velocities[a]);
    w.put(mine.thetas[a]);
  }
  SwarmState s;
  s.positions.assign(n, {});
  s.velocities.assign(n, {});
  s.thetas.assign(n, 0.0);
  int64_t seen = 0;
  for (const std::string& bytes : context.allgather(w.bytes())) {
    ByteReader in(bytes);
    while (!in.done()) {
      const auto id = in.get<int64_t>();
      s.positions[id] = in.get<cdouble>();
      s.velocities[id] = in.get<cdouble>();
      s.thetas[id] = in.get<double>();
      ++seen;
    }
  }
  if (seen != n)
    throw core::Error("distributed rollout: the ranks own " + std::to_string(seen) +
                      " agents, not " + std::to_string(n));
  return s;
}

}  // namespace

DistributedActor distributed_nominal(const SwarmConfig& config, ControllerMode mode) {
  config.validate();
  DistributedActor actor;
  const bool centralized = mode == ControllerMode::kCentralized;
  actor.name = centralized ? "nominal" : "decentralized";
  actor.halo = std::max(config.comm_radius, config.interaction_distance);
  const Potential potential = flocking_potential();
  actor.act = [config, centralized, potential](const LocalSwarm& local, std::vector<cdouble>& out,
                                               int64_t& saturated) {
    // NominalController::compute on the local agents, pair for pair in the same order.
    const SwarmState& s = local.state;
    const int64_t n = s.size();
    const graph::EdgeList& comm = local.observation.edges;
    const double d = config.interaction_distance, floor = config.distance_floor;
    std::vector<cdouble> u(n, cdouble(0.0, 0.0));
    if (centralized) {
      const double total_n = static_cast<double>(local.num_agents);
      for (int64_t i = 0; i < n; ++i) u[i] = -(total_n * s.velocities[i] - local.velocity_sum);
    } else {
      for (int64_t k = 0; k < comm.size(); ++k)
        u[comm.dst[k]] -= s.velocities[comm.dst[k]] - s.velocities[comm.src[k]];
    }
    if (d > 0.0 && local.num_agents > 1) {
      thread_local graph::EdgeList near_d;
      // With D <= R the pairs closer than D are communication pairs (as the controller uses).
      const bool use_comm = !centralized || d <= config.comm_radius;
      if (!use_comm) graph::radius_graph(s.positions, d, near_d);
      const graph::EdgeList& pairs = use_comm ? comm : near_d;
      std::vector<cdouble> r;
      std::vector<int64_t> receiver;
      for (int64_t k = 0; k < pairs.size(); ++k) {
        const int64_t i = pairs.dst[k], j = pairs.src[k];
        if (!local.owned[i]) continue;
        cdouble rij = s.positions[i] - s.positions[j];
        const double dist2 = std::norm(rij);
        if (!(dist2 < d * d)) continue;
        if (dist2 < floor * floor)
          rij =
              dist2 > 0.0 ? rij * (floor / std::sqrt(dist2)) : cdouble(i > j ? floor : -floor, 0.0);
        r.push_back(rij);
        receiver.push_back(i);
      }
      std::vector<cdouble> grad(r.size());
      potential.gradient(r, grad);
      for (size_t k = 0; k < r.size(); ++k) u[receiver[k]] -= grad[k];
    }
    out.clear();
    saturated = 0;
    for (int64_t i = 0; i < n; ++i) {
      if (!local.owned[i]) continue;
      if (!finite(u[i]))
        throw core::Error("NominalController: the action of agent " + std::to_string(local.ids[i]) +
                          " is not finite");
      const double norm2 = std::norm(u[i]);
      const double magnitude = std::isfinite(norm2) ? std::sqrt(norm2) : std::abs(u[i]);
      if (magnitude > config.u_max) ++saturated;
      out.push_back(clip_norm(u[i], config.u_max));
    }
  };
  return actor;
}

DistributedActor distributed_policy(const GnnPolicy& policy, const SwarmConfig& config, bool clip) {
  DistributedActor actor;
  actor.name = policy.spec().to_string();
  actor.halo = static_cast<double>(policy.spec().layers + 1) * config.comm_radius;
  actor.act = [&policy, config, clip](const LocalSwarm& local, std::vector<cdouble>& out,
                                      int64_t& saturated) {
    const std::vector<cdouble> actions = policy.act(local.observation);
    out.clear();
    saturated = 0;
    for (size_t i = 0; i < actions.size(); ++i) {
      if (!local.owned[i]) continue;
      if (!finite(actions[i])) {
        std::ostringstream msg;
        msg << "rollout: the policy output for agent " << local.ids[i] << " at step "
            << local.observation.step << " is not finite " << actions[i];
        throw core::Error(msg.str());
      }
      cdouble a = std::polar(1.0, local.state.thetas[i]) * actions[i];
      if (clip) {
        if (std::abs(a) > config.u_max) ++saturated;
        a = clip_norm(a, config.u_max);
      }
      out.push_back(a);
    }
  };
  return actor;
}

RolloutResult distributed_rollout(const SwarmConfig& config, uint64_t seed,
                                  const DistributedActor& actor, const RolloutOptions& options,
                                  const MpiContext& context, Decomposition d,
                                  DistributedStats* stats) {
  if (options.steps < 0)
    throw core::Error("rollout: steps = " + std::to_string(options.steps) + " is negative");
  if (!actor.act) throw core::Error("distributed rollout: the actor has no act function");
  if (!(actor.halo >= 0)) throw core::Error("distributed rollout: the halo must be >= 0");
  // The reset is sequential: every rank draws it whole and keeps its slab.
  Swarm swarm(config);
  swarm.reset(seed);
  const int64_t n = swarm.num_agents();
  const int me = context.rank();
  if (d.cuts.empty()) d = Decomposition::balanced(swarm.state().positions, context.size());
  if (d.ranks() != context.size())
    throw core::Error("distributed rollout: " + std::to_string(d.ranks()) + " slabs for " +
                      std::to_string(context.size()) + " ranks");
  if (!std::is_sorted(d.cuts.begin(), d.cuts.end()))
    throw core::Error("distributed rollout: the cuts must be non-decreasing");
  core::Generator noise = swarm.generator();
  const int64_t reset_attempts = swarm.reset_attempts();
  OwnedAgents mine;
  for (int64_t i = 0; i < n; ++i) {
    const SwarmState& s = swarm.state();
    if (d.owner(s.positions[i].real()) == me)
      mine.push(i, s.positions[i], s.velocities[i], s.thetas[i]);
  }
  swarm = Swarm(config);  // the whole state is no longer needed

  RolloutResult result;
  result.seed = seed;
  result.reset_attempts = reset_attempts;
  DistributedStats local_stats;
  const int64_t bytes_before = context.bytes_sent();
  auto record = [&](int64_t step) {
    if (!options.record_trajectory && !options.on_state) return;
    SwarmState whole = gather_state(mine, n, context);
    if (options.on_state) options.on_state(step, whole);
    if (options.record_trajectory) result.trajectory.states.push_back(std::move(whole));
  };
  LocalSwarm local;
  local.num_agents = n;
  auto refresh = [&](int64_t step) {
    exchange(mine, d, actor.halo, context, local);
    observe_local(local, config, step);
    local.velocity_sum = global_velocity_sum(mine, context);
    const int64_t owned = local.owned_count();
    local_stats.max_owned = std::max(local_stats.max_owned, owned);
    local_stats.max_ghosts =
        std::max(local_stats.max_ghosts, static_cast<int64_t>(local.ids.size()) - owned);
    // The local order is the id order and so is `mine`'s after an exchange.
    OwnedAgents next;
    for (size_t q = 0; q < local.ids.size(); ++q)
      if (local.owned[q]) {
        if (!std::binary_search(mine.ids.begin(), mine.ids.end(), local.ids[q]))
          ++local_stats.migrations;
        next.push(local.ids[q], local.state.positions[q], local.state.velocities[q],
                  local.state.thetas[q]);
      }
    mine = std::move(next);
  };
  refresh(0);
  record(0);
  result.final_variance = global_variance(mine, n, local.velocity_sum, context, 0, seed);
  const auto start = std::chrono::steady_clock::now();
  const double dt = config.dt, half_dt2 = 0.5 * dt * dt;
  std::vector<cdouble> u;
  double cost = 0.0;
  for (int64_t t = 0; t < options.steps; ++t) {
    int64_t saturated = 0;
    actor.act(local, u, saturated);
    if (u.size() != mine.size())
      throw core::Error("distributed rollout: the actor returned " + std::to_string(u.size()) +
                        " actions for " + std::to_string(mine.size()) + " owned agents");
    saturated = context.allreduce_sum(saturated);
    for (size_t a = 0; a < mine.size(); ++a) {
      const cdouble p = mine.positions[a] + mine.velocities[a] * dt + half_dt2 * u[a];
      const cdouble v = mine.velocities[a] + u[a] * dt;
      if (!finite(u[a]) || !finite(p) || !finite(v)) {
        std::ostringstream msg;
        msg << "Swarm::step: at step " << t << " agent " << mine.ids[a] << " has acceleration "
            << u[a]
            << (finite(u[a]) ? " that drives its state to infinity" : " that is not finite");
        throw core::Error(msg.str());
      }
      mine.positions[a] = p;
      mine.velocities[a] = v;
    }
    if (config.sigma_frame > 0.0) {
      // The whole swarm's noise stream, in agent order; this rank applies its agents' draws.
      size_t a = 0;
      for (int64_t i = 0; i < n; ++i) {
        const double z = noise.normal();
        if (a < mine.size() && mine.ids[a] == i) {
          mine.thetas[a] = wrap_angle(mine.thetas[a] + config.sigma_frame * z);
          ++a;
        }
      }
    }
    refresh(t + 1);
    const double variance = global_variance(mine, n, local.velocity_sum, context, t + 1, seed);
    cost += variance;
    if (!std::isfinite(cost))
      throw core::Error("rollout (seed " + std::to_string(seed) +
                        "): the episode cost overflows at step " + std::to_string(t + 1));
    result.final_variance = variance;
    const int64_t near = context.allreduce_sum(local.observation.near_collisions);
    result.total_near_collisions += near;
    if (options.record_series) {
      result.velocity_variance.push_back(variance);
      result.near_collisions.push_back(near);
      result.saturated.push_back(saturated);
    }
    record(t + 1);
  }
  result.cost = cost;
  local_stats.steps = options.steps;
  local_stats.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  local_stats.bytes_sent = context.bytes_sent() - bytes_before;
  if (stats) *stats = local_stats;
  return result;
}

}  // namespace cvgnn::sim
