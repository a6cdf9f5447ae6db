// The edge-conditioned aggregations (graph/conditioned_aggregation.h): conditioned_aggregate and
// pair_products against naive loops over the edges (values and gradients) on random multigraphs
// with isolated nodes, self loops and empty graphs; gradcheck; frame equivariance of both with the
// output orders conditioned_orders computes (and a wrong declaration shown to fail); errors.
#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/graph/conditioned_aggregation.h"
#include "cvgnn/graph/frames.h"
#include "support/graph_support.h"

namespace core = cvgnn::core;
using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::AnyTensor;
using cvgnn::core::AnyVariable;
using cvgnn::core::as_complex;
using cvgnn::core::as_real;
using cvgnn::core::cfloat;
using cvgnn::core::Error;
using cvgnn::core::real_t;
using cvgnn::graph::conditioned_aggregate;
using cvgnn::graph::conditioned_orders;
using cvgnn::graph::EdgeAttributePowers;
using cvgnn::graph::OrderBlock;
using cvgnn::graph::pair_products;
using cvgnn::graph::random_graph;
using cvgnn::graph::RandomGraphOptions;
using cvgnn::graph::Reduction;
using cvgnn::graph::RotationOrders;

namespace {

template <class T>
double tolerance() {
  return std::is_same_v<real_t<T>, float> ? 3e-5 : 1e-12;
}

// Up to three blocks of multiplicity 0..3 and order -2..2.
RotationOrders random_orders(Generator& gen, int64_t channels = -1) {
  if (channels >= 0) {
    std::vector<OrderBlock> blocks;
    for (int64_t c = 0; c < channels;) {
      const int64_t m = std::min<int64_t>(channels - c, 1 + int64_t(gen.below(3)));
      blocks.push_back({m, int(gen.below(5)) - 2});
      c += m;
    }
    return RotationOrders(blocks);
  }
  std::vector<OrderBlock> blocks;
  const int count = 1 + int(gen.below(3));
  for (int b = 0; b < count; ++b) blocks.push_back({int64_t(gen.below(4)), int(gen.below(5)) - 2});
  return RotationOrders(blocks);
}

// Y_p(r) = r^p (p >= 0), conj(r)^{-p} (p < 0), by std::pow.
cdouble attribute_power(cdouble r, int p) {
  return p >= 0 ? std::pow(r, p) : std::pow(std::conj(r), -p);
}

// A random graph with two columns of edge attributes, of orders 1 and 2.
Graph attributed_graph(int64_t nodes, Generator& gen) {
  RandomGraphOptions options;
  options.mean_in_degree = 3.0;
  const Graph g = random_graph(nodes, gen, options);
  return g.with_edge_attributes(random_tensor<cdouble>(Shape{g.num_edges(), 2}, gen),
                                RotationOrders::parse("1x1+1x2"));
}

// The per-edge factor of channel c: Y_{p_c}(r_e) rot_e^{k_c}, from the angle.
cdouble naive_factor(const Graph& g, int64_t e, int k, int p, int64_t column) {
  cdouble f = std::polar(1.0, double(k) * g.angles()[size_t(e)]);
  if (p != 0) f *= attribute_power(g.edge_attributes()[e * 2 + column], p);
  return f;
}

// Column `column`'s values to the powers `powers`.
EdgeAttributePowers column_powers(const Graph& g, int64_t column, const RotationOrders& powers) {
  return {cvgnn::graph::edge_attribute_column(g, column), powers, "",
          g.edge_attribute_orders().order(column)};
}

template <class T, class W>
struct NaiveConditioned {
  Tensor<T> y, grad_x;
  Tensor<W> grad_w;
};
template <class T, class W>
NaiveConditioned<T, W> naive_conditioned(const Graph& g, const Tensor<T>& x,
                                         const RotationOrders& orders, const RotationOrders& powers,
                                         int64_t column, bool mean, const Tensor<W>* w,
                                         int64_t heads, const Tensor<T>& gy) {
  using R = real_t<T>;
  const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
  const std::vector<int> k = orders.channel_orders();
  const std::vector<int> p = powers.dim() ? powers.channel_orders() : std::vector<int>(c, 0);
  const auto cnt = naive_counts(g.dst(), n);
  NaiveConditioned<T, W> out{Tensor<T>(Shape{n, c}), Tensor<T>(Shape{n, c}),
                             Tensor<W>(Shape{e, heads})};
  for (int64_t edge = 0; edge < e; ++edge) {
    const int64_t i = g.dst()[edge], j = g.src()[edge];
    const double s = mean ? 1.0 / std::max(cnt[i], 1.0) : 1.0;
    for (int64_t ch = 0; ch < c; ++ch) {
      const int64_t h = ch / (c / heads);
      const cdouble f = naive_factor(g, edge, k[ch], p[ch], column);
      const cdouble weight = w ? cdouble((*w)[edge * heads + h]) : cdouble(1);
      const cdouble coeff = weight * f * s;
      const cdouble xj(x[j * c + ch]), gi(gy[i * c + ch]);
      out.y[i * c + ch] += T(coeff * xj);
      out.grad_x[j * c + ch] += T(std::conj(coeff) * gi);
      const cdouble gw = s * gi * std::conj(f * xj);
      if constexpr (core::is_complex_v<W>)
        out.grad_w[edge * heads + h] += W(gw);
      else
        out.grad_w[edge * heads + h] += R(gw.real());
    }
  }
  return out;
}

template <class T, class W>
void check_conditioned(const Graph& g, Generator& gen) {
  const RotationOrders orders = random_orders(gen);
  const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
  const int64_t heads = random_heads(c, gen), column = int64_t(gen.below(2));
  const bool mean = gen.below(2) == 0, weighted = gen.below(4) != 0, powered = gen.below(4) != 0;
  const RotationOrders powers = powered ? random_orders(gen, c) : RotationOrders();
  INFO("orders " << orders.to_string() << " powers " << powers.to_string() << " column " << column
                 << " heads " << heads << " mean " << mean << " weighted " << weighted
                 << (core::is_complex_v<W> ? " complex" : " real") << " weights");
  Variable<T> x(random_tensor<T>(Shape{n, c}, gen), true);
  Variable<W> w(random_tensor<W>(Shape{e, heads}, gen), true);
  const Tensor<T> gy = random_tensor<T>(Shape{n, c}, gen);
  const auto reduction = mean ? Reduction::kMean : Reduction::kSum;
  auto y = conditioned_aggregate(x, g, orders, reduction, weighted ? w : Variable<W>(),
                                 column_powers(g, column, powers));
  const auto want = naive_conditioned<T, W>(g, x.value(), orders, powers, column, mean,
                                            weighted ? &w.value() : nullptr, heads, gy);
  const double tol = tolerance<T>();
  const double scale = 1.0 + max_abs(want.y) + max_abs(want.grad_x);
  CHECK(max_abs_diff(y.value(), want.y) <= tol * scale);
  REQUIRE(y.requires_grad());
  y.backward(gy);
  CHECK(max_abs_diff(x.has_grad() ? x.grad() : Tensor<T>(x.shape()), want.grad_x) <= tol * scale);
  if (weighted)
    CHECK(max_abs_diff(w.has_grad() ? w.grad() : Tensor<W>(w.shape()), want.grad_w) <=
          tol * (1.0 + max_abs(want.grad_w)) * double(c + 1));
}

// z[e, h] = sum_{c in h} conj(q_i[c]) Y_{p_c}(r_e) rot_e^{k_c} p_j[c].
template <class T>
Tensor<T> naive_pair_products(const Graph& g, const Tensor<T>& q, const Tensor<T>& p,
                              const RotationOrders& orders, const RotationOrders& powers,
                              int64_t column, int64_t heads) {
  const int64_t e = g.num_edges(), c = orders.dim();
  const std::vector<int> k = orders.channel_orders();
  const std::vector<int> pw = powers.dim() ? powers.channel_orders() : std::vector<int>(c, 0);
  Tensor<T> z(Shape{e, heads});
  for (int64_t edge = 0; edge < e; ++edge) {
    const int64_t i = g.dst()[edge], j = g.src()[edge];
    for (int64_t ch = 0; ch < c; ++ch)
      z[edge * heads + ch / (c / heads)] +=
          T(std::conj(cdouble(q[i * c + ch])) * naive_factor(g, edge, k[ch], pw[ch], column) *
            cdouble(p[j * c + ch]));
  }
  return z;
}

}  // namespace

