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
      ConfigurationSummary c;
      c.configuration = r.configuration;
      c.arch = r.arch;
      c.layers = r.layers;
      c.width = r.width;
      out.push_back(c);
      groups.emplace_back();
    }
    groups[k].push_back(&r);
  }
  for (size_t k = 0; k < out.size(); ++k) {
    auto& group = groups[k];
    std::stable_sort(group.begin(), group.end(), [](const SeedRun* a, const SeedRun* b) {
      return a->seed_index < b->seed_index;
    });
    std::vector<double> variance, cost, over_oracle, cost_over_oracle, std_ratio;
    bool references = true;
    for (const SeedRun* r : group) {
      out[k].seeds.push_back(r->seed);
      variance.push_back(r->final_variance_ratio);
      cost.push_back(r->cost_ratio);
      references = references && r->has_references;
      over_oracle.push_back(r->final_variance_over_oracle);
      cost_over_oracle.push_back(r->cost_over_oracle);
      std_ratio.push_back(r->final_variance_std_ratio);
    }
    out[k].final_variance_ratio = seed_spread(variance);
    out[k].cost_ratio = seed_spread(cost);
    out[k].has_references = references;
    if (references) {
      out[k].final_variance_over_oracle = seed_spread(over_oracle);
      out[k].cost_over_oracle = seed_spread(cost_over_oracle);
      out[k].has_std_ratio = std::all_of(std_ratio.begin(), std_ratio.end(),
                                         [](double x) { return std::isfinite(x); });
      if (out[k].has_std_ratio) out[k].final_variance_std_ratio = seed_spread(std_ratio);
    }
  }
  return out;
}

std::string seed_summaries_json(const std::vector<ConfigurationSummary>& summaries) {
  auto spread = [](const SeedSpread& s) {
    return nlohmann::json{{"median", s.median}, {"min", s.min}, {"max", s.max}};
  };
  nlohmann::json list = nlohmann::json::array();
  for (const ConfigurationSummary& c : summaries) {
    nlohmann::json entry{{"name", c.configuration},
                         {"arch", c.arch},
                         {"layers", c.layers},
                         {"width", c.width},
                         {"seeds", c.seeds},
                         {"final_variance_ratio", spread(c.final_variance_ratio)},
                         {"cost_ratio", spread(c.cost_ratio)}};
    if (c.has_references) {
      entry["final_variance_over_oracle"] = spread(c.final_variance_over_oracle);
      entry["cost_over_oracle"] = spread(c.cost_over_oracle);
      if (c.has_std_ratio) entry["final_variance_std_ratio"] = spread(c.final_variance_std_ratio);
    }
    list.push_back(entry);
  }
  return list.dump();
}

std::string seed_summaries_markdown(const std::vector<ConfigurationSummary>& summaries) {
  std::ostringstream md;
  md << std::setprecision(3);
  bool references = !summaries.empty();
  for (const ConfigurationSummary& c : summaries) references = references && c.has_references;
  const auto cell = [&](const SeedSpread& s) {
    std::ostringstream out;
    out << std::setprecision(3) << s.median << " [" << s.min << ", " << s.max << "]";
    return out.str();
  };
  md << "| configuration | seeds | final variance / nominal: median [min, max] | cost / nominal: "
        "median [min, max] |";
  if (references)
    md << " final variance / (L+1)-hop oracle | cost / (L+1)-hop oracle | final-variance std "
          "over episodes / nominal's |";
  md << "\n|---|---|---|---|" << (references ? "---|---|---|" : "") << "\n";
  for (const ConfigurationSummary& c : summaries) {
    md << "| " << c.configuration << " | ";
    for (size_t s = 0; s < c.seeds.size(); ++s) md << (s ? ", " : "") << c.seeds[s];
    md << " | " << cell(c.final_variance_ratio) << " | " << cell(c.cost_ratio) << " |";
    if (references)
      md << " " << cell(c.final_variance_over_oracle) << " | " << cell(c.cost_over_oracle) << " | "
         << (c.has_std_ratio ? cell(c.final_variance_std_ratio) : "") << " |";
    md << "\n";
  }
  return md.str();
}

}  // namespace cvgnn::sim
