#include "cvgnn/sim/rollout.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/frames.h"

namespace cvgnn::sim {
namespace {

// Writes the global accelerations for the swarm at one step into u, and how many agents were
// clipped into `saturated`.
using Actor = std::function<void(const Swarm&, const Observation&, std::vector<cdouble>& u,
                                 int64_t& saturated)>;

// The closest pair is within the communication graph whenever that has an edge (it holds every
// pair closer than R); only an edgeless swarm needs the general search.
double closest_pair(const SwarmState& s, const graph::EdgeList& comm) {
  return comm.size() > 0 ? min_edge_length(s.positions, comm) : min_pairwise_distance(s.positions);
}

RolloutResult run(const SwarmConfig& config, uint64_t seed, const Actor& act,
                  const RolloutOptions& options) {
  if (options.steps < 0)
    throw core::Error("rollout: steps = " + std::to_string(options.steps) + " is negative");
  Swarm swarm(config);
  swarm.reset(seed);
  RolloutResult result;
  result.seed = seed;
  result.reset_attempts = swarm.reset_attempts();
  const size_t steps = static_cast<size_t>(options.steps);
  result.velocity_variance.reserve(steps);
  result.components.reserve(steps);
  result.near_collisions.reserve(steps);
  result.saturated.reserve(steps);
  if (options.record_trajectory) result.trajectory.states.push_back(swarm.state());

  Observation obs = observe(swarm.state(), config, 0);
  std::vector<cdouble> u;
  for (int64_t t = 0; t < options.steps; ++t) {
    int64_t saturated = 0;
    act(swarm, obs, u, saturated);
    swarm.step(u);
    // The next step's observation doubles as this step's graph metrics.
    observe(swarm.state(), config, t + 1, obs);
    const SwarmState& s = swarm.state();
    result.velocity_variance.push_back(velocity_variance(s.velocities));
    if (options.record_min_distance) result.min_distance.push_back(closest_pair(s, obs.edges));
    result.components.push_back(connected_components(s.size(), obs.edges));
    result.near_collisions.push_back(obs.near_collisions);
    result.total_near_collisions += obs.near_collisions;
    result.saturated.push_back(saturated);
    if (options.record_trajectory) {
      result.trajectory.states.push_back(s);
      result.trajectory.actions.push_back(u);
    }
  }
  result.cost = episode_cost(result.velocity_variance);
  return result;
}

}  // namespace

RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const Policy& policy,
                      const RolloutOptions& options) {
  if (!policy) throw core::Error("rollout: empty policy");
  Actor act = [&](const Swarm& swarm, const Observation& obs, std::vector<cdouble>& u,
                  int64_t& saturated) {
    const std::vector<cdouble> local = policy(obs);
    const int64_t n = swarm.num_agents();
    if (static_cast<int64_t>(local.size()) != n)
      throw core::Error("rollout: the policy returned " + std::to_string(local.size()) +
                        " actions for " + std::to_string(n) + " agents at step " +
                        std::to_string(obs.step) + " (seed " + std::to_string(seed) + ")");
    for (int64_t i = 0; i < n; ++i)
      if (!std::isfinite(local[i].real()) || !std::isfinite(local[i].imag())) {
        std::ostringstream msg;
        msg << "rollout: the policy output for agent " << i << " at step " << obs.step
            << " is not finite " << local[i] << " (seed " << seed << ")";
        throw core::Error(msg.str());
      }
    u = to_global_frame(local, swarm.state().thetas);
    if (options.clip_policy_actions)
      for (cdouble& a : u) {
        if (std::abs(a) > config.u_max) ++saturated;
        a = clip_norm(a, config.u_max);
      }
  };
  return run(config, seed, act, options);
}

RolloutResult rollout(const SwarmConfig& config, uint64_t seed, const NominalController& controller,
                      const RolloutOptions& options) {
  NominalActions a;
  Actor act = [&](const Swarm& swarm, const Observation& obs, std::vector<cdouble>& u,
                  int64_t& saturated) {
    controller.compute(swarm.state(), &obs.edges, a);
    saturated = a.saturated;
    u.swap(a.global);  // a.global's buffer comes back next step
  };
  return run(config, seed, act, options);
}

EvaluationSummary summarize(const std::vector<RolloutResult>& results) {
  EvaluationSummary out;
  out.episodes = static_cast<int64_t>(results.size());
  std::vector<std::vector<double>> series;
  std::vector<double> costs, finals;
  for (const RolloutResult& r : results) {
    series.push_back(r.velocity_variance);
    costs.push_back(r.cost);
    if (!r.velocity_variance.empty()) finals.push_back(r.velocity_variance.back());
    out.near_collisions += r.total_near_collisions;
  }
  out.variance = summarize_series(series);
  out.cost = mean_std(costs);
  out.final_variance = mean_std(finals);
  return out;
}

}  // namespace cvgnn::sim