TEST_CASE("conditioned_aggregate equals a naive loop over the edges, values and gradients",
          "[conditioned][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3701);
  for (int trial = 0; trial < 60; ++trial) {
    const Graph g = attributed_graph(int64_t(gen.below(40)), gen);
    INFO("trial " << trial << ": " << g.num_nodes() << " nodes, " << g.num_edges() << " edges");
    check_conditioned<cdouble, double>(g, gen);
    check_conditioned<cdouble, cdouble>(g, gen);
    check_conditioned<cfloat, float>(g, gen);
    check_conditioned<cfloat, cfloat>(g, gen);
  }
}

TEST_CASE("conditioned_aggregate at widths past four wide vectors, one head per channel",
          "[conditioned][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3702);
  const Graph g = attributed_graph(60, gen);
  for (int64_t c : {1, 3, 8, 17, 40, 67}) {
    INFO(c << " channels");
    const RotationOrders orders = RotationOrders::uniform(c, 1);
    const RotationOrders powers = RotationOrders::uniform(c, -1);
    for (int64_t heads : {int64_t(1), c}) {
      Variable<cdouble> x(random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen), true);
      Variable<cdouble> w(random_tensor<cdouble>(Shape{g.num_edges(), heads}, gen), true);
      const Tensor<cdouble> gy = random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen);
      auto y = conditioned_aggregate(x, g, orders, Reduction::kSum, w, column_powers(g, 0, powers));
      const auto want = naive_conditioned<cdouble, cdouble>(g, x.value(), orders, powers, 0, false,
                                                            &w.value(), heads, gy);
      CHECK(max_abs_diff(y.value(), want.y) <= 1e-12 * (1 + max_abs(want.y)));
      y.backward(gy);
      CHECK(max_abs_diff(x.grad(), want.grad_x) <= 1e-12 * (1 + max_abs(want.grad_x)));
      CHECK(max_abs_diff(w.grad(), want.grad_w) <= 1e-12 * (1 + max_abs(want.grad_w)) * c);
    }
  }
}

