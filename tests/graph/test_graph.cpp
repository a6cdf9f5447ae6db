// Graph: construction, the two CSR views and their invariants on random multigraphs, counts,
// orientations, shared storage, and every validation error.
#include "cvgnn/graph/graph.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <thread>

#include "support/graph_support.h"

using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::Error;
using cvgnn::core::Index;
using cvgnn::graph::EdgeList;
using cvgnn::graph::random_graph;

namespace {

constexpr double kPi = std::numbers::pi;

// Checks one CSR (ptr, slot -> edge, slot -> other endpoint) against the edge lists: every edge
// in exactly one slot, in its key node's range, ascending edge order within a node.
void check_csr(const std::vector<int64_t>& ptr, const std::vector<int64_t>& edge,
               const std::vector<int64_t>& other, const Index& key, const Index& other_end,
               int64_t n) {
  const int64_t e = key.size();
  REQUIRE(int64_t(ptr.size()) == n + 1);
  REQUIRE(ptr.front() == 0);
  REQUIRE(ptr.back() == e);
  REQUIRE(int64_t(edge.size()) == e);
  REQUIRE(int64_t(other.size()) == e);
  std::vector<int> seen(e, 0);
  for (int64_t i = 0; i < n; ++i) {
    REQUIRE(ptr[i] <= ptr[i + 1]);
    for (int64_t s = ptr[i]; s < ptr[i + 1]; ++s) {
      const int64_t k = edge[s];
      REQUIRE(k >= 0);
      REQUIRE(k < e);
      ++seen[k];
      CHECK(key[k] == i);
      CHECK(other[s] == other_end[k]);
      if (s > ptr[i]) CHECK(edge[s - 1] < k);
    }
  }
  for (int64_t k = 0; k < e; ++k) CHECK(seen[k] == 1);
}

}  // namespace

TEST_CASE("a hand-built graph has the expected CSR views and counts", "[graph]") {
  // Edges: 0: 1->0, 1: 2->0, 2: 0->1, 3: 1->0 (a multi-edge), 4: 3->3 (self loop); node 4 isolated.
  Graph g(5, EdgeList{{1, 2, 0, 1, 3}, {0, 0, 1, 0, 3}});
  const auto& t = g.topology();
  CHECK(g.num_nodes() == 5);
  CHECK(g.num_edges() == 5);
  CHECK(t.in_ptr == std::vector<int64_t>{0, 3, 4, 4, 5, 5});
  CHECK(t.in_edge == std::vector<int64_t>{0, 1, 3, 2, 4});
  CHECK(t.in_src == std::vector<int64_t>{1, 2, 1, 0, 3});
  CHECK(t.out_ptr == std::vector<int64_t>{0, 1, 3, 4, 5, 5});
  CHECK(t.out_edge == std::vector<int64_t>{2, 0, 3, 1, 4});
  CHECK(t.out_dst == std::vector<int64_t>{1, 0, 0, 0, 3});
  CHECK(g.in_degree() == std::vector<double>{3, 1, 0, 1, 0});
  CHECK(t.inv_in_count == std::vector<double>{1.0 / 3, 1, 1, 1, 1});
  const auto div = g.mean_divisor_tensor();
  CHECK(div.shape() == Shape{5, 1});
  CHECK(div.to_vector() == std::vector<double>{3, 1, 1, 1, 1});
  // No rotations or angles were given.
  CHECK_FALSE(g.has_rotations());
  CHECK_FALSE(g.has_angles());
  CHECK_THROWS_WITH(g.rotation_tensor(), Contains("no edge rotations"));
  CHECK_THROWS_WITH(g.angle_tensor(), Contains("no edge angles"));
}

TEST_CASE("CSR views are consistent on random multigraphs", "[graph][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 101);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    const auto& t = g.topology();
    check_csr(t.in_ptr, t.in_edge, t.in_src, g.dst(), g.src(), n);
    check_csr(t.out_ptr, t.out_edge, t.out_dst, g.src(), g.dst(), n);
    const auto cnt = naive_counts(g.dst(), n);
    CHECK(g.in_degree() == cnt);
    for (int64_t i = 0; i < n; ++i) CHECK(t.inv_in_count[i] == 1.0 / std::max(cnt[i], 1.0));
    REQUIRE(g.has_rotations());
    const auto& f = g.edge_frames();
    for (int64_t s = 0; s < g.num_edges(); ++s) {
      CHECK(f.in_rotation[s] == g.rotations()[t.in_edge[s]]);
      const int64_t k = t.out_edge[s];
      CHECK(std::abs(f.out_weight[s] -
                     std::conj(g.rotations()[k]) / std::max(cnt[g.dst()[k]], 1.0)) < 1e-15);
    }
  }
}

