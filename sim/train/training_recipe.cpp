#include "cvgnn/sim/train/training_recipe.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <variant>

#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

bool recipe_active(const DaggerConfig& c) {
  const DaggerConfig defaults;
  return c.lr_schedule != defaults.lr_schedule || c.lr_final_factor != defaults.lr_final_factor ||
         c.grad_clip_norm != defaults.grad_clip_norm ||
         c.validate_every != defaults.validate_every ||
         c.validation_episodes != defaults.validation_episodes ||
         c.validation_first_seed != defaults.validation_first_seed;
}

double scheduled_learning_rate(const DaggerConfig& c, int64_t step, double base) {
  if (c.lr_schedule != "cosine") return base;
  const int64_t total = c.episodes * c.updates_per_episode;
  if (total <= 1) return base;
  const double progress =
      std::clamp(static_cast<double>(step - 1) / static_cast<double>(total - 1), 0.0, 1.0);
  const double f = c.lr_final_factor;
  return base * (f + (1.0 - f) * 0.5 * (1.0 + std::cos(std::numbers::pi * progress)));
}

double clip_gradients_by_global_norm(const std::vector<nn::Parameter<float>>& parameters,
                                     double max_norm) {
  double sum = 0.0;
  auto for_each_grad = [&](auto f) {
    for (const auto& parameter : parameters)
      std::visit(
          [&](auto p) {
            if (!p.has_grad()) return;
            auto& grad = p.node()->grad;
            f(grad);
          },
          parameter);
  };
  for_each_grad([&](auto& grad) {
    for (int64_t k = 0; k < grad.numel(); ++k) sum += static_cast<double>(std::norm(grad[k]));
  });
  const double norm = std::sqrt(sum);
  if (norm > max_norm && norm > 0) {
    const float factor = static_cast<float>(max_norm / norm);
    for_each_grad([&](auto& grad) {
      for (int64_t k = 0; k < grad.numel(); ++k) grad[k] *= factor;
    });
  }
  return norm;
}

std::vector<uint64_t> validation_seeds(const DaggerConfig& c) {
  std::vector<uint64_t> seeds;
  for (int64_t k = 0; k < c.validation_episodes; ++k)
    seeds.push_back(c.validation_first_seed + static_cast<uint64_t>(k));
  return seeds;
}

double validation_score(const GnnPolicy& learner, const DaggerConfig& c) {
  RolloutOptions options;
  options.steps = c.steps;
  options.record_min_distance = false;
  double total = 0.0;
  const Policy policy = learner.as_policy();
  const std::vector<uint64_t> seeds = validation_seeds(c);
  for (const uint64_t seed : seeds) total += rollout(c.env, seed, policy, options).cost;
  return seeds.empty() ? 0.0 : total / static_cast<double>(seeds.size());
}

}  // namespace cvgnn::sim
