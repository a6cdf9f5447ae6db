// Body frames (SPEC.md section 1): agent i's frame is rotated by theta_i in the global frame, so a
// global vector w reads w^(i) = exp(-i*theta_i) * w in agent i's coordinates.
#pragma once

#include <complex>
#include <span>
#include <vector>

#include "cvgnn/graph/frames.h"

namespace cvgnn::sim {

using cdouble = std::complex<double>;

// The angle in (-pi, pi] congruent to `angle`: the one definition, from graph/.
using graph::wrap_angle;

// w^(i) = exp(-i*theta_i) * w_i for every agent.
std::vector<cdouble> to_agent_frames(std::span<const cdouble> global,
                                     std::span<const double> thetas);
// The inverse: w_i = exp(i*theta_i) * w^(i).
std::vector<cdouble> to_global_frame(std::span<const cdouble> local,
                                     std::span<const double> thetas);

}  // namespace cvgnn::sim