// Edges sorted stably by `key` (dst or src), as radius_graph returns them by destination.
EdgeList sorted_by(const Graph& g, bool by_dst) {
  std::vector<int64_t> order(g.num_edges());
  for (int64_t k = 0; k < g.num_edges(); ++k) order[k] = k;
  const Index& key = by_dst ? g.dst() : g.src();
  std::stable_sort(order.begin(), order.end(),
                   [&](int64_t a, int64_t b) { return key[a] < key[b]; });
  EdgeList out;
  for (int64_t k : order) {
    out.src.push_back(g.src()[k]);
    out.dst.push_back(g.dst()[k]);
  }
  return out;
}

TEST_CASE("CSR views of edges already sorted by destination or source", "[graph][property]") {
  // Sorted keys take the construction's sequential path (the slot permutation is the identity);
  // one pair out of order must take the general one. Both must give the same views.
  CVGNN_PROPERTY_GENERATOR(gen, 104);
  int64_t identity_checked = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    for (bool by_dst : {true, false}) {
      EdgeList edges = sorted_by(g, by_dst);
      // Every other trial, break the order at one place where two keys differ.
      bool broken = false;
      if (trial % 2 == 1)
        for (size_t k = 1; k < edges.src.size() && !broken; ++k)
          if ((by_dst ? edges.dst : edges.src)[k] != (by_dst ? edges.dst : edges.src)[k - 1]) {
            std::swap(edges.src[k], edges.src[k - 1]);
            std::swap(edges.dst[k], edges.dst[k - 1]);
            broken = true;
          }
      INFO("trial " << trial << " nodes " << n << " edges " << edges.src.size() << " by "
                    << (by_dst ? "dst" : "src") << (broken ? " (one pair swapped)" : ""));
      std::vector<double> theta(n);
      for (double& t : theta) t = gen.uniform(0.0, 2 * kPi);
      const Graph h = Graph::from_orientations(n, edges, theta);
      const auto& t = h.topology();
      check_csr(t.in_ptr, t.in_edge, t.in_src, h.dst(), h.src(), n);
      check_csr(t.out_ptr, t.out_edge, t.out_dst, h.src(), h.dst(), n);
      const auto& slots = by_dst ? t.in_edge : t.out_edge;
      bool identity = true;
      for (int64_t k = 0; k < h.num_edges(); ++k) identity = identity && slots[k] == k;
      CHECK(identity == !broken);
      identity_checked += identity && h.num_edges() > 1;
      const auto& f = h.edge_frames();
      for (int64_t s = 0; s < h.num_edges(); ++s)
        CHECK(f.in_rotation[s] == h.rotations()[t.in_edge[s]]);
    }
  }
  CHECK(identity_checked > 100);
}

