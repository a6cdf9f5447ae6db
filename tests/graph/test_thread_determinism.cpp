// Every parallel kernel gives the same bits at 1, 2 and 3 threads: forward values and the
// gradients of its inputs, on random graphs (empty ones and isolated nodes included) big enough
// to be split into several blocks.
#include <catch2/catch.hpp>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/conditioned_aggregation.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"
#include "cvgnn/nn/layers/phase_amplitude_tanh.h"
#include "support/graph_support.h"

using namespace cvgnn;
using core::cfloat;
using core::Generator;
using core::Tensor;
using core::Variable;
using graph::Graph;

namespace {

// The raw bytes of a run's tensors, concatenated.
struct Bits {
  std::vector<unsigned char> bytes;
  std::vector<std::string> names;
  std::vector<size_t> offsets, sizes;
  template <class T>
  void add(const std::string& name, const Tensor<T>& t) {
    const auto* p = reinterpret_cast<const unsigned char*>(t.data());
    offsets.push_back(bytes.size());
    sizes.push_back(size_t(t.numel()) * sizeof(T));
    bytes.insert(bytes.end(), p, p + t.numel() * int64_t(sizeof(T)));
    names.push_back(name + " " + t.shape().to_string());
  }
};

// The name of the first tensor whose bytes differ between two runs of the same kernels, or "".
std::string first_difference(const Bits& a, const Bits& b) {
  for (size_t k = 0; k < a.names.size(); ++k)
    if (a.sizes[k] != b.sizes[k] ||
        std::memcmp(a.bytes.data() + a.offsets[k], b.bytes.data() + b.offsets[k], a.sizes[k]) != 0)
      return a.names[k];
  return "";
}

// y = op(inputs); backward with a fixed random seed; records y and every input's gradient.
template <class T, class... In>
void record(Bits& bits, const std::string& name, Variable<T> y, uint64_t seed,
            const Variable<In>&... inputs) {
  Generator gen(seed);
  y.backward(Tensor<T>::uniform(y.shape(), gen, -1.0, 1.0));
  bits.add(name, y.value());
  (bits.add(name + " grad", inputs.grad()), ...);
}

template <class T>
Variable<T> leaf(const Tensor<T>& t) {
  return Variable<T>(t, true);
}

// Every kernel on one graph and one set of inputs.
Bits run_kernels(const Graph& g, const Tensor<cfloat>& x, const Tensor<float>& rx,
                 const Tensor<float>& scores, const Tensor<cfloat>& edge_values,
                 const Tensor<cfloat>& w, const Tensor<cfloat>& w2, const Tensor<float>& bias,
                 const Tensor<float>& phase, const graph::RotationOrders& mixed) {
  Bits bits;
  const int64_t channels = x.dim(1);
  {
    auto xv = leaf(x);
    record(bits, "rotated_mean", graph::rotated_mean(xv, g), 1, xv);
  }
  {
    auto xv = leaf(rx);
    record(bits, "mean_aggregate", graph::mean_aggregate(xv, g), 2, xv);
  }
  {
    // GAT's fused scores and softmax from per-node logits (rx's columns as heads).
    auto av = leaf(rx);
    auto bv = leaf(rx);
    record(bits, "additive_attention", graph::additive_attention(av, bv, g, 0.2f), 9, av, bv);
  }
  {
    auto xv = leaf(x);
    auto sv = leaf(scores);
    const auto alpha = graph::edge_softmax(sv, g);
    record(bits, "rotated_aggregate 4 heads",
           graph::rotated_aggregate(xv, g, graph::RotationOrders::uniform(channels, 1),
                                    graph::Reduction::kSum, alpha),
           3, xv, sv);
  }
  {
    auto xv = leaf(x);
    auto sv = leaf(scores);
    record(bits, "rotated_aggregate mixed orders",
           graph::rotated_aggregate(xv, g, mixed, graph::Reduction::kMean, sv), 4, xv, sv);
  }
  {
    auto ev = leaf(edge_values);
    record(bits, "edge_sum", graph::edge_sum(ev, g), 5, ev);
  }
  {
    // Edge-conditioned messages: complex per-edge weights of 4 heads times powers of an edge
    // attribute (edge_values' first column), and the pair products of the same orders.
    Tensor<core::cdouble> attribute({g.num_edges(), 1});
    for (int64_t e = 0; e < g.num_edges(); ++e)
      attribute[e] = core::cdouble(edge_values[e * channels]);
    const Graph ga = g.with_edge_attributes(attribute, graph::RotationOrders::parse("1x1"));
    const auto powers = graph::RotationOrders::parse("8x0+8x1+8x-1+8x2");
    Tensor<cfloat> cw({g.num_edges(), 4});
    for (int64_t e = 0; e < g.num_edges(); ++e)
      for (int64_t h = 0; h < 4; ++h) cw[e * 4 + h] = edge_values[e * channels + 1 + h];
    auto xv = leaf(x);
    auto wv = leaf(cw);
    record(bits, "conditioned_aggregate",
           graph::conditioned_aggregate(xv, ga, mixed, graph::Reduction::kMean, wv,
                                        graph::unit_attribute_powers(ga, 0, powers)),
           14, xv, wv);
    auto qv = leaf(x);
    auto pv = leaf(x);
    record(bits, "pair_products",
           graph::pair_products(qv, pv, ga, mixed, 4, graph::unit_attribute_powers(ga, 0, powers)),
           15, qv, pv);
  }
  {
    auto ev = leaf(edge_values);
    record(bits, "edge_mean", graph::edge_mean(ev, g), 6, ev);
  }
  {
    auto ev = leaf(edge_values);
    record(bits, "rotate_edges", graph::rotate_edges(ev, g, mixed), 7, ev);
  }
  {
    auto sv = leaf(scores);
    record(bits, "edge_max", graph::edge_max(sv, g), 8, sv);
  }
  {
    auto xv = leaf(x);
    auto wv = leaf(w);
    record(bits, "matmul", core::matmul(xv, wv), 9, xv, wv);
  }
  {
    auto xv = leaf(x);
    auto av = leaf(x);
    auto wv = leaf(w2);
    record(bits, "matmul_concat", core::matmul_concat(xv, av, wv), 10, xv, av, wv);
  }
  {
    auto xv = leaf(x);
    auto bv = leaf(bias);
    auto pv = leaf(phase);
    record(bits, "phase_amplitude_tanh", nn::phase_amplitude_tanh(xv, bv, pv), 11, xv, bv, pv);
  }
  {
    auto xv = leaf(x);
    record(bits, "abs2 + tanh + mean", core::mean(core::tanh(core::abs2(xv))), 12, xv);
  }
  {
    auto xv = leaf(rx);
    auto yv = leaf(rx);
    record(bits, "mul + sum", core::sum(core::mul(xv, core::sigmoid(yv))), 13, xv, yv);
  }
  return bits;
}

}  // namespace

