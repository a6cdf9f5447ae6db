// Several training seeds per sweep configuration: how the seeds are named and numbered, and the
// median and spread over seeds of each configuration's scores relative to the nominal controller.
//
// Seed index s = 0, 1, ..., S-1 of a configuration trains with seed base + s, into the model file
// <configuration>.json for s = 0 (today's single-seed name, so S = 1 reuses exactly the models of
// a single-seed sweep, and a larger S only adds models) and <configuration>_s<s>.json above.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace cvgnn::sim {

// The median (the mean of the two middle values for an even count) and the range over seeds.
struct SeedSpread {
  double median = 0.0, min = 0.0, max = 0.0;
};
// Throws core::Error on an empty list or a non-finite value.
SeedSpread seed_spread(std::vector<double> values);

// "<configuration>" for seed index 0, "<configuration>_s<index>" above.
std::string seed_model_name(const std::string& configuration, int64_t seed_index);
// base + seed_index; core::Error when that passes the largest 64-bit seed.
uint64_t seed_for_index(uint64_t base, int64_t seed_index);

// One trained model's standard-test scores relative to the nominal controller's.
struct SeedRun {
  std::string configuration, arch;  // e.g. "invariant_L2_W8", "invariant"
  int64_t layers = 0, width = 0;
  int64_t seed_index = 0;
  uint64_t seed = 0;
  double final_variance_ratio = 0.0;  // mean final variance / the nominal's
  double cost_ratio = 0.0;            // mean episode cost / the nominal's
  // Against references on the same test episodes, when given (has_references): the
  // (L + 1)-hop oracle's mean final variance and mean cost (SPEC.md section 8: an L-layer model
  // sees L + 1 hops), and the nominal's standard deviation over episodes of the final variance.
  bool has_references = false;
  double final_variance_over_oracle = 0.0, cost_over_oracle = 0.0;
  double final_variance_std_ratio = 0.0;  // NaN when the nominal's std is 0 (one test episode)
};

struct ConfigurationSummary {
  std::string configuration, arch;
  int64_t layers = 0, width = 0;
  std::vector<uint64_t> seeds;  // in seed-index order
  SeedSpread final_variance_ratio, cost_ratio;
  // When every run of the configuration has references.
  bool has_references = false;
  SeedSpread final_variance_over_oracle, cost_over_oracle;
  bool has_std_ratio = false;  // every run's final_variance_std_ratio is finite
  SeedSpread final_variance_std_ratio;
};
// Groups the runs by configuration (in order of first appearance) and summarises each.
std::vector<ConfigurationSummary> summarize_seeds(const std::vector<SeedRun>& runs);

// The summaries as a JSON array (text): per configuration "name", "arch", "layers", "width",
// "seeds" (exact integers), and "final_variance_ratio" / "cost_ratio", each
// {"median", "min", "max"}; with references also "final_variance_over_oracle",
// "cost_over_oracle" and "final_variance_std_ratio".
std::string seed_summaries_json(const std::vector<ConfigurationSummary>& summaries);
// A Markdown section with one row per configuration: median [min, max] of both ratios, and of
// the ratios to the references when every configuration has them.
std::string seed_summaries_markdown(const std::vector<ConfigurationSummary>& summaries);

}  // namespace cvgnn::sim
