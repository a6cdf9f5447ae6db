#include "cvgnn/sim/tasks/task_experiments.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <ostream>

#include <map>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/experiments/sweep_job_source.h"
#include "cvgnn/sim/tasks/task_policy.h"
#include "cvgnn/sim/tasks/task_rollout.h"

namespace cvgnn::sim {

namespace fs = std::filesystem;

std::string TaskGridEntry::name() const {
  return arch + (observation == ObservationMode::kRaw ? "_raw_" : "_") + std::to_string(layers) +
         "x" + std::to_string(width);
}

std::vector<TaskGridEntry> task_grid(const std::string& task) {
  std::vector<TaskGridEntry> grid;
  for (const auto& [l, w] : {std::pair<int64_t, int64_t>{2, 16}, {3, 32}}) {
    grid.push_back({"invariant", ObservationMode::kEngineered, l, w});
    grid.push_back({"baseline", ObservationMode::kEngineered, l, w});
    if (task == "flocking" || task == "formation")
      grid.push_back({"tensor_product", ObservationMode::kRaw, l, w});
  }
  return grid;
}

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

nlohmann::ordered_json evaluation_json(const TaskEvaluation& ev) {
  nlohmann::ordered_json j;
  j["final_error_mean"] = ev.final_error.mean;
  j["final_error_std"] = ev.final_error.std;
  j["mean_error_mean"] = ev.mean_error.mean;
  j["error_mean_per_step"] = ev.error.mean;
  for (const auto& [k, ms] : ev.metrics) j["metrics"][k] = ms.mean;
  return j;
}

}  // namespace

