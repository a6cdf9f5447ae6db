#include "cvgnn/sim/tasks/flocking_task.h"

#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/env/observation.h"

namespace cvgnn::sim {

FlockingTask::FlockingTask(const SwarmConfig& config, ObservationMode mode)
    : config_(config), mode_(mode), swarm_(config), expert_(config, ControllerMode::kCentralized) {}

graph::RotationOrders FlockingTask::feature_orders() const {
  if (mode_ == ObservationMode::kEngineered) return graph::RotationOrders::uniform(3, 1);
  return graph::RotationOrders({{1, 0}, {1, 1}});
}

graph::RotationOrders FlockingTask::edge_attribute_orders() const {
  if (mode_ == ObservationMode::kEngineered) return {};
  return graph::RotationOrders::uniform(2, 1);
}

TaskObservation FlockingTask::observe() const {
  if (mode_ == ObservationMode::kRaw)
    return raw_observation(swarm_.state(),
                           graph::radius_graph(swarm_.state().positions, config_.comm_radius),
                           swarm_.steps_taken());
  Observation o = sim::observe(swarm_.state(), config_, swarm_.steps_taken());
  TaskObservation obs = observation_skeleton(swarm_.state(), std::move(o.edges), o.step);
  obs.features = std::move(o.features);
  obs.feature_orders = feature_orders();
  return obs;
}

std::vector<cdouble> FlockingTask::expert_actions() const {
  return expert_(swarm_.state()).local;
}

void FlockingTask::step(std::span<const cdouble> local_actions) {
  swarm_.step(actions_to_global(local_actions, swarm_.state(), config_.u_max, "FlockingTask"));
}

double FlockingTask::error() const {
  return velocity_variance(swarm_.state().velocities);
}

}  // namespace cvgnn::sim
