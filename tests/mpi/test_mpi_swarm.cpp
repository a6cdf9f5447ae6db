// The domain-decomposed swarm over K ranks against the single-process rollout, for the nominal
// controller (centralized and decentralized) and 2-layer invariant and baseline GNN policies:
// every state of the trajectory, the per-step variance and the cost agree within 1e-12, with
// agents migrating between ranks, with balanced slabs and with slabs that own no agent. A GNN
// given ghosts within R only (too few for 2 layers) must not agree.
// (The baseline's real products are row-invariant, core/ops_matmul.cpp: a rank's share of the
// rows gives the bits those rows get inside the whole swarm's matrix.)
#include <algorithm>
#include <cmath>
#include <limits>

#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/sim/distributed/domain_decomposition.h"
#include "support/mpi_support.h"

using namespace cvgnn;
using namespace cvgnn::sim;

namespace {

// The largest difference of two rollouts' states (positions, velocities, frames), variances
// (relative) and costs (relative).
double difference(const RolloutResult& a, const RolloutResult& b) {
  double worst = 0;
  if (a.trajectory.states.size() != b.trajectory.states.size()) return 1e300;
  for (size_t t = 0; t < a.trajectory.states.size(); ++t) {
    const SwarmState &x = a.trajectory.states[t], &y = b.trajectory.states[t];
    if (x.size() != y.size()) return 1e300;
    for (int64_t i = 0; i < x.size(); ++i) {
      worst = std::max(worst, std::abs(x.positions[i] - y.positions[i]));
      worst = std::max(worst, std::abs(x.velocities[i] - y.velocities[i]));
      worst = std::max(worst, std::abs(x.thetas[i] - y.thetas[i]));
    }
  }
  if (a.velocity_variance.size() != b.velocity_variance.size()) return 1e300;
  for (size_t t = 0; t < a.velocity_variance.size(); ++t)
    worst = std::max(worst, std::abs(a.velocity_variance[t] - b.velocity_variance[t]) /
                                (1.0 + std::abs(a.velocity_variance[t])));
  worst = std::max(worst, std::abs(a.cost - b.cost) / (1.0 + std::abs(a.cost)));
  if (a.saturated != b.saturated || a.near_collisions != b.near_collisions) return 1e300;
  return worst;
}

// Cuts that leave rank 0 and (for K >= 3) the last rank without agents.
Decomposition with_empty_ranks(int k) {
  Decomposition d;
  if (k == 1) return d;
  if (k == 2) return Decomposition{{-1e9}};  // rank 0 owns nothing
  d.cuts.push_back(-1e9);
  for (int r = 1; r < k - 2; ++r) d.cuts.push_back(-1.0 + 2.0 * r / (k - 2));
  d.cuts.push_back(1e9);
  return d;
}

}  // namespace

int main() {
  return cvgnn::testing::run("test_mpi_swarm", [] {
    const MpiContext& world = MpiContext::world();
    const int k = world.size();
    SwarmConfig env;
    env.num_agents = 30;
    RolloutOptions options;
    options.steps = 80;
    options.record_trajectory = true;
    options.record_min_distance = false;
    core::Generator init(11);
    const GnnPolicy invariant(std::make_unique<nn::InvariantGNN<float>>(8, 2, init), 10.0);
    const GnnPolicy baseline(std::make_unique<nn::BaselineGNN<float>>(8, 2, init), 10.0);
    const NominalController centralized(env, ControllerMode::kCentralized);
    const NominalController decentralized(env, ControllerMode::kDecentralized);
    int64_t migrations = 0;
    for (uint64_t seed : {3u, 4u}) {
      struct Case {
        const char* name;
        RolloutResult single;
        DistributedActor actor;
        RolloutOptions options;
        double tolerance;
      };
      std::vector<Case> cases;
      cases.push_back({"nominal", rollout(env, seed, centralized, options),
                       distributed_nominal(env, ControllerMode::kCentralized), options, 1e-12});
      cases.push_back({"decentralized", rollout(env, seed, decentralized, options),
                       distributed_nominal(env, ControllerMode::kDecentralized), options, 1e-12});
      cases.push_back({"invariant GNN", rollout(env, seed, invariant.as_policy(), options),
                       distributed_policy(invariant, env), options, 1e-12});
      cases.push_back({"baseline GNN", rollout(env, seed, baseline.as_policy(), options),
                       distributed_policy(baseline, env), options, 1e-12});
      MPI_CHECK(cases[2].actor.halo == 3.0 * env.comm_radius);
      for (const Case& c : cases) {
        for (const Decomposition& d : {Decomposition{}, with_empty_ranks(k)}) {
          DistributedStats stats;
          const RolloutResult shared =
              distributed_rollout(env, seed, c.actor, c.options, world, d, &stats);
          const double diff = difference(c.single, shared);
          if (world.is_root() && diff > c.tolerance)
            std::printf("%s, seed %llu, %s slabs: difference %.3g\n", c.name,
                        static_cast<unsigned long long>(seed),
                        d.cuts.empty() ? "balanced" : "fixed", diff);
          MPI_CHECK(diff <= c.tolerance);
          const int64_t owned = world.allreduce_sum(stats.max_owned);
          MPI_CHECK(owned >= env.num_agents);
          migrations += world.allreduce_sum(stats.migrations);
          if (k > 1 && !d.cuts.empty() && world.rank() == 0) MPI_CHECK(stats.max_owned == 0);
        }
      }
      // Ghosts within R feed a 2-layer GNN wrong inputs at the slab edges.
      if (k > 1) {
        DistributedActor short_halo = distributed_policy(invariant, env);
        short_halo.halo = env.comm_radius;
        const RolloutResult wrong = distributed_rollout(env, seed, short_halo, options, world);
        MPI_CHECK(difference(cases[2].single, wrong) > 1e-9);
      }
    }
    if (k > 1) MPI_CHECK(migrations > 0);
  });
}