TEST_CASE("kernels give the same bits at 1, 2 and 3 threads", "[threads][determinism]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9201);
  const auto mixed = graph::RotationOrders::parse("4x0+20x1+4x-1+4x2");
  for (int trial = 0; trial < 8; ++trial) {
    // 0 nodes, a few, then sizes up to 6000: several blocks of every kernel.
    const int64_t n = trial == 0 ? 0 : trial == 1 ? 3 : 2000 + int64_t(gen.below(4000));
    const Graph g = graph::random_graph(n, gen);
    const int64_t channels = 32, e = g.num_edges();
    const auto x = Tensor<cfloat>::uniform({n, channels}, gen, -1, 1);
    const auto rx = Tensor<float>::uniform({n, channels}, gen, -1, 1);
    const auto scores = Tensor<float>::uniform({e, 4}, gen, -3, 3);
    const auto edge_values = Tensor<cfloat>::uniform({e, channels}, gen, -1, 1);
    const auto w = Tensor<cfloat>::uniform({channels, 16}, gen, -1, 1);
    const auto w2 = Tensor<cfloat>::uniform({2 * channels, 16}, gen, -1, 1);
    const auto bias = Tensor<float>::uniform({channels}, gen, -1, 1);
    const auto phase = Tensor<float>::uniform({channels}, gen, -3, 3);
    std::vector<Bits> runs;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      runs.push_back(run_kernels(g, x, rx, scores, edge_values, w, w2, bias, phase, mixed));
    }
    INFO("nodes " << n << ", edges " << e);
    for (size_t r = 1; r < runs.size(); ++r) {
      INFO("threads " << r + 1);
      REQUIRE(runs[0].names == runs[r].names);
      REQUIRE(first_difference(runs[0], runs[r]) == "");
    }
  }
}

TEST_CASE("radius_graph gives the same edges at 1, 2 and 3 threads", "[threads][determinism]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9202);
  for (int trial = 0; trial < 6; ++trial) {
    const int64_t n = trial == 0 ? 0 : int64_t(gen.below(20000));
    const double side = std::sqrt(double(std::max<int64_t>(n, 1)) / 3.0);
    auto positions = Tensor<double>::uniform({n, 2}, gen, 0.0, side);
    std::vector<graph::EdgeList> edges;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      edges.push_back(graph::radius_graph(positions, 1.0));
    }
    INFO("nodes " << n);
    REQUIRE(edges[0].src == edges[1].src);
    REQUIRE(edges[0].dst == edges[1].dst);
    REQUIRE(edges[0].src == edges[2].src);
    REQUIRE(edges[0].dst == edges[2].dst);
  }
}
