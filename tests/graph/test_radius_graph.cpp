// radius_graph against an O(n^2) brute force on many random point sets, plus the boundary and
// error cases of SPEC.md section 4 (strict <, no self loops, symmetric, sorted by (dst, src)).
#include "cvgnn/graph/radius_graph.h"

#include <cmath>
#include <complex>
#include <limits>
#include <set>
#include <utility>

#include "support/graph_support.h"

using Catch::Contains;
using cvgnn::core::Error;
using cvgnn::core::Generator;
using cvgnn::core::Tensor;
using cvgnn::graph::EdgeList;
using cvgnn::graph::radius_graph;

namespace {

// The reference: every ordered pair, same predicate, emitted in (dst, src) order.
EdgeList brute_force(const Tensor<double>& p, double r, int64_t begin = 0, int64_t end = -1) {
  if (end < 0) end = p.dim(0);
  EdgeList out;
  for (int64_t i = begin; i < end; ++i)
    for (int64_t j = begin; j < end; ++j) {
      if (i == j) continue;
      double dx = p[2 * i] - p[2 * j], dy = p[2 * i + 1] - p[2 * j + 1];
      bool moderate = r >= 1e-150 && r <= 1e150;
      if (moderate ? dx * dx + dy * dy < r * r : std::hypot(dx, dy) < r) {
        out.src.push_back(j);
        out.dst.push_back(i);
      }
    }
  return out;
}

Tensor<double> from_points(const std::vector<std::pair<double, double>>& pts) {
  Tensor<double> t({static_cast<int64_t>(pts.size()), 2});
  for (size_t i = 0; i < pts.size(); ++i) {
    t[2 * i] = pts[i].first;
    t[2 * i + 1] = pts[i].second;
  }
  return t;
}

// One random point set of n points drawn in one of several layouts chosen by `kind`.
Tensor<double> random_points(Generator& gen, int64_t n, int kind, double r) {
  Tensor<double> t({n, 2});
  const double side = gen.uniform(0.1, 20.0) * r;
  const int num_clusters = 1 + static_cast<int>(gen.below(4));
  std::vector<std::pair<double, double>> centres;
  for (int c = 0; c < num_clusters; ++c)
    centres.push_back({gen.uniform(-1e3, 1e3) * r, gen.uniform(-1e3, 1e3) * r});
  for (int64_t i = 0; i < n; ++i) {
    double x = 0, y = 0;
    switch (kind) {
      case 0:  // uniform in a square
        x = gen.uniform(0, side);
        y = gen.uniform(0, side);
        break;
      case 1: {  // tight clusters far apart (exercises the hashed cells)
        auto [cx, cy] = centres[gen.below(centres.size())];
        x = cx + gen.normal() * r;
        y = cy + gen.normal() * r;
        break;
      }
      case 2:  // integer lattice: many pairs at exactly distance r when r is an integer
        x = static_cast<double>(gen.below(12));
        y = static_cast<double>(gen.below(12));
        break;
      case 3:  // duplicates of a few points
        if (i > 0 && gen.uniform() < 0.6) {
          int64_t k = static_cast<int64_t>(gen.below(i));
          x = t[2 * k];
          y = t[2 * k + 1];
        } else {
          x = gen.uniform(0, side);
          y = gen.uniform(0, side);
        }
        break;
      default:  // everything inside one radius (r larger than the spread)
        x = gen.uniform(0, 0.3 * r);
        y = gen.uniform(0, 0.3 * r);
        break;
    }
    t[2 * i] = x;
    t[2 * i + 1] = y;
  }
  return t;
}

void check_structure(const EdgeList& e, int64_t n) {
  REQUIRE(e.src.size() == e.dst.size());
  std::set<std::pair<int64_t, int64_t>> pairs;
  bool in_range = true, no_self_loop = true, sorted = true;
  for (int64_t k = 0; k < e.size(); ++k) {
    no_self_loop &= e.src[k] != e.dst[k];
    in_range &= e.src[k] >= 0 && e.src[k] < n && e.dst[k] >= 0 && e.dst[k] < n;
    if (k > 0)
      sorted &= e.dst[k - 1] < e.dst[k] || (e.dst[k - 1] == e.dst[k] && e.src[k - 1] < e.src[k]);
    pairs.insert({e.src[k], e.dst[k]});
  }
  bool symmetric = true;
  for (auto [s, d] : pairs) symmetric &= pairs.count({d, s}) == 1;
  CHECK(in_range);
  CHECK(no_self_loop);
  CHECK(sorted);
  CHECK(symmetric);
  CHECK(static_cast<int64_t>(pairs.size()) == e.size());  // no repeated edge
}

}  // namespace

