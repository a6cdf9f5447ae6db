// TaskTrainer: DAgger imitation of a task's expert (control tasks) or supervised learning of its
// prediction target (prediction tasks), for any registered architecture.
//
// Episode e (from 0): reset a copy of the task from seed (seed, e); at every step observe, label
// the observation with the expert's actions, keep the transition in the replay buffer, and act
// with the expert with probability beta = max(beta_decay^e, beta_min), else with the learner (a
// prediction task's state follows its own dynamics, so its data are the expert's trajectories).
// Then updates_per_episode Adam steps on minibatches of batch_size transitions collated into
// one disjoint graph, the learning rate on a cosine schedule from learning_rate to
// lr_final_factor * learning_rate over the run. With validate_every, the learner flies alone on
// validation_episodes validation episodes every K episodes and the best weights by the task's
// validation score (final error for control tasks, mean prediction error for prediction tasks)
// are the ones saved. Every random draw comes from (seed, episode), so a run is determined by
// its configuration. The flocking task's own trainer (dagger.h) adds checkpoints and MPI.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/sim/tasks/task_factory.h"
#include "cvgnn/sim/train/dagger_config.h"

namespace cvgnn::sim {

struct TaskTrainingConfig {
  TaskConfig task;
  std::string arch = "invariant";  // any registered architecture (task_model)
  nn::SpecOptions arch_options;
  int64_t layers = 2, width = 16;
  int64_t episodes = 100;
  int64_t steps = 100;  // per episode
  double beta_decay = 0.95, beta_min = 0.0;
  int64_t buffer_capacity = kAggregateAll;  // transitions kept; kAggregateAll: every one
  int64_t updates_per_episode = 50;
  int64_t batch_size = 16;
  double learning_rate = 3e-3;
  double lr_final_factor = 0.1;
  double grad_clip_norm = 0.0;  // > 0: clip gradients to this global norm
  int64_t validate_every = 10;
  int64_t validation_episodes = 10;
  uint64_t validation_first_seed = kFirstValidationSeed;
  uint64_t seed = 1;
  void validate() const;  // throws core::Error naming the first bad field
};

struct TaskEpisodeReport {
  int64_t episode = 0, episodes = 0;  // 1-based count of finished episodes
  double beta = 0.0, loss = 0.0;
  double episode_error = 0.0;     // mean error of the episode as flown
  double validation_score = 0.0;  // NaN when not scored
  int64_t best_episode = 0;
  int64_t buffer_size = 0;
  double seconds = 0.0;
};

class TaskTrainer {
 public:
  explicit TaskTrainer(TaskTrainingConfig config);
  ~TaskTrainer();

  void train(const std::function<void(const TaskEpisodeReport&)>& on_episode = {});
  // The learner (the best validated weights with validate_every) with metadata task,
  // observation, action_scale, episodes and, when validated, selected_episode and
  // validation_score; written atomically.
  void save_model(const std::string& path) const;
  const std::vector<ValidationPoint>& validation_curve() const;
  int64_t episodes_done() const;
  const TaskTrainingConfig& config() const;
  const Task& task() const;
  // The learner's mean validation score now (the learner alone on the validation episodes).
  double validation_score() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// The training record (`cvgnn train --task`'s <out>.training.json): the task, the architecture,
// the configuration, the validation curve and the wall time `seconds`, as JSON text.
std::string task_training_record(const TaskTrainer& trainer, double seconds);

}  // namespace cvgnn::sim
