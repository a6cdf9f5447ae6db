// Edge attributes: construction and validation, sharing, rotation powers, collation by
// GraphBatch, and their transformation under frame perturbations (they live in the receiver's
// frame), plus perturb_node_features for mixed rotation orders.
#include <numbers>

#include "cvgnn/graph/graph_batch.h"
#include "support/graph_support.h"

using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::Error;
using cvgnn::graph::EdgeList;
using cvgnn::graph::GraphBatch;
using cvgnn::graph::perturb_graph;
using cvgnn::graph::perturb_node_features;
using cvgnn::graph::random_graph;
using cvgnn::graph::random_perturbation;
using cvgnn::graph::RotationOrders;

namespace {

constexpr double kPi = std::numbers::pi;

Graph with_random_attributes(const Graph& g, const RotationOrders& orders, Generator& gen) {
  return g.with_edge_attributes(random_tensor<cdouble>(Shape{g.num_edges(), orders.dim()}, gen),
                                orders);
}

}  // namespace

TEST_CASE("edge attributes are carried with their orders and share the topology",
          "[graph][attributes]") {
  CVGNN_PROPERTY_GENERATOR(gen, 401);
  const Graph g = random_graph(30, gen);
  CHECK_FALSE(g.has_edge_attributes());
  CHECK(g.edge_attribute_orders() == RotationOrders());
  CHECK_THROWS_WITH(g.edge_attributes(), Contains("this graph has no edge attributes"));
  const RotationOrders orders = RotationOrders::parse("1x0+2x1");
  const Tensor<cdouble> values = random_tensor<cdouble>(Shape{g.num_edges(), 3}, gen);
  const Graph a = g.with_edge_attributes(values, orders);
  REQUIRE(a.has_edge_attributes());
  CHECK(max_abs_diff(a.edge_attributes(), values) == 0.0);
  CHECK(a.edge_attribute_orders() == orders);
  CHECK(a.topology_ptr() == g.topology_ptr());
  CHECK(a.edge_frames_ptr() == g.edge_frames_ptr());
  // New frames keep the attributes; without_edge_attributes drops them.
  const Graph f = a.with_edge_frames(g.rotations(), g.angles());
  CHECK(f.edge_attributes_ptr() == a.edge_attributes_ptr());
  CHECK_FALSE(a.without_edge_attributes().has_edge_attributes());
  CHECK(a.without_edge_attributes().topology_ptr() == g.topology_ptr());
}

TEST_CASE("with_edge_attributes validates shape and finiteness", "[graph][attributes][errors]") {
  const Graph g(3, EdgeList{{0, 1}, {1, 2}});
  const auto o2 = RotationOrders::uniform(2, 1);
  CHECK_THROWS_WITH(g.with_edge_attributes(Tensor<cdouble>(Shape{3, 2}), o2),
                    Contains("attributes of shape [3, 2] must be [2, 2]"));
  CHECK_THROWS_WITH(g.with_edge_attributes(Tensor<cdouble>(Shape{2, 3}), o2),
                    Contains("must be [2, 2] (one row per edge, one column per channel of the "
                             "orders 2x1)"));
  CHECK_THROWS_WITH(g.with_edge_attributes(Tensor<cdouble>(Shape{4}), o2),
                    Contains("attributes of shape [4]"));
  Tensor<cdouble> bad(Shape{2, 2});
  bad[3] = cdouble(0, INFINITY);
  CHECK_THROWS_WITH(g.with_edge_attributes(bad, o2),
                    Contains("attribute 1 of edge 1 is not finite"));
  CHECK_NOTHROW(g.with_edge_attributes(Tensor<cdouble>(Shape{2, 0}), RotationOrders()));
}

TEST_CASE("rotation_power_tensor is rot^k per edge", "[graph][attributes]") {
  CVGNN_PROPERTY_GENERATOR(gen, 402);
  const Graph g = random_graph(40, gen);
  for (int k = -3; k <= 3; ++k) {
    const Tensor<cdouble> p = g.rotation_power_tensor(k);
    REQUIRE(p.shape() == Shape{g.num_edges(), 1});
    double err = 0;
    for (int64_t e = 0; e < g.num_edges(); ++e)
      err = std::max(err, std::abs(p[e] - std::polar(1.0, k * g.angles()[e])));
    CHECK(err <= 1e-14);
  }
  CHECK(max_abs_diff(g.rotation_power_tensor(1), g.rotation_tensor()) == 0.0);
  CHECK_THROWS_WITH(Graph(2, EdgeList{{0}, {1}}).rotation_power_tensor(2),
                    Contains("rotation_power_tensor: this graph has no edge rotations"));
}

