#include "cvgnn/sim/frames.h"

#include <cmath>
#include <numbers>
#include <string>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {
namespace {

std::vector<cdouble> rotate_each(std::span<const cdouble> w, std::span<const double> thetas,
                                 double sign, const char* op) {
  if (w.size() != thetas.size())
    throw core::Error(std::string(op) + ": " + std::to_string(w.size()) + " vectors for " +
                      std::to_string(thetas.size()) + " frames");
  std::vector<cdouble> out(w.size());
  for (size_t i = 0; i < w.size(); ++i) out[i] = std::polar(1.0, sign * thetas[i]) * w[i];
  return out;
}

}  // namespace

double detail::wrap_angle_far(double angle) {
  constexpr double pi = std::numbers::pi, two_pi = 2.0 * pi;
  // remainder(x, 2*pi) lies in [-pi, pi] (2*pi is exactly twice the double pi); move -pi to pi.
  double w = std::remainder(angle, two_pi);
  return w <= -pi ? w + two_pi : w;
}

std::vector<cdouble> to_agent_frames(std::span<const cdouble> global,
                                     std::span<const double> thetas) {
  return rotate_each(global, thetas, -1.0, "to_agent_frames");
}

std::vector<cdouble> to_global_frame(std::span<const cdouble> local,
                                     std::span<const double> thetas) {
  return rotate_each(local, thetas, 1.0, "to_global_frame");
}

}  // namespace cvgnn::sim