TEST_CASE("CSR by source of graphs whose degrees balance, and of graphs that nearly do",
          "[graph][property]") {
  // A node sending as many edges as it receives (symmetric graphs, unions of cycles) takes the
  // one-pass construction; one edge more or less anywhere must fall back to the sort.
  CVGNN_PROPERTY_GENERATOR(gen, 106);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    EdgeList edges;
    const Graph g = random_graph(n, gen);
    if (trial % 3 == 2) {
      // A union of directed cycles through random nodes: balanced, not symmetric.
      for (int c = 0; c < 3 && n > 0; ++c) {
        const int64_t len = 1 + int64_t(gen.below(uint64_t(n)));
        std::vector<int64_t> nodes;
        for (int64_t k = 0; k < len; ++k) nodes.push_back(int64_t(gen.below(uint64_t(n))));
        for (int64_t k = 0; k < len; ++k) {
          edges.src.push_back(nodes[size_t(k)]);
          edges.dst.push_back(nodes[size_t((k + 1) % len)]);
        }
      }
    } else {
      // Symmetric: every edge and its reverse, in random order or sorted by destination.
      for (int64_t k = 0; k < g.num_edges(); ++k) {
        edges.src.push_back(g.src()[k]);
        edges.dst.push_back(g.dst()[k]);
        edges.src.push_back(g.dst()[k]);
        edges.dst.push_back(g.src()[k]);
      }
      if (trial % 3 == 1) {
        const Graph unsorted(n, edges);
        edges = sorted_by(unsorted, true);
      }
    }
    // Every fourth trial unbalances it by one edge: into node 0 or out of the last node (whose
    // slots would run past the end of the slot array).
    const int unbalance = n > 1 ? trial % 4 : 0;
    if (unbalance == 1) {
      edges.src.push_back(n - 1);
      edges.dst.push_back(0);
    } else if (unbalance == 2 && !edges.src.empty()) {
      edges.src.pop_back();
      edges.dst.pop_back();
    } else if (unbalance == 3) {
      edges.src.insert(edges.src.begin(), n - 1);
      edges.dst.insert(edges.dst.begin(), n - 2);
    }
    INFO("trial " << trial << " nodes " << n << " edges " << edges.src.size() << " unbalanced "
                  << unbalance);
    const Graph h(n, edges);
    const auto& t = h.topology();
    check_csr(t.in_ptr, t.in_edge, t.in_src, h.dst(), h.src(), n);
    check_csr(t.out_ptr, t.out_edge, t.out_dst, h.src(), h.dst(), n);
  }
}

TEST_CASE("from_unit_orientations gives from_orientations' rotations bit for bit",
          "[graph][frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 107);
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t n = trial < 2 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    const EdgeList edges{g.src().values(), g.dst().values()};
    std::vector<double> theta(n);
    std::vector<cvgnn::core::cdouble> units(n);
    for (int64_t i = 0; i < n; ++i) {
      theta[i] = gen.uniform(-20.0, 20.0);
      units[i] = std::polar(1.0, theta[i]);
    }
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    const Graph expected = Graph::from_orientations(n, edges, theta, Graph::FrameParts::kRotations);
    const Graph h = Graph::from_unit_orientations(n, edges, units);
    CHECK(h.rotations() == expected.rotations());
    CHECK(h.edge_frames().in_rotation == expected.edge_frames().in_rotation);
    CHECK(h.edge_frames().out_weight == expected.edge_frames().out_weight);
    CHECK(h.topology().out_edge == expected.topology().out_edge);
    if (g.num_edges() > 0) CHECK_FALSE(h.has_angles());
  }
  const EdgeList e{{0, 1}, {1, 0}};
  using C = cvgnn::core::cdouble;
  CHECK_THROWS_WITH(Graph::from_unit_orientations(2, e, std::vector<C>{C(1, 0)}),
                    Contains("from_unit_orientations: 1 orientations for 2 nodes"));
  CHECK_THROWS_WITH(Graph::from_unit_orientations(2, e, std::vector<C>{C(1, 0), C(0.6, 0.7)}),
                    Contains("orientation (0.59999999999999998,0.69999999999999996) of node 1 "
                             "is not a unit complex number"));
  CHECK_THROWS_WITH(
      Graph::from_unit_orientations(
          2, e, std::vector<C>{C(std::numeric_limits<double>::quiet_NaN(), 0), C(1, 0)}),
      Contains("of node 0 is not finite"));
  CHECK_THROWS_WITH(
      Graph::from_unit_orientations(2, EdgeList{{0, 2}, {1, 0}}, std::vector<C>{C(1, 0), C(0, 1)}),
      Contains("src[1] = 2 is out of range"));
}

