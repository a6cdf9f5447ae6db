// Losses. The paper trains with the mean over nodes of |u_nom,i - u_i|^2: the squared modulus
// for the complex model, the squared norm of the 2-vector for the real one (SPEC.md section 2).
#pragma once

#include <complex>

#include "cvgnn/core/variable.h"

namespace cvgnn::nn {

// PyTorch's MSELoss: mean over all elements of (pred - target)^2.
template <class R>
core::Variable<R> mse(const core::Variable<R>& pred, const core::Variable<R>& target);

// Mean over rows of the squared norm of (pred - target)'s row: for [N, 2] real actions this is
// the paper's loss, and it equals mean_squared_modulus of the same actions written as complex.
template <class R>
core::Variable<R> mean_squared_norm(const core::Variable<R>& pred, const core::Variable<R>& target);

// Mean over all elements of |pred - target|^2 for complex tensors.
template <class R>
core::Variable<R> mean_squared_modulus(const core::Variable<std::complex<R>>& pred,
                                       const core::Variable<std::complex<R>>& target);

}  // namespace cvgnn::nn
