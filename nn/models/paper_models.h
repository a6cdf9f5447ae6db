// The paper's two models.
//   InvariantGNN(in = 3, width W, layers L, out = 1): L ComplexSAGEConv layers
//     (in -> W -> ... -> W -> out) with PhaseAmplitudeTanh between them, none after the last.
//     Input: the 3 complex features per node in the node's own frame; output: the action
//     (acceleration) in the node's own frame. Frame-invariant by construction.
//   BaselineGNN(in = 6, width W, layers L, out = 2): L SAGEConv layers with the edge angle in
//     every message and tanh between layers. Input: the same features as 6 reals.
// Both are chains of graph layers: their forward is GraphModel's, the stages one after another,
// fused for inference (GraphLayer::fuse).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/layers/activations.h"
#include "cvgnn/nn/layers/complex_sage_conv.h"
#include "cvgnn/nn/layers/phase_amplitude_tanh.h"
#include "cvgnn/nn/layers/sage_conv.h"

namespace cvgnn::nn {

template <class R>
class InvariantGNN : public GraphModel<R> {
 public:
  using C = std::complex<R>;
  InvariantGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in = 3, int64_t out = 1,
               ComplexInit init = ComplexInit::He);
  // Built from a model file's spec (arch "invariant"); weights random until loaded.
  explicit InvariantGNN(const ModelSpec& spec);
  ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  // ComplexSAGEConv rotates messages by rot_ij and never reads the angles.
  graph::Graph::FrameParts frame_parts() const override {
    return graph::Graph::FrameParts::kRotations;
  }
  std::vector<const GraphLayer<R, C>*> complex_stages() const override;
  // Real scalars of the model a spec describes, without building it (model files check this
  // before allocating).
  static int64_t spec_parameter_count(const ModelSpec& spec);

  std::vector<std::unique_ptr<ComplexSAGEConv<R>>> convs;
  std::vector<std::unique_ptr<PhaseAmplitudeTanh<R>>> activations;  // layers - 1 of them

 private:
  ModelSpec spec_;
};

template <class R>
class BaselineGNN : public GraphModel<R> {
 public:
  BaselineGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in = 6, int64_t out = 2);
  explicit BaselineGNN(const ModelSpec& spec);
  ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return false; }
  // SAGEConv reads the mean incoming angle per node and no rotations.
  graph::Graph::FrameParts frame_parts() const override {
    return graph::Graph::FrameParts::kAngles;
  }
  std::vector<const GraphLayer<R, R>*> real_stages() const override;
  static int64_t spec_parameter_count(const ModelSpec& spec);

  std::vector<std::unique_ptr<SAGEConv<R>>> convs;
  std::vector<std::unique_ptr<Activation<R>>> activations;  // tanh, layers - 1 of them

 private:
  ModelSpec spec_;
};

extern template class InvariantGNN<float>;
extern template class InvariantGNN<double>;
extern template class BaselineGNN<float>;
extern template class BaselineGNN<double>;

}  // namespace cvgnn::nn
