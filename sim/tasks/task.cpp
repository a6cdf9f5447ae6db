#include "cvgnn/sim/tasks/task.h"

#include <cmath>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/observation.h"

namespace cvgnn::sim {

const char* observation_mode_name(ObservationMode mode) {
  return mode == ObservationMode::kRaw ? "raw" : "engineered";
}

ObservationMode parse_observation_mode(const std::string& text) {
  if (text == "engineered") return ObservationMode::kEngineered;
  if (text == "raw") return ObservationMode::kRaw;
  throw core::Error("unknown observation mode \"" + text + "\" (engineered or raw)");
}

graph::Graph observation_graph(const TaskObservation& observation, graph::Graph::FrameParts parts) {
  graph::Graph g = graph::Graph::from_orientations(observation.num_agents, observation.edges,
                                                   observation.thetas, parts);
  if (observation.edge_attribute_orders.dim() == 0) return g;
  return g.with_edge_attributes(observation.edge_attributes, observation.edge_attribute_orders);
}

core::Tensor<double> real_features(const core::Tensor<cdouble>& features) {
  const int64_t n = features.shape()[0], f = features.shape()[1];
  core::Tensor<double> out(core::Shape{n, 2 * f});
  for (int64_t q = 0; q < n * f; ++q) {
    out[2 * q] = features[q].real();
    out[2 * q + 1] = features[q].imag();
  }
  return out;
}

double prediction_error(std::span<const cdouble> actions, std::span<const cdouble> expert) {
  if (actions.size() != expert.size())
    throw core::Error("prediction_error: " + std::to_string(actions.size()) + " actions for " +
                      std::to_string(expert.size()) + " agents");
  if (actions.empty()) return 0.0;
  double sum = 0.0;
  for (size_t i = 0; i < actions.size(); ++i) sum += std::norm(actions[i] - expert[i]);
  return sum / static_cast<double>(actions.size());
}

TaskObservation observation_skeleton(const SwarmState& state, graph::EdgeList edges, int64_t step) {
  TaskObservation obs;
  obs.step = step;
  obs.num_agents = state.size();
  obs.edges = std::move(edges);
  obs.thetas = state.thetas;
  obs.edge_attributes = core::Tensor<cdouble>(core::Shape{obs.edges.size(), 0});
  return obs;
}

TaskObservation raw_observation(const SwarmState& state, graph::EdgeList edges, int64_t step,
                                const core::Tensor<cdouble>& node_extra,
                                const graph::RotationOrders& node_extra_orders,
                                const core::Tensor<cdouble>& edge_extra,
                                const graph::RotationOrders& edge_extra_orders) {
  TaskObservation obs = observation_skeleton(state, std::move(edges), step);
  const LocalMeasurements m = measure(state, obs.edges);
  const int64_t n = obs.num_agents, e = obs.edges.size();
  const int64_t x = node_extra_orders.dim(), y = edge_extra_orders.dim();
  if ((x > 0 && (node_extra.shape() != core::Shape{n, x})) ||
      (y > 0 && (edge_extra.shape() != core::Shape{e, y})))
    throw core::Error("raw_observation: the extra channels do not match their orders");
  const int64_t f = 2 + x, d = 2 + y;
  obs.features = core::Tensor<cdouble>(core::Shape{n, f});
  for (int64_t i = 0; i < n; ++i) {
    obs.features[i * f] = 1.0;
    obs.features[i * f + 1] = m.own_velocity[i];
    for (int64_t c = 0; c < x; ++c) obs.features[i * f + 2 + c] = node_extra[i * x + c];
  }
  std::vector<graph::OrderBlock> nodes = {{1, 0}, {1, 1}};
  for (const graph::OrderSlice& s : node_extra_orders.slices())
    nodes.push_back({s.end - s.begin, s.order});
  obs.feature_orders = graph::RotationOrders(std::move(nodes));
  obs.edge_attributes = core::Tensor<cdouble>(core::Shape{e, d});
  for (int64_t k = 0; k < e; ++k) {
    obs.edge_attributes[k * d] = m.relative_position[k];
    obs.edge_attributes[k * d + 1] = m.rot[k] * m.neighbour_velocity[k];
    for (int64_t c = 0; c < y; ++c) obs.edge_attributes[k * d + 2 + c] = edge_extra[k * y + c];
  }
  std::vector<graph::OrderBlock> attrs = {{2, 1}};
  for (const graph::OrderSlice& s : edge_extra_orders.slices())
    attrs.push_back({s.end - s.begin, s.order});
  obs.edge_attribute_orders = graph::RotationOrders(std::move(attrs));
  return obs;
}

void integrate_agents(SwarmState& state, std::span<const cdouble> accelerations, double dt,
                      double sigma_frame, core::Generator& gen, int64_t step, const char* task) {
  const int64_t n = state.size();
  if (static_cast<int64_t>(accelerations.size()) != n)
    throw core::Error(std::string(task) + ": " + std::to_string(accelerations.size()) +
                      " accelerations for " + std::to_string(n) + " agents");
  const double half_dt2 = 0.5 * dt * dt;
  for (int64_t i = 0; i < n; ++i) {
    const cdouble u = accelerations[i];
    const cdouble p = state.positions[i] + state.velocities[i] * dt + half_dt2 * u;
    const cdouble v = state.velocities[i] + u * dt;
    if (!std::isfinite(p.real()) || !std::isfinite(p.imag()) || !std::isfinite(v.real()) ||
        !std::isfinite(v.imag()))
      throw core::Error(std::string(task) + ": at step " + std::to_string(step) + " agent " +
                        std::to_string(i) + " has acceleration (" + std::to_string(u.real()) +
                        ", " + std::to_string(u.imag()) +
                        "): not finite, or driving its state to infinity");
  }
  for (int64_t i = 0; i < n; ++i) {
    const cdouble u = accelerations[i];
    state.positions[i] += state.velocities[i] * dt + half_dt2 * u;
    state.velocities[i] += u * dt;
  }
  if (sigma_frame > 0.0)
    for (double& theta : state.thetas) theta = wrap_angle(theta + sigma_frame * gen.normal());
}

std::vector<cdouble> actions_to_global(std::span<const cdouble> local, const SwarmState& state,
                                       double u_max, const char* task) {
  const int64_t n = state.size();
  if (static_cast<int64_t>(local.size()) != n)
    throw core::Error(std::string(task) + ": " + std::to_string(local.size()) + " actions for " +
                      std::to_string(n) + " agents");
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(local[i].real()) || !std::isfinite(local[i].imag()))
      throw core::Error(std::string(task) + ": the action of agent " + std::to_string(i) +
                        " is not finite");
  std::vector<cdouble> global = to_global_frame(local, state.thetas);
  for (cdouble& u : global) u = clip_norm(u, u_max);
  return global;
}

}  // namespace cvgnn::sim
