// Pairwise potentials V(r) of the relative position r = p_i - p_j, and their gradients.
// The flocking potential V(r) = 1/|r|^2 + log|r|^2 is written once, as a template over the scalar
// type; potential_autodiff.h turns any such template into a Potential whose gradient comes from
// Eigen's forward-mode AutoDiffScalar, so a new potential needs no hand-written derivative.
#pragma once

#include <cmath>
#include <complex>
#include <functional>
#include <span>
#include <string>

namespace cvgnn::sim {

using cdouble = std::complex<double>;

// V(x, y) = 1/(x^2 + y^2) + log(x^2 + y^2). Math calls are unqualified (with std:: brought in)
// so argument-dependent lookup finds Eigen's AutoDiff overloads.
struct FlockingPotential {
  template <class Scalar>
  Scalar operator()(const Scalar& x, const Scalar& y) const {
    using std::log;
    const Scalar r2 = x * x + y * y;
    return 1.0 / r2 + log(r2);
  }
};

// grad V(r) = (-2/|r|^4 + 2/|r|^2) * r, the closed form (SPEC.md section 5), for cross-checks.
cdouble flocking_potential_gradient(cdouble r);

// A potential as the controller uses it: value and gradient at relative positions r != 0.
class Potential {
 public:
  using Value = std::function<double(cdouble r)>;
  // Writes grad V(r[k]) to out[k] for every k (one call per step keeps the indirection cheap).
  using Gradient = std::function<void(std::span<const cdouble> r, std::span<cdouble> out)>;

  Potential(std::string name, Value value, Gradient gradient);

  double value(cdouble r) const { return value_(r); }
  cdouble gradient(cdouble r) const;
  // out.size() must equal r.size().
  void gradient(std::span<const cdouble> r, std::span<cdouble> out) const;
  const std::string& name() const { return name_; }

 private:
  std::string name_;
  Value value_;
  Gradient gradient_;
};

// FlockingPotential with its AutoDiff gradient (potential_autodiff.cpp): the controller's default.
Potential flocking_potential();

}  // namespace cvgnn::sim
