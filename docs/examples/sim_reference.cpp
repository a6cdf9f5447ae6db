// Reference check of the swarm environment (docs/sim.md): N = 100, R = 1, vmax = 3, dt = 0.01,
// 1000 steps; mean and std of the episode cost over 20 episodes (seeds 0..19) for the centralized
// expert and the decentralized controller, at u_max = 100 and u_max = 10.
//
//   sim_reference [episodes [steps]]     (defaults 20 and 1000)
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "cvgnn/sim/sim.h"

int main(int argc, char** argv) {
  using namespace cvgnn::sim;
  const int episodes = argc > 1 ? std::atoi(argv[1]) : 20;
  const int steps = argc > 2 ? std::atoi(argv[2]) : 1000;
  if (episodes < 1 || steps < 1) {
    std::fprintf(stderr, "usage: sim_reference [episodes >= 1 [steps >= 1]]\n");
    return 2;
  }
  std::printf(
      "N = 100, R = 1, D = 1, vmax = 3, dt = 0.01, sigma_frame = 0.1, %d steps, "
      "seeds 0..%d\n",
      steps, episodes - 1);
  std::printf("%-14s %6s %12s %10s %14s %12s %10s\n", "controller", "u_max", "cost mean",
              "cost std", "final var", "saturated", "attempts");
  for (double u_max : {100.0, 10.0}) {
    for (ControllerMode mode : {ControllerMode::kCentralized, ControllerMode::kDecentralized}) {
      SwarmConfig config;
      config.u_max = u_max;
      const NominalController controller(config, mode);
      RolloutOptions options;
      options.steps = steps;
      std::vector<RolloutResult> results;
      double saturated = 0, attempts = 0;
      for (int seed = 0; seed < episodes; ++seed) {
        results.push_back(rollout(config, static_cast<uint64_t>(seed), controller, options));
        for (int64_t s : results.back().saturated) saturated += static_cast<double>(s);
        attempts += static_cast<double>(results.back().reset_attempts);
      }
      const EvaluationSummary summary = summarize(results);
      std::printf("%-14s %6.0f %12.4f %10.4f %14.3e %11.2f%% %10.1f\n",
                  mode == ControllerMode::kCentralized ? "centralized" : "decentralized", u_max,
                  summary.cost.mean, summary.cost.std, summary.final_variance.mean,
                  100.0 * saturated / (100.0 * steps * episodes), attempts / episodes);
    }
  }
  return 0;
}
