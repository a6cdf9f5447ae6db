// TaskPolicy: a graph model of any registered architecture as a policy (or predictor) of any
// task: the observation's features and graph in, one complex action per agent in its own frame
// out, times the task's action scale. A model takes the task's features as complex channels
// ([N, F] -> [N, 1]) or, if it is real, as [N, 2F] -> [N, 2] (real_features).
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/tasks/task.h"

namespace cvgnn::sim {

using TaskActor = std::function<std::vector<cdouble>(const TaskObservation& observation)>;

// A model of `arch` shaped for `task`: the factory is asked for
// ModelSpec(arch, F, width, layers, 1, options) and, for a real architecture, for
// (arch, 2F, width, layers, 2, options). When the task's features are not all of order 1 (the
// raw observation), the options also get the task's "in_orders" and "edge_orders" (as
// RotationOrders text) unless they are given: an architecture that reads edge attributes and
// mixed orders (tensor_product) needs them, and one that takes no options refuses them by name.
nn::AnyModel<float> task_model(const std::string& arch, const Task& task, int64_t width,
                               int64_t layers, nn::SpecOptions options = {});

class TaskPolicy {
 public:
  // Throws core::Error unless the model's channels fit the task's observation.
  TaskPolicy(nn::AnyModel<float> model, const Task& task);
  // A model file; its metadata "task" and "observation", when present, must be the task's.
  static TaskPolicy load(const std::string& path, const Task& task);

  std::vector<cdouble> act(const TaskObservation& observation) const;
  TaskActor as_actor() const;  // the policy must outlive it

  const nn::AnyModel<float>& model() const { return model_; }
  nn::AnyModel<float>& model() { return model_; }
  double action_scale() const { return action_scale_; }

 private:
  nn::AnyModel<float> model_;
  double action_scale_;
  int64_t features_;
};

}  // namespace cvgnn::sim
