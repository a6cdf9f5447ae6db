// Tasks by name: the `cvgnn` command's --task and the trainer's TaskConfig.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "cvgnn/sim/env/swarm_config.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

// What make_task builds: the task's name, its size and observation mode; every other parameter
// has the task's documented default (docs/tasks.md).
struct TaskConfig {
  std::string name = "flocking";
  int64_t num_agents = 0;  // 0: the task's default
  ObservationMode observation = ObservationMode::kEngineered;
  // The swarm of the flocking and goal tasks (its num_agents is replaced by num_agents when
  // that is > 0; the goal task's default is 50).
  SwarmConfig swarm;
};

// "flocking", "formation", "goal", "nbody".
const std::vector<std::string>& task_names();
// Throws core::Error naming an unknown task (and the known ones) or a bad size.
std::unique_ptr<Task> make_task(const TaskConfig& config);

}  // namespace cvgnn::sim
