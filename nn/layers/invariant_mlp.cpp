#include "cvgnn/nn/layers/invariant_mlp.h"

#include <cmath>
#include <string>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

template <class R>
InvariantMLP<R>::InvariantMLP(std::vector<int64_t> widths, core::Generator& gen)
    : widths_(std::move(widths)) {
  if (widths_.size() < 2)
    throw core::Error("InvariantMLP: needs at least an input and an output width, got " +
                      std::to_string(widths_.size()));
  for (int64_t w : widths_)
    if (w < 1) throw core::Error("InvariantMLP: widths must be >= 1, got " + std::to_string(w));
  for (size_t k = 0; k + 1 < widths_.size(); ++k) {
    const double bound = 1.0 / std::sqrt(double(widths_[k]));
    const std::string name = "layer" + std::to_string(k);
    weights_.push_back(this->register_parameter(
        name + ".weight",
        core::Tensor<R>::uniform({widths_[k], widths_[k + 1]}, gen, R(-bound), R(bound))));
    biases_.push_back(this->register_parameter(
        name + ".bias", core::Tensor<R>::uniform({widths_[k + 1]}, gen, R(-bound), R(bound))));
  }
}

template <class R>
core::Variable<R> InvariantMLP<R>::forward(const core::Variable<R>& x) const {
  if (x.value().rank() != 2 || x.dim(1) != widths_.front())
    throw core::Error("InvariantMLP: input must be [M, " + std::to_string(widths_.front()) +
                      "], got " + x.shape().to_string());
  core::Variable<R> y = x;
  for (size_t k = 0; k < weights_.size(); ++k) {
    y = core::matmul(y, weights_[k]) + biases_[k];
    if (k + 1 < weights_.size()) y = core::silu(y);
  }
  return y;
}

template <class R>
core::Variable<R> InvariantMLP<R>::forward(const std::vector<core::Variable<R>>& parts) const {
  if (parts.empty()) throw core::Error("InvariantMLP: no input blocks");
  if (parts.size() == 1) return forward(parts[0]);
  if (parts.size() > 4) return forward(core::concat(parts, 1));  // matmul_concat takes up to 4
  int64_t width = 0;
  for (const auto& p : parts) {
    if (p.value().rank() != 2 || p.dim(0) != parts[0].dim(0))
      throw core::Error("InvariantMLP: input blocks must be [M, w_k] with one M, got " +
                        p.shape().to_string() + " beside " + parts[0].shape().to_string());
    width += p.dim(1);
  }
  if (width != widths_.front())
    throw core::Error("InvariantMLP: input blocks of " + std::to_string(width) +
                      " columns in all, the first layer takes " + std::to_string(widths_.front()));
  core::Variable<R> y = core::matmul_concat(parts, weights_[0]) + biases_[0];
  for (size_t k = 1; k < weights_.size(); ++k) {
    y = core::silu(y);
    y = core::matmul(y, weights_[k]) + biases_[k];
  }
  return y;
}

template class InvariantMLP<float>;
template class InvariantMLP<double>;

}  // namespace cvgnn::nn
