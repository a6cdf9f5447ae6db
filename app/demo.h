// `cvgnn demo` and the figures of an experiment directory: the application's use of the sweep
// (sim/experiments/experiments.h) and of its plotting script, plots.py.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

namespace cvgnn::app {

struct DemoOptions {
  std::string out = "results/demo";
  int64_t episodes = 150;
  int64_t test_episodes = 50;
  int threads = 2;
};
// A small sweep (2 layers, width 8, both architectures) into `out`, its results.md printed, and
// the figures when matplotlib is there.
void run_demo(const DemoOptions& options);

// The plotting script for the program at `program` (its path): $CVGNN_PLOT_SCRIPT when set,
// else <bin>/../share/cvgnn/plots.py (installed) or <bin>/share/cvgnn/plots.py (the build tree),
// <bin> the program's folder; empty when none exists.
std::filesystem::path find_plot_script(const std::filesystem::path& program);

// Runs plots.py (matplotlib) on an experiment directory; returns false, with a message on
// stderr, when the script, Python or matplotlib is not available.
bool make_figures(const std::string& experiment_dir);

}  // namespace cvgnn::app
