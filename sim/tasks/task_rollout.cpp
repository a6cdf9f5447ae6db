#include "cvgnn/sim/tasks/task_rollout.h"

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

TaskRolloutResult task_rollout(Task& task, uint64_t seed, const TaskActor& actor, int64_t steps,
                               bool record_states) {
  if (steps < 0) throw core::Error("task_rollout: steps must be >= 0");
  TaskRolloutResult result;
  result.seed = seed;
  task.reset(seed);
  if (record_states) result.states.push_back(task.state());
  result.initial_error = task.supervised() ? 0.0 : task.error();
  result.final_error = result.initial_error;
  for (int64_t t = 0; t < steps; ++t) {
    if (!actor && !task.supervised()) {
      try {
        task.step_with_expert();
      } catch (const core::Error& e) {
        throw core::Error(std::string(e.what()) + " (step " + std::to_string(t) + ", seed " +
                          std::to_string(seed) + ")");
      }
      result.error.push_back(task.error());
      if (record_states) result.states.push_back(task.state());
      continue;
    }
    std::vector<cdouble> actions;
    if (actor) {
      actions = actor(task.observe());
      if (static_cast<int64_t>(actions.size()) != task.num_agents())
        throw core::Error("task_rollout: the policy returned " + std::to_string(actions.size()) +
                          " actions for " + std::to_string(task.num_agents()) + " agents at step " +
                          std::to_string(t) + " (seed " + std::to_string(seed) + ")");
    } else {
      actions = task.expert_actions();
    }
    double error = 0.0;
    if (task.supervised()) error = prediction_error(actions, task.expert_actions());
    try {
      task.step(actions);
    } catch (const core::Error& e) {
      throw core::Error(std::string(e.what()) + " (step " + std::to_string(t) + ", seed " +
                        std::to_string(seed) + ")");
    }
    if (!task.supervised()) error = task.error();
    if (!std::isfinite(error))
      throw core::Error("task_rollout: the " + task.error_name() + " at step " +
                        std::to_string(t + 1) + " is not finite (seed " + std::to_string(seed) +
                        ")");
    result.error.push_back(error);
    if (record_states) result.states.push_back(task.state());
  }
  if (!result.error.empty()) {
    double sum = 0.0;
    for (double e : result.error) sum += e;
    result.mean_error = sum / static_cast<double>(result.error.size());
    result.final_error = result.error.back();
  }
  result.metrics = task.episode_metrics();
  return result;
}

TaskEvaluation evaluate_task(const Task& task, const TaskActor& actor, uint64_t first_seed,
                             int64_t episodes, int64_t steps) {
  if (episodes < 1) throw core::Error("evaluate_task: episodes must be >= 1");
  TaskEvaluation ev;
  ev.task = task.name();
  ev.error_name = task.error_name();
  ev.episodes = episodes;
  ev.steps = steps;
  ev.first_seed = first_seed;
  std::vector<std::vector<double>> series;
  std::vector<double> means;
  std::map<std::string, std::vector<double>> metrics;
  const std::unique_ptr<Task> copy = task.clone();
  for (int64_t k = 0; k < episodes; ++k) {
    const TaskRolloutResult r =
        task_rollout(*copy, first_seed + static_cast<uint64_t>(k), actor, steps);
    series.push_back(r.error);
    means.push_back(r.mean_error);
    ev.final_errors.push_back(r.final_error);
    for (const auto& [name, value] : r.metrics) metrics[name].push_back(value);
  }
  ev.error = summarize_series(series);
  ev.mean_error = mean_std(means);
  ev.final_error = mean_std(ev.final_errors);
  for (const auto& [name, values] : metrics) ev.metrics[name] = mean_std(values);
  return ev;
}

RolloutRecording task_page_recording(std::string name, const Task& task,
                                     const TaskRolloutResult& result, int64_t every) {
  const int64_t steps = static_cast<int64_t>(result.error.size());
  if (static_cast<int64_t>(result.states.size()) != steps + 1 || every < 1)
    throw core::Error("task_page_recording: the rollout did not record its states");
  RolloutRecording rec;
  rec.name = std::move(name);
  rec.every = every;
  for (int64_t t = 0; t <= steps; ++t)
    if (t % every == 0 || t == steps) {
      rec.frame_steps.push_back(t);
      rec.frames.push_back(result.states[static_cast<size_t>(t)]);
    }
  if (task.supervised()) {
    rec.variance = result.error;
    rec.variance.push_back(result.error.empty() ? 0.0 : result.error.back());
  } else {
    rec.variance.push_back(result.initial_error);
    rec.variance.insert(rec.variance.end(), result.error.begin(), result.error.end());
  }
  for (double e : result.error) rec.cost += e;
  rec.final_variance = result.final_error;
  return rec;
}

SwarmConfig task_page_frame(const Task& task) {
  SwarmConfig view;
  view.num_agents = task.num_agents();
  view.dt = task.dt();
  view.comm_radius = task.view_radius();
  return view;
}

std::string task_evaluation_json(const TaskEvaluation& ev, const std::string& controller) {
  nlohmann::ordered_json j;
  j["task"] = ev.task;
  j["controller"] = controller;
  j["error"] = ev.error_name;
  j["episodes"] = ev.episodes;
  j["steps"] = ev.steps;
  j["first_seed"] = ev.first_seed;
  j["mean_error_mean"] = ev.mean_error.mean;
  j["mean_error_std"] = ev.mean_error.std;
  j["final_error_mean"] = ev.final_error.mean;
  j["final_error_std"] = ev.final_error.std;
  j["final_errors"] = ev.final_errors;
  for (const auto& [name, ms] : ev.metrics) {
    j["metrics"][name]["mean"] = ms.mean;
    j["metrics"][name]["std"] = ms.std;
  }
  return j.dump(1) + "\n";
}

std::string task_evaluation_csv(const TaskEvaluation& ev, double dt) {
  std::string out = "step,time,error_mean,error_std\n";
  char line[128];
  for (size_t t = 0; t < ev.error.mean.size(); ++t) {
    std::snprintf(line, sizeof line, "%zu,%.10g,%.10g,%.10g\n", t + 1,
                  static_cast<double>(t + 1) * dt, ev.error.mean[t], ev.error.std[t]);
    out += line;
  }
  return out;
}

std::string task_trajectory_csv(const std::vector<SwarmState>& states, double dt) {
  std::string out = "step,time,agent,x,y,vx,vy,theta\n";
  char line[256];
  for (size_t t = 0; t < states.size(); ++t)
    for (int64_t i = 0; i < states[t].size(); ++i) {
      const SwarmState& s = states[t];
      std::snprintf(line, sizeof line, "%zu,%.10g,%lld,%.10g,%.10g,%.10g,%.10g,%.10g\n", t,
                    static_cast<double>(t) * dt, static_cast<long long>(i), s.positions[i].real(),
                    s.positions[i].imag(), s.velocities[i].real(), s.velocities[i].imag(),
                    s.thetas[i]);
      out += line;
    }
  return out;
}

}  // namespace cvgnn::sim
