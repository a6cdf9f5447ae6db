#include "cvgnn/nn/layers/activations.h"

#include "cvgnn/core/ops.h"
#include "cvgnn/core/row_chain.h"

namespace cvgnn::nn {

template <class R>
Activation<R>::Activation(ActivationKind kind, int64_t channels, R slope)
    : kind_(kind), channels_(channels), slope_(slope) {
  if (channels < 0) throw core::Error("Activation: channels must be >= 0");
}

template <class R>
core::Variable<R> Activation<R>::forward(const core::Variable<R>& x) const {
  switch (kind_) {
    case ActivationKind::kTanh:
      return core::tanh(x);
    case ActivationKind::kReLU:
      return core::relu(x);
    case ActivationKind::kLeakyReLU:
      return core::leaky_relu(x, slope_);
    case ActivationKind::kSigmoid:
      return core::sigmoid(x);
  }
  throw core::Error("Activation: unknown kind");
}

template <class R>
core::Variable<R> Activation<R>::forward(const core::Variable<R>& x,
                                         const graph::Graph& graph) const {
  this->check_input(x, graph, "Activation");
  return forward(x);
}

template <class R>
void Activation<R>::fuse(core::RowChain<R>& chain, const graph::Graph& graph) const {
  if (kind_ != ActivationKind::kTanh) return GraphLayer<R, R>::fuse(chain, graph);
  this->check_input(chain, graph, "Activation");
  chain.then_map(core::tanh_map<R>(channels_));
}

template class Activation<float>;
template class Activation<double>;

}  // namespace cvgnn::nn
