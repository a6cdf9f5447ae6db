// The `cvgnn` command line, in two steps: parse_command_line turns an argument vector into a
// ParsedCommand (pure: no files touched, no work run, never throws, so a fuzzer can feed it
// anything), and run_command checks the paths and runs it. docs/reliability.md
// lists every flag's range, the exit codes and the limits.
//
//   exit 0: done (or help printed); 1: the work failed (message names what); 2: a bad flag,
//   value or path, found before any work starts.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "cvgnn/sim/experiments.h"

namespace cvgnn::sim {

inline constexpr int kExitSuccess = 0;
inline constexpr int kExitFailure = 1;  // runtime failure
inline constexpr int kExitUsage = 2;    // bad flag, value or path

struct EvalCommand {
  std::string model;       // a model file, or empty and `controller` given
  std::string controller;  // "nominal" or "decentralized"
  std::string out;         // output directory
  int64_t episodes = 50;
  uint64_t first_seed = kFirstTestSeed;
  int threads = 2;
  SwarmConfig env;         // with the reset for its size (SwarmConfig::choose_reset_for_size)
  RolloutOptions options;  // steps (record_min_distance off)
};

struct RolloutCommand {
  std::string model, controller;
  std::string out;         // trajectory CSV, streamed (TrajectoryCsvWriter); optional with `html`
  std::string html;        // the viewer page (rollout_html.h), optional
  int64_t html_every = 1;  // the page keeps every html_every-th state (and the last)
  // Side by side on the page, from the same seed: "nominal", "decentralized" or model files
  // (`--compare nominal,inv.json,base.json`; instead of model / controller, needs html).
  std::vector<std::string> compare;
  uint64_t seed = kFirstTestSeed;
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
  TrainJob train;
  EvalCommand eval;
  RolloutCommand rollout;
  SweepOptions sweep;
  DemoOptions demo;
};

// `args` without the program name. Checks every value against its range, the flags against each
// other (--resume needs --checkpoint; --model or --controller) and the memory the run would need
// against this machine's memory; reads nothing but the memory limit.
ParsedCommand parse_command_line(const std::vector<std::string>& args) noexcept;

// The problem with the command's paths, or "" when none: an output that is empty, a directory
// where a file is expected (or the reverse), a device node or other non-regular file, a
// directory that cannot be created or written, a trajectory larger than the free space; an
// input model file that does not exist or is not a regular file. Creates the output
// directories (and removes a probe file it writes into each).
std::string check_paths(const ParsedCommand& command);

// Prints help or the parse error, or checks the paths (exit 2 on a problem) and runs the work
// (exit 1 with a message on failure, "out of memory: ..." for std::bad_alloc). Never throws.
int run_command(const ParsedCommand& command, std::ostream& out, std::ostream& err) noexcept;

// parse_command_line + run_command on std::cout / std::cerr.
int command_main(int argc, char** argv) noexcept;

}  // namespace cvgnn::sim
