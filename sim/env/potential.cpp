#include "cvgnn/sim/env/potential.h"

#include <string>
#include <utility>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

cdouble flocking_potential_gradient(cdouble r) {
  const double r2 = std::norm(r);
  return (-2.0 / (r2 * r2) + 2.0 / r2) * r;
}

Potential::Potential(std::string name, Value value, Gradient gradient)
    : name_(std::move(name)), value_(std::move(value)), gradient_(std::move(gradient)) {
  if (!value_ || !gradient_)
    throw core::Error("Potential '" + name_ + "': value and gradient must both be set");
}

cdouble Potential::gradient(cdouble r) const {
  cdouble out;
  gradient_(std::span<const cdouble>(&r, 1), std::span<cdouble>(&out, 1));
  return out;
}

void Potential::gradient(std::span<const cdouble> r, std::span<cdouble> out) const {
  if (r.size() != out.size())
    throw core::Error("Potential::gradient: " + std::to_string(r.size()) + " inputs but " +
                      std::to_string(out.size()) + " outputs");
  gradient_(r, out);
}

}  // namespace cvgnn::sim
