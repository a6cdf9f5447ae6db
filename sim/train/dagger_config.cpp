#include "cvgnn/sim/train/dagger_config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "cvgnn/core/error.h"
#include "cvgnn/nn/io/model_registry.h"

namespace cvgnn::sim {

void DaggerConfig::validate() const {
  env.validate();
  auto need = [](bool ok, const std::string& what) {
    if (!ok) throw core::Error("DaggerConfig: " + what);
  };
  // Any registered architecture trains (a user's too, once registered, e.g. by a plugin).
  need(
      nn::is_registered_architecture(arch),
      "arch \"" + arch + "\" is not a registered architecture (registered: " +
          [] {
            std::string names;
            for (const auto& n : nn::registered_architectures())
              names += (names.empty() ? "" : ", ") + n;
            return names;
          }() +
          ")");
  need(arch_options.empty() || (arch != "invariant" && arch != "baseline"),
       "arch_options are for registered architectures; \"" + arch + "\" takes none");
  need(layers >= 1 && layers <= 64, "layers must be in [1, 64]");
  need(width >= 1 && width <= 4096, "width must be in [1, 4096]");
  need(episodes >= 0, "episodes must be >= 0");
  need(steps >= 1, "steps must be >= 1");
  need(episodes <= std::numeric_limits<int64_t>::max() / steps,
       "episodes * steps must fit a 64-bit count");
  need(beta_start >= 0 && beta_start <= 1 && beta_min >= 0 && beta_min <= 1 && beta_decay > 0 &&
           beta_decay <= 1,
       "beta_start, beta_min in [0, 1] and beta_decay in (0, 1] required");
  need(buffer_capacity >= 1 || buffer_capacity == kAggregateAll,
       "buffer_capacity must be >= 1, or kAggregateAll (0: keep every transition)");
  need(updates_per_episode >= 0, "updates_per_episode must be >= 0");
  need(batch_size >= 1, "batch_size must be >= 1");
  need(learning_rate > 0 && std::isfinite(learning_rate), "learning_rate must be positive");
  need(action_scale > 0 && std::isfinite(action_scale), "action_scale must be positive");
  need(optimizer == "adam" || optimizer.rfind("nlopt:", 0) == 0,
       "optimizer must be \"adam\" or \"nlopt:<ALGORITHM>\", got \"" + optimizer + "\"");
  need(checkpoint_every >= 1, "checkpoint_every must be >= 1");
  need(lr_schedule == "constant" || lr_schedule == "cosine",
       "lr_schedule must be \"constant\" or \"cosine\", got \"" + lr_schedule + "\"");
  need(lr_final_factor >= 0 && lr_final_factor <= 1, "lr_final_factor must be in [0, 1]");
  need(grad_clip_norm >= 0 && std::isfinite(grad_clip_norm),
       "grad_clip_norm must be >= 0 (0: no clipping)");
  need(validate_every >= 0, "validate_every must be >= 0 (0: no model selection)");
  need(validation_episodes >= 1 && validation_episodes <= 100000,
       "validation_episodes must be in [1, 100000]");
  need(validation_first_seed <= kFirstTestSeed &&
           static_cast<uint64_t>(validation_episodes) <= kFirstTestSeed - validation_first_seed,
       "validation seeds " + std::to_string(validation_first_seed) + " .. " +
           std::to_string(validation_first_seed) + " + " + std::to_string(validation_episodes) +
           " - 1 must stay below the test seeds (from " + std::to_string(kFirstTestSeed) + ")");
  need(selection_metric == "cost" || selection_metric == "final-variance" ||
           selection_metric == "late-log-variance",
       "selection_metric must be \"cost\", \"final-variance\" or \"late-log-variance\", got \"" +
           selection_metric + "\"");
}

int64_t DaggerConfig::buffer_transitions() const {
  return buffer_capacity == kAggregateAll ? std::max<int64_t>(1, episodes * steps)
                                          : buffer_capacity;
}

uint64_t episode_stream_seed(uint64_t seed, int64_t episode, uint64_t stream) {
  const auto splitmix64 = [](uint64_t x) {
    x += 0x9E3779B97F4A7C15ULL;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
    return x ^ (x >> 31);
  };
  return splitmix64(splitmix64(splitmix64(seed) + static_cast<uint64_t>(episode)) + stream);
}

std::string spec_options_text(const nn::SpecOptions& options) {
  std::string out;
  for (const auto& [key, value] : options) {
    out += (out.empty() ? "" : " ") + key + "=";
    if (const double* x = std::get_if<double>(&value)) {
      char buf[40];
      std::snprintf(buf, sizeof buf, "%.17g", *x);
      out += buf;
    } else {
      out += std::get<std::string>(value);
    }
  }
  return out;
}

std::pair<std::string, nn::SpecValue> parse_spec_option(const std::string& text) {
  const std::size_t eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw core::Error("an architecture option is key=value, got \"" + text + "\"");
  const std::string key = text.substr(0, eq), value = text.substr(eq + 1);
  char* end = nullptr;
  const double x = value.empty() ? 0.0 : std::strtod(value.c_str(), &end);
  if (!value.empty() && end == value.c_str() + value.size() && std::isfinite(x))
    return {key, nn::SpecValue(x)};
  return {key, nn::SpecValue(value)};
}

}  // namespace cvgnn::sim
