// InvariantMLP: a real multilayer perceptron for order-0 quantities (edge lengths and their
// radial basis, moduli, pair scores): the small networks that make the weights and gates of the
// edge-conditioned layers (NequIP's radial network, EGNN's edge and gate MLPs).
//   y = L_{n-1}( s( ... s(L_0(x)) ... ) ),  L_k(x) = x W_k + b_k,  s = core::silu, x sigmoid(x)
// with no activation after the last layer. Widths {in, hidden..., out}; W_k and b_k initialised
// as PyTorch's nn.Linear, U(-1/sqrt(fan_in), 1/sqrt(fan_in)). Parameters "layer<k>.weight"
// [w_k, w_{k+1}] and "layer<k>.bias" [w_{k+1}].
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/core/random.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

template <class R>
class InvariantMLP : public Module<R> {
 public:
  // At least two widths, each >= 1; throws core::Error otherwise.
  InvariantMLP(std::vector<int64_t> widths, core::Generator& gen);
  // x: [M, widths.front()] -> [M, widths.back()].
  core::Variable<R> forward(const core::Variable<R>& x) const;
  // The same for x given as column blocks [x_0 | x_1 | ...] (widths summing to in_features()),
  // without concatenating them (core::matmul_concat).
  core::Variable<R> forward(const std::vector<core::Variable<R>>& parts) const;
  const std::vector<int64_t>& widths() const { return widths_; }
  int64_t in_features() const { return widths_.front(); }
  int64_t out_features() const { return widths_.back(); }

 private:
  std::vector<int64_t> widths_;
  std::vector<core::Variable<R>> weights_, biases_;
};

extern template class InvariantMLP<float>;
extern template class InvariantMLP<double>;

}  // namespace cvgnn::nn
