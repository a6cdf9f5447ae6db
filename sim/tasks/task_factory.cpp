#include "cvgnn/sim/tasks/task_factory.h"

#include "cvgnn/core/error.h"
#include "cvgnn/sim/tasks/flocking_task.h"
#include "cvgnn/sim/tasks/formation_task.h"
#include "cvgnn/sim/tasks/goal_task.h"
#include "cvgnn/sim/tasks/nbody_task.h"

namespace cvgnn::sim {

const std::vector<std::string>& task_names() {
  static const std::vector<std::string> names = {"flocking", "formation", "goal", "nbody"};
  return names;
}

std::unique_ptr<Task> make_task(const TaskConfig& config) {
  if (config.num_agents < 0)
    throw core::Error("make_task: num_agents must be >= 0 (0: the task's default), got " +
                      std::to_string(config.num_agents));
  if (config.name == "flocking") {
    SwarmConfig swarm = config.swarm;
    if (config.num_agents > 0) swarm.num_agents = config.num_agents;
    return std::make_unique<FlockingTask>(swarm, config.observation);
  }
  if (config.name == "goal") {
    GoalConfig goal;
    goal.swarm = config.swarm;
    goal.swarm.num_agents =
        config.num_agents > 0 ? config.num_agents : GoalConfig{}.swarm.num_agents;
    return std::make_unique<GoalTask>(goal, config.observation);
  }
  if (config.name == "formation") {
    FormationConfig formation;
    if (config.num_agents > 0) formation.num_agents = config.num_agents;
    return std::make_unique<FormationTask>(formation, config.observation);
  }
  if (config.name == "nbody") {
    NBodyConfig nbody;
    if (config.num_agents > 0) nbody.num_agents = config.num_agents;
    return std::make_unique<NBodyTask>(nbody, config.observation);
  }
  std::string known;
  for (const std::string& n : task_names()) known += (known.empty() ? "" : ", ") + n;
  throw core::Error("unknown task \"" + config.name + "\" (tasks: " + known + ")");
}

}  // namespace cvgnn::sim
