// Rollouts to watch: one self-contained HTML page (inline script and style, the episode embedded
// as JSON, drawn on canvases, no network access) that animates recorded episodes side by side,
// e.g. the nominal controller and trained models from the same initial state (the same seed).
//
//   RolloutOptions options;                 // steps, ...
//   std::vector<RolloutRecording> runs;
//   for (const std::string& actor : {"nominal", "inv.json"})
//     runs.push_back(record_actor(actor, actor != "nominal", env, seed, options, /*every=*/1));
//   write_rollout_page("rollout.html", runs, env, seed);
//
// The page shows each agent (a dot), its velocity (magenta arrow) and body-frame axes (red x,
// green y), the communication graph on demand (edges j -> i iff |p_i - p_j| < R, recomputed
// from the positions), play / pause, a time slider, the playback speed, and the velocity-variance
// curve of every run with a cursor at the shown time. Its element #viewer-status holds
// "frames=F agents=N1,N2,... runs=R errors=E" (the agents drawn in each panel at the last draw)
// and #viewer-errors any script error or console.error, for tests in a headless browser.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cvgnn/sim/eval/rollout.h"

namespace cvgnn::sim {

// One recorded episode, as the page shows it.
struct RolloutRecording {
  std::string name;                  // shown above its panel
  int64_t every = 1;                 // the stride between frames
  std::vector<int64_t> frame_steps;  // the steps of `frames`: 0, every, 2*every, ..., and the last
  std::vector<SwarmState> frames;
  std::vector<double> variance;  // steps + 1 values: after the reset, then after every step
  double cost = 0.0;
  double final_variance = 0.0;
};

// Keeps every `every`-th state of a rollout (and always the last), as an on_state callback.
class RolloutRecorder {
 public:
  RolloutRecorder(std::string name, int64_t steps, int64_t every);
  void record(int64_t step, const SwarmState& state);
  // Fills the variance series, cost and final variance from the finished rollout (which must
  // have recorded its series) and returns the recording.
  RolloutRecording finish(const RolloutResult& result);

 private:
  RolloutRecording recording_;
  int64_t steps_, every_;
};

// One episode of `actor` from `seed`: "nominal", "decentralized" or "oracle:L" (is_model false;
// controller_names.h), or a model file (is_model true, named by the file's stem and its
// architecture). `options.on_state`, when set, still sees every state (e.g. a
// TrajectoryCsvWriter); the series are always recorded.
RolloutRecording record_actor(const std::string& actor, bool is_model, const SwarmConfig& env,
                              uint64_t seed, RolloutOptions options, int64_t every);

// The same from a rollout that kept its trajectory (record_trajectory): every `every`-th state.
RolloutRecording recording_from_result(std::string name, const RolloutResult& result,
                                       int64_t every);

// Bytes of the page for `runs` episodes of `frames` frames of N agents, about: numbers are
// written with 4 significant digits, about 36 bytes per agent and frame, plus about 12 bytes
// per step of the variance curves and 40 kB of script and style.
double rollout_page_bytes(int64_t runs, int64_t frames, int64_t num_agents, int64_t steps);

// The page (HTML text). All recordings must come from the same environment and seed, hold the
// same frames and at least one frame each; core::Error otherwise. `metric` names the curve
// (RolloutRecording::variance holds a task's error series for the other tasks, docs/tasks.md).
std::string rollout_page_html(const std::vector<RolloutRecording>& runs, const SwarmConfig& env,
                              uint64_t seed, const std::string& title = "cvgnn rollout",
                              const std::string& metric = "velocity variance");
// The page written atomically to `path`.
void write_rollout_page(const std::string& path, const std::vector<RolloutRecording>& runs,
                        const SwarmConfig& env, uint64_t seed,
                        const std::string& title = "cvgnn rollout",
                        const std::string& metric = "velocity variance");

}  // namespace cvgnn::sim
