// FullBatchOptimizer: minimises a deterministic loss over all parameters with NLopt (default
// L-BFGS; any of NLopt's gradient-based algorithms by name, e.g. "LD_MMA", "LD_SLSQP",
// "LD_TNEWTON"). Parameters are flattened into one real vector (complex as two reals) and the
// engine's gradients are handed to NLopt as they are.
#pragma once

#include <functional>
#include <string>

#include "cvgnn/core/variable.h"
#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

struct FullBatchOptions {
  std::string algorithm = "LD_LBFGS";
  int max_evaluations = 1000;
  double relative_tolerance = 1e-12;  // on the loss
  double absolute_tolerance = 0.0;
};

struct FullBatchResult {
  double loss = 0;
  int evaluations = 0;
  std::string status;  // NLopt's result code, e.g. "SUCCESS", "FTOL_REACHED", "MAXEVAL_REACHED"
};

// Why FullBatchOptimizer cannot run `algorithm`, or "" when it can: a name NLopt does not know,
// or a derivative-free algorithm (the optimizer hands NLopt gradients: LD_* or GD_*).
std::string full_batch_algorithm_problem(const std::string& algorithm);

template <class R>
class FullBatchOptimizer {
 public:
  FullBatchOptimizer(std::vector<Parameter<R>> parameters, FullBatchOptions options = {});
  // `loss` builds the real scalar loss from the parameters' current values; the parameters end
  // at the best point found.
  FullBatchResult minimize(const std::function<core::Variable<R>()>& loss);

 private:
  std::vector<Parameter<R>> parameters_;
  FullBatchOptions options_;
};

extern template class FullBatchOptimizer<float>;
extern template class FullBatchOptimizer<double>;

}  // namespace cvgnn::nn
