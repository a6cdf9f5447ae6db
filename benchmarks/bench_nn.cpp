// The paper's two models at its sizes (2x8, 3x16, 4x32), in float: forward, and one training
// step (forward + backward + Adam), on one 100-node graph and on a batch of 32 such graphs.
//
// Graphs (seeded, so runs and the PyTorch comparison see the same ones): 100 positions uniform
// in a disk of radius sqrt(10), edges for |p_i - p_j| < 1 (about 1000 directed edges), frame
// angles U(0, 2 pi) giving rot_ij and phi_ij; features and targets standard normal.
#include <benchmark/benchmark.h>

#include <cmath>

#include "benchmark_graphs.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/optim/optimizer.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {

// Times forward (train = false) or a whole training step of `model` on (x, target).
template <class Model, class In, class Out, class Loss>
void run_model(benchmark::State& state, bool train, const graph::Graph& g, Model& model,
               const Variable<In>& x, const Variable<Out>& target, Loss loss_fn) {
  nn::Adam<float> adam(model.parameters(), {1e-3});
  for (auto _ : state) {
    if (train) {
      adam.zero_grad();
      auto loss = loss_fn(model.forward(x, g), target);
      loss.backward();
      adam.step();
      benchmark::DoNotOptimize(loss.value().data());
    } else {
      NoGradGuard inference;
      auto y = model.forward(x, g);
      benchmark::DoNotOptimize(y.value().data());
    }
  }
  state.counters["nodes"] = double(g.num_nodes());
  state.counters["edges"] = double(g.num_edges());
}

void run_invariant(benchmark::State& state, const graph::Graph& g, int64_t layers, int64_t width,
                   bool train) {
  Generator gen(1);
  nn::InvariantGNN<float> model(width, layers, gen);
  const Variable<cfloat> x(Tensor<cfloat>::randn({g.num_nodes(), 3}, gen));
  const Variable<cfloat> target(Tensor<cfloat>::randn({g.num_nodes(), 1}, gen));
  run_model(state, train, g, model, x, target,
            [](const auto& y, const auto& t) { return nn::mean_squared_modulus(y, t); });
}

void run_baseline(benchmark::State& state, const graph::Graph& g, int64_t layers, int64_t width,
                  bool train) {
  Generator gen(1);
  nn::BaselineGNN<float> model(width, layers, gen);
  const Variable<float> x(Tensor<float>::randn({g.num_nodes(), 6}, gen));
  const Variable<float> target(Tensor<float>::randn({g.num_nodes(), 2}, gen));
  run_model(state, train, g, model, x, target,
            [](const auto& y, const auto& t) { return nn::mean_squared_norm(y, t); });
}

// range(0) = layers, range(1) = width, range(2) = graphs in the batch, range(3) = train step?
void BM_Invariant(benchmark::State& state) {
  run_invariant(state, benchmarks::paper_graph_batch(state.range(2)), state.range(0),
                state.range(1), state.range(3) != 0);
}

void BM_Baseline(benchmark::State& state) {
  run_baseline(state, benchmarks::paper_graph_batch(state.range(2)), state.range(0), state.range(1),
               state.range(3) != 0);
}

// The scaled case of the PyTorch comparison (benchmarks::scaled_graph): width 32, 2 layers.
// range(0) = train step?
void BM_ScaledInvariant(benchmark::State& state) {
  run_invariant(state, benchmarks::scaled_graph(), 2, 32, state.range(0) != 0);
}

void BM_ScaledBaseline(benchmark::State& state) {
  run_baseline(state, benchmarks::scaled_graph(), 2, 32, state.range(0) != 0);
}

void paper_sizes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"L", "W", "graphs", "train"});
  for (int graphs : {1, 32})
    for (auto [layers, width] : {std::pair{2, 8}, {3, 16}, {4, 32}})
      for (int train : {0, 1}) b->Args({layers, width, graphs, train});
  b->Unit(benchmark::kMicrosecond);
}

}  // namespace

BENCHMARK(BM_Invariant)->Apply(paper_sizes);
BENCHMARK(BM_Baseline)->Apply(paper_sizes);
BENCHMARK(BM_ScaledInvariant)->Arg(0)->Arg(1)->ArgName("train")->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ScaledBaseline)->Arg(0)->Arg(1)->ArgName("train")->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
