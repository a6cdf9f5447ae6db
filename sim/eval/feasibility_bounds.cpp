#include "cvgnn/sim/eval/feasibility_bounds.h"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/error.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/controller_names.h"

namespace cvgnn::sim {
namespace {

ReferenceResult reference(const EvaluationRun& run, int hops) {
  ReferenceResult r;
  r.name = run.name;
  r.hops = hops;
  r.final_variance = run.summary.final_variance;
  r.cost = run.summary.cost;
  return r;
}

// Every field that changes an episode.
bool same_environment(const SwarmConfig& a, const SwarmConfig& b) {
  return a.num_agents == b.num_agents && a.dt == b.dt && a.comm_radius == b.comm_radius &&
         a.interaction_distance == b.interaction_distance && a.vmax == b.vmax &&
         a.u_max == b.u_max && a.sigma_frame == b.sigma_frame &&
         a.distance_floor == b.distance_floor && a.reset_disk_radius == b.reset_disk_radius &&
         a.reset_degree_radius == b.reset_degree_radius &&
         a.reset_min_degree == b.reset_min_degree && a.reset_min_distance == b.reset_min_distance &&
         a.reset_rejection == b.reset_rejection;
}

double ratio(double value, double reference) {
  return reference > 0.0 ? value / reference : std::numeric_limits<double>::quiet_NaN();
}

double finite(double value, const std::string& what) {
  if (!std::isfinite(value)) {
    std::ostringstream msg;
    msg << "feasibility bounds: " << what << " is not finite (" << value << ")";
    throw core::Error(msg.str());
  }
  return value;
}

nlohmann::json summary_json(const std::string& name, const MeanStd& final_variance,
                            const MeanStd& cost) {
  return {{"name", name},
          {"final_variance_mean", finite(final_variance.mean, name + " final_variance_mean")},
          {"final_variance_std", finite(final_variance.std, name + " final_variance_std")},
          {"cost_mean", finite(cost.mean, name + " cost_mean")},
          {"cost_std", finite(cost.std, name + " cost_std")}};
}

nlohmann::json reference_json(const ReferenceResult& r) {
  nlohmann::json j = summary_json(r.name, r.final_variance, r.cost);
  j["hops"] = r.hops;
  return j;
}

}  // namespace

FeasibilityBounds feasibility_bounds(const SwarmConfig& env, const std::vector<uint64_t>& seeds,
                                     int max_hops, const RolloutOptions& options, int threads) {
  if (max_hops < 0)
    throw core::Error("feasibility_bounds: max_hops = " + std::to_string(max_hops) +
                      " is negative");
  if (seeds.empty()) throw core::Error("feasibility_bounds: no seeds");
  FeasibilityBounds b;
  b.env = env;
  b.seeds = seeds;
  b.steps = options.steps;
  {
    const EvaluationRun nominal =
        evaluate_controller("nominal", env, ControllerMode::kCentralized, seeds, options, threads);
    b.nominal = reference(nominal, 0);
    if (!nominal.summary.reset_components)
      throw core::Error("feasibility_bounds: the rollouts did not record their reset graphs");
    b.reset_components = *nominal.summary.reset_components;
  }
  for (int hops = 1; hops <= max_hops; ++hops) {
    const ControllerSpec spec{ControllerMode::kLHopOracle, hops};
    const EvaluationRun oracle = evaluate_controller(
        controller_name(spec), env, make_controller(env, spec), seeds, options, threads);
    b.oracles.push_back(reference(oracle, hops));
  }
  return b;
}

BoundRatios bound_ratios(const FeasibilityBounds& bounds, const EvaluationSummary& run) {
  BoundRatios r;
  const double final_variance = run.final_variance.mean, cost = run.cost.mean;
  r.final_variance_over_nominal = ratio(final_variance, bounds.nominal.final_variance.mean);
  r.cost_over_nominal = ratio(cost, bounds.nominal.cost.mean);
  r.final_variance_over_floor = ratio(final_variance, bounds.reset_components.floor.mean);
  for (const ReferenceResult& oracle : bounds.oracles) {
    r.final_variance_over_oracle.push_back(ratio(final_variance, oracle.final_variance.mean));
    r.cost_over_oracle.push_back(ratio(cost, oracle.cost.mean));
  }
  return r;
}

std::string feasibility_bounds_json(const FeasibilityBounds& b, const EvaluationRun& run) {
  if (run.seeds != b.seeds)
    throw core::Error("feasibility bounds: the run of " + run.name +
                      " is on other seeds than the bounds");
  if (run.options.steps != b.steps)
    throw core::Error("feasibility bounds: the run of " + run.name + " has " +
                      std::to_string(run.options.steps) + " steps, the bounds " +
                      std::to_string(b.steps));
  if (!same_environment(run.env, b.env))
    throw core::Error("feasibility bounds: the run of " + run.name +
                      " is in another environment than the bounds");
  nlohmann::json oracles = nlohmann::json::array();
  for (const ReferenceResult& o : b.oracles) oracles.push_back(reference_json(o));
  const ResetComponentsSummary& c = b.reset_components;
  const nlohmann::json floor{{"mean", finite(c.floor.mean, "component_floor mean")},
                             {"std", finite(c.floor.std, "component_floor std")},
                             {"components_at_reset_mean", c.components.mean},
                             {"isolated_at_reset_mean", c.isolated.mean}};
  // Ratios whose reference is 0 (NaN) are left out.
  nlohmann::json ratios = nlohmann::json::object();
  const BoundRatios r = bound_ratios(b, run.summary);
  const auto put = [&](const std::string& key, double value) {
    if (!std::isnan(value)) ratios[key] = finite(value, key);
  };
  put("final_variance_over_nominal", r.final_variance_over_nominal);
  put("cost_over_nominal", r.cost_over_nominal);
  put("final_variance_over_floor", r.final_variance_over_floor);
  for (size_t k = 0; k < b.oracles.size(); ++k) {
    const std::string hops = std::to_string(b.oracles[k].hops);
    put("final_variance_over_oracle_" + hops, r.final_variance_over_oracle[k]);
    put("cost_over_oracle_" + hops, r.cost_over_oracle[k]);
  }
  const SwarmConfig& e = b.env;
  const nlohmann::json config{{"agents", e.num_agents},
                              {"dt", e.dt},
                              {"radius", e.comm_radius},
                              {"interaction_distance", e.interaction_distance},
                              {"reset_degree_radius", e.reset_degree_radius},
                              {"vmax", e.vmax},
                              {"umax", e.u_max},
                              {"sigma_frame", e.sigma_frame},
                              {"distance_floor", e.distance_floor},
                              {"reset", reset_rejection_name(e.reset_rejection)},
                              {"reset_disk_radius", e.disk_radius()},
                              {"steps", b.steps},
                              {"seeds", b.seeds}};
  const nlohmann::json out{
      {"format", "cvgnn-feasibility-bounds"},
      {"version", 1},
      {"episodes", static_cast<int64_t>(b.seeds.size())},
      {"steps", b.steps},
      {"max_hops", static_cast<int64_t>(b.oracles.size())},
      {"evaluated", summary_json(run.name, run.summary.final_variance, run.summary.cost)},
      {"nominal", reference_json(b.nominal)},
      {"oracles", oracles},
      {"component_floor", floor},
      {"ratios", ratios},
      {"config", config}};
  return out.dump(1);
}

void write_feasibility_bounds(const FeasibilityBounds& bounds, const EvaluationRun& run,
                              const std::string& path) {
  core::write_file_atomically(path, feasibility_bounds_json(bounds, run));
}

}  // namespace cvgnn::sim
