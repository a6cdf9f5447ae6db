// Episodes of any task: reset from a seed, then at every step observe, act (the expert or a
// policy), step, and record the task's error; and their summary over a set of test seeds.
// For a control task the error of step t is Task::error() after the step; for a prediction
// task (Task::supervised) it is the prediction's error against the expert at the observed state.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/eval/rollout_html.h"
#include "cvgnn/sim/tasks/task.h"
#include "cvgnn/sim/tasks/task_policy.h"

namespace cvgnn::sim {

struct TaskRolloutResult {
  uint64_t seed = 0;
  std::vector<double> error;              // one per step
  double mean_error = 0.0;                // over the steps
  double final_error = 0.0;               // of the last step (the reset's error for 0 steps)
  double initial_error = 0.0;             // Task::error() after the reset (0 when supervised)
  std::map<std::string, double> metrics;  // Task::episode_metrics at the end
  std::vector<SwarmState> states;         // steps + 1, with record_states
};

// `actor` empty: the task's expert acts. Non-finite or missing actions are an error naming the
// step (Task::step's check).
TaskRolloutResult task_rollout(Task& task, uint64_t seed, const TaskActor& actor, int64_t steps,
                               bool record_states = false);

struct TaskEvaluation {
  std::string task, error_name;
  int64_t episodes = 0, steps = 0;
  uint64_t first_seed = 0;
  SeriesSummary error;  // per-step mean and std across episodes
  MeanStd mean_error, final_error;
  std::vector<double> final_errors;  // per episode
  std::map<std::string, MeanStd> metrics;
};

// Episodes first_seed, first_seed + 1, ... on copies of `task`.
TaskEvaluation evaluate_task(const Task& task, const TaskActor& actor, uint64_t first_seed,
                             int64_t episodes, int64_t steps);

// A rollout that recorded its states as the viewer page shows it (rollout_html.h): every
// `every`-th state and the last, and the error after the reset and after every step (a
// prediction's error belongs to the state it was made at, so the last one is repeated for the
// final state).
RolloutRecording task_page_recording(std::string name, const Task& task,
                                     const TaskRolloutResult& result, int64_t every);
// The page's frame for a task: its agents, time step and neighbour radius (Task::view_radius).
SwarmConfig task_page_frame(const Task& task);

// The evaluation as JSON text (summary.json of `cvgnn eval --task`) and its per-step CSV.
std::string task_evaluation_json(const TaskEvaluation& evaluation, const std::string& controller);
std::string task_evaluation_csv(const TaskEvaluation& evaluation, double dt);
// A trajectory of states as CSV (step, time, agent, x, y, vx, vy, theta), as rollout.h's.
std::string task_trajectory_csv(const std::vector<SwarmState>& states, double dt);

}  // namespace cvgnn::sim
