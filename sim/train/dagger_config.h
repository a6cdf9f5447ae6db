// The configuration of a DAgger training run (dagger.h) and its validation: the environment,
// the learner's architecture, the schedule of beta and updates, the optimizer and the recipe
// (training_recipe.h). Checkpoints (checkpoint.h) and the recipe read it without the trainer.
#pragma once

#include <cstdint>
#include <string>
#include <utility>

#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/sim/env/swarm_config.h"

namespace cvgnn::sim {

inline constexpr uint64_t kFirstTestSeed = 1'000'000;  // test episodes: seeds 1000000, 1000001, ...
// Validation episodes (model selection, training_recipe.h) start here, below the test seeds.
inline constexpr uint64_t kFirstValidationSeed = 500'000;
// DaggerConfig::buffer_capacity that keeps every transition of the run.
inline constexpr int64_t kAggregateAll = 0;

// One model-selection score: the learner's mean validation score after `episode` episodes.
struct ValidationPoint {
  int64_t episode = 0;
  double score = 0.0;
};

struct DaggerConfig {
  SwarmConfig env;                 // the training environment (N = 100, dt = 0.01, R = 1, ...)
  std::string arch = "invariant";  // "baseline", or any registered architecture (swarm_model)
  // The spec options of a registered architecture's models (ModelSpec::options, e.g. heads);
  // empty for the paper's two, which take none.
  nn::SpecOptions arch_options;
  int64_t layers = 2, width = 8;
  int64_t episodes = 400;
  int64_t steps = 200;  // 2 s episodes
  // The expert acts with probability beta = max(beta_start * beta_decay^e, beta_min) in episode
  // e (from 0).
  double beta_start = 1.0, beta_decay = 0.98, beta_min = 0.0;
  // Transitions kept (one = the whole swarm at one step), first in first out; kAggregateAll
  // keeps every transition of the run (DAgger's aggregated data set).
  int64_t buffer_capacity = kAggregateAll;
  int64_t updates_per_episode = 200;
  int64_t batch_size = 20;
  double learning_rate = 3e-3;  // chosen by a small search (docs/results.md)
  double action_scale = 10.0;   // the learner predicts u / action_scale
  // "adam" (default), or "nlopt:<ALGORITHM>" (e.g. "nlopt:LD_LBFGS"): then each episode runs one
  // full-batch minimisation over updates_per_episode * batch_size / 10 sampled transitions with
  // at most updates_per_episode evaluations.
  std::string optimizer = "adam";
  uint64_t seed = 1;
  int64_t checkpoint_every = 10;  // episodes between checkpoints (when a directory is given)
  // The recipe's options (training_recipe.h): the defaults are recipe "dagger"'s, for the
  // invariant architecture (recipe_config("dagger", "baseline") has the baseline's rate);
  // recipe_config("paper-2026") reproduces runs made before the recipes.
  std::string lr_schedule = "cosine";  // or "constant"; to lr_final_factor * lr at the last update
  double lr_final_factor = 0.1;
  double grad_clip_norm = 0.0;  // > 0: gradients clipped to this global norm before each update
  int64_t validate_every = 10;  // > 0: model selection on validation episodes every K episodes
  int64_t validation_episodes = 20;
  uint64_t validation_first_seed = kFirstValidationSeed;  // + validation_episodes <= test seeds
  // What model selection minimises over the validation episodes (training_recipe.h):
  // "cost", "final-variance" or "late-log-variance".
  std::string selection_metric = "final-variance";

  // The replay buffer's capacity in transitions: buffer_capacity, or episodes * steps for
  // kAggregateAll.
  int64_t buffer_transitions() const;

  void validate() const;  // throws core::Error naming the first bad field
};

// The seed of stream `stream` of episode `episode` of a run seeded `seed` (splitmix64 mixing):
// every random draw of a training episode comes from such a stream, so a run is determined by
// its configuration (the DAgger trainer and the task trainer use the same streams).
uint64_t episode_stream_seed(uint64_t seed, int64_t episode, uint64_t stream);

// Spec options as text, "key=value key=value" in key order (numbers to 17 digits): how training
// records and checkpoints hold DaggerConfig::arch_options, and how --option reads them.
std::string spec_options_text(const nn::SpecOptions& options);
// The inverse for one "key=value": a value that reads as a finite number is a number, anything
// else a string. Throws core::Error for text without '=' or with an empty key.
std::pair<std::string, nn::SpecValue> parse_spec_option(const std::string& text);

}  // namespace cvgnn::sim
