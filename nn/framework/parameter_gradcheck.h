// gradcheck over a module's own named parameters: compares the gradients backward() gives
// every parameter of a double-precision module with central finite differences of the loss,
// perturbing real and imaginary parts separately (so complex parameters are checked against
// the convention grad(z) = dL/dRe(z) + i dL/dIm(z), SPEC.md section 3).
//
//   auto result = nn::gradcheck_parameters(layer, [&] { return loss_of(layer.forward(x, g)); });
//   REQUIRE(result.ok);  // result.report names the worst parameter entries
#pragma once

#include <functional>
#include <string>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

struct ParameterGradcheckOptions {
  double eps = 1e-6;
  double atol = 1e-6;
  double rtol = 1e-5;
  int64_t max_entries_per_parameter = 64;  // larger parameters are checked at random entries
  uint64_t seed = 0;
};

// `loss` must return a real scalar and recompute it from the module's current values.
core::GradcheckResult gradcheck_parameters(const Module<double>& module,
                                           const std::function<core::Variable<double>()>& loss,
                                           const ParameterGradcheckOptions& options = {});

}  // namespace cvgnn::nn
