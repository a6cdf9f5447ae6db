// Pointwise activations as graph stages (GraphLayer): each acts on every node's own row, so a
// model built from message-passing layers and these stays a chain of GraphLayers (agent runtime).
//   Tanh<R>           y = tanh(x)            real features (the baseline's activation)
//   ReLU<R>           y = max(x, 0)          real
//   LeakyReLU<R>      y = x or slope x       real
//   Sigmoid<R>        y = 1 / (1 + e^-x)     real
// On complex features of rotation order k != 0 only modulus nonlinearities are equivariant
// (SPEC.md section 6): use PhaseAmplitudeTanh or NormGate there.
#pragma once

#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

enum class ActivationKind { kTanh, kReLU, kLeakyReLU, kSigmoid };

template <class R>
class Activation : public GraphLayer<R, R> {
 public:
  Activation(ActivationKind kind, int64_t channels, R slope = R(0.01));
  core::Variable<R> forward(const core::Variable<R>& x) const;
  core::Variable<R> forward(const core::Variable<R>& x, const graph::Graph& graph) const override;
  int64_t in_channels() const override { return channels_; }
  int64_t out_channels() const override { return channels_; }
  bool uses_neighbours() const override { return false; }
  // Inference (GraphLayer::fuse): tanh joins the pending stages as a row-local map
  // (core::tanh_map); the other kinds run their forward.
  void fuse(core::RowChain<R>& chain, const graph::Graph& graph) const override;
  ActivationKind kind() const { return kind_; }

 private:
  ActivationKind kind_;
  int64_t channels_;
  R slope_;
};

extern template class Activation<float>;
extern template class Activation<double>;

}  // namespace cvgnn::nn
