// make_potential: a Potential from any potential written as a template over the scalar type,
// V(x, y) -> Scalar, with the gradient from Eigen's forward-mode AutoDiffScalar. This header pulls
// in Eigen; include it only where a potential is defined.
#pragma once

#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>
#include <utility>

#include "cvgnn/sim/env/potential.h"

namespace cvgnn::sim {

// `v` is called as v(double, double) for values and v(AD, AD) with
// AD = Eigen::AutoDiffScalar<Eigen::Vector2d> for gradients; write it with unqualified math calls
// (`using std::log; log(r2)`) so both resolve.
template <class V>
Potential make_potential(std::string name, V v) {
  auto value = [v](cdouble r) { return static_cast<double>(v(r.real(), r.imag())); };
  auto gradient = [v](std::span<const cdouble> r, std::span<cdouble> out) {
    using AD = Eigen::AutoDiffScalar<Eigen::Vector2d>;
    for (size_t k = 0; k < r.size(); ++k) {
      const AD x(r[k].real(), 2, 0), y(r[k].imag(), 2, 1);  // seeds d/dx and d/dy
      const AD value_and_slope = v(x, y);
      out[k] = {value_and_slope.derivatives()(0), value_and_slope.derivatives()(1)};
    }
  };
  return Potential(std::move(name), std::move(value), std::move(gradient));
}

}  // namespace cvgnn::sim
