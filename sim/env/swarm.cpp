#include "cvgnn/sim/env/swarm.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/env/frames.h"

namespace cvgnn::sim {
namespace {

// Agents per parallel block of Swarm::step (core::parallel_for): a block validates and then moves
// only its own agents, so the step is the same at any thread count, and the lowest-numbered
// block's error (the lowest bad agent's) is the one reported.
constexpr int64_t kStepGrain = 8192;

bool finite(cdouble z) {
  return std::isfinite(z.real()) && std::isfinite(z.imag());
}

// Points inserted so far, bucketed in a grid over [-a, a]^2 with cells no smaller than the
// minimum distance, so "is p closer than d to an inserted point" reads nine cells.
class ProximityGrid {
 public:
  ProximityGrid(double half_width, double min_distance, int64_t capacity)
      : half_width_(half_width), min_distance2_(min_distance * min_distance), next_(capacity) {
    // A hair of margin keeps rounding in the cell coordinate from splitting a close pair across
    // two cells; the cap keeps the grid O(N) however small the distance.
    const double cells_fit = 2.0 * half_width / (min_distance * (1.0 + 1e-9));
    const double cap = std::ceil(2.0 * std::sqrt(static_cast<double>(capacity))) + 1.0;
    cells_ = static_cast<int64_t>(std::clamp(std::floor(cells_fit), 1.0, cap));
    cell_size_ = 2.0 * half_width / static_cast<double>(cells_);
    head_.assign(cells_ * cells_, -1);
  }

  void clear() {
    std::fill(head_.begin(), head_.end(), -1);
    points_.clear();
  }

  bool too_close(cdouble p) const {
    const int64_t cx = coord(p.real()), cy = coord(p.imag());
    for (int64_t y = std::max<int64_t>(cy - 1, 0); y <= std::min(cy + 1, cells_ - 1); ++y)
      for (int64_t x = std::max<int64_t>(cx - 1, 0); x <= std::min(cx + 1, cells_ - 1); ++x)
        for (int64_t k = head_[y * cells_ + x]; k >= 0; k = next_[k])
          if (std::norm(p - points_[k]) < min_distance2_) return true;
    return false;
  }

  void insert(cdouble p) {
    const int64_t k = static_cast<int64_t>(points_.size());
    const int64_t cell = coord(p.imag()) * cells_ + coord(p.real());
    points_.push_back(p);
    next_[k] = head_[cell];
    head_[cell] = k;
  }

 private:
  int64_t coord(double x) const {
    double q = std::floor((x + half_width_) / cell_size_);
    return static_cast<int64_t>(std::clamp(q, 0.0, static_cast<double>(cells_ - 1)));
  }

