// GraphBatch: offsets, batch and ptr vectors as in PyG, collate/split round trips, and batched
// aggregations equal per-graph ones in value and gradient (empty graphs and isolated nodes
// included).
#include "cvgnn/graph/graph_batch.h"

#include <complex>
#include <numbers>
#include <stdexcept>

#include "cvgnn/graph/graph_transforms.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"
#include "support/graph_support.h"

namespace core = cvgnn::core;
using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::Error;
using cvgnn::core::Index;
using cvgnn::graph::edge_mean;
using cvgnn::graph::EdgeList;
using cvgnn::graph::GraphBatch;
using cvgnn::graph::mean_aggregate;
using cvgnn::graph::random_graph;
using cvgnn::graph::rotated_mean;
using cvgnn::graph::scatter_mean;

namespace {

constexpr double kPi = std::numbers::pi;

std::vector<Graph> random_graphs(Generator& gen, int count) {
  std::vector<Graph> graphs;
  for (int b = 0; b < count; ++b) {
    // Every few graphs is empty, and sizes stay moderate so batches stay fast.
    const int64_t n = gen.below(5) == 0 ? 0 : int64_t(gen.below(60));
    graphs.push_back(random_graph(n, gen));
  }
  return graphs;
}

}  // namespace

TEST_CASE("a batch offsets edges and records ptr and batch as PyG does", "[batch]") {
  const Graph a(2, EdgeList{{0, 1}, {1, 0}}, {cdouble(0, 1), cdouble(0, -1)}, {kPi / 2, -kPi / 2});
  const Graph empty;
  const Graph c(3, EdgeList{{2}, {0}}, {cdouble(-1, 0)}, {kPi});  // node 1 isolated
  const GraphBatch batch({a, empty, c});
  CHECK(batch.num_graphs() == 3);
  CHECK(batch.ptr() == std::vector<int64_t>{0, 2, 2, 5});
  CHECK(batch.edge_ptr() == std::vector<int64_t>{0, 2, 2, 3});
  CHECK(batch.batch().values() == std::vector<int64_t>{0, 0, 2, 2, 2});
  CHECK(batch.graph_num_nodes(1) == 0);
  const Graph& g = batch.graph();
  CHECK(g.num_nodes() == 5);
  CHECK(g.src().values() == std::vector<int64_t>{0, 1, 4});
  CHECK(g.dst().values() == std::vector<int64_t>{1, 0, 2});
  CHECK(g.rotations() == std::vector<cdouble>{cdouble(0, 1), cdouble(0, -1), cdouble(-1, 0)});
  CHECK(g.angles() == std::vector<double>{kPi / 2, -kPi / 2, kPi});
  CHECK(g.in_degree() == std::vector<double>{1, 1, 1, 0, 0});
}

TEST_CASE("a batch has rotations only when every member has them", "[batch]") {
  const Graph with(2, EdgeList{{0}, {1}}, {cdouble(1, 0)});
  const Graph without(2, EdgeList{{0}, {1}});
  const Graph edgeless(4, Index{}, Index{});
  CHECK(GraphBatch({with, edgeless}).graph().has_rotations());
  CHECK_FALSE(GraphBatch({with, without}).graph().has_rotations());
  CHECK_FALSE(GraphBatch({with, edgeless}).graph().has_angles());
}

TEST_CASE("an empty batch and a batch of empty graphs", "[batch]") {
  const GraphBatch none;
  CHECK(none.num_graphs() == 0);
  CHECK(none.num_nodes() == 0);
  CHECK(none.ptr() == std::vector<int64_t>{0});
  const GraphBatch also_none(std::vector<Graph>{});
  CHECK(also_none.num_graphs() == 0);
  CHECK(also_none.split_nodes(Tensor<double>(Shape{0, 3})).empty());
  const GraphBatch empties({Graph(), Graph()});
  CHECK(empties.ptr() == std::vector<int64_t>{0, 0, 0});
  const auto parts = empties.split_nodes(Tensor<double>(Shape{0, 3}));
  REQUIRE(parts.size() == 2);
  CHECK(parts[1].shape() == Shape{0, 3});
  CHECK(empties.collate_nodes(parts).shape() == Shape{0, 3});
}

