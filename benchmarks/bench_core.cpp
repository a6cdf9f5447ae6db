// Engine micro-benchmarks: per-op overhead on tiny tensors, a bias add, complex GEMM,
// gather/scatter-add.
// Run: build/benchmarks/bench_core (see docs/benchmarks.md for recorded figures).
#include <benchmark/benchmark.h>

#include "cvgnn/core/core.h"

using namespace cvgnn::core;

// The fixed cost of one op: 1x1 add, forward + backward (two leaves, one result, one sum).
static void BM_AddForwardBackward_1x1(benchmark::State& state) {
  Variable<double> a(Tensor<double>::ones({1, 1}), true), b(Tensor<double>::ones({1, 1}), true);
  const Tensor<double> seed = Tensor<double>::ones({1, 1});
  for (auto _ : state) {
    auto c = add(a, b);
    c.backward(seed);
    benchmark::DoNotOptimize(a.grad().data());
    a.zero_grad();
    b.zero_grad();
  }
}
BENCHMARK(BM_AddForwardBackward_1x1);

static void BM_AddForward_1x1(benchmark::State& state) {
  Variable<double> a(Tensor<double>::ones({1, 1}), true), b(Tensor<double>::ones({1, 1}), true);
  for (auto _ : state) {
    auto c = add(a, b);
    benchmark::DoNotOptimize(c.value().data());
  }
}
BENCHMARK(BM_AddForward_1x1);

static void BM_AddForward_1x1_NoGrad(benchmark::State& state) {
  Variable<double> a(Tensor<double>::ones({1, 1})), b(Tensor<double>::ones({1, 1}));
  NoGradGuard guard;
  for (auto _ : state) {
    auto c = add(a, b);
    benchmark::DoNotOptimize(c.value().data());
  }
}
BENCHMARK(BM_AddForward_1x1_NoGrad);

// A bias: x [rows, cols] + b [cols], forward and forward + backward (b's gradient sums the
// rows). The layers' shapes: the paper's batch of 32 graphs (3200 rows) and the scaled case.
static void BM_BiasAdd(benchmark::State& state) {
  const int64_t rows = state.range(0), cols = state.range(1);
  const bool backward = state.range(2) != 0;
  Generator gen(1);
  Variable<float> x(Tensor<float>::randn({rows, cols}, gen), true);
  Variable<float> b(Tensor<float>::randn({cols}, gen), true);
  const Tensor<float> seed = Tensor<float>::ones({rows, cols});
  for (auto _ : state) {
    auto y = add(x, b);
    if (backward) {
      y.backward(seed);
      benchmark::DoNotOptimize(b.grad().data());
      x.zero_grad();
      b.zero_grad();
    }
    benchmark::DoNotOptimize(y.value().data());
  }
}
BENCHMARK(BM_BiasAdd)
    ->ArgsProduct({{3200, 100000}, {16, 32}, {0, 1}})
    ->ArgNames({"rows", "cols", "bwd"});

// Complex matmul [m, 64] @ [64, 32], forward and forward + backward.
template <class T>
static void BM_Matmul(benchmark::State& state) {
  const int64_t m = state.range(0), k = 64, n = 32;
  const bool backward = state.range(1) != 0;
  Generator gen(0);
  Variable<T> a(Tensor<T>::randn({m, k}, gen), true), b(Tensor<T>::randn({k, n}, gen), true);
  const Tensor<T> seed = Tensor<T>::ones({m, n});
  for (auto _ : state) {
    auto c = matmul(a, b);
    if (backward) {
      c.backward(seed);
      a.zero_grad();
      b.zero_grad();
    }
    benchmark::DoNotOptimize(c.value().data());
  }
  // A complex multiply-add is 8 real flops; forward+backward does three products.
  const double flops = (is_complex_v<T> ? 8.0 : 2.0) * m * k * n * (backward ? 3 : 1);
  state.counters["GFLOP/s"] = benchmark::Counter(
      flops, benchmark::Counter::kIsIterationInvariantRate, benchmark::Counter::kIs1000);
}
BENCHMARK_TEMPLATE(BM_Matmul, cfloat)->ArgsProduct({{100, 3200}, {0, 1}})->ArgNames({"m", "bwd"});
BENCHMARK_TEMPLATE(BM_Matmul, cdouble)->ArgsProduct({{100, 3200}, {0, 1}})->ArgNames({"m", "bwd"});
BENCHMARK_TEMPLATE(BM_Matmul, float)->ArgsProduct({{100, 3200}, {0, 1}})->ArgNames({"m", "bwd"});

// Gather 30000 rows of 32 complex channels from a 3000-row table, then scatter-add them back:
// the access pattern of message passing over ~30000 edges.
static void BM_GatherScatter(benchmark::State& state) {
  const int64_t rows = 30000, nodes = 3000, channels = 32;
  const bool backward = state.range(0) != 0;
  Generator gen(0);
  std::vector<int64_t> src(rows), dst(rows);
  for (int64_t e = 0; e < rows; ++e) {
    src[e] = gen.below(nodes);
    dst[e] = gen.below(nodes);
  }
  Index src_index(src), dst_index(dst);
  Variable<cfloat> x(Tensor<cfloat>::randn({nodes, channels}, gen), true);
  Variable<cfloat> zero(Tensor<cfloat>::zeros({nodes, channels}));
  const Tensor<cfloat> seed = Tensor<cfloat>::ones({nodes, channels});
  for (auto _ : state) {
    auto out = index_add(zero, dst_index, index_select(x, src_index));
    if (backward) {
      out.backward(seed);
      x.zero_grad();
    }
    benchmark::DoNotOptimize(out.value().data());
  }
  state.counters["rows/s"] =
      benchmark::Counter(double(rows), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_GatherScatter)->Arg(0)->Arg(1)->ArgName("bwd");

BENCHMARK_MAIN();
