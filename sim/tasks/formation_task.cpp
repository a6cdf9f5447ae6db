#include "cvgnn/sim/tasks/formation_task.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "cvgnn/core/error.h"
#include "cvgnn/sim/env/frames.h"
#include "cvgnn/sim/env/nominal_controller.h"

namespace cvgnn::sim {

namespace {

void require(bool ok, const std::string& what) {
  if (!ok) throw core::Error("FormationConfig: " + what);
}

// The n points of a triangular lattice of spacing a nearest to the origin (ties by angle).
std::vector<cdouble> lattice_patch(int64_t n, double a) {
  const int64_t m = static_cast<int64_t>(std::ceil(std::sqrt(static_cast<double>(n)))) + 2;
  std::vector<cdouble> points;
  for (int64_t i = -m; i <= m; ++i)
    for (int64_t j = -m; j <= m; ++j)
      points.emplace_back(a * (static_cast<double>(i) + 0.5 * static_cast<double>(j)),
                          a * std::sqrt(3.0) / 2.0 * static_cast<double>(j));
  std::sort(points.begin(), points.end(), [](cdouble p, cdouble q) {
    const double np = std::round(std::norm(p) * 1e9), nq = std::round(std::norm(q) * 1e9);
    if (np != nq) return np < nq;
    return std::arg(p) < std::arg(q);
  });
  points.resize(static_cast<size_t>(n));
  return points;
}

}  // namespace

void FormationConfig::validate() const {
  require(num_agents >= 3 && num_agents <= 100000,
          "num_agents must be in [3, 100000], got " + std::to_string(num_agents));
  const auto positive = [](double x) { return std::isfinite(x) && x > 0.0; };
  const auto nonneg = [](double x) { return std::isfinite(x) && x >= 0.0; };
  require(positive(spacing), "spacing must be finite and > 0");
  require(nonneg(shape_jitter) && shape_jitter < 0.25 * spacing,
          "shape_jitter must be in [0, spacing / 4)");
  require(nonneg(reset_noise), "reset_noise must be finite and >= 0");
  require(nonneg(reset_speed), "reset_speed must be finite and >= 0");
  require(nonneg(gain), "gain must be finite and >= 0");
  require(nonneg(damping), "damping must be finite and >= 0");
  require(u_max > 0.0 && !std::isnan(u_max), "u_max must be > 0");
  require(positive(dt) && dt <= 1.0, "dt must be in (0, 1]");
  require(nonneg(sigma_frame), "sigma_frame must be finite and >= 0");
  require(positive(tolerance), "tolerance must be finite and > 0");
}

FormationTask::FormationTask(const FormationConfig& config, ObservationMode mode)
    : config_(config), mode_(mode) {
  config_.validate();
  lattice_ = lattice_patch(config_.num_agents, config_.spacing);
  // Lattice neighbours: pairs one spacing apart (both directions, sorted by (dst, src)).
  const int64_t n = config_.num_agents;
  for (int64_t i = 0; i < n; ++i)
    for (int64_t j = 0; j < n; ++j)
      if (i != j && std::abs(lattice_[i] - lattice_[j]) < 1.01 * config_.spacing) {
        edges_.src.push_back(j);
        edges_.dst.push_back(i);
      }
  distances_.assign(edges_.src.size(), config_.spacing);
}

graph::RotationOrders FormationTask::feature_orders() const {
  if (mode_ == ObservationMode::kEngineered) return graph::RotationOrders::uniform(3, 1);
  return graph::RotationOrders({{1, 0}, {1, 1}});
}

graph::RotationOrders FormationTask::edge_attribute_orders() const {
  if (mode_ == ObservationMode::kEngineered) return {};
  return graph::RotationOrders({{2, 1}, {1, 0}});
}

void FormationTask::reset(uint64_t seed) {
  gen_ = core::Generator(seed);
  const int64_t n = config_.num_agents;
  std::vector<cdouble> target(lattice_);
  for (cdouble& q : target)
    q += cdouble(gen_.uniform(-config_.shape_jitter, config_.shape_jitter),
                 gen_.uniform(-config_.shape_jitter, config_.shape_jitter));
  for (int64_t k = 0; k < edges_.size(); ++k)
    distances_[k] = std::abs(target[edges_.dst[k]] - target[edges_.src[k]]);
  state_ = SwarmState{};
  for (int64_t i = 0; i < n; ++i) {
    state_.positions.push_back(target[i] + cdouble(gen_.normal(0.0, config_.reset_noise),
                                                   gen_.normal(0.0, config_.reset_noise)));
    state_.velocities.emplace_back(gen_.normal(0.0, config_.reset_speed),
                                   gen_.normal(0.0, config_.reset_speed));
    state_.thetas.push_back(wrap_angle(gen_.uniform(-std::numbers::pi, std::numbers::pi)));
  }
  steps_ = 0;
}

void FormationTask::set_state(SwarmState state, std::vector<double> distances) {
  const size_t n = static_cast<size_t>(config_.num_agents);
  if (state.positions.size() != n || state.velocities.size() != n || state.thetas.size() != n ||
      distances.size() != edges_.src.size())
    throw core::Error("FormationTask::set_state: sizes do not match " + std::to_string(n) +
                      " agents and " + std::to_string(edges_.size()) + " target edges");
  state_ = std::move(state);
  distances_ = std::move(distances);
  steps_ = 0;
}

TaskObservation FormationTask::observe() const {
  const int64_t n = config_.num_agents, e = edges_.size();
  if (mode_ == ObservationMode::kRaw) {
    core::Tensor<cdouble> d(core::Shape{e, 1});
    for (int64_t k = 0; k < e; ++k) d[k] = distances_[k];
    return raw_observation(state_, edges_, steps_, {}, {}, d, graph::RotationOrders({{1, 0}}));
  }
  TaskObservation obs = observation_skeleton(state_, edges_, steps_);
  obs.features = core::Tensor<cdouble>(core::Shape{n, 3});
  const std::vector<cdouble> v = to_agent_frames(state_.velocities, state_.thetas);
  for (int64_t i = 0; i < n; ++i) obs.features[3 * i] = v[i];
  for (int64_t k = 0; k < e; ++k) {
    const int64_t i = edges_.dst[k], j = edges_.src[k];
    const cdouble t =
        std::polar(1.0, -state_.thetas[i]) * (state_.positions[i] - state_.positions[j]);
    const double err = std::norm(t) - distances_[k] * distances_[k];
    obs.features[3 * i + 1] += err * t;
    obs.features[3 * i + 2] += t;
  }
  obs.feature_orders = feature_orders();
  return obs;
}

std::vector<cdouble> FormationTask::expert_actions() const {
  const int64_t n = config_.num_agents;
  std::vector<cdouble> u(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) u[i] = -config_.damping * state_.velocities[i];
  for (int64_t k = 0; k < edges_.size(); ++k) {
    const int64_t i = edges_.dst[k], j = edges_.src[k];
    const cdouble r = state_.positions[i] - state_.positions[j];
    u[i] -= config_.gain * (std::norm(r) - distances_[k] * distances_[k]) * r;
  }
  for (cdouble& a : u) a = clip_norm(a, config_.u_max);
  return to_agent_frames(u, state_.thetas);
}

void FormationTask::step(std::span<const cdouble> local_actions) {
  if (state_.positions.empty()) throw core::Error("FormationTask::step: call reset() first");
  const std::vector<cdouble> u =
      actions_to_global(local_actions, state_, config_.u_max, "FormationTask");
  integrate_agents(state_, u, config_.dt, config_.sigma_frame, gen_, steps_, "FormationTask");
  ++steps_;
}

double FormationTask::error() const {
  double sum = 0.0;
  int64_t pairs = 0;
  for (int64_t k = 0; k < edges_.size(); ++k) {
    if (edges_.src[k] > edges_.dst[k]) continue;  // each undirected edge once
    const double gap =
        std::abs(state_.positions[edges_.dst[k]] - state_.positions[edges_.src[k]]) - distances_[k];
    sum += gap * gap;
    ++pairs;
  }
  return pairs > 0 ? sum / static_cast<double>(pairs) : 0.0;
}

std::map<std::string, double> FormationTask::episode_metrics() const {
  double worst = 0.0;
  for (int64_t k = 0; k < edges_.size(); ++k)
    worst = std::max(worst, std::abs(std::abs(state_.positions[edges_.dst[k]] -
                                              state_.positions[edges_.src[k]]) -
                                     distances_[k]));
  return {{"max_edge_error", worst}, {"success", worst < config_.tolerance ? 1.0 : 0.0}};
}

}  // namespace cvgnn::sim
