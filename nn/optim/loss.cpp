#include "cvgnn/nn/optim/loss.h"

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

namespace {
template <class T>
void check_same_shape(const core::Variable<T>& a, const core::Variable<T>& b, const char* op) {
  if (a.shape() != b.shape())
    throw core::Error(std::string(op) + ": prediction of shape " + a.shape().to_string() +
                      " and target of shape " + b.shape().to_string() + " differ");
}
}  // namespace

template <class R>
core::Variable<R> mse(const core::Variable<R>& pred, const core::Variable<R>& target) {
  check_same_shape(pred, target, "mse");
  return core::mean(core::square(pred - target));
}

template <class R>
core::Variable<R> mean_squared_norm(const core::Variable<R>& pred,
                                    const core::Variable<R>& target) {
  check_same_shape(pred, target, "mean_squared_norm");
  if (pred.value().rank() != 2)
    throw core::Error("mean_squared_norm: expects [N, D] tensors, got " + pred.shape().to_string());
  const R columns = static_cast<R>(pred.dim(1));
  return core::mean(core::square(pred - target)) * columns;
}

template <class R>
core::Variable<R> mean_squared_modulus(const core::Variable<std::complex<R>>& pred,
                                       const core::Variable<std::complex<R>>& target) {
  check_same_shape(pred, target, "mean_squared_modulus");
  return core::mean(core::abs2(pred - target));
}

template core::Variable<float> mse(const core::Variable<float>&, const core::Variable<float>&);
template core::Variable<double> mse(const core::Variable<double>&, const core::Variable<double>&);
template core::Variable<float> mean_squared_norm(const core::Variable<float>&,
                                                 const core::Variable<float>&);
template core::Variable<double> mean_squared_norm(const core::Variable<double>&,
                                                  const core::Variable<double>&);
template core::Variable<float> mean_squared_modulus(const core::Variable<std::complex<float>>&,
                                                    const core::Variable<std::complex<float>>&);
template core::Variable<double> mean_squared_modulus(const core::Variable<std::complex<double>>&,
                                                     const core::Variable<std::complex<double>>&);

}  // namespace cvgnn::nn
