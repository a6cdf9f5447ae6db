// SwarmConfig: every parameter of the planar flocking environment (SPEC.md section 5), with the
// reference defaults. docs/sim.md explains each choice the paper leaves open.
#pragma once

#include <cstdint>

namespace cvgnn::sim {

// How reset() enforces the minimum pairwise distance.
enum class ResetRejection {
  // The reference: redraw the whole configuration until every condition holds. Its acceptance
  // rate falls like exp(-c * N^1.5), so it is practical up to N of a few hundred.
  kWholeConfiguration,
  // Redraw only the agent that lands too close to an earlier one (random sequential placement),
  // then redraw only the agents with too few neighbours until none is left; a different
  // distribution (not the reference), usable at any N.
  kPerAgent,
};

// Names used in summaries: "whole-configuration" or "per-agent".
const char* reset_rejection_name(ResetRejection rejection);

// Largest N for which the paper's reset (whole-configuration rejection in a disk of radius
// N^(1/4)) is the definition (SPEC.md section 7).
inline constexpr int64_t kPaperResetMaxAgents = 100;

struct SwarmConfig {
  int64_t num_agents = 100;           // N
  double dt = 0.01;                   // zero-order-hold step [s]
  double comm_radius = 1.0;           // R: edge j -> i iff |p_i - p_j| < R
  double interaction_distance = 1.0;  // D: the potential acts iff |p_i - p_j| < D
  double vmax = 3.0;                  // reset velocities U(-vmax, vmax) per axis, plus a bias
  double u_max = 100.0;               // actuator limit: accelerations are clipped to |u| <= u_max
  double sigma_frame = 0.1;           // body frames rotate by Normal(0, sigma_frame) rad per step
  // Relative distances below this are raised to it (direction kept) before 1/|r|^k terms, so
  // near-collisions give large but finite features and forces; such events are counted.
  double distance_floor = 0.01;

  // Reset distribution: positions uniform in a disk; reset_disk_radius <= 0 means N^(1/4).
  double reset_disk_radius = 0.0;
  double reset_degree_radius = 1.0;  // every agent needs reset_min_degree neighbours within this
  int64_t reset_min_degree = 2;
  double reset_min_distance = 0.1;  // and no pair closer than this
  ResetRejection reset_rejection = ResetRejection::kWholeConfiguration;
  int64_t max_reset_attempts = 1'000'000;  // whole configurations tried before reset() gives up

  // The reset SPEC.md section 7 prescribes for num_agents (what the cvgnn command uses): the
  // paper's (whole-configuration rejection, disk radius N^(1/4)) up to kPaperResetMaxAgents;
  // above, per-agent placement in a disk of radius sqrt(N / 10), the density of N = 100.
  void choose_reset_for_size();

  // The "tied" variant of a reduced-radius test (SPEC.md section 8, as gym-flock ties them to
  // its communication radius): the reset's degree check and the potential's range D follow R,
  // reset_degree_radius = interaction_distance = comm_radius. Off by default (both stay 1.0 for
  // every R: the "radius only" variant). Call it after setting comm_radius.
  void tie_reset_to_radius();

  // Throws core::Error naming the first invalid field.
  void validate() const;
  // The disk radius actually used by reset().
  double disk_radius() const;

  // Throws core::Error when reset() could not succeed, before it samples anything: the agents'
  // spacing disks cannot all fit in the reset disk, or whole-configuration rejection would
  // almost surely exhaust max_reset_attempts (docs/sim.md, "Refused resets").
  void check_reset_feasible() const;
  // Expected neighbours within comm_radius of an agent at the reset density, plus one.
  double expected_degree() const;
  // Working memory of one simulated swarm: state, observation, controller scratch and radius
  // graphs per agent, and the edge lists (indices, rotations, features) per expected edge.
  double memory_bytes() const;
};

}  // namespace cvgnn::sim
