// The ranges of the numbers a run takes, one place for the `cvgnn` command (app/command_line.cpp)
// and the Python API (python/src/sim.cpp), so that both accept exactly the same values.
// docs/reliability.md lists them; `cvgnn <command> --help` prints each flag's.
#pragma once

#include <cstdint>

namespace cvgnn::sim::limits {

constexpr int64_t kMinAgents = 3;  // N = 2 can never give every agent 2 neighbours
constexpr int64_t kMaxAgents = 1'000'000;
constexpr int64_t kMaxSteps = 10'000'000;
constexpr int64_t kMaxEvalEpisodes = 1'000'000;
constexpr int64_t kMaxTrainEpisodes = 10'000'000;
constexpr int64_t kMaxSweepTestEpisodes = 100'000;
// `cvgnn eval --bounds K`: the oracles 1..K beside the evaluated run (an L-layer GNN sees L + 1
// hops; K = 8 covers the sweep's L = 2..4 with room).
constexpr int64_t kMaxBoundsHops = 8;
// Velocities, accelerations and radii up to 1e6, dt <= 1 and 10^7 steps keep every state and
// metric below about 1e34, far from overflow, for any actor that obeys |u| <= u_max.
constexpr double kMaxSpeed = 1e6;
constexpr double kMaxRadius = 1e6;
constexpr double kMaxDt = 1.0;
constexpr double kMaxSigmaFrame = 10.0;  // rad per step; beyond pi the frames are uniform anyway
// The model predicts u / scale in single precision: from 1e-6 up the targets stay below 1e12
// (|u| <= 1e6) and their squared errors far inside the float range; a scale such as 4.9e-324
// makes them inf.
constexpr double kMinActionScale = 1e-6;
constexpr double kMaxActionScale = 1e6;
constexpr double kMaxLearningRate = 1.0;
constexpr int64_t kMaxJobs = 64;
constexpr int64_t kMaxSeeds = 1000;
constexpr int64_t kMaxLayers = 64;
constexpr int64_t kMaxWidth = 4096;
constexpr int64_t kMaxUpdates = 1'000'000;
constexpr int64_t kMaxBatch = 10'000;  // transitions per minibatch
constexpr int64_t kMaxValidationEpisodes = 100'000;
constexpr double kMaxGradClip = 1e6;
// Replay-buffer transitions (--buffer); the memory estimate refuses what the machine cannot hold.
constexpr int64_t kMaxBufferTransitions = 1'000'000'000;

}  // namespace cvgnn::sim::limits
