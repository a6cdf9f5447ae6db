#include "cvgnn/sim/env/swarm_config.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {
namespace {

void require(bool ok, const char* field, double value, const char* rule) {
  if (ok) return;
  std::ostringstream msg;
  msg << "SwarmConfig: " << field << " = " << value << " is invalid (" << rule << ")";
  throw core::Error(msg.str());
}

bool positive_finite(double x) {
  return x > 0.0 && std::isfinite(x);
}

}  // namespace

void SwarmConfig::validate() const {
  require(num_agents >= 1, "num_agents", static_cast<double>(num_agents), "need >= 1");
  require(positive_finite(dt), "dt", dt, "need positive and finite");
  require(positive_finite(comm_radius), "comm_radius", comm_radius, "need positive and finite");
  require(interaction_distance >= 0.0 && std::isfinite(interaction_distance),
          "interaction_distance", interaction_distance, "need >= 0 and finite");
  require(vmax >= 0.0 && std::isfinite(vmax), "vmax", vmax, "need >= 0 and finite");
  require(u_max > 0.0, "u_max", u_max, "need > 0; +inf disables the clip");
  require(sigma_frame >= 0.0 && std::isfinite(sigma_frame), "sigma_frame", sigma_frame,
          "need >= 0 and finite");
  require(positive_finite(distance_floor) && distance_floor < comm_radius, "distance_floor",
          distance_floor, "need positive and below comm_radius");
  require(reset_disk_radius <= 0.0 || std::isfinite(reset_disk_radius), "reset_disk_radius",
          reset_disk_radius, "need finite; <= 0 selects N^(1/4)");
  require(positive_finite(reset_degree_radius), "reset_degree_radius", reset_degree_radius,
          "need positive and finite");
  require(reset_min_degree >= 0 && reset_min_degree < num_agents, "reset_min_degree",
          static_cast<double>(reset_min_degree), "need 0 <= reset_min_degree < num_agents");
  require(reset_min_distance >= 0.0 && std::isfinite(reset_min_distance) &&
              (reset_min_degree == 0 || reset_min_distance < reset_degree_radius),
          "reset_min_distance", reset_min_distance,
          "need >= 0, and below reset_degree_radius when a minimum degree is required");
  require(max_reset_attempts >= 1, "max_reset_attempts", static_cast<double>(max_reset_attempts),
          "need >= 1");
}

const char* reset_rejection_name(ResetRejection rejection) {
  return rejection == ResetRejection::kPerAgent ? "per-agent" : "whole-configuration";
}

void SwarmConfig::choose_reset_for_size() {
  if (num_agents <= kPaperResetMaxAgents) {
    reset_rejection = ResetRejection::kWholeConfiguration;
    reset_disk_radius = 0.0;  // N^(1/4)
  } else {
    reset_rejection = ResetRejection::kPerAgent;
    reset_disk_radius = std::sqrt(static_cast<double>(num_agents) / 10.0);
  }
}

void SwarmConfig::tie_reset_to_radius() {
  reset_degree_radius = comm_radius;
  interaction_distance = comm_radius;
}

void SwarmConfig::check_reset_feasible() const {
  const double n = static_cast<double>(num_agents);
  const double a = disk_radius(), d = reset_min_distance;
  if (d <= 0.0 || num_agents < 2) return;
  std::ostringstream msg;
  msg << "SwarmConfig: the " << reset_rejection_name(reset_rejection) << " reset cannot place "
      << num_agents << " agents in a disk of radius " << a << " with no two closer than " << d;
  // Agents at least d apart have disjoint disks of radius d / 2, all inside the disk of radius
  // a + d / 2. Random sequential placement jams when they cover about 0.547 of it; from half on
  // each placement needs ever more redraws.
  const double coverage = n * (0.5 * d) * (0.5 * d) / ((a + 0.5 * d) * (a + 0.5 * d));
  if (coverage > 0.5) {
    msg << ": their spacing disks would cover " << coverage
        << " of the disk, beyond the jamming limit 0.547 of random placement (and half of it "
           "is already slow); use a larger reset_disk_radius (SwarmConfig::choose_reset_for_size "
           "picks sqrt(N / 10) above "
        << kPaperResetMaxAgents << " agents) or fewer agents";
    throw core::Error(msg.str());
  }
  if (reset_rejection != ResetRejection::kWholeConfiguration) return;
  // Two uniform points in the disk are closer than d << a with probability (d / a)^2, so a
  // configuration holds about lambda = C(N, 2) (d / a)^2 close pairs, nearly Poisson: it is
  // accepted with probability about exp(-lambda) (the degree condition only lowers it).
  // Refused when even exp(-lambda / 2), a factor 2 of margin in the exponent for what the
  // Poisson estimate misses, gives all max_reset_attempts together a chance below 1e-6.
  const double lambda = 0.5 * n * (n - 1.0) * (d / a) * (d / a);
  const double log_success = std::log(static_cast<double>(max_reset_attempts)) - 0.5 * lambda;
  if (log_success < std::log(1e-6)) {
    msg << ": a configuration has about " << lambda << " pairs closer than " << d
        << ", so whole-configuration rejection would accept about one in exp(" << lambda
        << ") and max_reset_attempts = " << max_reset_attempts
        << " cannot get there; use ResetRejection::kPerAgent (per_agent in Python) in a disk of "
           "radius sqrt(N / 10), what SwarmConfig::choose_reset_for_size picks above "
        << kPaperResetMaxAgents << " agents";
    throw core::Error(msg.str());
  }
}

double SwarmConfig::expected_degree() const {
  const double n = static_cast<double>(num_agents);
  const double a = disk_radius();
  const double area_ratio = (comm_radius * comm_radius) / (a * a);
  return std::min(n - 1.0, n * area_ratio) + 1.0;
}

double SwarmConfig::memory_bytes() const {
  const double n = static_cast<double>(num_agents);
  return n * 1024.0 + n * expected_degree() * 192.0;
}

double SwarmConfig::disk_radius() const {
  return reset_disk_radius > 0.0 ? reset_disk_radius
                                 : std::pow(static_cast<double>(num_agents), 0.25);
}

}  // namespace cvgnn::sim
