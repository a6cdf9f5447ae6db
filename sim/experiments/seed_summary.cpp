#include "cvgnn/sim/experiments/seed_summary.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

SeedSpread seed_spread(std::vector<double> values) {
  if (values.empty()) throw core::Error("seed_spread: no values");
  for (const double v : values)
    if (!std::isfinite(v)) throw core::Error("seed_spread: a value is not finite");
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  SeedSpread s;
  s.median = n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
  s.min = values.front();
  s.max = values.back();
  return s;
}

std::string seed_model_name(const std::string& configuration, int64_t seed_index) {
  if (seed_index < 0)
    throw core::Error("seed_model_name: seed index " + std::to_string(seed_index) + " < 0");
  return seed_index == 0 ? configuration : configuration + "_s" + std::to_string(seed_index);
}

uint64_t seed_for_index(uint64_t base, int64_t seed_index) {
  if (seed_index < 0 ||
      static_cast<uint64_t>(seed_index) > std::numeric_limits<uint64_t>::max() - base)
    throw core::Error("seed " + std::to_string(base) + " + " + std::to_string(seed_index) +
                      " passes the largest seed 18446744073709551615");
  return base + static_cast<uint64_t>(seed_index);
}

std::vector<ConfigurationSummary> summarize_seeds(const std::vector<SeedRun>& runs) {
  std::vector<ConfigurationSummary> out;
  std::vector<std::vector<const SeedRun*>> groups;
  for (const SeedRun& r : runs) {
    size_t k = 0;
    while (k < out.size() && out[k].configuration != r.configuration) ++k;
    if (k == out.size()) {
      out.push_back({r.configuration, r.arch, r.layers, r.width, {}, {}, {}});
      groups.emplace_back();
    }
    groups[k].push_back(&r);
  }
  for (size_t k = 0; k < out.size(); ++k) {
    auto& group = groups[k];
    std::stable_sort(group.begin(), group.end(), [](const SeedRun* a, const SeedRun* b) {
      return a->seed_index < b->seed_index;
    });
    std::vector<double> variance, cost;
    for (const SeedRun* r : group) {
      out[k].seeds.push_back(r->seed);
      variance.push_back(r->final_variance_ratio);
      cost.push_back(r->cost_ratio);
    }
    out[k].final_variance_ratio = seed_spread(variance);
    out[k].cost_ratio = seed_spread(cost);
  }
  return out;
}

std::string seed_summaries_json(const std::vector<ConfigurationSummary>& summaries) {
  auto spread = [](const SeedSpread& s) {
    return nlohmann::json{{"median", s.median}, {"min", s.min}, {"max", s.max}};
  };
  nlohmann::json list = nlohmann::json::array();
  for (const ConfigurationSummary& c : summaries)
    list.push_back({{"name", c.configuration},
                    {"arch", c.arch},
                    {"layers", c.layers},
                    {"width", c.width},
                    {"seeds", c.seeds},
                    {"final_variance_ratio", spread(c.final_variance_ratio)},
                    {"cost_ratio", spread(c.cost_ratio)}});
  return list.dump();
}

std::string seed_summaries_markdown(const std::vector<ConfigurationSummary>& summaries) {
  std::ostringstream md;
  md << std::setprecision(3);
  md << "| configuration | seeds | final variance / nominal: median [min, max] | cost / nominal: "
        "median [min, max] |\n|---|---|---|---|\n";
  for (const ConfigurationSummary& c : summaries) {
    md << "| " << c.configuration << " | ";
    for (size_t s = 0; s < c.seeds.size(); ++s) md << (s ? ", " : "") << c.seeds[s];
    md << " | " << c.final_variance_ratio.median << " [" << c.final_variance_ratio.min << ", "
       << c.final_variance_ratio.max << "] | " << c.cost_ratio.median << " [" << c.cost_ratio.min
       << ", " << c.cost_ratio.max << "] |\n";
  }
  return md.str();
}

}  // namespace cvgnn::sim