TEST_CASE("pair_products equal a naive loop over the edges", "[conditioned][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3703);
  for (int trial = 0; trial < 60; ++trial) {
    const Graph g = attributed_graph(int64_t(gen.below(40)), gen);
    const RotationOrders orders = random_orders(gen);
    const int64_t c = orders.dim(), heads = random_heads(c, gen), column = int64_t(gen.below(2));
    const RotationOrders powers = gen.below(2) ? random_orders(gen, c) : RotationOrders();
    INFO("trial " << trial << " orders " << orders.to_string() << " powers " << powers.to_string()
                  << " heads " << heads);
    const auto q = random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen);
    const auto p = random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen);
    const auto z = pair_products(Variable<cdouble>(q), Variable<cdouble>(p), g, orders, heads,
                                 column_powers(g, column, powers));
    const auto want = naive_pair_products(g, q, p, orders, powers, column, heads);
    CHECK(max_abs_diff(z.value(), want) <= 1e-12 * (1 + max_abs(want)));
    const auto zf = pair_products(Variable<cfloat>(cast_tensor<cfloat>(q)),
                                  Variable<cfloat>(cast_tensor<cfloat>(p)), g, orders, heads,
                                  column_powers(g, column, powers));
    CHECK(max_abs_diff(zf.value(), cast_tensor<cfloat>(want)) <= 3e-5 * (1 + max_abs(want)));
  }
}

TEST_CASE("gradcheck of conditioned_aggregate and pair_products", "[conditioned][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3704);
  for (int trial = 0; trial < 8; ++trial) {
    const Graph g = attributed_graph(int64_t(gen.below(9)), gen);
    const RotationOrders orders = random_orders(gen);
    const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
    const int64_t heads = random_heads(c, gen);
    const RotationOrders powers = random_orders(gen, c);
    const bool mean = trial % 2 == 1;
    INFO("trial " << trial << " orders " << orders.to_string() << " powers " << powers.to_string()
                  << " heads " << heads);
    const auto reduction = mean ? Reduction::kMean : Reduction::kSum;
    const auto complex_weights = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return conditioned_aggregate(as_complex(in[0]), g, orders, reduction, as_complex(in[1]),
                                   column_powers(g, 1, powers));
    };
    const auto real_weights = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return conditioned_aggregate(as_complex(in[0]), g, orders, reduction, as_real(in[1]),
                                   column_powers(g, 0, powers));
    };
    const auto pairs = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return pair_products(as_complex(in[0]), as_complex(in[1]), g, orders, heads,
                           column_powers(g, 0, powers));
    };
    const auto x = random_tensor<cdouble>(Shape{n, c}, gen);
    auto r1 = core::gradcheck(complex_weights, {x, random_tensor<cdouble>(Shape{e, heads}, gen)});
    INFO(r1.report);
    CHECK(r1.ok);
    auto r2 = core::gradcheck(real_weights, {x, random_tensor<double>(Shape{e, heads}, gen)});
    INFO(r2.report);
    CHECK(r2.ok);
    auto r3 = core::gradcheck(pairs, {x, random_tensor<cdouble>(Shape{n, c}, gen)});
    INFO(r3.report);
    CHECK(r3.ok);
  }
}

