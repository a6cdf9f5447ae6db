#include "cvgnn/sim/eval/evaluation.h"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/io/model_file.h"

namespace cvgnn::sim {

std::vector<uint64_t> test_seeds(uint64_t first_seed, int64_t episodes) {
  if (episodes < 0) throw core::Error("test_seeds: negative episode count");
  // The seeds first_seed .. first_seed + episodes - 1 must not wrap around to 0.
  if (episodes > 0 && static_cast<uint64_t>(episodes - 1) > UINT64_MAX - first_seed)
    throw core::Error("test_seeds: " + std::to_string(episodes) + " episodes from seed " +
                      std::to_string(first_seed) + " pass the largest seed, 2^64 - 1");
  std::vector<uint64_t> seeds(episodes);
  for (int64_t k = 0; k < episodes; ++k) seeds[k] = first_seed + static_cast<uint64_t>(k);
  return seeds;
}

namespace {

// The thread count an evaluation runs on: `threads` when positive, else the library's.
int evaluation_threads(int threads) {
  return threads > 0 ? threads : core::num_threads();
}

// Runs run(k, slot) for every episode k in [0, count), one episode a block on the library's pool
// (the kernels inside an episode then run inline: no nested parallelism); slot is the running
// thread's core::worker_slot(). Exceptions are rethrown (the first by index) after all stop.
void parallel_for(int64_t count, int threads, const std::function<void(int64_t, int)>& run) {
  const core::ScopedThreadCount scoped(evaluation_threads(threads));
  std::vector<std::exception_ptr> errors(count);
  core::parallel_for(count, 1, [&](int64_t begin, int64_t end) {
    // A single episode (count 1) runs inline outside any region: its kernels may use the pool.
    for (int64_t k = begin; k < end; ++k) {
      try {
        run(k, core::worker_slot());
      } catch (...) {
        errors[k] = std::current_exception();
      }
    }
  });
  for (auto& e : errors)
    if (e) std::rethrow_exception(e);
}

EvaluationRun make_run(const std::string& name, const SwarmConfig& env,
                       const std::vector<uint64_t>& seeds, const RolloutOptions& options) {
  EvaluationRun run;
  run.name = name;
  run.env = env;
  run.seeds = seeds;
  run.options = options;
  run.results.resize(seeds.size());
  return run;
}

}  // namespace

EvaluationRun evaluate_controller(const std::string& name, const SwarmConfig& env,
                                  ControllerMode mode, const std::vector<uint64_t>& seeds,
                                  const RolloutOptions& options, int threads) {
  return evaluate_controller(name, env, NominalController(env, mode), seeds, options, threads);
}

EvaluationRun evaluate_controller(const std::string& name, const SwarmConfig& env,
                                  const NominalController& controller,
                                  const std::vector<uint64_t>& seeds, const RolloutOptions& options,
                                  int threads) {
  EvaluationRun run = make_run(name, env, seeds, options);
  parallel_for(static_cast<int64_t>(seeds.size()), threads, [&](int64_t k, int) {
    run.results[k] = rollout(env, seeds[k], controller, options);
  });
  run.summary = summarize(run.results);
  return run;
}

EvaluationRun evaluate_named_controller(const std::string& name, const SwarmConfig& env,
                                        const std::vector<uint64_t>& seeds,
                                        const RolloutOptions& options, int threads) {
  const ControllerSpec spec = controller_spec(name);
  return evaluate_controller(controller_name(spec), env, make_controller(env, spec), seeds, options,
                             threads);
}

EvaluationRun evaluate_policy(const std::string& name, const SwarmConfig& env,
                              const PolicyFactory& make_policy, const std::vector<uint64_t>& seeds,
                              const RolloutOptions& options, int threads) {
  if (!make_policy) throw core::Error("evaluate_policy: no policy factory");
  EvaluationRun run = make_run(name, env, seeds, options);
  std::vector<Policy> policies;  // one per thread of the pool
  for (int w = 0, n = evaluation_threads(threads); w < n; ++w) policies.push_back(make_policy());
  parallel_for(static_cast<int64_t>(seeds.size()), threads, [&](int64_t k, int w) {
    run.results[k] = rollout(env, seeds[k], policies[w], options);
  });
  run.summary = summarize(run.results);
  return run;
}

namespace {

// Summaries are numbers a reader can use: a non-finite value (a cost that overflowed in the
// mean) is an error naming it, never a null in the JSON or an inf in the CSV.
void require_finite(double value, const std::string& what) {
  if (!std::isfinite(value)) {
    std::ostringstream msg;
    msg << "evaluation summary: " << what << " is not finite (" << value << ")";
    throw core::Error(msg.str());
  }
}

void require_finite_summary(const EvaluationRun& run) {
  const auto& s = run.summary;
  require_finite(s.final_variance.mean, "final_variance_mean");
  require_finite(s.final_variance.std, "final_variance_std");
  require_finite(s.cost.mean, "cost_mean");
  require_finite(s.cost.std, "cost_std");
  if (s.reset_components) {
    require_finite(s.reset_components->floor.mean, "component_floor_mean");
    require_finite(s.reset_components->floor.std, "component_floor_std");
  }
  for (std::size_t t = 0; t < s.variance.mean.size(); ++t) {
    require_finite(s.variance.mean[t], "variance_mean at step " + std::to_string(t + 1));
    require_finite(s.variance.std[t], "variance_std at step " + std::to_string(t + 1));
  }
  for (const auto& r : run.results) {
    require_finite(r.cost, "the cost of seed " + std::to_string(r.seed));
    for (std::size_t t = 0; t < r.velocity_variance.size(); ++t)
      require_finite(r.velocity_variance[t], "the variance of seed " + std::to_string(r.seed) +
                                                 " at step " + std::to_string(t + 1));
  }
}

}  // namespace

void write_evaluation(const EvaluationRun& run, const std::string& dir,
                      const std::vector<std::pair<std::string, std::string>>& extra) {
  require_finite_summary(run);
  std::filesystem::create_directories(dir);
  const auto& s = run.summary;
  const int64_t steps = run.options.steps;
  std::ostringstream csv;
  csv << std::setprecision(10) << "step,time,variance_mean,variance_std";
  for (uint64_t seed : run.seeds) csv << ",seed_" << seed;
  csv << '\n';
  for (int64_t t = 0; t < steps; ++t) {
    csv << t + 1 << ',' << (t + 1) * run.env.dt << ',' << s.variance.mean[t] << ','
        << s.variance.std[t];
    for (const auto& r : run.results) csv << ',' << r.velocity_variance[t];
    csv << '\n';
  }
  core::write_file_atomically(dir + "/variance.csv", csv.str());

  nlohmann::json config{{"controller", run.name},
                        {"agents", run.env.num_agents},
                        {"dt", run.env.dt},
                        {"radius", run.env.comm_radius},
                        {"interaction_distance", run.env.interaction_distance},
                        {"vmax", run.env.vmax},
                        {"umax", run.env.u_max},
                        {"sigma_frame", run.env.sigma_frame},
                        {"distance_floor", run.env.distance_floor},
                        {"reset", reset_rejection_name(run.env.reset_rejection)},
                        {"reset_disk_radius", run.env.disk_radius()},
                        {"reset_degree_radius", run.env.reset_degree_radius},
                        {"steps", steps},
                        {"seeds", run.seeds}};
  for (const auto& [key, value] : extra) config[key] = value;
  std::vector<double> costs;
  for (const auto& r : run.results) costs.push_back(r.cost);
  nlohmann::json summary{{"episodes", s.episodes},
                         {"steps", steps},
                         {"variance_mean", s.variance.mean},
                         {"variance_std", s.variance.std},
                         {"final_variance_mean", s.final_variance.mean},
                         {"final_variance_std", s.final_variance.std},
                         {"cost_mean", s.cost.mean},
                         {"cost_std", s.cost.std},
                         {"costs", costs},
                         {"near_collisions", s.near_collisions},
                         {"config", config}};
  if (s.reset_components) {
    summary["component_floor_mean"] = s.reset_components->floor.mean;
    summary["component_floor_std"] = s.reset_components->floor.std;
    summary["components_at_reset_mean"] = s.reset_components->components.mean;
    summary["isolated_at_reset_mean"] = s.reset_components->isolated.mean;
  }
  if (s.components_final) summary["components_final_mean"] = s.components_final->mean;
  if (s.component_floor_final) {
    summary["component_floor_final_mean"] = s.component_floor_final->mean;
    summary["component_floor_final_std"] = s.component_floor_final->std;
  }
  core::write_file_atomically(dir + "/summary.json", summary.dump(1));
}

void write_trajectory(const Trajectory& trajectory, double dt, const std::string& path) {
  TrajectoryCsvWriter writer(path, dt);
  for (std::size_t t = 0; t < trajectory.states.size(); ++t)
    writer.write(static_cast<int64_t>(t), trajectory.states[t]);
  writer.commit();
}

}  // namespace cvgnn::sim