TEST_CASE("radius_graph equals brute force on random point sets", "[radius_graph][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 1);
  for (int trial = 0; trial < 600; ++trial) {
    const int64_t n = static_cast<int64_t>(gen.below(301));
    const int kind = static_cast<int>(gen.below(5));
    const double r = kind == 2 ? static_cast<double>(1 + gen.below(3)) : gen.uniform(0.05, 3.0);
    double scaled_r = r;
    Tensor<double> p = random_points(gen, n, kind, r);
    if (gen.uniform() < 0.2) {  // extreme scales: clamped cells, and hypot instead of squares
      const double scale = std::pow(10.0, static_cast<double>(gen.below(501)) - 250.0);
      for (int64_t k = 0; k < p.numel(); ++k) p[k] *= scale;
      scaled_r = r * scale;
    }
    INFO("trial " << trial << " n " << n << " kind " << kind << " r " << scaled_r);
    EdgeList fast = radius_graph(p, scaled_r);
    check_structure(fast, n);
    REQUIRE(fast == brute_force(p, scaled_r));
  }
}

TEST_CASE("radius_graph equals brute force on a few thousand points", "[radius_graph]") {
  CVGNN_PROPERTY_GENERATOR(gen, 2);
  for (int kind = 0; kind < 4; ++kind) {
    const double r = kind == 2 ? 1.0 : 0.7;
    Tensor<double> p = random_points(gen, 3000, kind, r);
    INFO("kind " << kind);
    EdgeList fast = radius_graph(p, r);
    REQUIRE(fast == brute_force(p, r));
  }
}

TEST_CASE("radius_graph is strict at distance exactly r", "[radius_graph]") {
  // Unit square corners plus the centre: sides are exactly 1, diagonals sqrt(2), centre 1/sqrt(2).
  Tensor<double> p = from_points({{0, 0}, {1, 0}, {0, 1}, {1, 1}});
  CHECK(radius_graph(p, 1.0).size() == 0);
  EdgeList e = radius_graph(p, std::nextafter(1.0, 2.0));  // sides only
  CHECK(e == EdgeList{{1, 2, 0, 3, 0, 3, 1, 2}, {0, 0, 1, 1, 2, 2, 3, 3}});
  CHECK(radius_graph(p, 1.5).size() == 12);  // complete graph on 4 nodes
  // Points 3 apart on a line, r = 3: exactly at the boundary, and cells of size ~r meet there.
  Tensor<double> line = from_points({{0, 0}, {3, 0}, {6, 0}, {6, 2.9999999}});
  CHECK(radius_graph(line, 3.0) == EdgeList{{3, 2}, {2, 3}});
}

TEST_CASE("radius_graph handles 0 and 1 points, duplicates and a huge radius", "[radius_graph]") {
  CHECK(radius_graph(Tensor<double>({0, 2}), 1.0).size() == 0);
  CHECK(radius_graph(Tensor<double>::from_values({1, 2}, {5.0, -3.0}), 1.0).size() == 0);
  Tensor<double> dup = from_points({{2, 2}, {2, 2}, {2, 2}});
  CHECK(radius_graph(dup, 1e-300) == EdgeList{{1, 2, 0, 2, 0, 1}, {0, 0, 1, 1, 2, 2}});
  // Radii whose square underflows or overflows still compare true distances.
  Tensor<double> tiny = from_points({{0, 0}, {1e-200, 0}, {3e-200, 0}});
  CHECK(radius_graph(tiny, 1.5e-200) == EdgeList{{1, 0}, {0, 1}});
  Tensor<double> huge = from_points({{0, 0}, {1e200, 0}, {3e200, 0}});
  CHECK(radius_graph(huge, 1.5e200) == EdgeList{{1, 0}, {0, 1}});
  Tensor<double> spread = from_points({{-1e6, 0}, {1e6, 5}, {0, -1e6}});
  CHECK(radius_graph(spread, 1e100).size() == 6);
  // Tiny radius against a huge spread: clamped cells must still find the one close pair.
  Tensor<double> outliers = from_points({{-1e15, 0}, {1e15, 0}, {0.5, 0.5}, {0.5, 0.5 + 1e-9}});
  CHECK(radius_graph(outliers, 1e-8) == EdgeList{{3, 2}, {2, 3}});
  // Coordinates near the double range overflow the cell arithmetic; the result stays exact.
  const double big = 0.75 * std::numeric_limits<double>::max();
  Tensor<double> extreme = from_points({{-big, 0}, {big, 0}, {big, 1}});
  CHECK(radius_graph(extreme, 2.0) == EdgeList{{2, 1}, {1, 2}});
}

