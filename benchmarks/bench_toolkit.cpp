// The equivariant toolkit at the paper's sizes (float, 100-node graphs, 1 or 32 per batch):
//   BM_SageHandFused vs BM_SageMessagePassing  the paper's InvariantGNN with its layers as the
//                      library writes them (ComplexSAGEConv on the MessagePassing base) and
//                      with the same arithmetic as direct kernel calls (rotated_mean +
//                      matmul_concat), side by side in one run: the price of the generic API;
//   BM_GCN, BM_GAT     training steps of L-layer ComplexGCNConv and 4-head ComplexGATConv
//                      models (3 -> W -> ... -> 1 order-1 channels, NormGate between layers;
//                      toolkit_models.h, shared with bench_compare's PyTorch comparison);
//   BM_GATOutside      the same GAT model with docs/extending.md's GAT written from outside
//                      the library (docs/examples/extending/outside_gat.h), beside BM_GAT.
//   BM_Layer/<layer>   one layer's forward and backward (loss mean |y|^2, gradients of every
//                      parameter), float, 32 graphs with relative positions, beside the shipped
//                      ComplexGATConv at the same width and heads ("gat"): the from-outside layers
//                      of docs/examples/extending (outside_gat.h, outside_conditioned.h) and the
//                      shipped edge-conditioned layers. range(0) = width (channels in and out),
//                      heads 4.
// Every model case is a training step: forward, backward and Adam.
#include <benchmark/benchmark.h>

#include "benchmark_graphs.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/nn/framework/aggregation_order.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/optim/optimizer.h"
#include "extending/outside_conditioned.h"
#include "toolkit_models.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {

// InvariantGNN's forward with each layer as direct kernel calls (what ComplexSAGEConv computes).
Variable<cfloat> hand_fused_forward(const nn::InvariantGNN<float>& model, const Variable<cfloat>& x,
                                    const graph::Graph& g) {
  Variable<cfloat> h = x;
  for (std::size_t l = 0; l < model.convs.size(); ++l) {
    const auto& w = model.convs[l]->weight;
    const int64_t in = w.dim(0) / 2, out = w.dim(1);
    if (nn::transform_before_aggregation(g.num_edges(), in, out)) {
      const auto both = concat<cfloat>({slice(w, 0, in), slice(w, in, 2 * in)}, 1);
      const auto z = matmul(h, both);
      h = slice_columns(z, 0, out) + graph::rotated_mean(slice_columns(z, out, 2 * out), g);
    } else {
      h = matmul_concat(h, graph::rotated_mean(h, g), w);
    }
    if (l < model.activations.size()) h = model.activations[l]->forward(h);
  }
  return h;
}

template <class Forward>
void training_steps(benchmark::State& state, const graph::Graph& g, const nn::Module<float>& model,
                    Forward forward) {
  Generator gen(1);
  const Variable<cfloat> x(Tensor<cfloat>::randn({g.num_nodes(), 3}, gen));
  const Variable<cfloat> target(Tensor<cfloat>::randn({g.num_nodes(), 1}, gen));
  nn::Adam<float> adam(model.parameters(), {1e-3});
  for (auto _ : state) {
    adam.zero_grad();
    auto loss = nn::mean_squared_modulus(forward(x, g), target);
    loss.backward();
    adam.step();
    benchmark::DoNotOptimize(loss.value().data());
  }
  state.counters["nodes"] = double(g.num_nodes());
  state.counters["edges"] = double(g.num_edges());
}

// range(0) = layers, range(1) = width, range(2) = graphs in the batch.
void BM_SageHandFused(benchmark::State& state) {
  Generator gen(1);
  nn::InvariantGNN<float> model(state.range(1), state.range(0), gen);
  training_steps(state, benchmarks::paper_graph_batch(state.range(2)), model,
                 [&](const auto& x, const auto& g) { return hand_fused_forward(model, x, g); });
}

void BM_SageMessagePassing(benchmark::State& state) {
  Generator gen(1);
  nn::InvariantGNN<float> model(state.range(1), state.range(0), gen);
  training_steps(state, benchmarks::paper_graph_batch(state.range(2)), model,
                 [&](const auto& x, const auto& g) { return model.forward(x, g); });
}

void BM_GCN(benchmark::State& state) {
  Generator gen(1);
  const auto model = benchmarks::gcn_model(state.range(0), state.range(1), gen);
  training_steps(state, benchmarks::paper_graph_batch(state.range(2)), *model,
                 [&](const auto& x, const auto& g) { return model->forward(x, g); });
}

void BM_GAT(benchmark::State& state) {
  Generator gen(1);
  const auto model = benchmarks::gat_model(state.range(0), state.range(1), gen);
  training_steps(state, benchmarks::paper_graph_batch(state.range(2)), *model,
                 [&](const auto& x, const auto& g) { return model->forward(x, g); });
}

