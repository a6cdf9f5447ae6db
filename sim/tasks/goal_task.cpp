#include "cvgnn/sim/tasks/goal_task.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>

#include "cvgnn/core/error.h"
#include "cvgnn/core/random.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/metrics.h"
#include "cvgnn/sim/env/observation.h"

namespace cvgnn::sim {

namespace {

SwarmConfig unclipped(SwarmConfig c) {
  c.u_max = std::numeric_limits<double>::infinity();
  return c;
}

void require(bool ok, const std::string& what) {
  if (!ok) throw core::Error("GoalConfig: " + what);
}

}  // namespace

void GoalConfig::validate() const {
  swarm.validate();
  require(std::isfinite(goal_distance) && goal_distance > 0.0,
          "goal_distance must be finite and > 0");
  require(informed_fraction >= 0.0 && informed_fraction <= 1.0,
          "informed_fraction must be in [0, 1]");
  require(std::isfinite(speed) && speed >= 0.0, "speed must be finite and >= 0");
  require(std::isfinite(drive_gain) && drive_gain >= 0.0, "drive_gain must be finite and >= 0");
}

GoalTask::GoalTask(const GoalConfig& config, ObservationMode mode)
    : config_(config),
      mode_(mode),
      swarm_((config.validate(), config.swarm)),
      nominal_(unclipped(config.swarm), ControllerMode::kCentralized) {}

graph::RotationOrders GoalTask::feature_orders() const {
  if (mode_ == ObservationMode::kEngineered) return graph::RotationOrders::uniform(4, 1);
  return graph::RotationOrders({{1, 0}, {2, 1}});
}

graph::RotationOrders GoalTask::edge_attribute_orders() const {
  if (mode_ == ObservationMode::kEngineered) return {};
  return graph::RotationOrders::uniform(2, 1);
}

cdouble GoalTask::centroid() const {
  const std::vector<cdouble>& p = swarm_.state().positions;
  return std::accumulate(p.begin(), p.end(), cdouble(0.0)) / static_cast<double>(p.size());
}

void GoalTask::reset(uint64_t seed) {
  swarm_.reset(seed);
  core::Generator gen(seed ^ 0x676f616c5f746b31ULL);  // the goal's own stream
  const int64_t n = num_agents();
  goal_ = centroid() +
          std::polar(config_.goal_distance, gen.uniform(-std::numbers::pi, std::numbers::pi));
  initial_distance_ = std::abs(goal_ - centroid());
  const int64_t k = std::max<int64_t>(
      1, static_cast<int64_t>(std::llround(config_.informed_fraction * static_cast<double>(n))));
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  informed_.assign(static_cast<size_t>(n), 0);
  for (int64_t i = 0; i < k; ++i) {
    const int64_t j = i + static_cast<int64_t>(gen.below(static_cast<uint64_t>(n - i)));
    std::swap(order[i], order[j]);
    informed_[order[i]] = 1;
  }
}

void GoalTask::set_state(SwarmState state, cdouble goal, std::vector<char> informed) {
  if (static_cast<int64_t>(informed.size()) != num_agents())
    throw core::Error("GoalTask::set_state: " + std::to_string(informed.size()) +
                      " informed flags for " + std::to_string(num_agents()) + " agents");
  swarm_.set_state(std::move(state));
  goal_ = goal;
  initial_distance_ = std::abs(goal_ - centroid());
  informed_ = std::move(informed);
}

core::Tensor<cdouble> GoalTask::bearings() const {
  const SwarmState& s = swarm_.state();
  const int64_t n = s.size();
  core::Tensor<cdouble> b(core::Shape{n, 1});
  for (int64_t i = 0; i < n; ++i) {
    if (!informed_[i]) continue;
    const cdouble to_goal = goal_ - s.positions[i];
    const double d = std::abs(to_goal);
    b[i] = d > 0.0 ? std::polar(1.0, -s.thetas[i]) * (to_goal / d) : cdouble(0.0);
  }
  return b;
}

TaskObservation GoalTask::observe() const {
  const SwarmState& s = swarm_.state();
  if (mode_ == ObservationMode::kRaw)
    return raw_observation(s, graph::radius_graph(s.positions, config_.swarm.comm_radius),
                           swarm_.steps_taken(), bearings(), graph::RotationOrders({{1, 1}}));
  Observation o = sim::observe(s, config_.swarm, swarm_.steps_taken());
  TaskObservation obs = observation_skeleton(s, std::move(o.edges), o.step);
  const int64_t n = obs.num_agents;
  const core::Tensor<cdouble> b = bearings();
  obs.features = core::Tensor<cdouble>(core::Shape{n, 4});
  for (int64_t i = 0; i < n; ++i) {
    for (int64_t c = 0; c < 3; ++c) obs.features[4 * i + c] = o.features[3 * i + c];
    obs.features[4 * i + 3] = b[i];
  }
  obs.feature_orders = feature_orders();
  return obs;
}

std::vector<cdouble> GoalTask::expert_actions() const {
  const SwarmState& s = swarm_.state();
  const NominalActions a = nominal_(s);
  const cdouble to_goal = goal_ - centroid();
  const double d = std::abs(to_goal);
  const cdouble ghat = d > 0.0 ? to_goal / d : cdouble(0.0);
  const cdouble vbar = std::accumulate(s.velocities.begin(), s.velocities.end(), cdouble(0.0)) /
                       static_cast<double>(s.size());
  const cdouble drive = config_.drive_gain * (config_.speed * ghat - vbar);
  std::vector<cdouble> u(a.global.size());
  for (size_t i = 0; i < u.size(); ++i) u[i] = clip_norm(a.global[i] + drive, config_.swarm.u_max);
  return to_agent_frames(u, s.thetas);
}

void GoalTask::step(std::span<const cdouble> local_actions) {
  swarm_.step(actions_to_global(local_actions, swarm_.state(), config_.swarm.u_max, "GoalTask"));
}

double GoalTask::error() const {
  const SwarmState& s = swarm_.state();
  const cdouble to_goal = goal_ - centroid();
  const double d = std::abs(to_goal);
  const cdouble target = d > 0.0 ? config_.speed * to_goal / d : cdouble(0.0);
  double sum = 0.0;
  for (const cdouble& v : s.velocities) sum += std::norm(v - target);
  return sum / static_cast<double>(s.size());
}

std::map<std::string, double> GoalTask::episode_metrics() const {
  const double distance = std::abs(goal_ - centroid());
  return {{"velocity_variance", velocity_variance(swarm_.state().velocities)},
          {"progress", initial_distance_ > 0.0 ? 1.0 - distance / initial_distance_ : 0.0},
          {"goal_distance", distance}};
}

}  // namespace cvgnn::sim
