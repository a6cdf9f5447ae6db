// Feasibility references for distributed flocking controllers (SPEC.md section 8; docs/sim.md,
// "Feasibility bounds"), on the seeds a model or controller was evaluated on: the centralized
// nominal law, the L-hop oracles L = 1..K (the nominal law with the mean velocity taken over
// each agent's L-hop neighbourhood only), and the component floor of the reset states; and the
// evaluated run's ratios against each. What `cvgnn eval --bounds K` writes as bounds.json.
//
//   const FeasibilityBounds b = feasibility_bounds(env, seeds, 4, options, threads);
//   write_feasibility_bounds(b, run, dir + "/bounds.json");   // run: on the same seeds
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/sim/eval/evaluation.h"

namespace cvgnn::sim {

// One reference controller on the test seeds.
struct ReferenceResult {
  std::string name;  // "nominal" or "oracle:L"
  int hops = 0;      // L; 0 for the nominal
  MeanStd final_variance;
  MeanStd cost;
};

struct FeasibilityBounds {
  SwarmConfig env;
  std::vector<uint64_t> seeds;
  int64_t steps = 0;
  ReferenceResult nominal;
  std::vector<ReferenceResult> oracles;  // L = 1 .. max_hops, in order
  // The communication graph of the reset states (the same for every controller): component
  // floor, components and isolated agents.
  ResetComponentsSummary reset_components;
};

// Evaluates the nominal controller and the oracles 1..max_hops (max_hops >= 0) on `seeds`
// (at least one) with evaluate_controller, one after the other, each on `threads` threads; only
// the summaries are kept. Results do not depend on the thread count.
FeasibilityBounds feasibility_bounds(const SwarmConfig& env, const std::vector<uint64_t>& seeds,
                                     int max_hops, const RolloutOptions& options, int threads);

// A run's mean final variance and mean cost over the references' (NaN where a reference is 0,
// e.g. the floor of test sets whose reset graphs are all connected).
struct BoundRatios {
  double final_variance_over_nominal = 0, cost_over_nominal = 0;
  double final_variance_over_floor = 0;
  std::vector<double> final_variance_over_oracle, cost_over_oracle;  // [L - 1]
};
BoundRatios bound_ratios(const FeasibilityBounds& bounds, const EvaluationSummary& run);

// The JSON text of bounds.json for `run`, which must be on the same seeds, steps and
// environment (core::Error otherwise): "evaluated", "nominal" and "oracles" (name, hops,
// final_variance_mean/std, cost_mean/std), "component_floor" (mean, std,
// components_at_reset_mean, isolated_at_reset_mean), "ratios" (final_variance_over_nominal,
// final_variance_over_oracle_L, final_variance_over_floor, cost_over_nominal, cost_over_oracle_L;
// a ratio whose reference is 0 is left out), "episodes", "steps", "max_hops" and "config" (the
// environment and the seeds). A non-finite number throws core::Error naming it.
std::string feasibility_bounds_json(const FeasibilityBounds& bounds, const EvaluationRun& run);

// The same written to `path` atomically (core::write_file_atomically).
void write_feasibility_bounds(const FeasibilityBounds& bounds, const EvaluationRun& run,
                              const std::string& path);

}  // namespace cvgnn::sim
