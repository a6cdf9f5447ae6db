#include "cvgnn/sim/distributed/distributed_evaluation.h"

#include <filesystem>
#include <memory>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

EvaluationRun evaluate_distributed(const std::string& what, bool is_model, const SwarmConfig& env,
                                   const std::vector<uint64_t>& seeds,
                                   const RolloutOptions& options, const MpiContext& context,
                                   DistributedStats* stats) {
  std::unique_ptr<GnnPolicy> policy;
  DistributedActor actor;
  EvaluationRun run;
  if (is_model) {
    policy = std::make_unique<GnnPolicy>(GnnPolicy::load(what));
    actor = distributed_policy(*policy, env, options.clip_policy_actions);
    run.name = std::filesystem::path(what).stem().string();
  } else {
    if (what != "nominal" && what != "decentralized")
      throw core::Error("controller must be \"nominal\" or \"decentralized\", got \"" + what +
                        "\"");
    actor = distributed_nominal(
        env, what == "nominal" ? ControllerMode::kCentralized : ControllerMode::kDecentralized);
    run.name = what;
  }
  run.env = env;
  run.seeds = seeds;
  run.options = options;
  DistributedStats total;
  for (uint64_t seed : seeds) {
    DistributedStats episode;
    run.results.push_back(distributed_rollout(env, seed, actor, options, context, {}, &episode));
    total.steps += episode.steps;
    total.bytes_sent += episode.bytes_sent;
    total.max_owned = std::max(total.max_owned, episode.max_owned);
    total.max_ghosts = std::max(total.max_ghosts, episode.max_ghosts);
    total.migrations += episode.migrations;
    total.seconds += episode.seconds;
  }
  run.summary = summarize(run.results);
  if (stats) *stats = total;
  return run;
}

}  // namespace cvgnn::sim
