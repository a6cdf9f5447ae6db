// Training recipes: named sets of DaggerConfig's training options, and the recipe's optional
// parts (DaggerConfig: lr_schedule, grad_clip_norm, validate_every, selection_metric):
//   - a cosine learning-rate schedule over all the run's updates;
//   - gradient clipping by global norm before every update;
//   - model selection on held-out validation episodes: every validate_every episodes (and after
//     the last) the learner flies validation_episodes episodes alone (seeds
//     validation_first_seed, +1, ...; disjoint from the test seeds, which start at
//     kFirstTestSeed), and the weights with the lowest validation score (selection_metric) are
//     the ones saved.
// The recipes (docs/results.md measures them):
//   "dagger"      DAgger as published (Ross et al.): beta decays to 0 (0.98^e), so the learner
//                 flies alone most of the run, and every transition is kept (the aggregated data
//                 set; docs/results.md compares it with a FIFO of 10 000); a cosine
//                 schedule; selection every 10 episodes on 20 validation episodes by the test's
//                 own metric, the final variance; lr 3e-3, the baseline's 1e-3. The default of
//                 cvgnn train, sweep and Python.
//   "paper-2026"  the defaults of the first reproduction: beta = max(0.993^e, 0.5), a FIFO of
//                 the last 10 000 transitions, constant lr 3e-3, no clipping, no selection.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/nn/framework/module.h"
#include "cvgnn/sim/train/dagger_config.h"

namespace cvgnn::sim {

class GnnPolicy;
struct RolloutResult;  // rollout.h

inline constexpr const char* kDefaultRecipe = "dagger";
// The names apply_recipe knows, the default first.
std::vector<std::string> recipe_names();
// Sets config's training options (beta's schedule, the buffer, the learning rate for
// config.arch, the schedule, clipping and selection) to the recipe's; the environment, the
// architecture and its sizes, the episodes, steps, updates, batch and seed stay. Throws
// core::Error for a name not in recipe_names().
void apply_recipe(DaggerConfig& config, const std::string& name);
// A configuration of `arch` with every training option of the recipe.
DaggerConfig recipe_config(const std::string& name, const std::string& arch = "invariant");

// Whether any optional recipe option (schedule, clipping, selection) differs from
// "paper-2026"'s (then the training record and checkpoint fingerprint carry those fields;
// otherwise they are what they were before the recipe existed, so older models stay reusable).
bool recipe_active(const DaggerConfig& config);

// The learning rate of update `step` (1-based) of `total`: the base rate for "constant";
// for "cosine", base * (f + (1 - f) * (1 + cos(pi * (step - 1) / (total - 1))) / 2) with
// f = lr_final_factor, so the first update uses the base rate and the last f times it.
double scheduled_learning_rate(const DaggerConfig& config, int64_t step, double base);

// Scales every gradient by min(1, max_norm / |g|), |g| the 2-norm of all gradients' real
// components together; returns |g| before clipping. Parameters without a gradient are skipped.
double clip_gradients_by_global_norm(const std::vector<nn::Parameter<float>>& parameters,
                                     double max_norm);

// The validation episodes' seeds: validation_first_seed, ..., + validation_episodes - 1.
std::vector<uint64_t> validation_seeds(const DaggerConfig& config);
// The steps "late-log-variance" averages over: the last second of an episode (round(1 / dt)
// steps), at least 1 and at most the episode's.
int64_t late_steps(const DaggerConfig& config);
// One episode's score under config.selection_metric, from its per-step velocity variances:
// "cost" their sum, "final-variance" the last, "late-log-variance" the mean of ln(variance) over
// the last late_steps (a variance of 0 counts as 1e-300).
double selection_score(const DaggerConfig& config, const std::vector<double>& variance_per_step);
// The mean of selection_score over the episodes of an evaluation (0 for none).
double mean_selection_score(const DaggerConfig& config, const std::vector<RolloutResult>& episodes);
// The learner's mean score over the validation episodes (config.steps steps each, actions
// clipped at u_max as in every test).
double validation_score(const GnnPolicy& learner, const DaggerConfig& config);

}  // namespace cvgnn::sim
