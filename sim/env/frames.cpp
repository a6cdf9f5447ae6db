#include "cvgnn/sim/env/frames.h"

#include <cmath>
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

std::vector<cdouble> to_agent_frames(std::span<const cdouble> global,
                                     std::span<const double> thetas) {
  return rotate_each(global, thetas, -1.0, "to_agent_frames");
}

std::vector<cdouble> to_global_frame(std::span<const cdouble> local,
                                     std::span<const double> thetas) {
  return rotate_each(local, thetas, 1.0, "to_global_frame");
}

}  // namespace cvgnn::sim
