// Body frames (SPEC.md section 1): agent i's frame is rotated by theta_i in the global frame, so a
// global vector w reads w^(i) = exp(-i*theta_i) * w in agent i's coordinates.
#pragma once

#include <complex>
#include <numbers>
#include <span>
#include <vector>

namespace cvgnn::sim {

using cdouble = std::complex<double>;

namespace detail {
double wrap_angle_far(double angle);
}

// The angle in (-pi, pi] congruent to `angle` (finite input). Inline for the common case of a
// sum or difference of two wrapped angles: a -+ 2*pi is exact for |a| in [pi, 4*pi] (Sterbenz),
// so the fast paths agree bit for bit with the remainder-based general case.
inline double wrap_angle(double angle) {
  constexpr double pi = std::numbers::pi, two_pi = 2.0 * std::numbers::pi;
  if (angle > -pi && angle <= pi) return angle;
  if (angle > pi && angle <= 4.0 * pi && angle - two_pi <= pi) return angle - two_pi;
  if (angle <= -pi && angle >= -4.0 * pi && angle + two_pi > -pi) return angle + two_pi;
  return detail::wrap_angle_far(angle);
}

// w^(i) = exp(-i*theta_i) * w_i for every agent.
std::vector<cdouble> to_agent_frames(std::span<const cdouble> global,
                                     std::span<const double> thetas);
// The inverse: w_i = exp(i*theta_i) * w^(i).
std::vector<cdouble> to_global_frame(std::span<const cdouble> local,
                                     std::span<const double> thetas);

}  // namespace cvgnn::sim