bool run_task_sweep(const TaskSweepOptions& options, std::ostream& log) {
  const std::vector<TaskGridEntry> grid =
      options.grid.empty() ? task_grid(options.base.task.name) : options.grid;
  fs::create_directories(options.out);
  const auto start = std::chrono::steady_clock::now();
  const auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  nlohmann::ordered_json results;
  results["task"] = options.base.task.name;
  results["episodes"] = options.base.episodes;
  results["steps"] = options.base.steps;
  results["updates_per_episode"] = options.base.updates_per_episode;
  results["test_episodes"] = options.test_episodes;
  results["learning_rate"] = options.base.learning_rate;
  results["baseline_learning_rate"] = options.baseline_learning_rate > 0
                                          ? options.baseline_learning_rate
                                          : options.base.learning_rate;
  results["first_test_seed"] = kFirstTestSeed;
  // The expert on the test episodes (the same for every observation mode).
  const std::unique_ptr<Task> task = make_task(options.base.task);
  const TaskEvaluation expert =
      evaluate_task(*task, {}, kFirstTestSeed, options.test_episodes, options.base.steps);
  results["error"] = task->error_name();
  results["supervised"] = task->supervised();
  results["expert"] = evaluation_json(expert);
  // A prediction task's score is the mean prediction error; a control task's the final error.
  const bool supervised = task->supervised();
  const auto score = [&](const TaskEvaluation& ev) {
    return supervised ? ev.mean_error.mean : ev.final_error.mean;
  };
  const auto write = [&] {
    core::write_file_atomically((fs::path(options.out) / "results.json").string(),
                                results.dump(1) + "\n");
  };
  // A prediction task's reference is predicting zero (its error is the mean |a_i|^2).
  const TaskActor zero = [](const TaskObservation& o) {
    return std::vector<cdouble>(static_cast<size_t>(o.num_agents));
  };
  const double reference = supervised ? evaluate_task(*task, zero, kFirstTestSeed,
                                                      options.test_episodes, options.base.steps)
                                            .mean_error.mean
                                      : score(expert);
  results["reference"] = reference;
  results["reference_name"] = supervised ? "predicting zero" : "expert";
  std::string table = std::string("| model | median | min | max | median / ") +
                      (supervised ? "predicting zero" : "expert") + " |\n|---|---|---|---|---|\n";
  // The jobs, (entry, seed) in grid order; trained first (by this process, or by the ranks a
  // job source hands them to), then evaluated in order by the process that writes the results.
  struct Job {
    const TaskGridEntry* entry;
    int64_t k;
    TaskTrainingConfig config;
    std::string name, path;
  };
  std::vector<Job> jobs;
  for (const TaskGridEntry& entry : grid)
    for (int64_t k = 0; k < options.seeds; ++k) {
      Job job{&entry, k, options.base, entry.name() + (k == 0 ? "" : "_s" + std::to_string(k)), ""};
      TaskTrainingConfig& c = job.config;
      c.arch = entry.arch;
      c.task.observation = entry.observation;
      c.layers = entry.layers;
      c.width = entry.width;
      c.seed = options.base.seed + static_cast<uint64_t>(k);
      if (entry.arch == "baseline" && options.baseline_learning_rate > 0)
        c.learning_rate = options.baseline_learning_rate;
      job.path = (fs::path(options.out) / (job.name + ".json")).string();
      jobs.push_back(std::move(job));
    }
  size_t next = 0;
  for (size_t j = options.job_source ? options.job_source->next(jobs.size()) : next++;
       j < jobs.size(); j = options.job_source ? options.job_source->next(jobs.size()) : next++) {
    const Job& job = jobs[j];
    const double t0 = elapsed();
    TaskTrainer trainer(job.config);
    trainer.train();
    trainer.save_model(job.path);
    core::write_file_atomically(job.path + ".training.json",
                                task_training_record(trainer, elapsed() - t0));
    char line[256];
    std::snprintf(line, sizeof line, "trained %s (%.0f s, elapsed %.0f s)\n", job.name.c_str(),
                  elapsed() - t0, elapsed());
    log << line << std::flush;
  }
  if (options.job_source && !options.job_source->finish_training()) return false;
  size_t at = 0;
  for (const TaskGridEntry& entry : grid) {
    std::vector<double> scores;
    for (int64_t k = 0; k < options.seeds; ++k, ++at) {
      const Job& job = jobs[at];
      const std::unique_ptr<Task> job_task = make_task(job.config.task);
      const TaskPolicy policy = TaskPolicy::load(job.path, *job_task);
      const TaskEvaluation ev = evaluate_task(*job_task, policy.as_actor(), kFirstTestSeed,
                                              options.test_episodes, job.config.steps);
      const auto record = nlohmann::json::parse(core::read_file(job.path + ".training.json"));
      nlohmann::ordered_json j = evaluation_json(ev);
      j["seed"] = job.config.seed;
      j["train_seconds"] = record.at("seconds");
      j["score"] = score(ev);
      results["models"][job.name] = j;
      scores.push_back(score(ev));
      write();
      char line[256];
      std::snprintf(line, sizeof line, "%s: %s %.4g\n", job.name.c_str(),
                    supervised ? "mean error" : "final error", score(ev));
      log << line << std::flush;
    }
    const double med = median(scores);
    results["configurations"][entry.name()] = {
        {"median", med},
        {"min", *std::min_element(scores.begin(), scores.end())},
        {"max", *std::max_element(scores.begin(), scores.end())},
        {"scores", scores}};
    char row[256];
    std::snprintf(
        row, sizeof row, "| %s | %.4g | %.4g | %.4g | %s |\n", entry.name().c_str(), med,
        *std::min_element(scores.begin(), scores.end()),
        *std::max_element(scores.begin(), scores.end()),
        reference > 0 ? (std::to_string(med / reference).substr(0, 6) + "x").c_str() : "-");
    table += row;
    write();
  }
  // The expert and the best model of each architecture and observation on the first test
  // episode: trajectories (rollouts/<name>.csv) and one viewer page with them side by side.
  std::map<std::string, std::pair<double, const Job*>> best;
  for (const Job& job : jobs) {
    const std::string kind =
        job.entry->arch + (job.entry->observation == ObservationMode::kRaw ? "_raw" : "");
    const double s = results["models"][job.name]["score"].get<double>();
    if (!best.count(kind) || s < best[kind].first) best[kind] = {s, &job};
  }
  const fs::path rollouts = fs::path(options.out) / "rollouts";
  fs::create_directories(rollouts);
  std::vector<RolloutRecording> page;
  const auto record = [&](const std::string& name, const TaskConfig& config,
                          const std::string& model) {
    const std::unique_ptr<Task> t = make_task(config);
    std::unique_ptr<TaskPolicy> policy;
    if (!model.empty()) policy = std::make_unique<TaskPolicy>(TaskPolicy::load(model, *t));
    const TaskRolloutResult r = task_rollout(
        *t, kFirstTestSeed, policy ? policy->as_actor() : TaskActor{}, options.base.steps, true);
    core::write_file_atomically((rollouts / (name + ".csv")).string(),
                                task_trajectory_csv(r.states, t->dt()));
    page.push_back(
        task_page_recording(name, *t, r, std::max<int64_t>(1, options.base.steps / 100)));
  };
  record("expert", options.base.task, "");
  for (const auto& [kind, entry] : best)
    record(kind, entry.second->config.task, entry.second->path);
  SwarmConfig view;
  view.num_agents = task->num_agents();
  view.dt = task->dt();
  view.comm_radius = task->view_radius();
  write_rollout_page(
      (rollouts / (options.base.task.name + ".html")).string(), page, view, kFirstTestSeed,
      "cvgnn " + options.base.task.name + ": the expert and the best models", task->error_name());
  for (const auto& [kind, entry] : best) results["best"][kind] = entry.second->name;
  results["wall_seconds"] = elapsed();
  write();
  char head[256];
  std::snprintf(head, sizeof head,
                "# %s: %s of the test episodes (%lld episodes from seed %llu), %lld seeds\n\n"
                "%s: %.4g. Wall time %.0f s.\n\n",
                options.base.task.name.c_str(),
                supervised ? "mean prediction error" : ("final " + task->error_name()).c_str(),
                static_cast<long long>(options.test_episodes),
                static_cast<unsigned long long>(kFirstTestSeed),
                static_cast<long long>(options.seeds), supervised ? "Predicting zero" : "Expert",
                reference, elapsed());
  core::write_file_atomically((fs::path(options.out) / "results.md").string(), head + table);
  return true;
}

}  // namespace cvgnn::sim
