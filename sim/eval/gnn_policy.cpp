#include "cvgnn/sim/eval/gnn_policy.h"

#include <cmath>

#include "cvgnn/core/ops.h"
#include "cvgnn/nn/io/model_registry.h"

namespace cvgnn::sim {

namespace {
constexpr int64_t kComplexFeatures = 3;  // F1, F2, F3 (SPEC.md section 5)

// A model's forward must return exactly what the policy reads (a user model could return
// another shape than its spec says).
void check_output(const core::Shape& shape, int64_t n, int64_t channels) {
  if (shape != core::Shape{n, channels})
    throw core::Error("GnnPolicy: the model returned " + shape.to_string() + ", expected [" +
                      std::to_string(n) + ", " + std::to_string(channels) + "]");
}
}  // namespace

graph::Graph observation_graph(const Observation& obs) {
  return graph::Graph(obs.num_agents, obs.edges, obs.rot, obs.phi);
}

nn::AnyModel<float> swarm_model(const std::string& arch, int64_t width, int64_t layers,
                                const nn::SpecOptions& options) {
  nn::AnyModel<float> model =
      nn::make_model<float>(nn::ModelSpec(arch, kComplexFeatures, width, layers, 1, options));
  if (!model->complex_features())
    model =
        nn::make_model<float>(nn::ModelSpec(arch, 2 * kComplexFeatures, width, layers, 2, options));
  return model;
}

GnnPolicy::GnnPolicy(nn::AnyModel<float> model, double action_scale)
    : model_(std::move(model)), action_scale_(action_scale) {
  if (!model_) throw core::Error("GnnPolicy: no model");
  if (!(action_scale > 0) || !std::isfinite(action_scale))
    throw core::Error("GnnPolicy: action_scale must be positive, got " +
                      std::to_string(action_scale));
  // The policy feeds F1..F3 (3 complex or 6 real channels) and reads one planar action.
  const bool complex = model_->complex_features();
  const int64_t in = complex ? kComplexFeatures : 2 * kComplexFeatures, out = complex ? 1 : 2;
  if (model_->in_channels() != in || model_->out_channels() != out)
    throw core::Error("GnnPolicy: a " + std::string(complex ? "complex" : "real") +
                      " swarm policy takes " + std::to_string(in) + " input and returns " +
                      std::to_string(out) + " output channels per agent; the model " +
                      model_->spec().to_string() + " does not");
}

GnnPolicy GnnPolicy::load(const std::string& path, std::optional<double> action_scale) {
  nn::ModelFile<float> file = nn::load_model_file<float>(path);
  try {
    // A missing scale is an error, not 1: a model trained at scale 10 would run ten times too
    // weak and still look plausible.
    if (!action_scale) {
      if (!file.metadata.count("action_scale"))
        throw core::Error(
            "the model file has no \"action_scale\" in its metadata, so the scale of its "
            "actions is unknown; pass the action scale explicitly (the one it was trained with, "
            "cvgnn train's --action-scale, 10 by default) or add \"metadata\": "
            "{\"action_scale\": S} to the file");
      action_scale = nn::metadata_number(file.metadata, "action_scale", 0.0);
    }
    return GnnPolicy(std::move(file.model), *action_scale);
  } catch (const core::Error& e) {
    throw core::Error(path + ": " + e.what());
  }
}

std::vector<cdouble> GnnPolicy::act(const Observation& obs) const {
  const graph::Graph g = observation_graph(obs);
  const int64_t n = obs.num_agents;
  core::NoGradGuard inference;
  std::vector<cdouble> actions(n);
  if (model_->complex_features()) {
    core::Tensor<core::cfloat> x(obs.features.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = core::cfloat(obs.features[k]);
    const auto y = model_->forward(core::Variable<core::cfloat>(std::move(x)), g).value();
    check_output(y.shape(), n, 1);
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[i]);
  } else {
    core::Tensor<float> x(obs.features_real.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = float(obs.features_real[k]);
    const auto y = model_->forward(core::Variable<float>(std::move(x)), g).value();
    check_output(y.shape(), n, 2);
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[2 * i], y[2 * i + 1]);
  }
  return actions;
}

Policy GnnPolicy::as_policy() const {
  return [this](const Observation& obs) { return act(obs); };
}

}  // namespace cvgnn::sim