TEST_CASE("radius_graph overloads agree", "[radius_graph]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3);
  for (int trial = 0; trial < 50; ++trial) {
    const int64_t n = static_cast<int64_t>(gen.below(200));
    Tensor<float> pf({n, 2});
    Tensor<double> pd({n, 2});
    std::vector<std::complex<double>> pc(n);
    for (int64_t i = 0; i < 2 * n; ++i) {
      pf[i] = static_cast<float>(gen.uniform(-3, 3));
      pd[i] = pf[i];
    }
    for (int64_t i = 0; i < n; ++i) pc[i] = {pd[2 * i], pd[2 * i + 1]};
    EdgeList expected = brute_force(pd, 0.8);
    CHECK(radius_graph(pf, 0.8) == expected);
    CHECK(radius_graph(pc, 0.8) == expected);
    CHECK(radius_graph(pd, 0.8) == expected);
    // Into an edge list that holds another graph: replaced, not appended to.
    EdgeList reused{{5, 6, 7}, {1, 2, 3}};
    radius_graph(pc, 0.8, reused);
    CHECK(reused == expected);
  }
}

TEST_CASE("batched radius_graph keeps graphs apart", "[radius_graph][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4);
  for (int trial = 0; trial < 100; ++trial) {
    const int num_graphs = static_cast<int>(gen.below(6));
    std::vector<int64_t> ptr{0};
    for (int b = 0; b < num_graphs; ++b) ptr.push_back(ptr.back() + gen.below(60));
    const int64_t n = ptr.back();
    // All graphs occupy the same square, so a batch-blind search would join them.
    // Float-representable coordinates, so the float overload must give the same edges.
    Tensor<double> p = Tensor<double>::uniform({n, 2}, gen, 0.0, 2.0);
    Tensor<float> pf({n, 2});
    for (int64_t i = 0; i < 2 * n; ++i) p[i] = pf[i] = static_cast<float>(p[i]);
    const double r = gen.uniform(0.1, 1.0);
    EdgeList expected;
    for (int b = 0; b < num_graphs; ++b) {
      EdgeList part = brute_force(p, r, ptr[b], ptr[b + 1]);
      expected.src.insert(expected.src.end(), part.src.begin(), part.src.end());
      expected.dst.insert(expected.dst.end(), part.dst.begin(), part.dst.end());
    }
    INFO("trial " << trial << " graphs " << num_graphs);
    EdgeList got = radius_graph(p, ptr, r);
    check_structure(got, n);
    REQUIRE(got == expected);
    REQUIRE(radius_graph(pf, ptr, r) == expected);
  }
}

TEST_CASE("radius_graph with r = +inf connects every pair", "[radius_graph]") {
  const double inf = std::numeric_limits<double>::infinity();
  // Distances that overflow to +inf (coordinates near the double range) are still pairs.
  const Tensor<double> p = from_points({{0, 0}, {1.5e308, 0}, {-1.5e308, 1}, {2, -3}});
  const EdgeList got = radius_graph(p, inf);
  EdgeList expected;
  for (int64_t i = 0; i < 4; ++i)
    for (int64_t j = 0; j < 4; ++j)
      if (j != i) {
        expected.src.push_back(j);
        expected.dst.push_back(i);
      }
  check_structure(got, 4);
  CHECK(got == expected);
  CHECK(radius_graph(p, {0, 2, 4}, inf) == EdgeList{{1, 0, 3, 2}, {0, 1, 2, 3}});
  Tensor<float> pf({3, 2});
  pf[2] = 3e38f;
  pf[4] = -3e38f;
  CHECK(radius_graph(pf, inf).size() == 6);
  const std::vector<std::complex<double>> z = {{0, 0}, {1e300, -1e300}};
  CHECK(radius_graph(z, inf) == EdgeList{{1, 0}, {0, 1}});
  CHECK(radius_graph(Tensor<double>({0, 2}), inf).size() == 0);
  CHECK(radius_graph(from_points({{5, 5}}), inf).size() == 0);
}

