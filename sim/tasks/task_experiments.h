// A task's experiment grid (`cvgnn sweep --task NAME`): for each configuration (architecture,
// observation, L x W) and training seed, train with TaskTrainer, then evaluate on the test
// episodes (seeds from kFirstTestSeed); the task's expert on the same episodes is the
// reference. Configurations: invariant and baseline on the engineered features at 2x16 and
// 3x32, and for flocking and formation also tensor_product on the raw observation. Every model
// is trained first (model file and <model>.training.json), then evaluated in grid order;
// results.json (after each evaluation) and results.md (at the end) are written atomically. The
// expert and the best model of each architecture then fly the first test episode:
// rollouts/<name>.csv and the viewer page rollouts/<task>.html.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/sim/experiments/sweep_job_source.h"
#include "cvgnn/sim/tasks/task_trainer.h"

namespace cvgnn::sim {

struct TaskGridEntry {
  std::string arch;
  ObservationMode observation = ObservationMode::kEngineered;
  int64_t layers = 2, width = 16;
  std::string name() const;  // "invariant_2x16", "tensor_product_raw_3x32"
};

struct TaskSweepOptions {
  std::string out;          // the experiment directory
  TaskTrainingConfig base;  // task, episodes, steps, the recipe; arch and size per entry
  int64_t seeds = 3;        // base.seed, base.seed + 1, ...
  int64_t test_episodes = 20;
  double baseline_learning_rate = 0.0;  // > 0: the baseline entries' rate (the recipe's 1e-3)
  std::vector<TaskGridEntry> grid;      // empty: task_grid(base.task.name)
  // Where the training jobs come from (MPI ranks: distributed_sweep.h); null: this process
  // trains every one. Only the process whose finish_training() is true evaluates and writes.
  SweepJobSource* job_source = nullptr;
};

std::vector<TaskGridEntry> task_grid(const std::string& task);

// Runs the grid; progress lines go to `log`. Returns true on the process that evaluated and
// wrote the results (always without a job source).
bool run_task_sweep(const TaskSweepOptions& options, std::ostream& log);

}  // namespace cvgnn::sim
