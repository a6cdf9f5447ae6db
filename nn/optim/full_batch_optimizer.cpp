#include "cvgnn/nn/optim/full_batch_optimizer.h"

#include <cmath>
#include <nlopt.hpp>

#include "cvgnn/nn/optim/optimizer.h"

namespace cvgnn::nn {

namespace {
std::string result_name(nlopt::result r) {
  switch (r) {
    case nlopt::SUCCESS:
      return "SUCCESS";
    case nlopt::STOPVAL_REACHED:
      return "STOPVAL_REACHED";
    case nlopt::FTOL_REACHED:
      return "FTOL_REACHED";
    case nlopt::XTOL_REACHED:
      return "XTOL_REACHED";
    case nlopt::MAXEVAL_REACHED:
      return "MAXEVAL_REACHED";
    case nlopt::MAXTIME_REACHED:
      return "MAXTIME_REACHED";
    default:
      return "FAILURE(" + std::to_string(static_cast<int>(r)) + ")";
  }
}
}  // namespace

std::string full_batch_algorithm_problem(const std::string& algorithm) {
  // Looked up among the valid enumerators (nlopt_algorithm_from_string returns -1 as an
  // nlopt_algorithm for an unknown name, a value the enum does not have).
  bool known = false;
  for (int a = 0; a < NLOPT_NUM_ALGORITHMS && !known; ++a) {
    const char* name = nlopt_algorithm_to_string(static_cast<nlopt_algorithm>(a));
    known = name != nullptr && algorithm == name;
  }
  if (!known) return "unknown NLopt algorithm '" + algorithm + "'";
  // Gradient-based algorithms are named LD_* (local) or GD_* (global).
  if (algorithm.size() < 2 || algorithm[1] != 'D')
    return "'" + algorithm +
           "' is derivative-free; use a gradient-based NLopt algorithm (LD_* or GD_*)";
  return "";
}

template <class R>
FullBatchOptimizer<R>::FullBatchOptimizer(std::vector<Parameter<R>> parameters,
                                          FullBatchOptions options)
    : parameters_(std::move(parameters)), options_(std::move(options)) {
  const std::string problem = full_batch_algorithm_problem(options_.algorithm);
  if (!problem.empty()) throw core::Error("FullBatchOptimizer: " + problem);
  if (options_.max_evaluations <= 0)
    throw core::Error("FullBatchOptimizer: max_evaluations must be positive");
}

template <class R>
FullBatchResult FullBatchOptimizer<R>::minimize(const std::function<core::Variable<R>()>& loss) {
  const int64_t n = real_size(parameters_);
  if (n == 0) throw core::Error("FullBatchOptimizer: no parameters to optimise");
  nlopt::opt opt(options_.algorithm.c_str(), static_cast<unsigned>(n));
  struct Context {
    FullBatchOptimizer* self;
    const std::function<core::Variable<R>()>* loss;
    int evaluations = 0;
    std::string error;
  } ctx{this, &loss, 0, {}};
  opt.set_min_objective(
      [](unsigned, const double* x, double* grad, void* data) -> double {
        auto& c = *static_cast<Context*>(data);
        ++c.evaluations;
        // NLopt would swallow our exceptions into "nlopt failure": keep the message and stop.
        try {
          scatter_values(c.self->parameters_, x);
          for (auto& p : c.self->parameters_) std::visit([](auto& v) { v.zero_grad(); }, p);
          core::Variable<R> value = (*c.loss)();
          if (grad) {
            value.backward();
            gather_grads(c.self->parameters_, grad);
          }
          const double f = value.value().item();
          if (!std::isfinite(f))
            throw core::Error("loss is not finite at evaluation " + std::to_string(c.evaluations));
          return f;
        } catch (const std::exception& e) {
          c.error = e.what();
          throw nlopt::forced_stop();
        }
      },
      &ctx);
  opt.set_maxeval(options_.max_evaluations);
  opt.set_ftol_rel(options_.relative_tolerance);
  if (options_.absolute_tolerance > 0) opt.set_ftol_abs(options_.absolute_tolerance);
  std::vector<double> x(n);
  gather_values(parameters_, x.data());
  double best = 0;
  nlopt::result status;
  try {
    status = opt.optimize(x, best);
  } catch (const nlopt::forced_stop&) {
    throw core::Error("FullBatchOptimizer: " + ctx.error);
  } catch (const nlopt::roundoff_limited&) {
    status = nlopt::SUCCESS;  // converged as far as round-off allows; x holds the best point
    best = opt.last_optimum_value();
  } catch (const std::exception& e) {
    throw core::Error("FullBatchOptimizer: NLopt failed (" + std::string(e.what()) + ")");
  }
  scatter_values(parameters_, x.data());
  for (auto& p : parameters_) std::visit([](auto& v) { v.zero_grad(); }, p);
  return {best, ctx.evaluations, result_name(status)};
}

template class FullBatchOptimizer<float>;
template class FullBatchOptimizer<double>;

}  // namespace cvgnn::nn
