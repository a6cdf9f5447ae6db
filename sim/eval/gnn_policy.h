// GnnPolicy: a trained InvariantGNN or BaselineGNN as a swarm policy. It turns an Observation
// into the model's input graph and features, runs the model without recording a graph, and
// returns each agent's acceleration in its own frame: action_scale * output (the trainer fits
// u / action_scale, SPEC.md section 5). The rollout applies the actuator limit.
#pragma once

#include <optional>
#include <string>

#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/env/observation.h"
#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

// The GNN input graph of an observation: its edges with rot_ij and phi_ij.
graph::Graph observation_graph(const Observation& observation);

// A model of any registered architecture shaped as a swarm policy: its factory is asked for
// ModelSpec(arch, 3, width, layers, 1, options) (3 complex features in, 1 complex action out),
// and, if the architecture's models take real features, for (arch, 6, width, layers, 2, options).
// Its initial weights are whatever the factory draws. Throws core::Error naming the architecture.
nn::AnyModel<float> swarm_model(const std::string& arch, int64_t width, int64_t layers,
                                const nn::SpecOptions& options = {});

class GnnPolicy {
 public:
  // Throws core::Error unless the model takes the 3 complex (or 6 real) features per agent and
  // returns 1 complex (or 2 real) action channels.
  GnnPolicy(nn::AnyModel<float> model, double action_scale);
  // Loads a model file; its metadata "action_scale" sets the scale, or `action_scale` when
  // given. A file without that metadata and no explicit scale is refused (core::Error naming the
  // file).
  static GnnPolicy load(const std::string& path, std::optional<double> action_scale = {});

  std::vector<cdouble> act(const Observation& observation) const;
  // As a rollout Policy (the policy object must outlive it).
  Policy as_policy() const;

  const nn::AnyModel<float>& model() const { return model_; }
  nn::AnyModel<float>& model() { return model_; }
  double action_scale() const { return action_scale_; }
  nn::ModelSpec spec() const { return model_->spec(); }

 private:
  nn::AnyModel<float> model_;
  double action_scale_;
};

}  // namespace cvgnn::sim