TEST_CASE("the batch's concatenated CSRs equal ones built from scratch", "[batch][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 303);
  for (int trial = 0; trial < 30; ++trial) {
    const GraphBatch batch(random_graphs(gen, int(gen.below(12))));
    const Graph& g = batch.graph();
    const Graph fresh(g.num_nodes(), g.src(), g.dst(), g.rotations(), g.angles());
    check_same_structure(g, fresh);
    for (int64_t b2 = 0; b2 < batch.num_graphs(); ++b2)
      for (int64_t v = batch.ptr()[b2]; v < batch.ptr()[b2 + 1]; ++v) CHECK(batch.batch()[v] == b2);
  }
}

TEST_CASE("collate_nodes and split_nodes are inverse", "[batch][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 301);
  for (int trial = 0; trial < 20; ++trial) {
    const auto graphs = random_graphs(gen, 1 + int(gen.below(8)));
    const GraphBatch batch(graphs);
    std::vector<Tensor<cdouble>> parts;
    for (const auto& g : graphs)
      parts.push_back(random_tensor<cdouble>(Shape{g.num_nodes(), 3}, gen));
    const Tensor<cdouble> all = batch.collate_nodes(parts);
    REQUIRE(all.shape() == Shape{batch.num_nodes(), 3});
    const auto back = batch.split_nodes(all);
    REQUIRE(back.size() == parts.size());
    for (size_t b = 0; b < parts.size(); ++b) CHECK(max_abs_diff(back[b], parts[b]) == 0.0);
    for (int64_t v = 0; v < batch.num_nodes(); ++v) {
      const int64_t b = batch.batch()[v];
      CHECK(batch.ptr()[b] <= v);
      CHECK(v < batch.ptr()[b + 1]);
    }
    const auto edges = batch.split_edges(batch.graph().rotation_tensor());
    for (size_t b = 0; b < graphs.size(); ++b)
      CHECK(max_abs_diff(edges[b], graphs[b].rotation_tensor()) == 0.0);
  }
}

TEST_CASE("batched aggregations equal per-graph aggregations, values and gradients",
          "[batch][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 302);
  for (int trial = 0; trial < 30; ++trial) {
    const auto graphs = random_graphs(gen, 1 + int(gen.below(10)));
    const GraphBatch batch(graphs);
    const int64_t c = 1 + int64_t(gen.below(4));
    INFO("trial " << trial << " graphs " << graphs.size() << " nodes " << batch.num_nodes());
    std::vector<Tensor<cdouble>> xs, ws;
    std::vector<Tensor<double>> es;
    for (const auto& g : graphs) {
      xs.push_back(random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen));
      ws.push_back(random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen));
      es.push_back(random_tensor<double>(Shape{g.num_edges(), 1}, gen));
    }
    // One loss over the whole batch, split back per graph (split_nodes is differentiable).
    Variable<cdouble> x(batch.collate_nodes(xs), true);
    Variable<double> e(Tensor<double>::concat(es, 0), true);
    auto y_rot = rotated_mean(x, batch.graph());
    auto y_mean = mean_aggregate(x, batch.graph());
    const auto rot_parts = batch.split_nodes(y_rot);
    const auto mean_parts = batch.split_nodes(y_mean);
    const auto edge_parts = batch.split_nodes(edge_mean(e, batch.graph()).value());
    Tensor<cdouble> seed = batch.collate_nodes(ws);
    auto total = core::add(y_rot, y_mean);
    total.backward(seed);

    for (size_t b = 0; b < graphs.size(); ++b) {
      const Graph& g = graphs[b];
      Variable<cdouble> xb(xs[b], true);
      auto rb = rotated_mean(xb, g);
      auto mb = mean_aggregate(xb, g);
      CHECK(max_abs_diff(rot_parts[b].value(), rb.value()) == 0.0);
      CHECK(max_abs_diff(mean_parts[b].value(), mb.value()) == 0.0);
      CHECK(max_abs_diff(edge_parts[b], edge_mean(Variable<double>(es[b]), g).value()) == 0.0);
      core::add(rb, mb).backward(ws[b]);
      CHECK(max_abs_diff(batch.split_nodes(x.grad())[b], xb.grad()) <= 1e-15);
    }
    // The gradient through split_nodes (a per-graph loss) reaches only that graph's rows.
    Variable<cdouble> x2(x.value(), true);
    auto parts2 = batch.split_nodes(rotated_mean(x2, batch.graph()));
    const size_t pick = gen.below(graphs.size());
    if (graphs[pick].num_nodes() > 0) {
      parts2[pick].backward(ws[pick]);
      const auto grads = batch.split_nodes(x2.grad());
      for (size_t b = 0; b < graphs.size(); ++b)
        if (b != pick) CHECK(max_abs(grads[b]) == 0.0);
    }
  }
}

