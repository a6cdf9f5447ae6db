#include "cvgnn/app/task_command.h"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include <sstream>

#include "cvgnn/app/demo.h"
#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/tasks/task_experiments.h"
#include "cvgnn/sim/tasks/task_policy.h"
#include "cvgnn/sim/tasks/task_rollout.h"
#include "cvgnn/sim/tasks/task_trainer.h"

namespace cvgnn::app {

using namespace cvgnn::sim;

namespace {

namespace fs = std::filesystem;

// The task trainer's configuration from the swarm trainer's flags (the same names and recipe).
TaskTrainingConfig training_config(const ParsedCommand& c, const DaggerConfig& d) {
  TaskTrainingConfig t;
  t.task = c.task;
  t.arch = d.arch;
  t.arch_options = d.arch_options;
  t.layers = d.layers;
  t.width = d.width;
  t.episodes = d.episodes;
  t.steps = c.task_steps;
  t.beta_decay = d.beta_decay;
  t.beta_min = d.beta_min;
  t.buffer_capacity = d.buffer_capacity;
  t.updates_per_episode = d.updates_per_episode;
  t.batch_size = d.batch_size;
  t.learning_rate = d.learning_rate;
  t.lr_final_factor = d.lr_schedule == "constant" ? 1.0 : d.lr_final_factor;
  t.grad_clip_norm = d.grad_clip_norm;
  t.validate_every = d.validate_every;
  t.validation_episodes = d.validation_episodes;
  t.validation_first_seed = d.validation_first_seed;
  t.seed = d.seed;
  return t;
}

// One episode of an actor ("nominal": the expert, or a model file) as the viewer shows it:
// every `every`-th state and the last, and the error after the reset and after every step.
RolloutRecording task_recording(Task& task, const std::string& actor, uint64_t seed, int64_t steps,
                                int64_t every) {
  std::unique_ptr<TaskPolicy> policy;
  if (actor != "nominal") policy = std::make_unique<TaskPolicy>(TaskPolicy::load(actor, task));
  const TaskRolloutResult result =
      task_rollout(task, seed, policy ? policy->as_actor() : TaskActor{}, steps, true);
  return task_page_recording(actor == "nominal" ? "expert" : fs::path(actor).stem().string(), task,
                             result, every);
}

void write_task_page(const RolloutCommand& r, Task& task, std::ostream& out) {
  std::vector<std::string> actors = r.compare;
  if (actors.empty()) actors.push_back(r.model.empty() ? std::string("nominal") : r.model);
  std::vector<RolloutRecording> runs;
  for (const std::string& actor : actors) {
    runs.push_back(task_recording(task, actor, r.seed, r.options.steps, r.html_every));
    out << runs.back().name << ": final " << task.error_name() << " " << runs.back().final_variance
        << "\n";
  }
  std::ostringstream title;
  title << "cvgnn rollout: " << task.name() << ", seed " << r.seed << ", " << task.num_agents()
        << " agents, " << r.options.steps << " steps";
  write_rollout_page(r.html, runs, task_page_frame(task), r.seed, title.str(), task.error_name());
  if (!r.out.empty()) {
    // --out with --html: the one actor's whole trajectory (the page keeps every K-th state).
    std::unique_ptr<TaskPolicy> policy;
    if (actors.front() != "nominal")
      policy = std::make_unique<TaskPolicy>(TaskPolicy::load(actors.front(), task));
    const TaskRolloutResult all = task_rollout(
        task, r.seed, policy ? policy->as_actor() : TaskActor{}, r.options.steps, true);
    core::write_file_atomically(r.out, task_trajectory_csv(all.states, task.dt()));
    out << "wrote " << r.out << "\n";
  }
  out << "wrote " << r.html << " (" << runs.front().frames.size() << " frames x " << runs.size()
      << (runs.size() == 1 ? " run" : " runs") << ")\n";
}

}  // namespace

void run_task_command(const ParsedCommand& c, std::ostream& out, SweepJobSource* jobs) {
  switch (c.kind) {
    case CommandKind::kTrain: {
      TaskTrainer trainer(training_config(c, c.train.dagger));
      const std::string who = c.task.name + " " + trainer.config().arch + " " +
                              std::to_string(trainer.config().layers) + "x" +
                              std::to_string(trainer.config().width);
      double seconds = 0.0;
      trainer.train([&](const TaskEpisodeReport& r) {
        seconds = r.seconds;
        if (r.episode == 1 || r.episode == r.episodes || r.episode % 10 == 0) {
          char line[256];
          std::snprintf(line, sizeof line, "train %s %lld/%lld beta %.3g loss %.3g error %.3g%s\n",
                        who.c_str(), static_cast<long long>(r.episode),
                        static_cast<long long>(r.episodes), r.beta, r.loss, r.episode_error,
                        std::isnan(r.validation_score)
                            ? ""
                            : (" validation " + std::to_string(r.validation_score)).c_str());
          out << line << std::flush;
        }
      });
      trainer.save_model(c.train.out);
      core::write_file_atomically(training_record_path(c.train.out),
                                  task_training_record(trainer, seconds));
      out << "wrote " << c.train.out << " and " << training_record_path(c.train.out) << "\n";
      return;
    }
    case CommandKind::kEval: {
      const EvalCommand& e = c.eval;
      const std::unique_ptr<Task> task = make_task(c.task);
      std::unique_ptr<TaskPolicy> policy;
      if (!e.model.empty()) policy = std::make_unique<TaskPolicy>(TaskPolicy::load(e.model, *task));
      const TaskEvaluation ev = evaluate_task(*task, policy ? policy->as_actor() : TaskActor{},
                                              e.first_seed, e.episodes, e.options.steps);
      const std::string name = e.model.empty() ? "expert" : e.model;
      fs::create_directories(e.out);
      core::write_file_atomically((fs::path(e.out) / "summary.json").string(),
                                  task_evaluation_json(ev, name));
      core::write_file_atomically((fs::path(e.out) / "error.csv").string(),
                                  task_evaluation_csv(ev, task->dt()));
      out << name << " on " << c.task.name << ": final " << ev.error_name << " "
          << ev.final_error.mean << " +- " << ev.final_error.std << ", mean " << ev.mean_error.mean
          << " over " << ev.episodes << " episodes; wrote " << e.out << "/summary.json\n";
      return;
    }
    case CommandKind::kRollout: {
      const RolloutCommand& r = c.rollout;
      const std::unique_ptr<Task> task = make_task(c.task);
      if (!r.html.empty()) {
        write_task_page(r, *task, out);
        return;
      }
      std::unique_ptr<TaskPolicy> policy;
      if (!r.model.empty()) policy = std::make_unique<TaskPolicy>(TaskPolicy::load(r.model, *task));
      const TaskRolloutResult result = task_rollout(
          *task, r.seed, policy ? policy->as_actor() : TaskActor{}, r.options.steps, true);
      core::write_file_atomically(r.out, task_trajectory_csv(result.states, task->dt()));
      out << "wrote " << r.out << " (final " << task->error_name() << " " << result.final_error
          << ")\n";
      return;
    }
    case CommandKind::kSweep: {
      const SweepOptions& s = c.sweep;
      TaskSweepOptions options;
      options.out = s.out;
      ParsedCommand copy = c;
      options.base = training_config(copy, s.base);
      options.base.episodes = s.episodes;
      options.seeds = s.seeds;
      options.test_episodes = s.test_episodes;
      options.baseline_learning_rate = s.baseline_learning_rate;
      options.job_source = jobs;
      if (run_task_sweep(options, out)) {
        out << "wrote " << s.out << "/results.md\n";
        make_figures(s.out);
      }
      return;
    }
    default:
      throw core::Error("run_task_command: not a task subcommand");
  }
}

}  // namespace cvgnn::app
