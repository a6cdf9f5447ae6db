#include "cvgnn/sim/train/training_recipe.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <variant>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/eval/gnn_policy.h"
#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

std::vector<std::string> recipe_names() {
  return {"dagger", "paper-2026"};
}

void apply_recipe(DaggerConfig& c, const std::string& name) {
  if (name == "paper-2026") {
    c.beta_start = 1.0;
    c.beta_decay = 0.993;
    c.beta_min = 0.5;
    c.buffer_capacity = 10000;
    c.learning_rate = 3e-3;
    c.lr_schedule = "constant";
    c.lr_final_factor = 0.1;
    c.grad_clip_norm = 0.0;
    c.validate_every = 0;
    c.validation_episodes = 5;
    c.validation_first_seed = kFirstValidationSeed;
    c.selection_metric = "cost";
    return;
  }
  if (name == "dagger") {
    c.beta_start = 1.0;
    c.beta_decay = 0.98;
    c.beta_min = 0.0;
    c.buffer_capacity = kAggregateAll;
    c.learning_rate = c.arch == "baseline" ? 1e-3 : 3e-3;
    c.lr_schedule = "cosine";
    c.lr_final_factor = 0.1;
    c.grad_clip_norm = 0.0;
    c.validate_every = 10;
    c.validation_episodes = 20;
    c.validation_first_seed = kFirstValidationSeed;
    c.selection_metric = "final-variance";
    return;
  }
  std::string known;
  for (const std::string& n : recipe_names()) known += (known.empty() ? "" : ", ") + n;
  throw core::Error("unknown training recipe \"" + name + "\" (known: " + known + ")");
}

DaggerConfig recipe_config(const std::string& name, const std::string& arch) {
  DaggerConfig c;
  c.arch = arch;
  apply_recipe(c, name);
  return c;
}

bool recipe_active(const DaggerConfig& c) {
  const DaggerConfig paper = recipe_config("paper-2026", c.arch);
  return c.lr_schedule != paper.lr_schedule || c.lr_final_factor != paper.lr_final_factor ||
         c.grad_clip_norm != paper.grad_clip_norm || c.validate_every != paper.validate_every ||
         c.validation_episodes != paper.validation_episodes ||
         c.validation_first_seed != paper.validation_first_seed ||
         c.selection_metric != paper.selection_metric;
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

int64_t late_steps(const DaggerConfig& c) {
  const auto second = static_cast<int64_t>(std::llround(1.0 / c.env.dt));
  return std::clamp<int64_t>(second, 1, std::max<int64_t>(1, c.steps));
}

double selection_score(const DaggerConfig& c, const std::vector<double>& variance) {
  if (variance.empty()) throw core::Error("selection_score: an episode without steps");
  if (c.selection_metric == "cost") return episode_cost(variance);
  if (c.selection_metric == "final-variance") return variance.back();
  if (c.selection_metric != "late-log-variance")
    throw core::Error("selection_score: unknown selection_metric \"" + c.selection_metric + "\"");
  const int64_t late = std::min<int64_t>(late_steps(c), static_cast<int64_t>(variance.size()));
  double sum = 0.0;
  for (auto it = variance.end() - late; it != variance.end(); ++it)
    sum += std::log(std::max(*it, 1e-300));
  return sum / static_cast<double>(late);
}

double mean_selection_score(const DaggerConfig& c, const std::vector<RolloutResult>& episodes) {
  double total = 0.0;
  for (const RolloutResult& r : episodes) total += selection_score(c, r.velocity_variance);
  return episodes.empty() ? 0.0 : total / static_cast<double>(episodes.size());
}

double validation_score(const GnnPolicy& learner, const DaggerConfig& c) {
  RolloutOptions options;
  options.steps = c.steps;
  options.record_min_distance = false;
  double total = 0.0;
  const Policy policy = learner.as_policy();
  const std::vector<uint64_t> seeds = validation_seeds(c);
  for (const uint64_t seed : seeds)
    total += selection_score(c, rollout(c.env, seed, policy, options).velocity_variance);
  return seeds.empty() ? 0.0 : total / static_cast<double>(seeds.size());
}

}  // namespace cvgnn::sim
