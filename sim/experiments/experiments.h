// The paper's experiments as library functions (the `cvgnn` command is a thin layer over them):
// training one model, evaluating models and controllers on the shared test set, the full sweep
// of section "Experiments" (L x W x architecture, extended run, reduced radius), and the demo.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cvgnn/core/file_io.h"
#include "cvgnn/sim/eval/evaluation.h"
#include "cvgnn/sim/train/dagger.h"

namespace cvgnn::sim {

class SweepJobSource;  // sweep_job_source.h

// kFirstTestSeed (test episodes: seeds 1000000, 1000001, ...) is in dagger.h.

// Progress of long work on stderr: a redrawn bar when stderr is a terminal, otherwise a plain
// line at most every `plain_every` seconds.
class Progress {
 public:
  explicit Progress(std::string label, double plain_every = 10.0);
  void update(int64_t done, int64_t total, const std::string& detail);
  void finish();

 private:
  std::string label_;
  double plain_every_;
  bool tty_;
  double start_, last_;
};

struct TrainJob {
  DaggerConfig dagger;
  std::string out;                 // model file
  std::string checkpoint_dir;      // optional
  bool resume = false;             // Resume::kRequired (cvgnn train --resume), else Resume::kNo
  bool resume_if_present = false;  // Resume::kIfPresent instead (the sweep)
  // The caller's lock of checkpoint_dir, if it holds one (DaggerTrainer::train's held_lock).
  const core::FileLock* checkpoint_lock = nullptr;
  bool quiet = false;  // no progress output
};
// Trains and writes the model file `out`, then its training record (training_record_path). The
// caller holds the lock of `out` (core::FileLock::output), as cvgnn train and the sweep do.
void train_model(const TrainJob& job);

// The training record of a model file: <model>.training.json, written atomically after the
// model, holding every DaggerConfig field (environment included; the seed as an exact integer):
//   { "format": "cvgnn-training-record", "version": 1, "model": "<file name>",
//     "config": { "arch": ..., "layers": ..., ..., "seed": 18446744073709551615, "env": {...} } }
std::string training_record_path(const std::string& model_path);
// The configuration as that record's "config" object (JSON text).
std::string training_config_json(const DaggerConfig& config);
// With a validation curve (DaggerTrainer::validation_curve), the record also holds
//   "validation_curve": [{"episode": e, "transitions": e * steps, "score": s}, ...]
// (the learning curve; a transition is one expert-labelled swarm state, N agents' labels).
void write_training_record(const std::string& model_path, const DaggerConfig& config,
                           const std::vector<ValidationPoint>& validation_curve = {});
// Why the model file cannot stand for a model trained with `config`, or "" when it can: the
// record is missing, unreadable, names another model file, has a field it should not, or is of
// another configuration (the message names the first field that differs; values compare with
// their JSON types, so 9007199254740992.0 never stands for the integer 9007199254740993), or
// the model file itself (its architecture, read from the file, never from its name; its
// recorded episodes and action scale) disagrees.
std::string training_record_mismatch(const std::string& model_path, const DaggerConfig& config);

// A controller ("nominal", "decentralized" or "oracle:L": evaluate_named_controller) or a model
// file, on `seeds`.
EvaluationRun evaluate_named(const std::string& model_or_controller, bool is_model,
                             const SwarmConfig& env, const std::vector<uint64_t>& seeds,
                             const RolloutOptions& options, int threads);

inline constexpr int64_t kDefaultSweepSeeds = 3;  // `cvgnn sweep --seeds`

struct SweepOptions {
  std::string out = "results/sweep";
  int64_t episodes = 400;  // training episodes per model
  int jobs = 2;            // models trained at once, each on one thread (1: one on every thread)
  int64_t test_episodes = 50;
  std::vector<int64_t> layers = {2, 3, 4};
  std::vector<int64_t> widths = {8, 16, 32};
  std::vector<std::string> archs = {"invariant", "baseline"};
  // Training seeds per configuration: seed index s trains with base.seed + s into
  // <configuration>.json (s = 0) or <configuration>_s<s>.json (seed_summary.h). 1 here, the
  // single-seed sweep; `cvgnn sweep` defaults to kDefaultSweepSeeds.
  int64_t seeds = 1;
  DaggerConfig base;  // everything else of the training configuration
  // The baseline's Adam learning rate when it differs from base.learning_rate (its best rate is
  // not the invariant model's: docs/results.md); 0 means base.learning_rate for both. The
  // default is recipe "dagger"'s.
  double baseline_learning_rate = 1e-3;
  int threads = 2;  // evaluation threads (episodes side by side)
  // Where the training jobs come from (sweep_job_source.h; distributed_sweep.h: over MPI
  // ranks); empty: all here.
  std::shared_ptr<SweepJobSource> job_source;
};
// Trains (or reuses) every model (every configuration with `seeds` seeds), evaluates all of them
// and the nominal controller on the same test episodes (2 s), summarises each configuration over
// its seeds (median and min-max of the final variance and cost relative to the nominal), runs the
// extended (5 s) and reduced-radius (0.8) tests on the best model of each architecture (the
// lowest mean validation score of any seed, on validation_seeds(base) under
// base.selection_metric, never on the test episodes), writes results.md, results.json and the
// figures. A model already in out/models is reused only when training_record_mismatch finds
// nothing; otherwise it is retrained (and the reason printed). The reported architecture of
// every model is read from its file.
void run_sweep(const SweepOptions& options);

}  // namespace cvgnn::sim
