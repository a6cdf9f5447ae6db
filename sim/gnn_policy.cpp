#include "cvgnn/sim/gnn_policy.h"

#include <cmath>

#include "cvgnn/core/ops.h"

namespace cvgnn::sim {

graph::Graph observation_graph(const Observation& obs) {
  return graph::Graph(obs.num_agents, obs.edges, obs.rot, obs.phi);
}

GnnPolicy::GnnPolicy(nn::AnyModel<float> model, double action_scale)
    : model_(std::move(model)), action_scale_(action_scale) {
  if (!(action_scale > 0) || !std::isfinite(action_scale))
    throw core::Error("GnnPolicy: action_scale must be positive, got " +
                      std::to_string(action_scale));
}

GnnPolicy GnnPolicy::load(const std::string& path) {
  nn::ModelFile<float> file = nn::load_model_file<float>(path);
  auto it = file.metadata.find("action_scale");
  return GnnPolicy(std::move(file.model), it == file.metadata.end() ? 1.0 : it->second);
}

std::vector<cdouble> GnnPolicy::act(const Observation& obs) const {
  const graph::Graph g = observation_graph(obs);
  const int64_t n = obs.num_agents;
  core::NoGradGuard inference;
  std::vector<cdouble> actions(n);
  if (auto* inv = std::get_if<std::unique_ptr<nn::InvariantGNN<float>>>(&model_)) {
    core::Tensor<core::cfloat> x(obs.features.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = core::cfloat(obs.features[k]);
    const auto y = (*inv)->forward(core::Variable<core::cfloat>(std::move(x)), g).value();
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[i]);
  } else {
    const auto& base = std::get<std::unique_ptr<nn::BaselineGNN<float>>>(model_);
    core::Tensor<float> x(obs.features_real.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = float(obs.features_real[k]);
    const auto y = base->forward(core::Variable<float>(std::move(x)), g).value();
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[2 * i], y[2 * i + 1]);
  }
  return actions;
}

Policy GnnPolicy::as_policy() const {
  return [this](const Observation& obs) { return act(obs); };
}

}  // namespace cvgnn::sim