TEST_CASE("from_orientations builds only the frame parts asked for, the same values",
          "[graph][frames]") {
  using Parts = Graph::FrameParts;
  CVGNN_PROPERTY_GENERATOR(gen, 105);
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t n = trial < 2 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    const EdgeList edges{g.src().values(), g.dst().values()};
    std::vector<double> theta(n);
    // Orientations in one turn (the wrap's single shift) and far outside it (the remainder).
    const double spread = trial % 3 == 0 ? 60.0 : 2 * kPi;
    for (double& t : theta)
      t = trial % 3 == 0 ? gen.uniform(-spread, spread) : gen.uniform(0, spread);
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    const Graph both = Graph::from_orientations(n, edges, theta);
    const Graph rotations = Graph::from_orientations(n, edges, theta, Parts::kRotations);
    const Graph angles = Graph::from_orientations(n, edges, theta, Parts::kAngles);
    CHECK(rotations.rotations() == both.rotations());
    CHECK(rotations.edge_frames().in_rotation == both.edge_frames().in_rotation);
    CHECK(rotations.edge_frames().out_weight == both.edge_frames().out_weight);
    CHECK(angles.angles() == both.angles());
    CHECK(angles.in_angle_mean() == both.in_angle_mean());
    for (int64_t k = 0; k < g.num_edges(); ++k)  // bit for bit the documented wrap
      CHECK(both.angles()[k] ==
            cvgnn::graph::wrap_angle(theta[edges.src[k]] - theta[edges.dst[k]]));
    if (g.num_edges() > 0) {
      CHECK_FALSE(rotations.has_angles());
      CHECK_FALSE(angles.has_rotations());
      CHECK_THROWS_WITH(angles.rotation_tensor(), Contains("no edge rotations"));
      CHECK_THROWS_WITH(rotations.in_angle_mean(), Contains("no edge angles"));
    }
  }
  CHECK_THROWS_WITH(
      Graph::from_orientations(1, EdgeList{}, std::vector<double>{0.0}, static_cast<Parts>(0)),
      Contains("frame parts 0 is not kRotations, kAngles or kBoth"));
}

TEST_CASE("Graph::memo computes a graph constant once and shares it", "[graph]") {
  CVGNN_PROPERTY_GENERATOR(gen, 106);
  const Graph g = random_graph(30, gen);
  int calls = 0;
  const auto degree_sum = [&] {
    ++calls;
    double total = 0;
    for (double d : g.in_degree()) total += d;
    return total;
  };
  const auto first = g.memo<double>("test.degree_sum", degree_sum);
  CHECK(*first == double(g.num_edges()));
  CHECK(g.memo<double>("test.degree_sum", degree_sum) == first);
  const Graph copy = g;  // copies share it, and so do graphs differing only in attributes
  CHECK(copy.memo<double>("test.degree_sum", degree_sum) == first);
  const Graph with_attributes =
      g.with_edge_attributes(cvgnn::core::Tensor<cdouble>(Shape{g.num_edges(), 1}),
                             cvgnn::graph::RotationOrders::uniform(1, 0));
  CHECK(with_attributes.memo<double>("test.degree_sum", degree_sum) == first);
  CHECK(calls == 1);
  // New frames make a new graph with its own values; other keys are other values.
  const Graph reframed = g.with_edge_frames(g.rotations());
  CHECK(reframed.memo<double>("test.degree_sum", degree_sum) != first);
  CHECK(*g.memo<double>("test.other", [] { return 7.0; }) == 7.0);
  CHECK(calls == 2);
  // make() may memo other values of the same graph (no lock is held while it runs).
  const auto nested = g.memo<double>(
      "test.nested", [&] { return *g.memo<double>("test.inner", [] { return 2.0; }) + 1.0; });
  CHECK(*nested == 3.0);
  CHECK_THROWS_WITH(
      g.memo<int>("test.degree_sum", [] { return 1; }),
      Contains("memo: the value of key 'test.degree_sum' was stored with another type"));
  // Threads racing on one key all get the one value that is kept.
  std::vector<std::shared_ptr<const double>> seen(8);
  std::vector<std::thread> threads;
  for (size_t k = 0; k < seen.size(); ++k)
    threads.emplace_back(
        [&, k] { seen[k] = g.memo<double>("test.race", [k] { return double(k); }); });
  for (auto& t : threads) t.join();
  for (const auto& p : seen) CHECK(p == seen[0]);
}

