// PhaseAmplitudeTanh: the paper's frame-equivariant activation with learnable bias and phase.
// Per channel k, with real learnable b_k and theta_k:
//   sigma(c) = exp(i theta_k) * tanh(|c| + b_k) * c / |c|,   sigma(0) = 0.
// It commutes with rotations, sigma(exp(-i delta) c) = exp(-i delta) sigma(c), because only the
// phase of c passes through. When |c| + b_k < 0 the tanh is negative and the output points
// against c (negative saturation). The gradient at c = 0 is defined as 0, like sgn's.
#pragma once

#include "cvgnn/core/row_chain.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

// The fused op: c is [N, C] complex, bias and phase are [C] real.
template <class R>
core::Variable<std::complex<R>> phase_amplitude_tanh(const core::Variable<std::complex<R>>& c,
                                                     const core::Variable<R>& bias,
                                                     const core::Variable<R>& phase);

// The same function as a row-local map for core::RowChain (inference: the forward's kernel, so
// the same bits, with bias and phase copied as they are at the call).
template <class R>
core::RowMap<std::complex<R>> phase_amplitude_tanh_map(const core::Variable<R>& bias,
                                                       const core::Variable<R>& phase);

template <class R>
class PhaseAmplitudeTanh : public GraphLayer<R, std::complex<R>> {
 public:
  // Bias and phase start at 0 (plain split phase-amplitude tanh).
  explicit PhaseAmplitudeTanh(int64_t channels);
  core::Variable<std::complex<R>> forward(const core::Variable<std::complex<R>>& c) const {
    return phase_amplitude_tanh(c, bias, phase);
  }
  // As a graph stage: acts on each node's own row only.
  core::Variable<std::complex<R>> forward(const core::Variable<std::complex<R>>& c,
                                          const graph::Graph& graph) const override {
    this->check_input(c, graph, "PhaseAmplitudeTanh");
    return forward(c);
  }
  // For core::RowChain (inference): this activation as a row-local map.
  core::RowMap<std::complex<R>> row_map() const { return phase_amplitude_tanh_map(bias, phase); }
  // Inference (GraphLayer::fuse): the map joins the pending stages.
  void fuse(core::RowChain<std::complex<R>>& chain, const graph::Graph& graph) const override {
    this->check_input(chain, graph, "PhaseAmplitudeTanh");
    chain.then_map(row_map());
  }
  int64_t channels() const { return bias.numel(); }
  int64_t in_channels() const override { return channels(); }
  int64_t out_channels() const override { return channels(); }
  bool uses_neighbours() const override { return false; }

  core::Variable<R> bias;   // b, [C]
  core::Variable<R> phase;  // theta, [C]
};

extern template class PhaseAmplitudeTanh<float>;
extern template class PhaseAmplitudeTanh<double>;

}  // namespace cvgnn::nn
