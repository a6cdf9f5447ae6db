// Shared by the sim tests: random swarm states, the small DAgger configuration the training
// tests start from, and running this build's `cvgnn` binary.
#pragma once

#include <sys/wait.h>

#include <cmath>
#include <complex>
#include <cstdio>
#include <numbers>
#include <string>

#include "cvgnn/core/random.h"
#include "cvgnn/sim/env/swarm.h"
#include "cvgnn/sim/train/dagger.h"
#include "cvgnn/sim/train/training_recipe.h"
#include "support/nn_support.h"

namespace cvgnn::testing {

// N agents uniform in a square of side `side`, no two closer than `spacing` (so the distance
// floor stays out of comparisons with exact formulas), velocities uniform in [-3, 3]^2, random
// frames.
inline sim::SwarmState random_state(core::Generator& gen, int64_t n, double side,
                                    double spacing = 0.02) {
  sim::SwarmState s;
  for (int64_t i = 0; i < n; ++i) {
    std::complex<double> p;
    bool clear = false;
    while (!clear) {
      p = {gen.uniform(0, side), gen.uniform(0, side)};
      clear = true;
      for (const auto& q : s.positions) clear = clear && std::abs(p - q) >= spacing;
    }
    s.positions.push_back(p);
    s.velocities.push_back({gen.uniform(-3, 3), gen.uniform(-3, 3)});
    s.thetas.push_back(gen.uniform(-std::numbers::pi, std::numbers::pi));
  }
  return s;
}

// A DAgger run small enough for a test to train in a fraction of a second (4 episodes of 20
// steps, 20 agents, 2 layers of width 4), checkpointing every 2 episodes. Tests that need
// another size or seed change those fields of it.
// It starts from recipe "paper-2026" (a FIFO buffer, no selection), which tests of the recipe's
// options switch on one at a time.
inline sim::DaggerConfig tiny_dagger_config(const std::string& arch = "invariant") {
  sim::DaggerConfig c = sim::recipe_config("paper-2026", arch);
  c.env.num_agents = 20;
  c.arch = arch;
  c.layers = 2;
  c.width = 4;
  c.episodes = 4;
  c.steps = 20;
  c.updates_per_episode = 5;
  c.batch_size = 4;
  c.buffer_capacity = 50;  // smaller than the transitions of the run: the FIFO drops old ones
  c.checkpoint_every = 2;
  c.seed = 3;
  c.learning_rate = 0.02;  // large enough that Adam's moments visibly shape each step
  return c;
}

// Running this build's `cvgnn` binary through the shell, for the tests of the command as a user
// runs it: only in the test programs that define CVGNN_CLI_PATH.
#ifdef CVGNN_CLI_PATH
struct CliRun {
  int exit_code;       // -1 when the command did not exit normally
  std::string output;  // stderr, and stdout unless `redirect` sends it elsewhere
};

// `args` is one shell string; `redirect` is applied to stdout after stderr joined the collected
// output (e.g. ">/dev/full", ">&-").
inline CliRun run_cli(const std::string& args, const std::string& redirect = "") {
  const std::string command = std::string(CVGNN_CLI_PATH) + " " + args + " 2>&1 " + redirect;
  std::FILE* pipe = ::popen(command.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::string output;
  char buffer[4096];
  for (size_t got; (got = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;)
    output.append(buffer, got);
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}
#endif

}  // namespace cvgnn::testing