TEST_CASE("an empty graph and a graph without edges", "[graph]") {
  Graph empty;
  CHECK(empty.num_nodes() == 0);
  CHECK(empty.num_edges() == 0);
  CHECK(empty.topology().in_ptr == std::vector<int64_t>{0});
  CHECK(empty.has_rotations());  // vacuously: every one of its zero edges has one
  CHECK(empty.rotation_tensor().shape() == Shape{0, 1});

  Graph lonely(3, Index{}, Index{});
  CHECK(lonely.topology().in_ptr == std::vector<int64_t>{0, 0, 0, 0});
  CHECK(lonely.in_degree() == std::vector<double>{0, 0, 0});
}

TEST_CASE("from_orientations computes rot_ij = exp(i(theta_j - theta_i)) and the wrapped angle",
          "[graph][frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 102);
  for (int trial = 0; trial < 30; ++trial) {
    const int64_t n = 1 + int64_t(gen.below(30));
    EdgeList edges;
    for (int k = 0; k < 3 * n; ++k) {
      edges.src.push_back(int64_t(gen.below(n)));
      edges.dst.push_back(int64_t(gen.below(n)));
    }
    std::vector<double> theta(n);
    for (double& t : theta) t = gen.uniform(-50.0, 50.0);  // far outside one turn
    const Graph g = Graph::from_orientations(n, edges, theta);
    REQUIRE(g.has_rotations());
    REQUIRE(g.has_angles());
    for (int64_t k = 0; k < g.num_edges(); ++k) {
      const double diff = theta[edges.src[k]] - theta[edges.dst[k]];
      const cdouble expected = std::exp(cdouble(0, diff));
      CHECK(std::abs(g.rotations()[k] - expected) < 1e-12);
      CHECK(g.angles()[k] > -kPi);
      CHECK(g.angles()[k] <= kPi);
      CHECK(std::abs(std::exp(cdouble(0, g.angles()[k])) - expected) < 1e-12);
    }
  }
}

TEST_CASE("copies and with_edge_frames share the topology", "[graph]") {
  CVGNN_PROPERTY_GENERATOR(gen, 103);
  const Graph g = random_graph(40, gen);
  REQUIRE(g.num_edges() > 0);
  const Graph copy = g;
  CHECK(copy.topology_ptr() == g.topology_ptr());
  CHECK(copy.edge_frames_ptr() == g.edge_frames_ptr());
  std::vector<cdouble> ones(g.num_edges(), cdouble(1, 0));
  const Graph h = g.with_edge_frames(ones);
  CHECK(h.topology_ptr() == g.topology_ptr());
  CHECK(h.rotations() == ones);
  CHECK_FALSE((h.has_angles() && h.num_edges() > 0));
  CHECK(g.rotations() != ones);  // the original is untouched
}

TEST_CASE("Graph construction validates every index", "[graph][errors]") {
  CHECK_THROWS_WITH(Graph(-1, Index{}, Index{}), Contains("num_nodes = -1 is negative"));
  CHECK_THROWS_WITH(Graph(3, Index{0, 1}, Index{1}), Contains("src has 2 entries but dst has 1"));
  CHECK_THROWS_WITH(Graph(3, Index{0, -2}, Index{1, 1}), Contains("src[1] = -2 is negative"));
  CHECK_THROWS_WITH(Graph(3, Index{0, 1}, Index{1, 3}),
                    Contains("dst[1] = 3 is out of range for a graph of 3 nodes"));
  CHECK_THROWS_WITH(Graph(0, Index{0}, Index{0}), Contains("src[0] = 0 is out of range"));
  CHECK_THROWS_WITH(Graph(2, EdgeList{{0, 5}, {1, 0}}), Contains("src[1] = 5 is out of range"));
  CHECK_THROWS_WITH(Graph(2, EdgeList{{0, 1}, {1, -1}}), Contains("dst[1] = -1 is negative"));
  CHECK_THROWS_AS(Graph(2, EdgeList{{0}, {1, 0}}), Error);
  // Large indices do not wrap around.
  CHECK_THROWS_WITH(Graph(2, Index{0}, Index{std::numeric_limits<int64_t>::max()}),
                    Contains("out of range"));
  CHECK_THROWS_WITH(Graph(2, Index{std::numeric_limits<int64_t>::min()}, Index{0}),
                    Contains("is negative"));
}