TEST_CASE("conditioned_aggregate and pair_products are frame-equivariant with conditioned_orders",
          "[conditioned][property][equivariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3705);
  int broken_failures = 0, broken_cases = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Graph g = attributed_graph(1 + int64_t(gen.below(40)), gen);
    const int64_t column = int64_t(gen.below(2));
    const int attribute_order = g.edge_attribute_orders().order(column);
    const RotationOrders orders = random_orders(gen);
    const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
    const int64_t heads = random_heads(c, gen);
    const RotationOrders powers = random_orders(gen, c);
    const RotationOrders out_orders = conditioned_orders(orders, powers, attribute_order);
    INFO("trial " << trial << " orders " << orders.to_string() << " powers " << powers.to_string()
                  << " -> " << out_orders.to_string());
    const auto delta = cvgnn::graph::random_perturbation(n, gen);
    const Graph gp = cvgnn::graph::perturb_graph(g, delta);
    const auto x = random_tensor<cdouble>(Shape{n, c}, gen);
    // Order-0 weights: the same in every frame.
    const Variable<cdouble> w(random_tensor<cdouble>(Shape{e, heads}, gen));
    const auto xp = cvgnn::graph::perturb_node_features(x, delta, orders);
    const auto y = conditioned_aggregate(Variable<cdouble>(x), g, orders, Reduction::kMean, w,
                                         column_powers(g, column, powers));
    const auto yp = conditioned_aggregate(Variable<cdouble>(xp), gp, orders, Reduction::kMean, w,
                                          column_powers(gp, column, powers));
    const auto want = cvgnn::graph::perturb_node_features(y.value(), delta, out_orders);
    CHECK(max_abs_diff(yp.value(), want) <= 1e-12 * (1 + max_abs(want)));
    // Declaring the input orders as the output's (forgetting the attribute) must fail wherever
    // the attribute changes an order and reaches a node.
    if (out_orders != orders && max_abs(y.value()) > 1e-9) {
      ++broken_cases;
      const auto wrong = cvgnn::graph::perturb_node_features(y.value(), delta, orders);
      broken_failures += max_abs_diff(yp.value(), wrong) > 1e-6;
    }
    // Pair products: q of the conditioned orders makes z invariant.
    const auto q = random_tensor<cdouble>(Shape{n, c}, gen);
    const auto qp = cvgnn::graph::perturb_node_features(q, delta, out_orders);
    const auto z = pair_products(Variable<cdouble>(q), Variable<cdouble>(x), g, orders, heads,
                                 column_powers(g, column, powers));
    const auto zp = pair_products(Variable<cdouble>(qp), Variable<cdouble>(xp), gp, orders, heads,
                                  column_powers(gp, column, powers));
    CHECK(max_abs_diff(zp.value(), z.value()) <= 1e-12 * (1 + max_abs(z.value())));
  }
  INFO("wrong output orders caught in " << broken_failures << " of " << broken_cases);
  CHECK(broken_cases > 5);
  CHECK(broken_failures == broken_cases);
}

