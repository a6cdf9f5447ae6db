// add_self_loops, gcn_normalization and in_degree_tensor against naive definitions on random
// multigraphs, hand-computed cases, and errors.
#include "cvgnn/graph/graph_transforms.h"

#include "support/graph_support.h"

using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::graph::add_self_loops;
using cvgnn::graph::EdgeList;
using cvgnn::graph::gcn_normalization;
using cvgnn::graph::in_degree_tensor;
using cvgnn::graph::random_graph;
using cvgnn::graph::RandomGraphOptions;
using cvgnn::graph::RotationOrders;

TEST_CASE("add_self_loops appends one loop per node (rotation 1, angle 0) as the constructor would",
          "[transforms][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 501);
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t n = trial < 2 ? trial : random_size(gen);
    RandomGraphOptions options;
    options.rotations = trial % 3 != 1;
    options.angles = trial % 3 == 0;
    const Graph g = random_graph(n, gen, options);
    const int64_t e = g.num_edges();
    const Graph s = add_self_loops(g);
    INFO("trial " << trial << " nodes " << n << " edges " << e);
    REQUIRE(s.num_nodes() == n);
    REQUIRE(s.num_edges() == e + n);
    for (int64_t k = 0; k < e; ++k) {
      CHECK(s.src()[k] == g.src()[k]);
      CHECK(s.dst()[k] == g.dst()[k]);
    }
    for (int64_t i = 0; i < n; ++i) {
      CHECK(s.src()[e + i] == i);
      CHECK(s.dst()[e + i] == i);
      CHECK(s.in_degree()[i] == g.in_degree()[i] + 1);
    }
    CHECK(s.has_rotations() == g.has_rotations());
    CHECK(s.has_angles() == g.has_angles());
    if (g.has_rotations() && n > 0) {
      CHECK(s.rotations()[e + n - 1] == cdouble(1, 0));
      for (int64_t k = 0; k < e; ++k) CHECK(s.rotations()[k] == g.rotations()[k]);
    }
    if (g.has_angles() && n > 0) CHECK(s.angles()[e] == 0.0);
    // Exactly the graph the constructor builds from the looped edges (CSRs, counts, frames).
    EdgeList edges{g.src().values(), g.dst().values()};
    std::vector<cdouble> rotations;
    std::vector<double> angles;
    if (g.has_rotations()) rotations = g.rotations();
    if (g.has_angles()) angles = g.angles();
    for (int64_t i = 0; i < n; ++i) {
      edges.src.push_back(i);
      edges.dst.push_back(i);
      if (g.has_rotations()) rotations.push_back(cdouble(1, 0));
      if (g.has_angles()) angles.push_back(0.0);
    }
    const Graph expected(n, std::move(edges), std::move(rotations), std::move(angles));
    check_same_structure(s, expected);
    if (g.has_angles()) CHECK(s.in_angle_mean() == expected.in_angle_mean());
    // Built once per graph: a second call (a GAT layer's next forward) and a copy's get it.
    const Graph again = add_self_loops(g), copy = g;
    CHECK(again.topology_ptr() == s.topology_ptr());
    CHECK(add_self_loops(copy).edge_frames_ptr() == s.edge_frames_ptr());
    // Other frames on the same topology are another graph: their loops are their own.
    if (g.has_rotations() && e > 0) {
      const Graph other = g.with_edge_frames(std::vector<cdouble>(size_t(e), cdouble(0, 1)));
      const Graph looped = add_self_loops(other);
      CHECK(looped.topology_ptr() != s.topology_ptr());
      CHECK(looped.rotations()[0] == cdouble(0, 1));
    }
  }
}

TEST_CASE("add_self_loops gives the loops zero or filled edge attributes", "[transforms]") {
  CVGNN_PROPERTY_GENERATOR(gen, 502);
  const Graph base = random_graph(12, gen);
  const RotationOrders orders = RotationOrders::parse("1x0+1x1");
  const Tensor<cdouble> values = random_tensor<cdouble>(Shape{base.num_edges(), 2}, gen);
  const Graph g = base.with_edge_attributes(values, orders);
  const int64_t e = g.num_edges();
  const Graph zero = add_self_loops(g);
  REQUIRE(zero.edge_attributes().shape() == Shape{e + 12, 2});
  CHECK(zero.edge_attribute_orders() == orders);
  CHECK(max_abs_diff(zero.edge_attributes().slice(0, e), values) == 0.0);
  CHECK(max_abs(zero.edge_attributes().slice(e, e + 12)) == 0.0);
  const Tensor<cdouble> fill(Shape{2}, {cdouble(1, 0), cdouble(0, 2)});
  const Graph filled = add_self_loops(g, fill);
  for (int64_t i = 0; i < 12; ++i) {
    CHECK(filled.edge_attributes()[(e + i) * 2] == fill[0]);
    CHECK(filled.edge_attributes()[(e + i) * 2 + 1] == fill[1]);
  }
  CHECK_THROWS_WITH(add_self_loops(g, Tensor<cdouble>(Shape{3})),
                    Contains("add_self_loops: the fill value of shape [3] must be [2]"));
  CHECK_THROWS_WITH(add_self_loops(base, fill),
                    Contains("a fill value of shape [2] was given but the graph has no edge"));
  CHECK_THROWS_WITH(add_self_loops(g, Tensor<cdouble>(Shape{2}, {cdouble(NAN, 0), 0})),
                    Contains("the fill value is not finite"));
}

TEST_CASE("gcn_normalization is 1 / sqrt(d_src d_dst) with in-degrees, as PyG's gcn_norm",
          "[transforms][property]") {
  // Hand case: edges 0 -> 1, 1 -> 1, 2 -> 1, 1 -> 0. In-degrees: d0 = 1, d1 = 3, d2 = 0.
  const Graph g(3, EdgeList{{0, 1, 2, 1}, {1, 1, 1, 0}});
  const auto w = gcn_normalization(g);
  REQUIRE(w.shape() == Shape{4, 1});
  CHECK(w[0] == Approx(1.0 / std::sqrt(3.0)));
  CHECK(w[1] == Approx(1.0 / 3.0));
  CHECK(w[2] == 0.0);  // the source has in-degree 0
  CHECK(w[3] == Approx(1.0 / std::sqrt(3.0)));
  CHECK(in_degree_tensor(g).to_vector() == std::vector<double>{1, 3, 0});
  CVGNN_PROPERTY_GENERATOR(gen, 503);
  for (int trial = 0; trial < 100; ++trial) {
    const Graph r = add_self_loops(random_graph(random_size(gen), gen));
    const auto cnt = naive_counts(r.dst(), r.num_nodes());
    const auto d = in_degree_tensor(r);
    REQUIRE(d.shape() == Shape{r.num_nodes(), 1});
    CHECK(d.to_vector() == cnt);
    const auto wr = gcn_normalization(r);
    double err = 0;
    for (int64_t k = 0; k < r.num_edges(); ++k)
      err = std::max(err, std::abs(wr[k] - 1.0 / std::sqrt(cnt[r.src()[k]] * cnt[r.dst()[k]])));
    CHECK(err <= 1e-15);
  }
}
