// The training recipe's optional parts (DaggerConfig: lr_schedule, grad_clip_norm,
// validate_every), each off by default so that runs without them reproduce exactly:
//   - a cosine learning-rate schedule over all the run's updates;
//   - gradient clipping by global norm before every update;
//   - model selection on held-out validation episodes: every validate_every episodes (and after
//     the last) the learner flies validation_episodes episodes alone (seeds
//     validation_first_seed, +1, ...; disjoint from the test seeds, which start at
//     kFirstTestSeed), and the weights with the lowest mean episode cost are the ones saved.
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/nn/framework/module.h"
#include "cvgnn/sim/train/dagger_config.h"

namespace cvgnn::sim {

class GnnPolicy;

// Whether any recipe option differs from its default (then the training record and checkpoint
// fingerprint carry the recipe's fields; otherwise they are what they were before the recipe).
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
// The learner's mean episode cost over the validation episodes (config.steps steps each, actions
// clipped at u_max as in every test).
double validation_score(const GnnPolicy& learner, const DaggerConfig& config);

}  // namespace cvgnn::sim