  double half_width_, min_distance2_, cell_size_ = 1.0;
  int64_t cells_ = 1;
  std::vector<int64_t> head_, next_;
  std::vector<cdouble> points_;
};

// Agents with fewer than min_degree neighbours within `radius` (none when min_degree <= 0).
std::vector<int64_t> under_connected(const std::vector<cdouble>& positions, double radius,
                                     int64_t min_degree) {
  std::vector<int64_t> lonely;
  if (min_degree <= 0) return lonely;
  thread_local graph::EdgeList edges;
  thread_local std::vector<int64_t> degree;
  graph::radius_graph(positions, radius, edges);
  degree.assign(positions.size(), 0);
  for (int64_t d : edges.dst) ++degree[d];
  for (size_t i = 0; i < degree.size(); ++i)
    if (degree[i] < min_degree) lonely.push_back(static_cast<int64_t>(i));
  return lonely;
}

}  // namespace

Swarm::Swarm(const SwarmConfig& config) : config_(config) {
  config_.validate();
}

void Swarm::reset(uint64_t seed) {
  constexpr double two_pi = 2.0 * std::numbers::pi;
  const SwarmConfig& c = config_;
  const int64_t n = c.num_agents;
  // A reset that cannot succeed fails here, not after max_reset_attempts draws.
  c.check_reset_feasible();
  gen_ = core::Generator(seed);
  seed_ = seed;
  steps_ = 0;
  // rho = sqrt(U(0, a^2)) is uniform over the disk; for the default a = N^(1/4), a^2 = sqrt(N)
  // exactly as the reference writes it.
  const double a = c.disk_radius();
  const double a2 = c.reset_disk_radius > 0.0 ? a * a : std::sqrt(static_cast<double>(n));
  auto draw_position = [&] {
    double rho = std::sqrt(gen_.uniform(0.0, a2));
    double angle = gen_.uniform(0.0, two_pi);
    return std::polar(rho, angle);
  };

  const bool check_distance = c.reset_min_distance > 0.0;
  ProximityGrid grid(a, check_distance ? c.reset_min_distance : a, n);
  std::vector<cdouble> positions(n);
  // Draws a position for agent i at least reset_min_distance from the grid's points.
  auto place = [&](int64_t i) {
    int64_t tries = 0;
    do {
      if (++tries > c.max_reset_attempts)
        throw core::Error("Swarm::reset: could not place agent " + std::to_string(i) +
                          " at distance >= " + std::to_string(c.reset_min_distance) +
                          " from the others (the disk is too crowded)");
      positions[i] = draw_position();
    } while (check_distance && grid.too_close(positions[i]));
    if (check_distance) grid.insert(positions[i]);
  };

  bool accepted = false;
  if (c.reset_rejection == ResetRejection::kWholeConfiguration) {
    for (reset_attempts_ = 1; reset_attempts_ <= c.max_reset_attempts; ++reset_attempts_) {
      grid.clear();
      bool spaced = true;
      // Only positions decide acceptance, so a configuration is abandoned at its first close
      // pair; velocities and frames are drawn once, after acceptance (same distribution).
      for (int64_t i = 0; i < n && spaced; ++i) {
        positions[i] = draw_position();
        spaced = !(check_distance && grid.too_close(positions[i]));
        if (check_distance) grid.insert(positions[i]);
      }
      if (spaced && under_connected(positions, c.reset_degree_radius, c.reset_min_degree).empty()) {
        accepted = true;
        break;
      }
    }
  } else {
    // Place agents one by one, then repair: redraw every under-connected agent (away from the
    // others) and check again, until no agent lacks neighbours. Each round counts as an attempt.
    grid.clear();
    for (int64_t i = 0; i < n; ++i) place(i);
    for (reset_attempts_ = 1; reset_attempts_ <= c.max_reset_attempts; ++reset_attempts_) {
      const std::vector<int64_t> lonely =
          under_connected(positions, c.reset_degree_radius, c.reset_min_degree);
      if (lonely.empty()) {
        accepted = true;
        break;
      }
      std::vector<bool> redraw(n, false);
      for (int64_t i : lonely) redraw[i] = true;
      grid.clear();
      for (int64_t i = 0; i < n; ++i)
        if (!redraw[i] && check_distance) grid.insert(positions[i]);
      for (int64_t i : lonely) place(i);
    }
  }
  if (!accepted) {
    reset_attempts_ = c.max_reset_attempts;
    std::ostringstream msg;
    msg << "Swarm::reset: no configuration of " << n << " agents in a disk of radius " << a
        << " with min degree " << c.reset_min_degree << " at radius " << c.reset_degree_radius
        << " and min distance " << c.reset_min_distance << " after " << c.max_reset_attempts
        << " attempts (seed " << seed << ")";
    if (c.reset_rejection == ResetRejection::kWholeConfiguration)
      msg << "; whole-configuration rejection is hopeless for large N: use "
             "ResetRejection::kPerAgent or a smaller reset_min_distance";
    throw core::Error(msg.str());
  }

  state_.positions = std::move(positions);
  state_.velocities.assign(n, {});
  state_.thetas.assign(n, 0.0);
  const double bias_x = gen_.uniform(-c.vmax, c.vmax), bias_y = gen_.uniform(-c.vmax, c.vmax);
  for (int64_t i = 0; i < n; ++i) {
    double vx = gen_.uniform(-c.vmax, c.vmax) + bias_x;
    double vy = gen_.uniform(-c.vmax, c.vmax) + bias_y;
    state_.velocities[i] = {vx, vy};
    if (!finite(state_.velocities[i])) {
      std::ostringstream msg;
      msg << "Swarm::reset: vmax = " << c.vmax << " is too large: the reset velocity of agent " << i
          << " is not finite (seed " << seed << ")";
      throw core::Error(msg.str());
    }
  }
  for (int64_t i = 0; i < n; ++i) state_.thetas[i] = wrap_angle(gen_.uniform(0.0, two_pi));
}

void Swarm::step(std::span<const cdouble> accelerations) {
  const int64_t n = state_.size();
  if (n == 0) throw core::Error("Swarm::step: call reset() or set_state() first");
  if (static_cast<int64_t>(accelerations.size()) != n)
    throw core::Error("Swarm::step: " + std::to_string(accelerations.size()) +
                      " accelerations for " + std::to_string(n) + " agents");
  const double dt = config_.dt, half_dt2 = 0.5 * dt * dt;
  auto next_position = [&](int64_t i, cdouble u) {
    return state_.positions[i] + state_.velocities[i] * dt + half_dt2 * u;
  };
  // Validate everything first so a rejected step leaves the state untouched.
  core::parallel_for(n, kStepGrain, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const cdouble u = accelerations[i];
      const cdouble p = next_position(i, u);
      const cdouble v = state_.velocities[i] + u * dt;
      if (!finite(u) || !finite(p) || !finite(v)) {
        std::ostringstream msg;
        msg << "Swarm::step: at step " << steps_ << " agent " << i << " has acceleration " << u
            << (finite(u) ? " that drives its state to infinity"
                          : ", which is not finite (accelerations must be finite)");
        throw core::Error(msg.str());
      }
    }
  });
  core::parallel_for(n, kStepGrain, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const cdouble u = accelerations[i];
      state_.positions[i] = next_position(i, u);
      state_.velocities[i] += u * dt;
    }
  });
  // One generator stream, drawn in agent order: parallel draws would need a stream per agent
  // and change every noisy run's frames (N normals are a small part of a step in any case).
  if (config_.sigma_frame > 0.0)
    for (double& theta : state_.thetas)
      theta = wrap_angle(theta + config_.sigma_frame * gen_.normal());
  ++steps_;
}

void Swarm::set_state(SwarmState state) {
  const int64_t n = config_.num_agents;
  if (state.size() != n || static_cast<int64_t>(state.velocities.size()) != n ||
      static_cast<int64_t>(state.thetas.size()) != n)
    throw core::Error("Swarm::set_state: sizes " + std::to_string(state.positions.size()) + ", " +
                      std::to_string(state.velocities.size()) + ", " +
                      std::to_string(state.thetas.size()) + " for " + std::to_string(n) +
                      " agents");
  for (int64_t i = 0; i < n; ++i)
    if (!finite(state.positions[i]) || !finite(state.velocities[i]) ||
        !std::isfinite(state.thetas[i]))
      throw core::Error("Swarm::set_state: agent " + std::to_string(i) + " is not finite");
  for (double& theta : state.thetas) theta = wrap_angle(theta);
  state_ = std::move(state);
  steps_ = 0;
}

}  // namespace cvgnn::sim