void BM_GATOutside(benchmark::State& state) {
  Generator gen(1);
  const auto model =
      benchmarks::gat_model(state.range(0), state.range(1), gen, benchmarks::GatLayer::kOutside);
  training_steps(state, benchmarks::paper_graph_batch(state.range(2)), *model,
                 [&](const auto& x, const auto& g) { return model->forward(x, g); });
}

// The layer cases, by name; width W (a multiple of 16), 4 heads of W / 4 channels.
std::unique_ptr<nn::GraphLayer<float, cfloat>> make_layer(const std::string& name, int64_t width,
                                                          Generator& gen) {
  using graph::RotationOrders;
  const int64_t heads = 4, m = width / 4;
  const RotationOrders vectors = RotationOrders::uniform(width, 1);
  // The tensor-product cases: W / 4, W / 2 and W / 4 channels of orders 0, 1 and 2.
  const RotationOrders mixed({{m, 0}, {2 * m, 1}, {m, 2}});
  nn::RadialBasis radial{nn::RadialBasisKind::kBessel, 8, 1.0};
  if (name == "gat") {
    nn::GATOptions o;
    o.heads = heads;
    return std::make_unique<nn::ComplexGATConv<float>>(vectors, RotationOrders::uniform(m, 1),
                                                       gen, o);
  }
  if (name == "outside_additive")
    return std::make_unique<OutsideGATConv<float>>(vectors, RotationOrders::uniform(m, 1), heads,
                                                   gen);
  if (name == "outside_scored")
    return std::make_unique<OutsideScoredGAT<float>>(vectors, RotationOrders::uniform(m, 1), heads,
                                                     gen);
  if (name == "outside_pair_score")
    return std::make_unique<OutsidePairScoreGAT<float>>(vectors, RotationOrders::uniform(m, 1),
                                                        heads, gen);
  if (name == "outside_tensor_product")
    return std::make_unique<OutsideEdgeTensorProduct<float>>(m, gen);  // 3m in, 4m out
  if (name == "so2_tensor_product") {
    nn::TensorProductOptions o;
    o.radial = radial;
    o.max_power = 1;
    return std::make_unique<nn::SO2TensorProductConv<float>>(mixed, mixed, gen, o);
  }
  if (name == "so2_conv") {
    nn::SO2ConvOptions o;
    o.radial = radial;
    o.max_order_change = 1;
    return std::make_unique<nn::SO2Conv<float>>(mixed, mixed, gen, o);
  }
  if (name == "invariant_gated") {
    nn::GatedConvOptions o;
    o.use_lengths = true;
    o.radial = radial;
    return std::make_unique<nn::InvariantGatedConv<float>>(vectors, vectors, gen, o);
  }
  if (name == "pair_attention")
    return std::make_unique<nn::PairAttentionConv<float>>(vectors, RotationOrders::uniform(m, 1),
                                                          heads, gen);
  throw Error("bench_toolkit: no layer case \"" + name + "\"");
}

void layer_step(benchmark::State& state, const std::string& name) {
  Generator gen(1);
  const auto layer = make_layer(name, state.range(0), gen);
  const graph::Graph g = benchmarks::paper_graph_batch(32, true);
  const Variable<cfloat> x(Tensor<cfloat>::randn({g.num_nodes(), layer->in_channels()}, gen));
  for (auto _ : state) {
    layer->zero_grad();
    auto loss = mean(abs2(layer->forward(x, g)));
    loss.backward();
    benchmark::DoNotOptimize(loss.value().data());
  }
  state.counters["nodes"] = double(g.num_nodes());
  state.counters["edges"] = double(g.num_edges());
}

void layer_sizes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"W"});
  for (int width : {16, 32}) b->Args({width});
  b->Unit(benchmark::kMicrosecond);
}

void paper_sizes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"L", "W", "graphs"});
  for (int graphs : {1, 32})
    for (auto [layers, width] : {std::pair{2, 8}, {3, 16}, {4, 32}})
      b->Args({layers, width, graphs});
  b->Unit(benchmark::kMicrosecond);
}

}  // namespace

BENCHMARK(BM_SageHandFused)->Apply(paper_sizes);
BENCHMARK(BM_SageMessagePassing)->Apply(paper_sizes);
BENCHMARK(BM_GCN)->Apply(paper_sizes);
BENCHMARK(BM_GAT)->Apply(paper_sizes);
BENCHMARK(BM_GATOutside)->Apply(paper_sizes);
BENCHMARK_CAPTURE(layer_step, gat, "gat")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, outside_additive, "outside_additive")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, outside_scored, "outside_scored")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, outside_pair_score, "outside_pair_score")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, outside_tensor_product, "outside_tensor_product")
    ->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, so2_tensor_product, "so2_tensor_product")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, so2_conv, "so2_conv")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, invariant_gated, "invariant_gated")->Apply(layer_sizes);
BENCHMARK_CAPTURE(layer_step, pair_attention, "pair_attention")->Apply(layer_sizes);
BENCHMARK_MAIN();