TEST_CASE("a node count beyond memory is refused before anything is allocated", "[graph][errors]") {
  // 2^62 nodes once surfaced as std::length_error ("vector::_M_default_append").
  CHECK_THROWS_WITH(Graph(int64_t(1) << 62, Index{0}, Index{1}),
                    Contains("num_nodes 4611686018427387904 needs about") &&
                        Contains("bytes per node") && Contains("too large"));
  CHECK_THROWS_WITH(Graph(std::numeric_limits<int64_t>::max(), EdgeList{}), Contains("too large"));
  CHECK(Graph(1'000'000, Index{0}, Index{1}).num_nodes() == 1'000'000);
}

TEST_CASE("Graph construction validates rotations and angles", "[graph][errors]") {
  const EdgeList e{{0, 1}, {1, 0}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const cdouble one(1, 0), i(0, 1);
  CHECK_THROWS_WITH(Graph(2, e, {one}), Contains("1 rotations for 2 edges"));
  CHECK_THROWS_WITH(Graph(2, e, {one, one, one}), Contains("3 rotations for 2 edges"));
  CHECK_THROWS_WITH(Graph(2, e, {}, {0.0}), Contains("1 angles for 2 edges"));
  CHECK_THROWS_WITH(Graph(2, e, {one, cdouble(2, 0)}),
                    Contains("rotation of edge 1 is not a unit complex number"));
  CHECK_THROWS_WITH(Graph(2, e, {cdouble(0, 0), one}),
                    Contains("rotation of edge 0 is not a unit"));
  CHECK_THROWS_WITH(Graph(2, e, {one, cdouble(1 + 1e-4, 0)}), Contains("not a unit"));
  CHECK_THROWS_WITH(Graph(2, e, {one, cdouble(nan, 0)}),
                    Contains("rotation of edge 1 is not finite"));
  CHECK_THROWS_WITH(Graph(2, e, {cdouble(0, inf), one}),
                    Contains("rotation of edge 0 is not finite"));
  CHECK_THROWS_WITH(Graph(2, e, {}, {0.0, nan}), Contains("angle of edge 1 = nan is not finite"));
  CHECK_THROWS_WITH(Graph(2, e, {}, {inf, 0.0}), Contains("angle of edge 0 = inf is not finite"));
  CHECK_THROWS_WITH(Graph(2, e, {}, {0.0, 4.0}), Contains("outside (-pi, pi]"));
  CHECK_THROWS_WITH(Graph(2, e, {}, {-kPi, 0.0}), Contains("angle of edge 0"));
  CHECK_THROWS_WITH(Graph(2, e, {one, i}, {0.0, -kPi / 2}),
                    Contains("of edge 1 disagrees with exp(i*angle)"));
  // The boundary values that are allowed, and a rotation within the tolerance.
  CHECK_NOTHROW(Graph(2, e, {}, {kPi, std::nextafter(-kPi, 0.0)}));
  CHECK_NOTHROW(Graph(2, e, {one, cdouble(0, 1 + 1e-9)}));
  CHECK_NOTHROW(Graph(2, e, {one, i}, {0.0, kPi / 2}));
  // The same checks guard with_edge_frames.
  const Graph g(2, e);
  CHECK_THROWS_WITH(g.with_edge_frames({one, cdouble(0.5, 0)}), Contains("not a unit"));
  CHECK_THROWS_WITH(g.with_edge_frames({one}), Contains("1 rotations for 2 edges"));
  CHECK_THROWS_WITH(g.with_edge_frames({}, {0.0, 7.0}), Contains("outside (-pi, pi]"));
}

TEST_CASE("from_orientations validates its orientations", "[graph][errors]") {
  const EdgeList e{{0, 1}, {1, 0}};
  CHECK_THROWS_WITH(Graph::from_orientations(2, e, std::vector<double>{0.0}),
                    Contains("1 orientations for 2 nodes"));
  CHECK_THROWS_WITH(Graph::from_orientations(
                        2, e, std::vector<double>{0.0, std::numeric_limits<double>::infinity()}),
                    Contains("orientation of node 1 is not finite"));
  CHECK_THROWS_WITH(
      Graph::from_orientations(2, EdgeList{{0, 2}, {1, 0}}, std::vector<double>{0, 0}),
      Contains("src[1] = 2 is out of range"));
}