TEST_CASE("GraphBatch collates edge attributes in edge order", "[batch][attributes]") {
  CVGNN_PROPERTY_GENERATOR(gen, 403);
  const RotationOrders orders = RotationOrders::parse("2x1+1x-1");
  std::vector<Graph> graphs;
  for (int b = 0; b < 6; ++b)
    graphs.push_back(with_random_attributes(random_graph(b == 2 ? 0 : 25, gen), orders, gen));
  const GraphBatch batch(graphs);
  REQUIRE(batch.graph().has_edge_attributes());
  CHECK(batch.graph().edge_attribute_orders() == orders);
  const auto parts = batch.split_edges(batch.graph().edge_attributes());
  for (size_t b = 0; b < graphs.size(); ++b)
    CHECK(max_abs_diff(parts[b], graphs[b].edge_attributes()) == 0.0);
  // Without attributes anywhere: none; an empty batch: none.
  CHECK_FALSE(
      GraphBatch({random_graph(5, gen), random_graph(3, gen)}).graph().has_edge_attributes());
  CHECK_FALSE(GraphBatch().graph().has_edge_attributes());
  // Mixed members are an error naming both.
  std::vector<Graph> mixed = {graphs[0], random_graph(4, gen)};
  CHECK_THROWS_WITH(GraphBatch(mixed),
                    Contains("GraphBatch: graph 1 has no edge attributes but "
                             "graph 0 has edge attributes of orders '2x1+1x-1'"));
  std::vector<Graph> other = {
      graphs[0], with_random_attributes(random_graph(4, gen), RotationOrders::uniform(3, 1), gen)};
  CHECK_THROWS_WITH(GraphBatch(other), Contains("graph 1 has edge attributes of orders '3x1'"));
}

TEST_CASE("perturb_graph transforms edge attributes in the receiver's frame",
          "[frames][attributes][property]") {
  // A global vector w_e expressed in the receiver's frame: a_e = exp(-i k theta_dst) w_e^k-ish
  // per order k; the graph of perturbed orientations has exactly perturb_graph's attributes.
  CVGNN_PROPERTY_GENERATOR(gen, 404);
  const RotationOrders orders = RotationOrders::parse("1x0+1x1+1x2+1x-1");
  for (int trial = 0; trial < 30; ++trial) {
    const int64_t n = random_size(gen);
    const Graph base = random_graph(n, gen);
    std::vector<double> theta(n);
    for (double& t : theta) t = gen.uniform(0, 2 * kPi);
    const auto delta = random_perturbation(n, gen);
    std::vector<double> moved(n);
    for (int64_t i = 0; i < n; ++i) moved[i] = theta[i] + delta[i];
    const EdgeList edges{base.src().values(), base.dst().values()};
    const Tensor<cdouble> w = random_tensor<cdouble>(Shape{base.num_edges(), 4}, gen);
    auto local = [&](const std::vector<double>& th) {
      Tensor<cdouble> a = w;
      for (int64_t e = 0; e < base.num_edges(); ++e) {
        const double t = th[base.dst()[e]];
        for (int c = 0; c < 4; ++c) a[e * 4 + c] *= std::polar(1.0, -orders.order(c) * t);
      }
      return Graph::from_orientations(n, edges, th).with_edge_attributes(a, orders);
    };
    const Graph g = local(theta), expected = local(moved);
    const Graph p = perturb_graph(g, delta);
    REQUIRE(p.has_edge_attributes());
    CHECK(p.edge_attribute_orders() == orders);
    CHECK(max_abs_diff(p.edge_attributes(), expected.edge_attributes()) <= 1e-12);
  }
}

TEST_CASE("perturb_node_features with rotation orders", "[frames][attributes]") {
  CVGNN_PROPERTY_GENERATOR(gen, 405);
  const int64_t n = 20;
  const auto delta = random_perturbation(n, gen);
  const Tensor<cdouble> x = random_tensor<cdouble>(Shape{n, 3}, gen);
  // Uniform order 1 is the plain perturbation.
  CHECK(max_abs_diff(perturb_node_features(x, delta, RotationOrders::uniform(3, 1)),
                     perturb_node_features(x, delta)) == 0.0);
  const Tensor<cdouble> y = perturb_node_features(x, delta, RotationOrders::parse("1x0+1x2+1x-1"));
  for (int64_t i = 0; i < n; ++i) {
    CHECK(y[i * 3] == x[i * 3]);
    CHECK(std::abs(y[i * 3 + 1] - std::polar(1.0, -2 * delta[i]) * x[i * 3 + 1]) <= 1e-14);
    CHECK(std::abs(y[i * 3 + 2] - std::polar(1.0, delta[i]) * x[i * 3 + 2]) <= 1e-14);
  }
  // Real features: invariant orders only (and then unchanged).
  const Tensor<float> r = random_tensor<float>(Shape{n, 2}, gen);
  CHECK(max_abs_diff(perturb_node_features(r, delta, RotationOrders::uniform(2, 0)), r) == 0.0);
  CHECK_THROWS_WITH(perturb_node_features(r, delta, RotationOrders::uniform(2, 1)),
                    Contains("real features can only have rotation order 0, not 2x1"));
  CHECK_THROWS_WITH(perturb_node_features(x, delta, RotationOrders::uniform(2, 1)),
                    Contains("have 3 channels per row but the rotation orders 2x1 describe 2"));
}
