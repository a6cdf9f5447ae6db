#include "cvgnn/nn/framework/init.h"

#include <cmath>

namespace cvgnn::nn {

template <class R>
core::Tensor<std::complex<R>> complex_weight(int64_t fan_in, int64_t fan_out, ComplexInit scheme,
                                             core::Generator& gen) {
  if (fan_in <= 0 || fan_out <= 0)
    throw core::Error("complex_weight: fan_in and fan_out must be positive, got " +
                      std::to_string(fan_in) + " and " + std::to_string(fan_out));
  const double variance =
      scheme == ComplexInit::He ? 1.0 / double(fan_in) : 2.0 / double(fan_in + fan_out);
  // Tensor::randn gives each part variance stddev^2 / 2, so E|w|^2 = stddev^2.
  return core::Tensor<std::complex<R>>::randn({fan_in, fan_out}, gen, std::sqrt(variance));
}

template <class R>
core::Tensor<R> linear_uniform(const core::Shape& shape, int64_t fan_in, core::Generator& gen) {
  if (fan_in <= 0) throw core::Error("linear_uniform: fan_in must be positive");
  const double bound = 1.0 / std::sqrt(double(fan_in));
  return core::Tensor<R>::uniform(shape, gen, -bound, bound);
}

template core::Tensor<std::complex<float>> complex_weight<float>(int64_t, int64_t, ComplexInit,
                                                                 core::Generator&);
template core::Tensor<std::complex<double>> complex_weight<double>(int64_t, int64_t, ComplexInit,
                                                                   core::Generator&);
template core::Tensor<float> linear_uniform<float>(const core::Shape&, int64_t, core::Generator&);
template core::Tensor<double> linear_uniform<double>(const core::Shape&, int64_t, core::Generator&);

}  // namespace cvgnn::nn