TEST_CASE("radius_graph rejects bad radii, positions and ptr", "[radius_graph][errors]") {
  Tensor<double> p = from_points({{0, 0}, {1, 0}, {2, 0}});
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  CHECK_THROWS_WITH(radius_graph(p, 0.0), Contains("radius") && Contains("positive"));
  CHECK_THROWS_AS(radius_graph(p, -1.0), Error);
  CHECK_THROWS_AS(radius_graph(p, nan), Error);
  CHECK_THROWS_AS(radius_graph(Tensor<double>({0, 2}), nan), Error);
  Tensor<double> bad = p;
  bad.at({2, 1}) = nan;
  CHECK_THROWS_WITH(radius_graph(bad, 1.0), Contains("row 2") && Contains("not finite"));
  bad.at({2, 1}) = 0;
  bad.at({1, 0}) = -inf;
  CHECK_THROWS_WITH(radius_graph(bad, 1.0), Contains("row 1"));
  CHECK_THROWS_WITH(radius_graph(bad, {0, 1, 3}, 1.0), Contains("row 1"));
  CHECK_THROWS_WITH(radius_graph(Tensor<double>({3, 3}), 1.0),
                    Contains("[N, 2]") && Contains("[3, 3]"));
  CHECK_THROWS_WITH(radius_graph(Tensor<double>({6}), 1.0), Contains("[6]"));
  CHECK_THROWS_WITH(radius_graph(Tensor<float>({2, 1}), 1.0), Contains("[2, 1]"));
  CHECK_THROWS_WITH(radius_graph(p, {0, 2}, 1.0), Contains("ptr"));
  CHECK_THROWS_WITH(radius_graph(p, {1, 3}, 1.0), Contains("ptr"));
  CHECK_THROWS_WITH(radius_graph(p, {}, 1.0), Contains("ptr"));
  CHECK_THROWS_WITH(radius_graph(p, {0, 2, 1, 3}, 1.0), Contains("decreases"));
  CHECK_THROWS_WITH(radius_graph(p, {0, 3}, -2.0), Contains("radius"));
  CHECK(radius_graph(p, {0, 3}, 1.5).size() == 4);
  CHECK(radius_graph(Tensor<double>({0, 2}), {0}, 1.0).size() == 0);
}

TEST_CASE("incoming_edges lists each node's incoming edges in list order",
          "[radius_graph][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 220);
  int64_t sorted_seen = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = int64_t(gen.below(30));
    EdgeList edges;
    if (trial % 2 == 0 && n > 0) {  // radius_graph's order: sorted by destination
      Tensor<double> p = Tensor<double>::uniform({n, 2}, gen, 0.0, 3.0);
      edges = radius_graph(p, 1.0);
    } else if (n > 0) {
      for (int64_t k = 0, e = int64_t(gen.below(4 * uint64_t(n) + 1)); k < e; ++k) {
        edges.src.push_back(int64_t(gen.below(uint64_t(n))));
        edges.dst.push_back(int64_t(gen.below(uint64_t(n))));
      }
    }
    INFO("trial " << trial << " nodes " << n << " edges " << edges.size());
    const auto in = cvgnn::graph::incoming_edges(edges, n);
    REQUIRE(int64_t(in.ptr.size()) == n + 1);
    REQUIRE(in.ptr.back() == edges.size());
    bool sorted = true;
    for (int64_t k = 1; k < edges.size(); ++k) sorted = sorted && edges.dst[k] >= edges.dst[k - 1];
    CHECK(in.order.empty() == sorted);
    sorted_seen += sorted && edges.size() > 1;
    // Node i's slots name exactly its incoming edges, ascending (the order of a serial pass).
    for (int64_t i = 0; i < n; ++i) {
      std::vector<int64_t> expected, got;
      for (int64_t k = 0; k < edges.size(); ++k)
        if (edges.dst[k] == i) expected.push_back(k);
      for (int64_t s = in.ptr[i]; s < in.ptr[i + 1]; ++s) got.push_back(in.edge(s));
      CHECK(got == expected);
    }
  }
  CHECK(sorted_seen > 50);
  CHECK_THROWS_WITH(cvgnn::graph::incoming_edges(EdgeList{{0, 3}, {1, 0}}, 3, "agents"),
                    Contains("edge 1 (3 -> 0) is out of range for 3 agents"));
  CHECK_THROWS_WITH(cvgnn::graph::incoming_edges(EdgeList{{0}, {-1}}, 3),
                    Contains("edge 0 (0 -> -1) is out of range for 3 nodes"));
  CHECK_THROWS_WITH(cvgnn::graph::incoming_edges(EdgeList{{0, 1}, {1}}, 3),
                    Contains("2 sources for 1 destinations"));
}
