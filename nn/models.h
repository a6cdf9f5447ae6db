// The paper's two models.
//   InvariantGNN(in = 3, width W, layers L, out = 1): L ComplexSAGEConv layers
//     (in -> W -> ... -> W -> out) with PhaseAmplitudeTanh between them, none after the last.
//     Input: the 3 complex features per node in the node's own frame; output: the action
//     (acceleration) in the node's own frame. Frame-invariant by construction.
//   BaselineGNN(in = 6, width W, layers L, out = 2): L SAGEConv layers with the edge angle in
//     every message and tanh between layers. Input: the same features as 6 reals.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "cvgnn/nn/complex_sage_conv.h"
#include "cvgnn/nn/phase_amplitude_tanh.h"
#include "cvgnn/nn/sage_conv.h"

namespace cvgnn::nn {

// What a model file records about the architecture.
struct ModelSpec {
  std::string arch;  // "invariant" or "baseline"
  int64_t in = 0, width = 0, layers = 0, out = 0;
  std::string to_string() const;  // "invariant 3x16x1, 3 layers"
};

template <class R>
class InvariantGNN : public Module<R> {
 public:
  using C = std::complex<R>;
  InvariantGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in = 3, int64_t out = 1,
               ComplexInit init = ComplexInit::He);
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const;
  ModelSpec spec() const { return spec_; }

  std::vector<std::unique_ptr<ComplexSAGEConv<R>>> convs;
  std::vector<std::unique_ptr<PhaseAmplitudeTanh<R>>> activations;  // layers - 1 of them

 private:
  ModelSpec spec_;
};

template <class R>
class BaselineGNN : public Module<R> {
 public:
  BaselineGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in = 6, int64_t out = 2);
  core::Variable<R> forward(const core::Variable<R>& x, const graph::Graph& graph) const;
  ModelSpec spec() const { return spec_; }

  std::vector<std::unique_ptr<SAGEConv<R>>> convs;

 private:
  ModelSpec spec_;
};

extern template class InvariantGNN<float>;
extern template class InvariantGNN<double>;
extern template class BaselineGNN<float>;
extern template class BaselineGNN<double>;

}  // namespace cvgnn::nn
