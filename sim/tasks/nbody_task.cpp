#include "cvgnn/sim/tasks/nbody_task.h"

#include <cmath>
#include <numbers>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/frames.h"

namespace cvgnn::sim {

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw core::Error("NBodyConfig: " + what);
}

}  // namespace

void NBodyConfig::validate() const {
  require(num_agents >= 2 && num_agents <= 100000,
          "num_agents must be in [2, 100000], got " + std::to_string(num_agents));
  const auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  require(positive(disk_radius), "disk_radius must be finite and > 0");
  require(std::isfinite(speed) && speed >= 0.0, "speed must be finite and >= 0");
  require(std::isfinite(strength), "strength must be finite");
  require(positive(softening), "softening must be finite and > 0");
  require(positive(cutoff), "cutoff must be finite and > 0");
  require(positive(dt) && dt <= 1.0, "dt must be in (0, 1]");
  require(std::isfinite(sigma_frame) && sigma_frame >= 0.0, "sigma_frame must be finite and >= 0");
}

NBodyTask::NBodyTask(const NBodyConfig& config, ObservationMode mode)
    : config_(config), mode_(mode) {
  config_.validate();
}

graph::RotationOrders NBodyTask::feature_orders() const {
  if (mode_ == ObservationMode::kEngineered) return graph::RotationOrders::uniform(3, 1);
  return graph::RotationOrders({{1, 0}, {1, 1}, {1, 0}});
}

graph::RotationOrders NBodyTask::edge_attribute_orders() const {
  if (mode_ == ObservationMode::kEngineered) return {};
  return graph::RotationOrders({{2, 1}, {1, 0}});
}

double NBodyTask::envelope(double length) const {
  const double d = length / config_.cutoff;
  if (d >= 1.0) return 0.0;
  const double s = 1.0 - d * d;
  return s * s;
}

void NBodyTask::reset(uint64_t seed) {
  gen_ = core::Generator(seed);
  const int64_t n = config_.num_agents;
  state_ = SwarmState{};
  for (int64_t i = 0; i < n; ++i) {
    // Uniform in the disk: radius sqrt(U) R.
    state_.positions.push_back(std::polar(config_.disk_radius * std::sqrt(gen_.uniform()),
                                          gen_.uniform(-std::numbers::pi, std::numbers::pi)));
    state_.velocities.emplace_back(gen_.normal(0.0, config_.speed),
                                   gen_.normal(0.0, config_.speed));
    state_.thetas.push_back(wrap_angle(gen_.uniform(-std::numbers::pi, std::numbers::pi)));
  }
  // Half the charges +1, half -1, in random order.
  charges_.assign(static_cast<size_t>(n), -1.0);
  for (int64_t i = 0; i < n / 2; ++i) charges_[i] = 1.0;
  for (int64_t i = n - 1; i > 0; --i)
    std::swap(charges_[i], charges_[gen_.below(static_cast<uint64_t>(i + 1))]);
  steps_ = 0;
}

void NBodyTask::set_state(SwarmState state, std::vector<double> charges) {
  const size_t n = static_cast<size_t>(config_.num_agents);
  if (state.positions.size() != n || state.velocities.size() != n || state.thetas.size() != n ||
      charges.size() != n)
    throw core::Error("NBodyTask::set_state: sizes do not match " + std::to_string(n) +
                      " particles");
  state_ = std::move(state);
  charges_ = std::move(charges);
  steps_ = 0;
}

std::vector<cdouble> NBodyTask::accelerations() const {
  const graph::EdgeList edges = graph::radius_graph(state_.positions, config_.cutoff);
  std::vector<cdouble> a(state_.positions.size());
  const double eps2 = config_.softening * config_.softening;
  for (int64_t k = 0; k < edges.size(); ++k) {
    const int64_t i = edges.dst[k], j = edges.src[k];
    const cdouble r = state_.positions[i] - state_.positions[j];
    const double l2 = std::norm(r), s = l2 + eps2;
    a[i] += (charges_[j] * envelope(std::sqrt(l2)) / (s * std::sqrt(s))) * r;
  }
  for (size_t i = 0; i < a.size(); ++i) a[i] *= config_.strength * charges_[i];
  return a;
}

TaskObservation NBodyTask::observe() const {
  graph::EdgeList edges = graph::radius_graph(state_.positions, config_.cutoff);
  const int64_t n = config_.num_agents, e = edges.size();
  if (mode_ == ObservationMode::kRaw) {
    core::Tensor<cdouble> q(core::Shape{n, 1}), qj(core::Shape{e, 1});
    for (int64_t i = 0; i < n; ++i) q[i] = charges_[i];
    for (int64_t k = 0; k < e; ++k) qj[k] = charges_[edges.src[k]];
    return raw_observation(state_, std::move(edges), steps_, q, graph::RotationOrders({{1, 0}}), qj,
                           graph::RotationOrders({{1, 0}}));
  }
  TaskObservation obs = observation_skeleton(state_, std::move(edges), steps_);
  obs.features = core::Tensor<cdouble>(core::Shape{n, 3});
  const std::vector<cdouble> v = to_agent_frames(state_.velocities, state_.thetas);
  const double eps2 = config_.softening * config_.softening;
  for (int64_t i = 0; i < n; ++i) obs.features[3 * i] = v[i];
  for (int64_t k = 0; k < e; ++k) {
    const int64_t i = obs.edges.dst[k], j = obs.edges.src[k];
    const cdouble t =
        std::polar(1.0, -state_.thetas[i]) * (state_.positions[i] - state_.positions[j]);
    const double s = std::norm(t) + eps2;
    const double w = charges_[i] * charges_[j] * envelope(std::abs(t));
    obs.features[3 * i + 1] += (w / s) * t;
    obs.features[3 * i + 2] += (w / (s * s)) * t;
  }
  obs.feature_orders = feature_orders();
  return obs;
}

std::vector<cdouble> NBodyTask::expert_actions() const {
  return to_agent_frames(accelerations(), state_.thetas);
}

void NBodyTask::step(std::span<const cdouble> local_actions) {
  if (state_.positions.empty()) throw core::Error("NBodyTask::step: call reset() first");
  if (static_cast<int64_t>(local_actions.size()) != config_.num_agents)
    throw core::Error("NBodyTask::step: " + std::to_string(local_actions.size()) +
                      " predictions for " + std::to_string(config_.num_agents) + " particles");
  integrate_agents(state_, accelerations(), config_.dt, config_.sigma_frame, gen_, steps_,
                   "NBodyTask");
  ++steps_;
}

double NBodyTask::error() const {
  const std::vector<cdouble> a = accelerations();
  double sum = 0.0;
  for (const cdouble& x : a) sum += std::norm(x);
  return a.empty() ? 0.0 : sum / static_cast<double>(a.size());
}

}  // namespace cvgnn::sim
