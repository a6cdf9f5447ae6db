// gradcheck: compares the engine's reverse-mode gradients with central finite differences,
// in double precision, for any function of several real or complex tensors.
//
// For an output y and a random seed w of y's shape the checked real function is
//   phi = sum(w * y)              (real y)
//   phi = Re sum(conj(w) * y)     (complex y; checked for seed w and seed i*w, i.e. the
//                                  real and imaginary parts of y as two real functions).
// Real and imaginary parts of complex inputs are perturbed separately, so the check verifies
// the PyTorch convention grad(z) = dphi/dRe(z) + i dphi/dIm(z) directly.
#pragma once

#include <functional>
#include <string>
#include <variant>
#include <vector>

#include "cvgnn/core/variable.h"

namespace cvgnn::core {

using AnyTensor = std::variant<Tensor<double>, Tensor<cdouble>>;
using AnyVariable = std::variant<Variable<double>, Variable<cdouble>>;
using GradcheckFn = std::function<AnyVariable(const std::vector<AnyVariable>& inputs)>;

struct GradcheckOptions {
  double eps = 1e-6;   // finite-difference step
  double atol = 1e-6;  // pass if |analytic - numeric| <= atol + rtol * |numeric|
  double rtol = 1e-5;
  uint64_t seed = 0;  // for the random output seed w
};

struct GradcheckResult {
  bool ok = true;
  double max_abs_error = 0.0;
  std::string report;  // the worst mismatches, one per line
};

GradcheckResult gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                          const GradcheckOptions& options = {});

// Typed access to gradcheck's inputs inside the checked function.
inline const Variable<double>& as_real(const AnyVariable& v) {
  return std::get<Variable<double>>(v);
}
inline const Variable<cdouble>& as_complex(const AnyVariable& v) {
  return std::get<Variable<cdouble>>(v);
}

}  // namespace cvgnn::core
