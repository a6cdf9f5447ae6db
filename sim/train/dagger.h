// DAgger imitation learning of the centralized nominal controller (SPEC.md section 5).
//
// Episode e (from 0): reset the swarm from the episode's seed; at every step observe, label the
// observation with the centralized expert's action in each agent's own frame, store the
// transition in a FIFO replay buffer, and act with the expert with probability beta (else with
// the learner). After the episode beta <- max(beta_decay * beta, beta_min) and the learner takes
// updates_per_episode Adam steps on minibatches of batch_size transitions, collated into one
// disjoint graph. The learner fits u / action_scale. Frames are random at reset and rotate every
// step (the environment's sigma_frame).
//
// Every random draw of episode e comes from generators seeded by (seed, e), so a run is
// determined by its configuration, and a checkpointed run resumed after a kill ends with the same
// weights as one that ran straight through.
#pragma once

#include <functional>
#include <memory>
#include <span>
#include <string>

#include "cvgnn/nn/io/model_file.h"
#include "cvgnn/sim/train/dagger_config.h"

namespace cvgnn::core {
class FileLock;  // file_io.h
}

namespace cvgnn::sim {

struct EpisodeReport {
  int64_t episode = 0;  // 1-based count of finished episodes
  int64_t episodes = 0;
  double beta = 0;          // the beta used in this episode
  double loss = 0;          // mean training loss over this episode's updates
  double episode_cost = 0;  // velocity-variance cost of the episode as flown (mixed actors)
  int64_t buffer_size = 0;
  double seconds = 0;  // wall time since start (or resume)
  // With validate_every: the learner's mean validation cost after this episode (NaN when it was
  // not scored), and the episode whose weights are the best so far (0: none yet).
  double validation_score = 0;
  int64_t best_episode = 0;
};

// How DaggerTrainer::train treats the checkpoint directory it is given.
enum class Resume {
  kNo,        // start afresh: a checkpoint and replay log already there are removed
  kRequired,  // continue from the directory's checkpoint; a missing one is an error (--resume)
  // Continue from a checkpoint when the directory holds one, start afresh when it holds neither
  // checkpoint.json nor a replay log (the sweep's own directories); a replay log without a
  // checkpoint is an error, as with kRequired.
  kIfPresent,
};

class DaggerTrainer {
 public:
  explicit DaggerTrainer(DaggerConfig config);
  ~DaggerTrainer();

  // Trains until config.episodes are done. With a checkpoint directory, state is saved there
  // atomically at the start, every checkpoint_every episodes and at the end. `resume` true is
  // Resume::kRequired: the directory must hold a checkpoint of the same configuration, and
  // training continues from it; false is Resume::kNo.
  void train(const std::string& checkpoint_dir = "", bool resume = false,
             const std::function<void(const EpisodeReport&)>& on_episode = {});
  // The same with an explicit mode. `held_lock`, when given, is the caller's lock of
  // `checkpoint_dir` (core::FileLock::directory), held for the whole call; the trainer then takes
  // none of its own.
  void train(const std::string& checkpoint_dir, Resume resume,
             const std::function<void(const EpisodeReport&)>& on_episode = {},
             const core::FileLock* held_lock = nullptr);

  // Data-parallel training (distributed_training.h): process `rank` of `size` computes the
  // gradient of its contiguous share of every minibatch (each process runs the same episodes and
  // draws the same minibatches), weighted by its share of the minibatch's agents; `sum` replaces
  // a vector with its sum over the processes, the same on all of them. Adam only.
  void set_data_parallel(int rank, int size, std::function<void(std::span<double>)> sum);

  // Runs at most `episodes` more episodes (for tests that interrupt training).
  void train_episodes(int64_t episodes, const std::string& checkpoint_dir = "");

  int64_t episodes_done() const;
  // Saves the learner with metadata (action_scale, episodes) to a model file; with
  // validate_every, the best validated weights (metadata selected_episode, validation_score).
  void save_model(const std::string& path) const;
  // Every model-selection score so far, in episode order (empty without validate_every): the
  // learning curve on the validation episodes.
  const std::vector<ValidationPoint>& validation_curve() const;
  // The learner's flat real parameters (for comparing runs).
  std::vector<double> flat_parameters() const;
  const DaggerConfig& config() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace cvgnn::sim