TEST_CASE("unit attributes: r / |r|, lengths, and factor tables kept per graph with the same bits",
          "[conditioned]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3708);
  Graph g = attributed_graph(30, gen);
  // One zero relative position (a self loop at one place): its unit vector is 0.
  Tensor<cdouble> a = g.edge_attributes();
  if (g.num_edges() > 0) a[0] = 0;
  g = g.with_edge_attributes(a, g.edge_attribute_orders());
  const auto unit = cvgnn::graph::unit_edge_attribute(g, 0);
  const auto length = cvgnn::graph::edge_attribute_length(g, 0);
  REQUIRE(unit->numel() == g.num_edges());
  for (int64_t k = 0; k < g.num_edges(); ++k) {
    CHECK(std::abs((*length)[k] - std::abs(a[k * 2])) <= 1e-15);
    const cdouble want = a[k * 2] == 0.0 ? cdouble(0) : a[k * 2] / std::abs(a[k * 2]);
    CHECK(std::abs((*unit)[k] - want) <= 1e-15);
  }
  CHECK(cvgnn::graph::unit_edge_attribute(g, 0).get() == unit.get());  // computed once
  const RotationOrders orders = RotationOrders::parse("3x1+2x0");
  const RotationOrders powers = RotationOrders::parse("1x0+1x1+1x-2+1x2+1x-1");
  const Variable<cdouble> x(random_tensor<cdouble>(Shape{g.num_nodes(), 5}, gen));
  const Variable<double> w(random_tensor<double>(Shape{g.num_edges(), 5}, gen));
  const auto kept = cvgnn::graph::unit_attribute_powers(g, 0, powers);
  const EdgeAttributePowers fresh{unit, powers, ""};
  for (int pass = 0; pass < 2; ++pass) {
    const auto y = conditioned_aggregate(x, g, orders, Reduction::kSum, w, kept);
    const auto want = conditioned_aggregate(x, g, orders, Reduction::kSum, w, fresh);
    CHECK(differing_elements(y.value(), want.value()) == 0);
  }
}

TEST_CASE("values kept per graph follow its edge attributes, not only its frames",
          "[conditioned]") {
  // Graphs made from one graph by with_edge_attributes share its frames and their memo: what is
  // derived from the attributes must still be each graph's own.
  CVGNN_PROPERTY_GENERATOR(gen, 3709);
  const Graph base = attributed_graph(25, gen);
  const Graph a = base.with_edge_attributes(random_tensor<cdouble>(Shape{base.num_edges(), 2}, gen),
                                            base.edge_attribute_orders());
  const Graph b = base.with_edge_attributes(random_tensor<cdouble>(Shape{base.num_edges(), 2}, gen),
                                            base.edge_attribute_orders());
  REQUIRE(a.edge_frames_ptr() == b.edge_frames_ptr());
  const RotationOrders orders = RotationOrders::parse("2x1+1x0");
  const RotationOrders powers = RotationOrders::parse("1x1+1x-1+1x2");
  const Variable<cdouble> x(random_tensor<cdouble>(Shape{base.num_nodes(), 3}, gen));
  int pass = 0;
  for (const Graph* g : {&a, &b, &a}) {
    INFO("pass " << pass++);
    const auto unit = cvgnn::graph::unit_edge_attribute(*g, 0);
    for (int64_t k = 0; k < g->num_edges(); ++k) {
      const cdouble r = g->edge_attributes()[k * 2];
      CHECK(std::abs((*unit)[k] - r / std::abs(r)) <= 1e-15);
    }
    const auto kept = conditioned_aggregate(x, *g, orders, Reduction::kSum, Variable<double>(),
                                            cvgnn::graph::unit_attribute_powers(*g, 0, powers));
    Tensor<cdouble> fresh_unit(Shape{g->num_edges()});
    for (int64_t k = 0; k < g->num_edges(); ++k)
      fresh_unit[k] = g->edge_attributes()[k * 2] / std::abs(g->edge_attributes()[k * 2]);
    const EdgeAttributePowers fresh{std::make_shared<const Tensor<cdouble>>(fresh_unit), powers, "",
                                    1};
    const auto want =
        conditioned_aggregate(x, *g, orders, Reduction::kSum, Variable<double>(), fresh);
    CHECK(max_abs_diff(kept.value(), want.value()) <= 1e-13 * (1 + max_abs(want.value())));
  }
}

TEST_CASE("conditioned_orders adds the attribute's orders channel by channel", "[conditioned]") {
  const RotationOrders orders = RotationOrders::parse("2x0+2x1");
  CHECK(conditioned_orders(orders, RotationOrders::parse("1x0+1x1+1x-1+1x2"), 1) ==
        RotationOrders::parse("1x0+1x1+1x0+1x3"));
  CHECK(conditioned_orders(orders, RotationOrders::parse("4x1"), 2) ==
        RotationOrders::parse("2x2+2x3"));
  CHECK(conditioned_orders(orders, RotationOrders(), 1) == orders);
  CHECK_THROWS_WITH(conditioned_orders(orders, RotationOrders::parse("3x1"), 1),
                    Contains("describe 3 channels"));
}

