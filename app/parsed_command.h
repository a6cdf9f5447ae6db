// What the `cvgnn` command line asks for (command_parser.h reads it, command_runner.h runs it):
// one subcommand with its checked options, or the message to print and the exit code.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/app/demo.h"
#include "cvgnn/sim/experiments/experiments.h"
#include "cvgnn/sim/tasks/task_factory.h"

namespace cvgnn::app {

using sim::DaggerConfig;
using sim::RolloutOptions;
using sim::SwarmConfig;
using sim::SweepOptions;
using sim::TrainJob;

inline constexpr int kExitSuccess = 0;
inline constexpr int kExitFailure = 1;  // runtime failure
inline constexpr int kExitUsage = 2;    // bad flag, value or path

struct EvalCommand {
  std::string model;       // a model file, or empty and `controller` given
  std::string controller;  // "nominal", "decentralized" or "oracle:L" (controller_names.h)
  std::string out;         // output directory
  // --bounds K: also the nominal controller and the oracles 1..K on the same seeds, into
  // bounds.json (feasibility_bounds.h); 0: off.
  int64_t bounds = 0;
  int64_t episodes = 50;
  uint64_t first_seed = sim::kFirstTestSeed;
  int threads = 2;
  SwarmConfig env;         // with the reset for its size (SwarmConfig::choose_reset_for_size)
  RolloutOptions options;  // steps (record_min_distance off)
};

struct RolloutCommand {
  std::string model, controller;
  std::string out;         // trajectory CSV, streamed (TrajectoryCsvWriter); optional with `html`
  std::string html;        // the viewer page (rollout_html.h), optional
  int64_t html_every = 1;  // the page keeps every html_every-th state (and the last)
  // Side by side on the page, from the same seed: controllers ("nominal", "decentralized",
  // "oracle:L") or model files (`--compare nominal,oracle:3,inv.json`; instead of model /
  // controller, needs html).
  std::vector<std::string> compare;
  uint64_t seed = sim::kFirstTestSeed;
  SwarmConfig env;
  RolloutOptions options;
};

enum class CommandKind {
  kError,  // print `message` on stderr, exit with `exit_code` (2; 1 when out of memory)
  kHelp,   // print `message` on stdout, exit 0
  kTrain,
  kEval,
  kRollout,
  kSweep,
  kDemo,
};

struct ParsedCommand {
  CommandKind kind = CommandKind::kError;
  int exit_code = kExitUsage;
  std::string message;
  std::vector<std::string> warnings;  // printed on stderr before the work (large memory use)
  int threads = 1;  // --threads: the library's thread count for the run (core::set_num_threads)
  // --task and --observation. Flocking with the engineered features runs the swarm pipeline
  // (sim/train, sim/eval); any other task or the raw observation runs the task pipeline
  // (sim/tasks, app/task_command.h) with the same subcommand's fields.
  sim::TaskConfig task;
  bool task_pipeline = false;
  int64_t task_steps = 0;  // train/sweep --steps, or the task's default
  TrainJob train;
  EvalCommand eval;
  RolloutCommand rollout;
  SweepOptions sweep;
  DemoOptions demo;
};

}  // namespace cvgnn::app