TEST_CASE("GraphBatch validates the tensors it collates and splits", "[batch][errors]") {
  const GraphBatch batch({Graph(2, Index{}, Index{}), Graph(3, Index{}, Index{})});
  CHECK_THROWS_WITH(batch.collate_nodes(std::vector<Tensor<double>>{Tensor<double>(Shape{2, 1})}),
                    Contains("1 tensors for a batch of 2 graphs"));
  CHECK_THROWS_WITH(batch.collate_nodes(std::vector<Tensor<double>>{Tensor<double>(Shape{2, 1}),
                                                                    Tensor<double>(Shape{2, 1})}),
                    Contains("tensor 1 of shape [2, 1] must have 3 rows"));
  CHECK_THROWS_WITH(batch.split_nodes(Tensor<double>(Shape{4, 1})),
                    Contains("split_nodes: tensor of shape [4, 1] must have 5 rows"));
  CHECK_THROWS_WITH(batch.split_nodes(Variable<double>(Tensor<double>(Shape{6}))),
                    Contains("must have 5 rows"));
  CHECK_THROWS_WITH(batch.split_edges(Tensor<double>(Shape{1})),
                    Contains("split_edges: tensor of shape [1] must have 0 rows"));
  CHECK_THROWS_AS(batch.graph_num_nodes(2), std::out_of_range);
}

TEST_CASE("in_angle_mean is the edge mean of the angles, for graphs and their batches",
          "[batch][frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 612);
  auto check = [](const Graph& g) {
    const auto mean =
        edge_mean(cvgnn::core::Variable<double>(g.angle_tensor()), g).value();  // [N, 1]
    REQUIRE(int64_t(g.in_angle_mean().size()) == g.num_nodes());
    for (int64_t i = 0; i < g.num_nodes(); ++i)
      CHECK(std::abs(g.in_angle_mean()[i] - mean[i]) < 1e-12);
  };
  for (int trial = 0; trial < 30; ++trial) {
    const std::vector<Graph> graphs = random_graphs(gen, 1 + int(gen.below(6)));
    for (const Graph& g : graphs) check(g);
    check(GraphBatch(graphs).graph());
    check(cvgnn::graph::perturb_graph(
        graphs[0], cvgnn::graph::random_perturbation(graphs[0].num_nodes(), gen)));
  }
  cvgnn::graph::RandomGraphOptions no_angles;
  no_angles.angles = false;
  CHECK_THROWS_WITH(random_graph(4, gen, no_angles).in_angle_mean(), Contains("no edge angles"));
}

TEST_CASE("float_rotations are the CSR-ordered rotations and weights rounded to complex<float>",
          "[batch][frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 613);
  // The float kernels of rotated_mean read these instead of rounding each slot's
  // complex<double>: equal to the rounding of the definitions, bit for bit.
  const auto rounded = [](std::complex<double> z) {
    return std::complex<float>(float(z.real()), float(z.imag()));
  };
  auto check = [&](const Graph& g) {
    const auto& t = g.topology();
    const auto& f = g.float_rotations();
    REQUIRE(int64_t(f.in_rotation.size()) == g.num_edges());
    REQUIRE(int64_t(f.out_weight.size()) == g.num_edges());
    for (int64_t k = 0; k < g.num_edges(); ++k) {
      CHECK(f.in_rotation[k] == rounded(g.rotations()[t.in_edge[k]]));
      CHECK(f.out_weight[k] ==
            rounded(std::conj(g.rotations()[t.out_edge[k]]) * t.inv_in_count[t.out_dst[k]]));
    }
  };
  for (int trial = 0; trial < 30; ++trial) {
    const std::vector<Graph> graphs = random_graphs(gen, 1 + int(gen.below(6)));
    for (const Graph& g : graphs) check(g);
    check(GraphBatch(graphs).graph());
    check(cvgnn::graph::add_self_loops(graphs[0]));
    check(cvgnn::graph::perturb_graph(
        graphs[0], cvgnn::graph::random_perturbation(graphs[0].num_nodes(), gen)));
  }
  cvgnn::graph::RandomGraphOptions no_rotations;
  no_rotations.rotations = false;
  CHECK_THROWS_WITH(random_graph(4, gen, no_rotations).float_rotations(),
                    Contains("no edge rotations"));
}
