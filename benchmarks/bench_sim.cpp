// The swarm environment at the sizes of issue 5: a 200-step episode (reset, observation with
// graph and features, expert, integration) at N = 100, 1000 and 10000, and radius_graph at 100,
// 10k and 1M points at the reference density.
#include <benchmark/benchmark.h>

#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

#include "cvgnn/core/random.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/sim/sim.h"

namespace {

using namespace cvgnn;

// Larger swarms keep the reference density of N = 100 (disk radius 100^(1/4) * sqrt(N / 100),
// about 8 neighbours each), so the cost per agent is comparable; the reference disk N^(1/4)
// itself packs sqrt(N) times more agents per area (see BM_EpisodeReferenceDisk). Whole-
// configuration rejection is only feasible near N = 100, so larger resets place agents one by one.
sim::SwarmConfig config_for(int64_t n, bool reference_disk = false) {
  sim::SwarmConfig c;
  c.num_agents = n;
  if (n > 200) {
    c.reset_rejection = sim::ResetRejection::kPerAgent;
    if (!reference_disk) c.reset_disk_radius = std::pow(100.0, 0.25) * std::sqrt(n / 100.0);
  }
  return c;
}

// Reset, then 200 x (observe: radius graph + features; controller; ZOH step).
void run_episodes(benchmark::State& state, const sim::SwarmConfig& config,
                  sim::ControllerMode mode) {
  const sim::NominalController controller(config, mode);
  sim::Swarm swarm(config);
  sim::Observation obs;
  sim::NominalActions actions;
  uint64_t seed = 0;
  int64_t edges = 0;
  for (auto _ : state) {
    swarm.reset(seed++ % 16);
    for (int t = 0; t < 200; ++t) {
      sim::observe(swarm.state(), config, t, obs);
      controller.compute(swarm.state(), &obs.edges, actions);
      swarm.step(actions.global);
      edges += obs.edges.size();
      benchmark::DoNotOptimize(obs.features.data());
    }
  }
  state.counters["edges/step"] =
      static_cast<double>(edges) / (200.0 * static_cast<double>(state.iterations()));
}

void BM_Episode(benchmark::State& state, sim::ControllerMode mode) {
  run_episodes(state, config_for(state.range(0)), mode);
}
BENCHMARK_CAPTURE(BM_Episode, expert, sim::ControllerMode::kCentralized)
    ->Arg(100)
    ->Arg(1000)
    ->Arg(10000)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Episode, decentralized, sim::ControllerMode::kDecentralized)
    ->Arg(100)
    ->Arg(1000)
    ->Arg(10000)
    ->Unit(benchmark::kMillisecond);

void BM_EpisodeReferenceDisk(benchmark::State& state) {
  run_episodes(state, config_for(state.range(0), true), sim::ControllerMode::kCentralized);
}
BENCHMARK(BM_EpisodeReferenceDisk)
    ->Arg(1000)
    ->Arg(10000)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// The full rollout: the same loop plus every per-step metric (variance, min distance,
// components).
void BM_Rollout(benchmark::State& state) {
  const sim::SwarmConfig config = config_for(state.range(0));
  const sim::NominalController expert(config);
  uint64_t seed = 0;
  for (auto _ : state) {
    sim::RolloutResult r = sim::rollout(config, seed++ % 16, expert);
    benchmark::DoNotOptimize(r.cost);
  }
}
BENCHMARK(BM_Rollout)->Arg(100)->Arg(1000)->Unit(benchmark::kMillisecond);

void BM_Reset(benchmark::State& state) {
  sim::Swarm swarm(config_for(state.range(0)));
  uint64_t seed = 0, attempts = 0;
  for (auto _ : state) {
    swarm.reset(seed++);
    attempts += swarm.reset_attempts();
  }
  state.counters["attempts"] =
      static_cast<double>(attempts) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_Reset)->Arg(100)->Arg(1000)->Arg(10000)->Unit(benchmark::kMicrosecond);

// The expert's O(N^2) definition would need N^2 pair terms; ours is O(N + E) (see docs/sim.md).
void BM_Expert(benchmark::State& state) {
  const sim::SwarmConfig config = config_for(state.range(0));
  sim::Swarm swarm(config);
  swarm.reset(1);
  const sim::NominalController expert(config);
  for (auto _ : state) benchmark::DoNotOptimize(expert(swarm.state()).global.data());
}
BENCHMARK(BM_Expert)->Arg(100)->Arg(1000)->Arg(10000)->Unit(benchmark::kMicrosecond);

// Uniform points at the reference reset density at N = 100 (100 / (pi * sqrt(100)) per unit
// area, about 10 neighbours within r = 1).
void BM_RadiusGraph(benchmark::State& state) {
  const int64_t n = state.range(0);
  const double side = std::sqrt(static_cast<double>(n) / (100.0 / (std::numbers::pi * 10.0)));
  core::Generator gen(7);
  std::vector<std::complex<double>> points(n);
  for (auto& p : points) p = {gen.uniform(0, side), gen.uniform(0, side)};
  int64_t edges = 0;
  for (auto _ : state) {
    graph::EdgeList e = graph::radius_graph(points, 1.0);
    edges = e.size();
    benchmark::DoNotOptimize(e.src.data());
  }
  state.counters["edges"] = static_cast<double>(edges);
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_RadiusGraph)->Arg(100)->Arg(10000)->Arg(1000000)->Unit(benchmark::kMicrosecond);

// The same into a reused edge list (what the simulator does each step): no fresh memory, so no
// page faults once warm; on this machine first-touch page faults cost more than the search.
void BM_RadiusGraphReused(benchmark::State& state) {
  const int64_t n = state.range(0);
  const double side = std::sqrt(static_cast<double>(n) / (100.0 / (std::numbers::pi * 10.0)));
  core::Generator gen(7);
  std::vector<std::complex<double>> points(n);
  for (auto& p : points) p = {gen.uniform(0, side), gen.uniform(0, side)};
  graph::EdgeList edges;
  graph::radius_graph(points, 1.0, edges);  // warm up
  for (auto _ : state) {
    graph::radius_graph(points, 1.0, edges);
    benchmark::DoNotOptimize(edges.src.data());
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_RadiusGraphReused)->Arg(100)->Arg(10000)->Arg(1000000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