TEST_CASE("conditioned_aggregate and pair_products name bad input", "[conditioned][errors]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3706);
  const Graph g = attributed_graph(12, gen);
  const int64_t n = g.num_nodes(), e = g.num_edges();
  const RotationOrders orders = RotationOrders::parse("4x1");
  const Variable<cdouble> x(random_tensor<cdouble>(Shape{n, 4}, gen));
  const Variable<double> w(random_tensor<double>(Shape{e, 3}, gen));
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, orders, Reduction::kSum, w),
                    Contains("3 heads, which must divide the 4 channels"));
  const Variable<double> short_w(random_tensor<double>(Shape{e + 1, 2}, gen));
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, orders, Reduction::kSum, short_w),
                    Contains("one row per edge"));
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, RotationOrders::parse("3x1"), Reduction::kSum,
                                          Variable<double>()),
                    Contains("describe 3 channels but x has 4"));
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, orders, Reduction::kSum, Variable<double>(),
                                          column_powers(g, 0, RotationOrders::parse("2x1"))),
                    Contains("must describe the 4 channels"));
  CHECK_THROWS_WITH(cvgnn::graph::edge_attribute_column(g, 2), Contains("column 2 is outside"));
  CHECK_THROWS_WITH(cvgnn::graph::unit_edge_attribute(g.without_edge_attributes(), 0),
                    Contains("no edge attributes"));
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, orders, Reduction::kSum, Variable<double>(),
                                          EdgeAttributePowers{nullptr, orders, ""}),
                    Contains("and none is given"));
  const auto short_attribute = std::make_shared<const Tensor<cdouble>>(Shape{e + 1});
  CHECK_THROWS_WITH(conditioned_aggregate(x, g, orders, Reduction::kSum, Variable<double>(),
                                          EdgeAttributePowers{short_attribute, orders, ""}),
                    Contains("one value per edge"));
  const Graph bare(n, g.src(), g.dst());
  CHECK_THROWS_WITH(conditioned_aggregate(x, bare, orders, Reduction::kSum, Variable<double>()),
                    Contains("need the graph's edge rotations"));
  const Variable<cdouble> wrong_rows(random_tensor<cdouble>(Shape{n + 1, 4}, gen));
  CHECK_THROWS_AS(conditioned_aggregate(wrong_rows, g, orders, Reduction::kSum, Variable<double>()),
                  Error);
  const Variable<cdouble> other(random_tensor<cdouble>(Shape{n, 2}, gen));
  CHECK_THROWS_WITH(pair_products(other, x, g, orders, 1), Contains("must have the same shape"));
  CHECK_THROWS_WITH(pair_products(x, x, g, orders, 3), Contains("3 heads"));
  CHECK_THROWS_WITH(pair_products(x, x, g, orders, 0), Contains("0 heads"));
}

TEST_CASE("conditioned_aggregate and pair_products on empty graphs", "[conditioned]") {
  const Graph none =
      Graph().with_edge_attributes(Tensor<cdouble>(Shape{0, 1}), RotationOrders::parse("1x1"));
  const RotationOrders orders = RotationOrders::parse("2x1");
  Variable<cdouble> x(Tensor<cdouble>(Shape{0, 2}), true);
  auto y = conditioned_aggregate(x, none, orders, Reduction::kMean,
                                 Variable<cdouble>(Tensor<cdouble>(Shape{0, 2}), true),
                                 column_powers(none, 0, RotationOrders::parse("2x1")));
  CHECK(y.shape() == Shape{0, 2});
  auto z = pair_products(x, x, none, orders, 2);
  CHECK(z.shape() == Shape{0, 2});
  // Nodes without edges get 0, and their gradient is 0.
  CVGNN_PROPERTY_GENERATOR(gen, 3707);
  const Graph lonely(5, cvgnn::core::Index{}, cvgnn::core::Index{});
  Variable<cdouble> x5(random_tensor<cdouble>(Shape{5, 2}, gen), true);
  auto y5 = conditioned_aggregate(x5, lonely, RotationOrders::parse("2x0"), Reduction::kSum,
                                  Variable<double>());
  CHECK(max_abs(y5.value()) == 0.0);
  y5.backward(random_tensor<cdouble>(Shape{5, 2}, gen));
  CHECK(max_abs(x5.grad()) == 0.0);
}
