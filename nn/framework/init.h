// Weight initialisation. Complex weights have independent Gaussian real and imaginary parts
// with E|w|^2 = 1/fan_in (He) or 2/(fan_in + fan_out) (Glorot); real layers follow PyTorch's
// nn.Linear default, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights and biases.
#pragma once

#include <complex>

#include "cvgnn/core/tensor.h"

namespace cvgnn::nn {

enum class ComplexInit { He, Glorot };

// A [fan_in, fan_out] complex weight (layers compute x @ W).
template <class R>
core::Tensor<std::complex<R>> complex_weight(int64_t fan_in, int64_t fan_out, ComplexInit scheme,
                                             core::Generator& gen);

// Entries U(-1/sqrt(fan_in), 1/sqrt(fan_in)) of the given shape.
template <class R>
core::Tensor<R> linear_uniform(const core::Shape& shape, int64_t fan_in, core::Generator& gen);

}  // namespace cvgnn::nn
