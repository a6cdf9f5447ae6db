#include "cvgnn/sim/tasks/task_policy.h"

#include "cvgnn/core/error.h"
#include "cvgnn/nn/io/model_registry.h"

namespace cvgnn::sim {

nn::AnyModel<float> task_model(const std::string& arch, const Task& task, int64_t width,
                               int64_t layers, nn::SpecOptions options) {
  const graph::RotationOrders in = task.feature_orders();
  if (!in.is_uniform(1) && (arch == "invariant" || arch == "baseline"))
    throw core::Error("the \"" + arch + "\" model takes features of order 1 only (" +
                      (arch == "invariant" ? "ComplexSAGEConv rotates every channel by rot_ij"
                                           : "the paper's baseline reads the engineered features") +
                      "); the " + task.name() + " task's " +
                      observation_mode_name(task.observation_mode()) + " observation has " +
                      in.to_string() + " and edge attributes: use an architecture for raw " +
                      "geometry, such as tensor_product");
  if (!in.is_uniform(1)) {
    options.emplace("in_orders", in.to_string());
    options.emplace("edge_orders", task.edge_attribute_orders().to_string());
  }
  const int64_t f = in.dim();
  try {
    nn::AnyModel<float> model =
        nn::make_model<float>(nn::ModelSpec(arch, f, width, layers, 1, options));
    if (!model->complex_features())
      model = nn::make_model<float>(nn::ModelSpec(arch, 2 * f, width, layers, 2, options));
    return model;
  } catch (const core::Error& e) {
    throw core::Error("a model of \"" + arch + "\" for the " + task.name() + " task (" +
                      observation_mode_name(task.observation_mode()) + " observation, features " +
                      in.to_string() + "): " + e.what());
  }
}

TaskPolicy::TaskPolicy(nn::AnyModel<float> model, const Task& task)
    : model_(std::move(model)),
      action_scale_(task.action_scale()),
      features_(task.feature_orders().dim()) {
  if (!model_) throw core::Error("TaskPolicy: no model");
  const bool complex = model_->complex_features();
  const int64_t in = complex ? features_ : 2 * features_, out = complex ? 1 : 2;
  if (model_->in_channels() != in || model_->out_channels() != out)
    throw core::Error("TaskPolicy: a " + std::string(complex ? "complex" : "real") + " " +
                      task.name() + " policy (" + observation_mode_name(task.observation_mode()) +
                      " observation) takes " + std::to_string(in) + " input and returns " +
                      std::to_string(out) + " output channels per agent; the model " +
                      model_->spec().to_string() + " does not");
}

TaskPolicy TaskPolicy::load(const std::string& path, const Task& task) {
  nn::ModelFile<float> file = nn::load_model_file<float>(path);
  const auto text = [&](const char* key) -> std::string {
    const auto it = file.metadata.find(key);
    if (it == file.metadata.end()) return "";
    const std::string* s = std::get_if<std::string>(&it->second);
    return s ? *s : "";
  };
  const std::string trained_task = text("task"), observation = text("observation");
  if (!trained_task.empty() && trained_task != task.name())
    throw core::Error(path + ": the model was trained on the " + trained_task + " task, not " +
                      task.name() + " (pass --task " + trained_task + ")");
  if (!observation.empty() && observation != observation_mode_name(task.observation_mode()))
    throw core::Error(path + ": the model takes the " + observation + " observation, not " +
                      observation_mode_name(task.observation_mode()) + " (pass --observation " +
                      observation + ")");
  try {
    return TaskPolicy(std::move(file.model), task);
  } catch (const core::Error& e) {
    throw core::Error(path + ": " + e.what());
  }
}

std::vector<cdouble> TaskPolicy::act(const TaskObservation& obs) const {
  const graph::Graph g = observation_graph(obs, model_->frame_parts());
  const int64_t n = obs.num_agents;
  core::NoGradGuard inference;
  std::vector<cdouble> actions(static_cast<size_t>(n));
  if (model_->complex_features()) {
    core::Tensor<core::cfloat> x(obs.features.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = core::cfloat(obs.features[k]);
    const auto y = model_->forward(core::Variable<core::cfloat>(std::move(x)), g).value();
    if (y.shape() != core::Shape{n, 1})
      throw core::Error("TaskPolicy: the model returned " + y.shape().to_string());
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[i]);
  } else {
    const core::Tensor<double> real = real_features(obs.features);
    core::Tensor<float> x(real.shape());
    for (int64_t k = 0; k < x.numel(); ++k) x[k] = float(real[k]);
    const auto y = model_->forward(core::Variable<float>(std::move(x)), g).value();
    if (y.shape() != core::Shape{n, 2})
      throw core::Error("TaskPolicy: the model returned " + y.shape().to_string());
    for (int64_t i = 0; i < n; ++i) actions[i] = action_scale_ * cdouble(y[2 * i], y[2 * i + 1]);
  }
  return actions;
}

TaskActor TaskPolicy::as_actor() const {
  return [this](const TaskObservation& obs) { return act(obs); };
}

}  // namespace cvgnn::sim
