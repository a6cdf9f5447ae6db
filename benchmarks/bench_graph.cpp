// Message-passing benchmarks: the fused rotated_mean (CSR forward, transposed-CSR backward)
// against the unfused path from core ops (index_select -> mul -> index_add -> div), complex<float>;
// the attention / GCN aggregations (rotated_aggregate with per-edge, per-head weights, and
// edge_softmax) at the paper's batch size against their compositions from core ops; GAT's scores
// (additive_attention) and a GAT layer's whole aggregation (attention_aggregate).
// Run: build/benchmarks/bench_graph (figures in docs/benchmarks.md, section "graph").
#include <benchmark/benchmark.h>

#include "benchmark_graphs.h"
#include "cvgnn/core/core.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/graph_batch.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"

using namespace cvgnn::core;
using cvgnn::graph::EdgeList;
using cvgnn::graph::Graph;

namespace {

// A graph of n nodes with ~n * degree edges. "local": node i receives from degree random nodes
// within +-2*degree of i (like a radius graph of sorted points: neighbours' rows are close in
// memory); otherwise from uniformly random nodes (the cache-unfriendly worst case).
Graph make_graph(int64_t n, int64_t degree, bool local, uint64_t seed = 1) {
  Generator gen(seed);
  EdgeList edges;
  edges.src.reserve(n * degree);
  edges.dst.reserve(n * degree);
  for (int64_t i = 0; i < n; ++i)
    for (int64_t d = 0; d < degree; ++d) {
      int64_t j = local ? i - 2 * degree + int64_t(gen.below(4 * degree + 1))
                        : int64_t(gen.below(uint64_t(n)));
      j = std::clamp<int64_t>(j, 0, n - 1);
      edges.src.push_back(j);
      edges.dst.push_back(i);
    }
  std::vector<double> theta(n);
  for (double& t : theta) t = gen.uniform(0.0, 6.283185307179586);
  return Graph::from_orientations(n, edges, theta);
}

template <class T>
Variable<T> unfused_rotated_mean(const Variable<T>& x, const Graph& g, const Variable<T>& rot,
                                 const Variable<T>& divisor, const Variable<T>& zeros) {
  Variable<T> messages = mul(index_select(x, g.src()), rot);
  return div(index_add(zeros, g.dst(), messages), divisor);
}

template <class T>
Tensor<T> cast(const Tensor<cdouble>& t) {
  Tensor<T> out(t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) out[i] = T(t[i]);
  return out;
}
template <class T>
Tensor<T> cast(const Tensor<double>& t) {
  Tensor<T> out(t.shape());
  for (int64_t i = 0; i < t.numel(); ++i) out[i] = T(real_t<T>(t[i]));
  return out;
}

// Args: nodes, edges per node, channels, backward (0/1), fused (0/1), local (0/1).
void BM_RotatedMean(benchmark::State& state) {
  using T = cfloat;
  const int64_t n = state.range(0), degree = state.range(1), c = state.range(2);
  const bool backward = state.range(3) != 0, fused = state.range(4) != 0,
             local = state.range(5) != 0;
  const Graph g = make_graph(n, degree, local);
  Generator gen(2);
  Variable<T> x(Tensor<T>::randn({n, c}, gen), true);
  const Tensor<T> seed = Tensor<T>::randn({n, c}, gen);
  // The unfused path's constants are built once, as a layer would cache them.
  const Variable<T> rot(cast<T>(g.rotation_tensor()));
  const Variable<T> divisor(cast<T>(g.mean_divisor_tensor()));
  const Variable<T> zeros(Tensor<T>::zeros({n, c}));
  for (auto _ : state) {
    Variable<T> y =
        fused ? cvgnn::graph::rotated_mean(x, g) : unfused_rotated_mean(x, g, rot, divisor, zeros);
    if (backward) {
      y.backward(seed);
      benchmark::DoNotOptimize(x.grad().data());
      x.zero_grad();
    }
    benchmark::DoNotOptimize(y.value().data());
  }
  state.counters["edges"] = double(g.num_edges());
  // One complex multiply-add per edge and channel (8 real flops), twice with backward.
  state.counters["GFLOP/s"] =
      benchmark::Counter(8.0 * double(g.num_edges()) * double(c) * (backward ? 2 : 1) *
                             double(state.iterations()) * 1e-9,
                         benchmark::Counter::kIsRate);
}

void RotatedMeanArgs(benchmark::internal::Benchmark* b) {
  for (int backward : {0, 1})
    for (int fused : {1, 0}) {
      for (int c : {8, 16, 32}) b->Args({100, 10, c, backward, fused, 0});
      b->Args({100000, 10, 32, backward, fused, 1});
      b->Args({100000, 10, 32, backward, fused, 0});
    }
  // The scaled invariant model's two aggregations: its 3 input channels and its 1 output.
  for (int backward : {0, 1})
    for (int c : {1, 3}) b->Args({100000, 10, c, backward, 1, 1});
  b->ArgNames({"nodes", "deg", "ch", "bwd", "fused", "local"});
}
BENCHMARK(BM_RotatedMean)->Apply(RotatedMeanArgs)->Unit(benchmark::kMicrosecond);

// mean_aggregate and edge_mean (the real baseline's aggregation), forward + backward, float.
void BM_RealBaselineAggregation(benchmark::State& state) {
  const int64_t n = state.range(0), degree = 10, c = state.range(1);
  const Graph g = make_graph(n, degree, true);
  Generator gen(3);
  Variable<float> x(Tensor<float>::randn({n, c}, gen), true);
  Variable<float> phi(cast<float>(g.angle_tensor()), true);
  const Tensor<float> seed_x = Tensor<float>::randn({n, c}, gen);
  const Tensor<float> seed_e = Tensor<float>::randn({n, 1}, gen);
  for (auto _ : state) {
    auto a = cvgnn::graph::mean_aggregate(x, g);
    auto e = cvgnn::graph::edge_mean(phi, g);
    a.backward(seed_x);
    e.backward(seed_e);
    benchmark::DoNotOptimize(x.grad().data());
    x.zero_grad();
    phi.zero_grad();
  }
}
BENCHMARK(BM_RealBaselineAggregation)
    ->Args({100, 16})
    ->Args({100000, 32})
    ->ArgNames({"nodes", "ch"})
    ->Unit(benchmark::kMicrosecond);

// rotated_aggregate with per-head edge weights (the attention layer's aggregation): 32 paper
// graphs collated (3200 nodes, 27 602 edges), complex<float> x [N, C] of order 1 and real weights
// [E, H] that require grad. Args: channels, heads (0: no weights, the rotated_mean kernel, for
// reference), backward, fused. The unfused path is what a user composes from core ops: gather,
// rotate, weight per head, index_add.
void BM_WeightedRotatedAggregate(benchmark::State& state) {
  using T = cfloat;
  const int64_t c = state.range(0), heads = state.range(1);
  const bool backward = state.range(2) != 0, fused = state.range(3) != 0;
  const Graph g = cvgnn::benchmarks::paper_graph_batch(32);
  const int64_t n = g.num_nodes(), e = g.num_edges();
  Generator gen(4);
  Variable<T> x(Tensor<T>::randn({n, c}, gen), true);
  Variable<float> w(Tensor<float>::uniform({e, std::max<int64_t>(heads, 1)}, gen), true);
  const Tensor<T> seed = Tensor<T>::randn({n, c}, gen);
  const auto orders = cvgnn::graph::RotationOrders::uniform(c, 1);
  const Variable<T> rot(cast<T>(g.rotation_tensor()));
  const Variable<T> zeros(Tensor<T>::zeros({n, c}));
  const Variable<T> divisor(cast<T>(g.mean_divisor_tensor()));
  for (auto _ : state) {
    Variable<T> y;
    if (fused && heads == 0) {  // for reference: no weights, the paper's rotated_mean kernel
      y = cvgnn::graph::rotated_aggregate(x, g, orders, cvgnn::graph::Reduction::kMean);
    } else if (fused) {
      y = cvgnn::graph::rotated_aggregate(x, g, orders, cvgnn::graph::Reduction::kSum, w);
    } else if (heads == 0) {
      y = unfused_rotated_mean(x, g, rot, divisor, zeros);
    } else {
      Variable<T> m = mul(index_select(x, g.src()), rot);
      Variable<T> wc = reshape(to_complex(w), {e, heads, 1});
      m = reshape(mul(reshape(m, {e, heads, c / heads}), wc), {e, c});
      y = index_add(zeros, g.dst(), m);
    }
    if (backward) {
      y.backward(seed);
      benchmark::DoNotOptimize(x.grad().data());
      if (w.has_grad()) benchmark::DoNotOptimize(w.grad().data());
      x.zero_grad();
      w.zero_grad();
    }
    benchmark::DoNotOptimize(y.value().data());
  }
  state.counters["edges"] = double(e);
}
// Heads split the channels, so only the counts that divide them are run.
BENCHMARK(BM_WeightedRotatedAggregate)
    ->Apply([](benchmark::internal::Benchmark* b) {
      for (int64_t c : {1, 8, 32})
        for (int64_t heads : {0, 1, 4})
          if (heads == 0 || c % heads == 0)
            for (int64_t bwd : {0, 1})
              for (int64_t fused : {1, 0}) b->Args({c, heads, bwd, fused});
    })
    ->ArgNames({"ch", "heads", "bwd", "fused"})
    ->Unit(benchmark::kMicrosecond);

// edge_softmax of float scores [E, H] over the same 32-graph batch. Args: heads, backward, fused.
// The unfused path: per-node max (scatter_max), subtract, exp, scatter_sum, gather, divide.
void BM_EdgeSoftmax(benchmark::State& state) {
  const int64_t heads = state.range(0);
  const bool backward = state.range(1) != 0, fused = state.range(2) != 0;
  const Graph g = cvgnn::benchmarks::paper_graph_batch(32);
  const int64_t n = g.num_nodes(), e = g.num_edges();
  Generator gen(5);
  Variable<float> s(Tensor<float>::randn({e, heads}, gen), true);
  const Tensor<float> seed = Tensor<float>::randn({e, heads}, gen);
  for (auto _ : state) {
    Variable<float> a;
    if (fused) {
      a = cvgnn::graph::edge_softmax(s, g);
    } else {
      // The maximum is a constant shift (no gradient), as in PyG's softmax.
      Variable<float> top = cvgnn::graph::scatter_max(s.detach(), g.dst(), n);
      Variable<float> ex = exp(sub(s, index_select(top, g.dst())));
      Variable<float> total = cvgnn::graph::scatter_sum(ex, g.dst(), n);
      a = div(ex, index_select(total, g.dst()));
    }
    if (backward) {
      a.backward(seed);
      benchmark::DoNotOptimize(s.grad().data());
      s.zero_grad();
    }
    benchmark::DoNotOptimize(a.value().data());
  }
  state.counters["edges"] = double(e);
}
BENCHMARK(BM_EdgeSoftmax)
    ->ArgsProduct({{1, 4}, {0, 1}, {1, 0}})
    ->ArgNames({"heads", "bwd", "fused"})
    ->Unit(benchmark::kMicrosecond);

// additive_attention (GAT's scores and their softmax in one op) on the same batch: node logits
// a, b [N, H], alpha_e = softmax over i's incoming edges of leaky_relu(a_j + b_i). Args: heads,
// backward.
void BM_AdditiveAttention(benchmark::State& state) {
  const int64_t heads = state.range(0);
  const bool backward = state.range(1) != 0;
  const Graph g = cvgnn::benchmarks::paper_graph_batch(32);
  const int64_t n = g.num_nodes(), e = g.num_edges();
  Generator gen(6);
  Variable<float> a(Tensor<float>::randn({n, heads}, gen), true);
  Variable<float> b(Tensor<float>::randn({n, heads}, gen), true);
  const Tensor<float> seed = Tensor<float>::randn({e, heads}, gen);
  for (auto _ : state) {
    Variable<float> alpha = cvgnn::graph::additive_attention(a, b, g, 0.2f);
    if (backward) {
      alpha.backward(seed);
      benchmark::DoNotOptimize(a.grad().data());
      a.zero_grad();
      b.zero_grad();
    }
    benchmark::DoNotOptimize(alpha.value().data());
  }
  state.counters["edges"] = double(e);
}
BENCHMARK(BM_AdditiveAttention)
    ->ArgsProduct({{1, 4}, {0, 1}})
    ->ArgNames({"heads", "bwd"})
    ->Unit(benchmark::kMicrosecond);

// attention_aggregate (a GAT layer's softmax and weighted rotated sum as one op) on the same
// batch, at the toolkit models' layer shapes: 4 heads of 2, 4 or 8 order-1 channels (the hidden
// layers of the 2 x 8, 3 x 16 and 4 x 32 GAT models) and 1 head of 1 channel (their output
// layer). Args: heads, channels per head, backward.
void BM_AttentionAggregate(benchmark::State& state) {
  const int64_t heads = state.range(0), channels = heads * state.range(1);
  const bool backward = state.range(2) != 0;
  const Graph g = cvgnn::benchmarks::paper_graph_batch(32);
  const int64_t n = g.num_nodes();
  const auto orders = cvgnn::graph::RotationOrders::uniform(channels, 1);
  Generator gen(7);
  Variable<cfloat> x(Tensor<cfloat>::randn({n, channels}, gen), true);
  Variable<float> logits(Tensor<float>::randn({n, 2 * heads}, gen), true);
  const Tensor<cfloat> seed = Tensor<cfloat>::randn({n, channels}, gen);
  for (auto _ : state) {
    Variable<cfloat> y = cvgnn::graph::attention_aggregate(x, logits, g, orders, 0.2f);
    if (backward) {
      y.backward(seed);
      benchmark::DoNotOptimize(x.grad().data());
      x.zero_grad();
      logits.zero_grad();
    }
    benchmark::DoNotOptimize(y.value().data());
  }
  state.counters["edges"] = double(g.num_edges());
}
BENCHMARK(BM_AttentionAggregate)
    ->Args({4, 2, 0})
    ->Args({4, 2, 1})
    ->Args({4, 8, 0})
    ->Args({4, 8, 1})
    ->Args({1, 1, 0})
    ->Args({1, 1, 1})
    ->ArgNames({"heads", "per_head", "bwd"})
    ->Unit(benchmark::kMicrosecond);

// Graph construction (both CSRs, rotations from orientations) and batching 20 such graphs: the
// per-step cost of a training minibatch.
void BM_BuildGraph(benchmark::State& state) {
  const int64_t n = state.range(0), degree = 10;
  const Graph g = make_graph(n, degree, true);
  const EdgeList edges{g.src().values(), g.dst().values()};
  std::vector<double> theta(n, 0.5);
  for (auto _ : state) {
    Graph h = Graph::from_orientations(n, edges, theta);
    benchmark::DoNotOptimize(h.topology().in_ptr.data());
  }
}
BENCHMARK(BM_BuildGraph)->Arg(100)->Arg(100000)->Unit(benchmark::kMicrosecond);

// A DAgger minibatch's graph as the invariant model reads it: 20 paper graphs (2000 nodes,
// ~17 000 edges sorted by destination), rotations only, from orientation angles (units: 0) or
// from the stored unit orientations exp(i theta) (units: 1).
void BM_MinibatchGraph(benchmark::State& state) {
  const Graph batch = cvgnn::benchmarks::paper_graph_batch(20);
  const int64_t n = batch.num_nodes();
  const EdgeList edges{batch.src().values(), batch.dst().values()};
  Generator gen(3);
  std::vector<double> theta(size_t(n), 0.0);
  std::vector<cdouble> exp_theta(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    theta[size_t(i)] = gen.uniform(0.0, 6.283185307179586);
    exp_theta[size_t(i)] = std::polar(1.0, theta[size_t(i)]);
  }
  for (auto _ : state) {
    Graph h = state.range(0)
                  ? Graph::from_unit_orientations(n, edges, exp_theta)
                  : Graph::from_orientations(n, edges, theta, Graph::FrameParts::kRotations);
    benchmark::DoNotOptimize(h.topology().in_ptr.data());
  }
  state.counters["edges"] = double(batch.num_edges());
}
BENCHMARK(BM_MinibatchGraph)->Arg(0)->Arg(1)->ArgName("units")->Unit(benchmark::kMicrosecond);

void BM_Batch20(benchmark::State& state) {
  std::vector<Graph> graphs;
  for (int b = 0; b < 20; ++b) graphs.push_back(make_graph(100, 10, true, b + 1));
  for (auto _ : state) {
    cvgnn::graph::GraphBatch batch(graphs);
    benchmark::DoNotOptimize(batch.graph().topology().in_ptr.data());
  }
}
BENCHMARK(BM_Batch20)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
