// The order-aware aggregations: rotated_aggregate (orders, heads, sum / mean, weights), edge
// softmax, edge sum / max / min, scatter max / min and rotate_edges, against naive loops over the
// edges (values and gradients) on many random multigraphs (empty graphs, isolated nodes,
// multi-edges, self loops), gradcheck of each, the fast paths against the paper's kernels, and
// every error path.
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"

#include <array>
#include <limits>
#include <numbers>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/graph/graph_transforms.h"
#include "support/graph_support.h"

namespace core = cvgnn::core;
using namespace cvgnn::testing;
using Catch::Contains;
using cvgnn::core::AnyTensor;
using cvgnn::core::AnyVariable;
using cvgnn::core::as_complex;
using cvgnn::core::as_real;
using cvgnn::core::Error;
using cvgnn::core::GradcheckFn;
using cvgnn::core::Index;
using cvgnn::core::real_t;
using cvgnn::graph::additive_attention;
using cvgnn::graph::edge_max;
using cvgnn::graph::edge_min;
using cvgnn::graph::edge_softmax;
using cvgnn::graph::edge_sum;
using cvgnn::graph::EdgeList;
using cvgnn::graph::OrderBlock;
using cvgnn::graph::random_graph;
using cvgnn::graph::RandomGraphOptions;
using cvgnn::graph::Reduction;
using cvgnn::graph::rotate_edges;
using cvgnn::graph::rotated_aggregate;
using cvgnn::graph::RotationOrders;
using cvgnn::graph::scatter_max;
using cvgnn::graph::scatter_min;

namespace {

template <class T>
double tolerance() {
  return std::is_same_v<real_t<T>, float> ? 2e-5 : 1e-12;
}

template <class T>
Tensor<T> grad_of(Variable<T> y, const Tensor<T>& w, Variable<T>& x) {
  x.zero_grad();
  if (y.requires_grad()) y.backward(w);
  return x.has_grad() ? x.grad() : Tensor<T>(x.shape());
}

// Random orders: up to three blocks of multiplicity 0..3 and order -2..2 (all 0 for real T).
template <class T>
RotationOrders random_orders(Generator& gen) {
  std::vector<OrderBlock> blocks;
  const int count = 1 + int(gen.below(3));
  for (int b = 0; b < count; ++b)
    blocks.push_back({int64_t(gen.below(4)), core::is_complex_v<T> ? int(gen.below(5)) - 2 : 0});
  return RotationOrders(blocks);
}

// rot_e^k from the edge angle (independent of the kernels' repeated products).
cdouble naive_power(const Graph& g, int64_t e, int k) {
  return std::polar(1.0, double(k) * g.angles()[size_t(e)]);
}

// out_i[c] = s_i sum_{e = j -> i} w[e, h(c)] rot_e^{k_c} x_j[c], its x gradient and weight
// gradient for seed gy, one edge at a time in edge order.
template <class T>
struct NaiveAggregate {
  Tensor<T> y, grad_x;
  Tensor<real_t<T>> grad_w;
};
template <class T>
NaiveAggregate<T> naive_aggregate(const Graph& g, const Tensor<T>& x, const RotationOrders& orders,
                                  bool mean, const Tensor<real_t<T>>* w, int64_t heads,
                                  const Tensor<T>& gy) {
  using R = real_t<T>;
  const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
  const std::vector<int> k = orders.channel_orders();
  const auto cnt = naive_counts(g.dst(), n);
  NaiveAggregate<T> out{Tensor<T>(Shape{n, c}), Tensor<T>(Shape{n, c}), Tensor<R>(Shape{e, heads})};
  for (int64_t edge = 0; edge < e; ++edge) {
    const int64_t i = g.dst()[edge], j = g.src()[edge];
    const R s = mean ? R(1.0 / std::max(cnt[i], 1.0)) : R(1);
    for (int64_t ch = 0; ch < c; ++ch) {
      const int64_t h = ch / (c / heads);
      const R weight = w ? (*w)[edge * heads + h] : R(1);
      T a(1);
      if constexpr (core::is_complex_v<T>) a = T(naive_power(g, edge, k[ch]));
      const T coeff = a * weight * s;
      out.y[i * c + ch] += coeff * x[j * c + ch];
      out.grad_x[j * c + ch] += core::conj_of(coeff) * gy[i * c + ch];
      out.grad_w[edge * heads + h] +=
          s * core::real_of_value(gy[i * c + ch] * core::conj_of(a * x[j * c + ch]));
    }
  }
  return out;
}

template <class T>
void check_rotated_aggregate(const Graph& g, Generator& gen) {
  using R = real_t<T>;
  const RotationOrders orders = random_orders<T>(gen);
  const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
  const int64_t heads = random_heads(c, gen);
  const bool mean = gen.below(2) == 0, weighted = gen.below(4) != 0;
  INFO("orders " << orders.to_string() << " heads " << heads << " mean " << mean << " weighted "
                 << weighted);
  const double tol = tolerance<T>();
  Variable<T> x(random_tensor<T>(Shape{n, c}, gen), true);
  Variable<R> w(random_tensor<R>(Shape{e, heads}, gen), true);
  const Tensor<T> gy = random_tensor<T>(Shape{n, c}, gen);
  const auto reduction = mean ? Reduction::kMean : Reduction::kSum;
  auto y = weighted ? rotated_aggregate(x, g, orders, reduction, w)
                    : rotated_aggregate(x, g, orders, reduction);
  const auto expected =
      naive_aggregate(g, x.value(), orders, mean, weighted ? &w.value() : nullptr, heads, gy);
  const double scale = 1.0 + max_abs(expected.y) + max_abs(expected.grad_x);
  CHECK(max_abs_diff(y.value(), expected.y) <= tol * scale);
  if (!y.requires_grad()) return;
  y.backward(gy);
  CHECK(max_abs_diff(x.has_grad() ? x.grad() : Tensor<T>(x.shape()), expected.grad_x) <=
        tol * scale);
  if (weighted)
    CHECK(max_abs_diff(w.has_grad() ? w.grad() : Tensor<R>(w.shape()), expected.grad_w) <=
          tol * (1.0 + max_abs(expected.grad_w)) * double(c + 1));
}

void expect_gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                      const std::string& what) {
  auto result = cvgnn::core::gradcheck(f, inputs);
  INFO(what << "\n" << result.report);
  CHECK(result.ok);
}

Graph small_graph(Generator& gen) {
  RandomGraphOptions small;
  small.mean_in_degree = 2.5;
  return random_graph(int64_t(gen.below(10)), gen, small);
}

}  // namespace

TEST_CASE("rotated_aggregate equals a naive loop over the edges, values and gradients",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 301);
  for (int trial = 0; trial < 300; ++trial) {
    const int64_t n = trial < 3 ? trial : (trial == 3 ? 200 : random_size(gen));
    const Graph g = random_graph(n, gen);
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    check_rotated_aggregate<cdouble>(g, gen);
    check_rotated_aggregate<cfloat>(g, gen);
    check_rotated_aggregate<double>(g, gen);
    check_rotated_aggregate<float>(g, gen);
  }
}

TEST_CASE("rotated_aggregate at the widths the vector tiers cover", "[aggregations][property]") {
  // Head widths 1..20 complex channels exercise every tile width of the CSR kernels.
  CVGNN_PROPERTY_GENERATOR(gen, 302);
  // One order split into 2, 4 or 8 heads runs the multi-head kernel; two orders the per-segment
  // path.
  // One weighted sum against the naive loop, values and both gradients.
  const auto check = [&]<class T>(int64_t per_head, int64_t heads, const RotationOrders& orders,
                                  double tolerance) {
    using R = real_t<T>;
    const Graph g = random_graph(40, gen);
    const int64_t c = per_head * heads;
    Variable<T> x(random_tensor<T>(Shape{40, c}, gen), true);
    Variable<R> w(random_tensor<R>(Shape{g.num_edges(), heads}, gen), true);
    const Tensor<T> gy = random_tensor<T>(Shape{40, c}, gen);
    auto y = rotated_aggregate(x, g, orders, Reduction::kSum, w);
    const auto expected = naive_aggregate(g, x.value(), orders, false, &w.value(), heads, gy);
    y.backward(gy);
    INFO((sizeof(R) == 4 ? "float" : "double")
         << ", per head " << per_head << " heads " << heads << " orders " << orders.to_string());
    const double scale = 1.0 + max_abs(expected.y) + max_abs(expected.grad_w);
    CHECK(max_abs_diff(y.value(), expected.y) <= tolerance * scale);
    CHECK(max_abs_diff(x.grad(), expected.grad_x) <= tolerance * scale);
    CHECK(max_abs_diff(w.grad(), expected.grad_w) <= tolerance * scale * double(c));
  };
  for (int64_t per_head = 1; per_head <= 20; ++per_head)
    for (int64_t heads : {1, 2, 4, 8})
      for (const int mixed : {0, 1, 2}) {
        const int64_t c = per_head * heads;
        const RotationOrders orders = mixed == 0   ? RotationOrders({{c / 2, 1}, {c - c / 2, -1}})
                                      : mixed == 1 ? RotationOrders::uniform(c, 1)
                                                   : RotationOrders::uniform(c, -2);
        check.operator()<cfloat>(per_head, heads, orders, 2e-5);
      }
  // Heads narrower than a vector share it (2, 4 or 8 heads of 1, 2 or 4 channels in one or two
  // vectors per row), in double as well as float.
  for (int64_t per_head : {1, 2, 4})
    for (int64_t heads : {2, 4, 8})
      check.operator()<cdouble>(per_head, heads, RotationOrders::uniform(per_head * heads, 1),
                                1e-12);
}

TEST_CASE("rotated_aggregate's fast paths are the paper's kernels", "[aggregations]") {
  CVGNN_PROPERTY_GENERATOR(gen, 303);
  for (int trial = 0; trial < 20; ++trial) {
    const Graph g = random_graph(random_size(gen), gen);
    const int64_t n = g.num_nodes();
    Variable<cfloat> x(random_tensor<cfloat>(Shape{n, 5}, gen), true);
    const auto orders = RotationOrders::uniform(5, 1);
    CHECK(max_abs_diff(rotated_aggregate(x, g, orders, Reduction::kMean).value(),
                       cvgnn::graph::rotated_mean(x, g).value()) == 0.0);
    CHECK(max_abs_diff(
              rotated_aggregate(x, g, RotationOrders::uniform(5, 0), Reduction::kMean).value(),
              cvgnn::graph::mean_aggregate(x, g).value()) == 0.0);
    // Unit weights of one head give the same numbers through the general kernel.
    Variable<float> ones(Tensor<float>::ones(Shape{g.num_edges(), 1}));
    CHECK(max_abs_diff(rotated_aggregate(x, g, orders, Reduction::kMean, ones).value(),
                       cvgnn::graph::rotated_mean(x, g).value()) <= 1e-5);
  }
}

TEST_CASE("rotated_aggregate is frame-equivariant for every order", "[aggregations][property]") {
  // A channel of order k at node j, rotated by rot_ij^k, lands in i's frame with order k:
  // aggregate(delta |> x, delta |> G) = delta |> aggregate(x, G), with invariant weights.
  CVGNN_PROPERTY_GENERATOR(gen, 304);
  for (int trial = 0; trial < 50; ++trial) {
    const Graph g = random_graph(random_size(gen), gen);
    const int64_t n = g.num_nodes();
    const RotationOrders orders = RotationOrders::parse("2x0+3x1+1x-1+2x2+1x-3");
    const auto delta = cvgnn::graph::random_perturbation(n, gen);
    const Graph gp = cvgnn::graph::perturb_graph(g, delta);
    Variable<cdouble> x(random_tensor<cdouble>(Shape{n, orders.dim()}, gen));
    Variable<cdouble> xp(cvgnn::graph::perturb_node_features(x.value(), delta, orders));
    Variable<double> w(random_tensor<double>(Shape{g.num_edges(), 3}, gen));
    const auto y = rotated_aggregate(x, g, orders, Reduction::kMean, w).value();
    const auto yp = rotated_aggregate(xp, gp, orders, Reduction::kMean, w).value();
    CHECK(max_abs_diff(yp, cvgnn::graph::perturb_node_features(y, delta, orders)) <= 1e-12);
  }
}

TEST_CASE("gradcheck of rotated_aggregate in x and the weights", "[aggregations][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 305);
  for (int trial = 0; trial < 40; ++trial) {
    const Graph g = small_graph(gen);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    const RotationOrders orders = RotationOrders::parse("1x0+2x1+1x-2");
    const auto reduction = trial % 2 ? Reduction::kMean : Reduction::kSum;
    const std::string where = "trial " + std::to_string(trial) + " n " + std::to_string(n);
    GradcheckFn complex_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return rotated_aggregate(as_complex(in[0]), g, orders, reduction, as_real(in[1]));
    };
    expect_gradcheck(
        complex_fn,
        {random_tensor<cdouble>(Shape{n, 4}, gen), random_tensor<double>(Shape{e, 2}, gen)},
        "complex " + where);
    GradcheckFn real_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return rotated_aggregate(as_real(in[0]), g, RotationOrders::uniform(4, 0), reduction,
                               as_real(in[1]));
    };
    expect_gradcheck(
        real_fn, {random_tensor<double>(Shape{n, 4}, gen), random_tensor<double>(Shape{e, 4}, gen)},
        "real " + where);
    GradcheckFn unweighted = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return rotated_aggregate(as_complex(in[0]), g, orders, reduction);
    };
    expect_gradcheck(unweighted, {random_tensor<cdouble>(Shape{n, 4}, gen)}, "unweighted " + where);
    // A nonlinear function of the output (not only linear seeds).
    GradcheckFn nonlinear = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      auto y = rotated_aggregate(as_complex(in[0]), g, orders, reduction, as_real(in[1]));
      return core::mul(core::mul(y, core::conj(y)), as_complex(in[0]));
    };
    expect_gradcheck(
        nonlinear,
        {random_tensor<cdouble>(Shape{n, 4}, gen), random_tensor<double>(Shape{e, 1}, gen)},
        "nonlinear " + where);
  }
}

TEST_CASE("edge_softmax equals a naive softmax per node and head", "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 306);
  auto check = [&]<class R>(const Graph& g, int64_t heads, double spread) {
    const int64_t n = g.num_nodes(), e = g.num_edges();
    Variable<R> s(Tensor<R>::uniform(Shape{e, heads}, gen, -spread, spread), true);
    const Tensor<R> gy = random_tensor<R>(Shape{e, heads}, gen);
    auto alpha = edge_softmax(s, g);
    REQUIRE(alpha.value().all_finite());
    Tensor<double> expected(Shape{e, heads}), expected_grad(Shape{e, heads});
    for (int64_t i = 0; i < n; ++i)
      for (int64_t h = 0; h < heads; ++h) {
        double top = -INFINITY, total = 0, dot = 0;
        for (int64_t k = 0; k < e; ++k)
          if (g.dst()[k] == i) top = std::max(top, double(s.value()[k * heads + h]));
        for (int64_t k = 0; k < e; ++k)
          if (g.dst()[k] == i) total += std::exp(double(s.value()[k * heads + h]) - top);
        for (int64_t k = 0; k < e; ++k)
          if (g.dst()[k] == i) {
            expected[k * heads + h] = std::exp(double(s.value()[k * heads + h]) - top) / total;
            dot += expected[k * heads + h] * double(gy[k * heads + h]);
          }
        for (int64_t k = 0; k < e; ++k)
          if (g.dst()[k] == i)
            expected_grad[k * heads + h] =
                expected[k * heads + h] * (double(gy[k * heads + h]) - dot);
      }
    const double tol = std::is_same_v<R, float> ? 1e-5 : 1e-13;
    CHECK(max_abs_diff(cast_real_tensor<R>(expected), alpha.value()) <= tol);
    CHECK(max_abs_diff(cast_real_tensor<R>(expected_grad), grad_of(alpha, gy, s)) <= tol);
  };
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    const int64_t heads = 1 + int64_t(gen.below(4));
    // Spreads up to 1e4: exp without the maximum subtracted would overflow.
    const double spread = trial % 3 == 0 ? 1e4 : 3.0;
    INFO("trial " << trial << " nodes " << n << " heads " << heads << " spread " << spread);
    check.operator()<double>(g, heads, spread);
    check.operator()<float>(g, heads, spread);
  }
}

TEST_CASE("edge_softmax weights sum to 1 per node and handle -inf", "[aggregations]") {
  // Edges into node 0: 0, 2 (and 3 with -inf); into node 1: 1 (-inf only); node 2: none.
  const Graph g(3, EdgeList{{1, 0, 2, 1}, {0, 1, 0, 0}});
  const double inf = std::numeric_limits<double>::infinity();
  Variable<double> s(Tensor<double>(Shape{4}, {1000.0, -inf, 1000.0 + std::log(3.0), -inf}));
  const auto alpha = edge_softmax(s, g).value();
  CHECK(alpha[0] == Approx(0.25).epsilon(1e-12));
  CHECK(alpha[2] == Approx(0.75).epsilon(1e-12));
  CHECK(alpha[3] == 0.0);
  CHECK(alpha[1] == 0.0);  // all -inf: zero weights, no NaN
  CHECK_THROWS_WITH(edge_softmax(Variable<double>(Tensor<double>(Shape{4}, {0, 0, NAN, 0})), g),
                    Contains("edge_softmax: score nan of edge 2 is not finite"));
  CHECK_THROWS_WITH(edge_softmax(Variable<double>(Tensor<double>(Shape{4}, {inf, 0, 0, 0})), g),
                    Contains("edge_softmax: score inf of edge 0 is not finite"));
  CHECK_THROWS_WITH(edge_softmax(Variable<double>(Tensor<double>(Shape{3, 1})), g),
                    Contains("edge_softmax: scores of shape [3, 1] must have 4 rows"));
  CHECK_THROWS_WITH(edge_softmax(Variable<double>(Tensor<double>(Shape{4, 1, 1})), g),
                    Contains("must be [E] or [E, H]"));
}

TEST_CASE("additive_attention equals edge_softmax(leaky_relu(a_j + b_i)), values and gradients",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 309);
  auto check = [&]<class R>(const Graph& g, int64_t heads, double spread, double slope) {
    const int64_t n = g.num_nodes(), e = g.num_edges();
    Variable<R> a(Tensor<R>::uniform(Shape{n, heads}, gen, -spread, spread), true);
    Variable<R> b(Tensor<R>::uniform(Shape{n, heads}, gen, -spread, spread), true);
    const Tensor<R> gy = random_tensor<R>(Shape{e, heads}, gen);
    // The composition the op fuses, through the library's own differentiable ops.
    Variable<R> a2(a.value(), true), b2(b.value(), true);
    auto composed = edge_softmax(core::leaky_relu(core::add(cvgnn::graph::gather(a2, g.src()),
                                                            cvgnn::graph::gather(b2, g.dst())),
                                                  R(slope)),
                                 g);
    auto fused = additive_attention(a, b, g, R(slope));
    REQUIRE(fused.shape() == Shape{e, heads});
    REQUIRE(fused.value().all_finite());
    const double tol = std::is_same_v<R, float> ? 2e-6 : 1e-14;
    CHECK(max_abs_diff(composed.value(), fused.value()) <= tol);
    composed.backward(gy);
    fused.backward(gy);
    const double gtol = std::is_same_v<R, float> ? 2e-5 : 1e-12;
    CHECK(max_abs_diff(a2.grad(), a.grad()) <= gtol * std::max(1.0, spread));
    CHECK(max_abs_diff(b2.grad(), b.grad()) <= gtol * std::max(1.0, spread));
    // Both terms in one [N, 2H] tensor: the same op, bit for bit, and one gradient split the
    // same way.
    Tensor<R> both(Shape{n, 2 * heads});
    for (int64_t i = 0; i < n; ++i)
      for (int64_t h = 0; h < heads; ++h) {
        both[i * 2 * heads + h] = a.value()[i * heads + h];
        both[i * 2 * heads + heads + h] = b.value()[i * heads + h];
      }
    Variable<R> ab(both, true);
    auto paired = additive_attention(ab, g, R(slope));
    CHECK(max_abs_diff(paired.value(), fused.value()) == 0.0);
    paired.backward(gy);
    double split = 0;
    for (int64_t i = 0; i < n; ++i)
      for (int64_t h = 0; h < heads; ++h)
        split = std::max(
            {split, std::abs(double(ab.grad()[i * 2 * heads + h] - a.grad()[i * heads + h])),
             std::abs(double(ab.grad()[i * 2 * heads + heads + h] - b.grad()[i * heads + h]))});
    CHECK(split == 0.0);
  };
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    // 1, 2, 4, 8 run the compile-time head counts; 3 and 5 the general path.
    const int64_t heads = std::array<int64_t, 6>{1, 2, 3, 4, 5, 8}[gen.below(6)];
    const double spread = trial % 3 == 0 ? 1e3 : 3.0;  // exp(1e3) overflows without the max
    const double slope = trial % 4 == 0 ? 0.0 : gen.uniform(-0.5, 1.0);
    INFO("trial " << trial << " nodes " << n << " heads " << heads << " spread " << spread
                  << " slope " << slope);
    check.operator()<double>(g, heads, spread, slope);
    check.operator()<float>(g, heads, spread, slope);
  }
}

TEST_CASE("additive_attention: gradcheck and its errors", "[aggregations][gradcheck][errors]") {
  CVGNN_PROPERTY_GENERATOR(gen, 310);
  for (int trial = 0; trial < 40; ++trial) {
    const Graph g = small_graph(gen);
    const int64_t n = g.num_nodes();
    GradcheckFn fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return additive_attention(as_real(in[0]), as_real(in[1]), g, 0.2);
    };
    expect_gradcheck(
        fn, {random_tensor<double>(Shape{n, 2}, gen), random_tensor<double>(Shape{n, 2}, gen)},
        "additive_attention trial " + std::to_string(trial));
  }
  const Graph g(3, EdgeList{{1, 0, 2}, {0, 1, 0}});
  const Variable<double> ok(Tensor<double>(Shape{3, 2}));
  CHECK_THROWS_WITH(additive_attention(Variable<double>(Tensor<double>(Shape{2, 2})), ok, g, 0.2),
                    Contains("additive_attention: source_logits of shape [2, 2] must be [3, H]"));
  CHECK_THROWS_WITH(additive_attention(ok, Variable<double>(Tensor<double>(Shape{3, 1})), g, 0.2),
                    Contains("target_logits of shape [3, 1] must match source_logits [3, 2]"));
  Tensor<double> bad(Shape{3, 2});
  bad[3] = NAN;
  CHECK_THROWS_WITH(additive_attention(ok, Variable<double>(bad), g, 0.2),
                    Contains("additive_attention: target logit nan of node 1 is not finite"));
  CHECK_THROWS_WITH(additive_attention(ok, ok, g, INFINITY), Contains("negative_slope inf"));
  CHECK_THROWS_WITH(additive_attention(Variable<double>(Tensor<double>(Shape{3, 3})), g, 0.2),
                    Contains("additive_attention: logits of shape [3, 3] must be [3, 2H]"));
  CHECK_THROWS_WITH(additive_attention(Variable<double>(bad), g, 0.2),
                    Contains("additive_attention: logit nan of node 1 is not finite"));
  // A node without incoming edges gets no rows; one edge into a node gets weight 1.
  const auto alpha =
      additive_attention(Variable<double>(Tensor<double>::randn({3, 2}, gen)),
                         Variable<double>(Tensor<double>::randn({3, 2}, gen)), g, 0.2);
  CHECK(alpha.value()[2] == 1.0);  // edge 1 (0 -> 1) is node 1's only edge
  CHECK(alpha.value()[0] + alpha.value()[4] == Approx(1.0).epsilon(1e-14));
}

TEST_CASE("attention_aggregate equals rotated_aggregate weighted by additive_attention",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 311);
  // Values bit for bit (the same kernels), gradients to rounding: the fused backward takes the
  // softmax's per-node sum as Re <g_i, out_i> instead of summing over the edges.
  auto check = [&]<class T>(const Graph& g, const RotationOrders& orders, int64_t heads,
                            double spread, double slope) {
    using R = real_t<T>;
    const int64_t n = g.num_nodes(), c = orders.dim();
    Variable<T> x(random_tensor<T>(Shape{n, c}, gen), true);
    Variable<R> logits(Tensor<R>::uniform(Shape{n, 2 * heads}, gen, -spread, spread), true);
    const Tensor<T> gy = random_tensor<T>(Shape{n, c}, gen);
    Variable<T> x2(x.value(), true);
    Variable<R> logits2(logits.value(), true);
    auto composed =
        rotated_aggregate(x2, g, orders, Reduction::kSum, additive_attention(logits2, g, R(slope)));
    auto fused = cvgnn::graph::attention_aggregate(x, logits, g, orders, R(slope));
    REQUIRE(fused.shape() == Shape{n, c});
    CHECK(max_abs_diff(composed.value(), fused.value()) == 0.0);
    composed.backward(gy);
    fused.backward(gy);
    CHECK(max_abs_diff(x2.grad(), x.grad()) == 0.0);
    const double tol = tolerance<T>() * std::max(1.0, spread) * double(c + 1);
    CHECK(max_abs_diff(logits2.grad(), logits.grad()) <= tol * (1.0 + max_abs(logits2.grad())));
  };
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    // 1, 2, 4 and 8 heads run the fused kernels; 3 and 5 the composition. Every fourth trial
    // has one head of one channel of order +-1 (a GAT output layer), which has kernels of its own.
    const bool one_channel = trial % 4 == 1;
    const int64_t heads = one_channel ? 1 : std::array<int64_t, 6>{1, 2, 3, 4, 5, 8}[gen.below(6)];
    const int64_t per_head = 1 + int64_t(gen.below(trial % 2 ? 9 : 3));
    // Uniform order 1 (the packed and wide kernels) or mixed orders (the general path).
    const RotationOrders orders =
        one_channel ? RotationOrders::parse(trial % 8 == 1 ? "1x1" : "1x-1")
        : trial % 3 == 0
            ? RotationOrders::parse(std::to_string(per_head * heads) + "x1")
            : RotationOrders::parse(std::to_string(heads) + "x0+" +
                                    std::to_string(heads * (per_head - 1) + heads) + "x-2");
    const double spread = trial % 5 == 0 ? 1e2 : 3.0;
    const double slope = trial % 4 == 0 ? 0.0 : gen.uniform(-0.5, 1.0);
    INFO("trial " << trial << " nodes " << n << " heads " << heads << " orders "
                  << orders.to_string() << " spread " << spread << " slope " << slope);
    check.operator()<cdouble>(g, orders, heads, spread, slope);
    check.operator()<cfloat>(g, orders, heads, spread, slope);
    if (trial % 3 != 0) {  // real features: order 0 only
      const RotationOrders invariant = RotationOrders::uniform(orders.dim(), 0);
      check.operator()<double>(g, invariant, heads, spread, slope);
    }
  }
}

TEST_CASE("attention_aggregate: gradcheck and its errors", "[aggregations][gradcheck][errors]") {
  CVGNN_PROPERTY_GENERATOR(gen, 312);
  for (int trial = 0; trial < 40; ++trial) {
    const Graph g = small_graph(gen);
    const int64_t n = g.num_nodes();
    // Trials 3 and 7 mod 8: one head of one channel of order +-1 (its own kernels).
    const bool one_channel = trial % 4 == 3;
    const int64_t heads = !one_channel && trial % 2 ? 2 : 1;
    const RotationOrders orders = one_channel
                                      ? RotationOrders::parse(trial % 8 == 3 ? "1x1" : "1x-1")
                                      : RotationOrders::parse(trial % 3 ? "4x1" : "1x0+2x1+1x-2");
    GradcheckFn fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      auto y = cvgnn::graph::attention_aggregate(as_complex(in[0]), as_real(in[1]), g, orders, 0.2);
      return core::mul(core::mul(y, core::conj(y)), as_complex(in[0]));  // not only linear seeds
    };
    expect_gradcheck(fn,
                     {random_tensor<cdouble>(Shape{n, orders.dim()}, gen),
                      random_tensor<double>(Shape{n, 2 * heads}, gen)},
                     "attention_aggregate trial " + std::to_string(trial));
  }
  const Graph g(3, EdgeList{{1, 0, 2}, {0, 1, 0}});  // no rotations: order 0 channels
  const auto orders = RotationOrders::uniform(4, 0);
  const Variable<cdouble> x(Tensor<cdouble>(Shape{3, 4}));
  CHECK_THROWS_WITH(
      cvgnn::graph::attention_aggregate(x, Variable<double>(Tensor<double>(Shape{3, 2})), g,
                                        RotationOrders::uniform(4, 1), 0.2),
      Contains("attention_aggregate: channels of order != 0"));
  CHECK_THROWS_WITH(cvgnn::graph::attention_aggregate(
                        x, Variable<double>(Tensor<double>(Shape{3, 3})), g, orders, 0.2),
                    Contains("attention_aggregate: logits of shape [3, 3] must be [3, 2H]"));
  CHECK_THROWS_WITH(cvgnn::graph::attention_aggregate(
                        x, Variable<double>(Tensor<double>(Shape{3, 6})), g, orders, 0.2),
                    Contains("3 heads, which must divide the 4 channels"));
  CHECK_THROWS_WITH(cvgnn::graph::attention_aggregate(
                        Variable<cdouble>(Tensor<cdouble>(Shape{2, 4})),
                        Variable<double>(Tensor<double>(Shape{3, 2})), g, orders, 0.2),
                    Contains("attention_aggregate"));
  Tensor<double> bad(Shape{3, 2});
  bad[3] = NAN;
  CHECK_THROWS_WITH(cvgnn::graph::attention_aggregate(x, Variable<double>(bad), g, orders, 0.2),
                    Contains("attention_aggregate: logit nan of node 1 is not finite"));
  CHECK_THROWS_WITH(cvgnn::graph::attention_aggregate(
                        x, Variable<double>(Tensor<double>(Shape{3, 2})), g, orders, INFINITY),
                    Contains("negative_slope inf"));
}

TEST_CASE("rotated_aggregate with constant weights: the same bits, the tables kept per graph",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 313);
  auto check = [&]<class T>(const Graph& g, const RotationOrders& orders, Reduction reduction,
                            const std::string& key) {
    using R = real_t<T>;
    const int64_t n = g.num_nodes(), e = g.num_edges(), c = orders.dim();
    const Variable<R> w(Tensor<R>::uniform(Shape{e, 1}, gen, R(0.1), R(1)));
    const Tensor<T> gy = random_tensor<T>(Shape{n, c}, gen);
    Variable<T> x(random_tensor<T>(Shape{n, c}, gen), true);
    Variable<T> x2(x.value(), true);
    auto plain = rotated_aggregate(x, g, orders, reduction, w);
    plain.backward(gy);
    for (int call = 0; call < 2; ++call) {  // the first builds the tables, the second reuses them
      x2.zero_grad();
      auto cached = rotated_aggregate(x2, g, orders, reduction, w, key);
      CHECK(max_abs_diff(plain.value(), cached.value()) == 0.0);
      cached.backward(gy);
      CHECK(max_abs_diff(x.grad(), x2.grad()) == 0.0);
    }
    // The key promises the same weights: other weights under it get the kept tables' result.
    if (e > 0) {
      const Variable<R> other(Tensor<R>::uniform(Shape{e, 1}, gen, R(2), R(3)));
      auto again = rotated_aggregate(Variable<T>(x.value()), g, orders, reduction, other, key);
      CHECK(max_abs_diff(plain.value(), again.value()) == 0.0);
    }
  };
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    const int64_t c = 1 + int64_t(gen.below(9));
    const auto orders = RotationOrders::uniform(c, trial % 2 ? 1 : -2);
    const auto reduction = trial % 3 ? Reduction::kSum : Reduction::kMean;
    INFO("trial " << trial << " nodes " << n << " orders " << orders.to_string());
    check.operator()<cdouble>(g, orders, reduction, "test.constant." + std::to_string(trial));
    check.operator()<cfloat>(g, orders, reduction, "test.constant." + std::to_string(trial));
  }
  const Graph g(3, EdgeList{{1, 0, 2}, {0, 1, 0}});
  const auto orders = RotationOrders::uniform(2, 0);
  const Variable<double> x(Tensor<double>(Shape{3, 2}));
  CHECK_THROWS_WITH(
      rotated_aggregate(x, g, orders, Reduction::kSum,
                        Variable<double>(Tensor<double>(Shape{3, 1}), true), "test.key"),
      Contains("rotated_aggregate: constant_weights_key \"test.key\"") && Contains("require grad"));
  CHECK_THROWS_WITH(rotated_aggregate(x, g, orders, Reduction::kSum, {}, "test.key"),
                    Contains("are undefined"));
}

TEST_CASE("edge_sum, edge_max, edge_min and scatter_max / min equal naive loops",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 307);
  auto check = [&]<class R>(const Graph& g, int64_t c) {
    const int64_t n = g.num_nodes(), e = g.num_edges();
    // Small integers: many ties, so the first-arg-max rule is exercised.
    Tensor<R> values(Shape{e, c});
    for (int64_t k = 0; k < values.numel(); ++k) values[k] = R(int(gen.below(5)) - 2);
    Variable<R> v(values, true);
    const Tensor<R> gy = random_tensor<R>(Shape{n, c}, gen);
    for (bool is_max : {true, false}) {
      Tensor<R> expected(Shape{n, c}), expected_grad(Shape{e, c});
      for (int64_t i = 0; i < n; ++i)
        for (int64_t ch = 0; ch < c; ++ch) {
          int64_t arg = -1;
          for (int64_t k = 0; k < e; ++k)
            if (g.dst()[k] == i &&
                (arg < 0 || (is_max ? values[k * c + ch] > values[arg * c + ch]
                                    : values[k * c + ch] < values[arg * c + ch])))
              arg = k;
          if (arg >= 0) {
            expected[i * c + ch] = values[arg * c + ch];
            expected_grad[arg * c + ch] = gy[i * c + ch];
          }
        }
      auto y = is_max ? edge_max(v, g) : edge_min(v, g);
      CHECK(max_abs_diff(y.value(), expected) == 0.0);
      CHECK(max_abs_diff(grad_of(y, gy, v), expected_grad) == 0.0);
      auto z = is_max ? scatter_max(v, g.dst(), n) : scatter_min(v, g.dst(), n);
      CHECK(max_abs_diff(z.value(), expected) == 0.0);
      CHECK(max_abs_diff(grad_of(z, gy, v), expected_grad) == 0.0);
    }
    Tensor<R> expected_sum(Shape{n, c});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t ch = 0; ch < c; ++ch) expected_sum[g.dst()[k] * c + ch] += values[k * c + ch];
    auto s = edge_sum(v, g);
    CHECK(max_abs_diff(s.value(), expected_sum) == 0.0);
    CHECK(max_abs_diff(grad_of(s, gy, v),
                       grad_of(cvgnn::graph::scatter_sum(v, g.dst(), n), gy, v)) == 0.0);
  };
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = trial < 3 ? trial : random_size(gen);
    const Graph g = random_graph(n, gen);
    const int64_t c = 1 + int64_t(gen.below(5));
    INFO("trial " << trial << " nodes " << n << " channels " << c);
    check.operator()<double>(g, c);
    check.operator()<float>(g, c);
  }
  // Complex edge_sum.
  const Graph g = random_graph(30, gen);
  Variable<cdouble> v(random_tensor<cdouble>(Shape{g.num_edges(), 3}, gen), true);
  const Tensor<cdouble> gy = random_tensor<cdouble>(Shape{30, 3}, gen);
  auto s = edge_sum(v, g);
  auto reference = cvgnn::graph::scatter_sum(v, g.dst(), 30);
  CHECK(max_abs_diff(s.value(), reference.value()) <= 1e-14);
  CHECK(max_abs_diff(grad_of(s, gy, v), grad_of(reference, gy, v)) == 0.0);
}

TEST_CASE("scatter_max over any index, NaN and empty rows", "[aggregations]") {
  Variable<double> v(Tensor<double>(Shape{5}, {3.0, NAN, 7.0, 7.0, -1.0}), true);
  // Index: row 0 -> 2, rows 1, 2 -> 0, rows 3, 4 -> 3; node 1 receives nothing.
  const Index index{2, 0, 0, 3, 3};
  auto m = scatter_max(v, index, 4);
  CHECK(std::isnan(m.value()[0]));  // a NaN wins, as torch.max propagates it
  CHECK(m.value()[1] == 0.0);
  CHECK(m.value()[2] == 3.0);
  CHECK(m.value()[3] == 7.0);
  m.backward(Tensor<double>(Shape{4}, {1.0, 2.0, 3.0, 4.0}));
  CHECK(v.grad().to_vector() == std::vector<double>{3.0, 1.0, 0.0, 4.0, 0.0});
  CHECK(scatter_min(v, index, 4).value()[3] == -1.0);
  CHECK_THROWS_WITH(scatter_max(v, Index{0, 1}, 4),
                    Contains("scatter_max: src of shape [5] must have 2 rows"));
  CHECK_THROWS_WITH(scatter_min(v, Index{0, 1, 2, 3, 9}, 4),
                    Contains("scatter_min: index[4] = 9 is out of range for 4 nodes"));
}

TEST_CASE("gradcheck of edge softmax, sums, extremes and rotate_edges",
          "[aggregations][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 308);
  for (int trial = 0; trial < 40; ++trial) {
    const Graph g = small_graph(gen);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    const std::string where = "trial " + std::to_string(trial) + " n " + std::to_string(n);
    GradcheckFn softmax = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return edge_softmax(as_real(in[0]), g);
    };
    expect_gradcheck(softmax, {random_tensor<double>(Shape{e, 3}, gen)}, "softmax " + where);
    GradcheckFn sum_real = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return edge_sum(as_real(in[0]), g);
    };
    expect_gradcheck(sum_real, {random_tensor<double>(Shape{e, 2}, gen)}, "edge_sum " + where);
    GradcheckFn sum_complex = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return edge_sum(as_complex(in[0]), g);
    };
    expect_gradcheck(sum_complex, {random_tensor<cdouble>(Shape{e, 2}, gen)},
                     "edge_sum complex " + where);
    // Distinct values (ties are a kink): continuous random draws.
    GradcheckFn max_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return core::add(edge_max(as_real(in[0]), g),
                       scatter_min(as_real(in[0]), g.dst(), g.num_nodes()));
    };
    expect_gradcheck(max_fn, {random_tensor<double>(Shape{e, 2}, gen)}, "max/min " + where);
    const RotationOrders orders = RotationOrders::parse("1x0+1x1+1x-2");
    GradcheckFn rotate = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return rotate_edges(as_complex(in[0]), g, orders);
    };
    expect_gradcheck(rotate, {random_tensor<cdouble>(Shape{e, 3}, gen)}, "rotate " + where);
  }
}

TEST_CASE("rotate_edges multiplies each channel by rot^k", "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 309);
  for (int trial = 0; trial < 30; ++trial) {
    const Graph g = random_graph(random_size(gen), gen);
    const RotationOrders orders = random_orders<cdouble>(gen);
    const int64_t e = g.num_edges(), c = orders.dim();
    Variable<cdouble> v(random_tensor<cdouble>(Shape{e, c}, gen), true);
    const Tensor<cdouble> gy = random_tensor<cdouble>(Shape{e, c}, gen);
    Tensor<cdouble> expected(Shape{e, c}), expected_grad(Shape{e, c});
    const auto k = orders.channel_orders();
    for (int64_t edge = 0; edge < e; ++edge)
      for (int64_t ch = 0; ch < c; ++ch) {
        const cdouble a = naive_power(g, edge, k[ch]);
        expected[edge * c + ch] = a * v.value()[edge * c + ch];
        expected_grad[edge * c + ch] = std::conj(a) * gy[edge * c + ch];
      }
    auto y = rotate_edges(v, g, orders);
    CHECK(max_abs_diff(y.value(), expected) <= 1e-13);
    CHECK(max_abs_diff(grad_of(y, gy, v), expected_grad) <= 1e-13);
  }
}

TEST_CASE("aggregations validate their inputs", "[aggregations][errors]") {
  const Graph g(3, EdgeList{{0, 1}, {1, 2}}, {cdouble(1, 0), cdouble(0, 1)});
  const Graph bare(3, EdgeList{{0, 1}, {1, 2}});
  Variable<cdouble> x(Tensor<cdouble>(Shape{3, 4}));
  Variable<double> xr(Tensor<double>(Shape{3, 4}));
  const auto o4 = RotationOrders::uniform(4, 1);
  CHECK_THROWS_WITH(rotated_aggregate(Variable<cdouble>(Tensor<cdouble>(Shape{2, 4})), g, o4),
                    Contains("rotated_aggregate: x of shape [2, 4] must have 3 rows"));
  CHECK_THROWS_WITH(rotated_aggregate(x, g, RotationOrders::uniform(3, 1)),
                    Contains("the rotation orders 3x1 describe 3 channels but x has 4 per row"));
  CHECK_THROWS_WITH(rotated_aggregate(xr, g, o4),
                    Contains("real features can only have rotation order 0, not 4x1"));
  CHECK_THROWS_WITH(rotated_aggregate(x, bare, o4), Contains("need the graph's edge rotations"));
  CHECK_NOTHROW(rotated_aggregate(x, bare, RotationOrders::uniform(4, 0)));
  CHECK_THROWS_WITH(
      rotated_aggregate(x, g, o4, Reduction::kSum, Variable<double>(Tensor<double>(Shape{3, 1}))),
      Contains("edge_weights of shape [3, 1] must be [2, H]"));
  CHECK_THROWS_WITH(
      rotated_aggregate(x, g, o4, Reduction::kSum, Variable<double>(Tensor<double>(Shape{2, 3}))),
      Contains("edge_weights has 3 heads, which must divide the 4 channels of x"));
  CHECK_THROWS_WITH(edge_sum(x, g), Contains("edge_sum: edge_values of shape [3, 4] must have 2"));
  CHECK_THROWS_WITH(edge_max(xr, g), Contains("edge_max: edge_values of shape [3, 4]"));
  CHECK_THROWS_WITH(edge_min(xr, g), Contains("edge_min: edge_values of shape [3, 4]"));
  CHECK_THROWS_WITH(rotate_edges(x, g, o4), Contains("rotate_edges: edge_values of shape [3, 4]"));
  Variable<cdouble> ev(Tensor<cdouble>(Shape{2, 4}));
  CHECK_THROWS_WITH(rotate_edges(ev, bare, o4), Contains("need the graph's edge rotations"));
  CHECK_THROWS_WITH(rotate_edges(ev, g, RotationOrders::uniform(2, 1)),
                    Contains("describe 2 channels but edge_values has 4"));
}

namespace {

// The docs/graph.md examples, verbatim but for namespaces.
Variable<cdouble> attend(const Variable<cdouble>& x, const Variable<double>& scores,
                         const Graph& g) {
  Variable<double> alpha = edge_softmax(core::leaky_relu(scores, 0.2), g);
  return rotated_aggregate(x, g, RotationOrders::uniform(x.dim(1), 1), Reduction::kSum, alpha);
}
Variable<cdouble> gcn(const Variable<cdouble>& x, const Variable<cdouble>& w, const Graph& g,
                      const RotationOrders& orders) {
  Graph loops = cvgnn::graph::add_self_loops(g);
  Variable<double> norm(cvgnn::graph::gcn_normalization(loops));
  return rotated_aggregate(core::matmul(x, w), loops, orders, Reduction::kSum, norm);
}

}  // namespace

TEST_CASE("the docs/graph.md attention and GCN aggregations are equivariant and pass gradcheck",
          "[aggregations][docs]") {
  CVGNN_PROPERTY_GENERATOR(gen, 310);
  for (int trial = 0; trial < 10; ++trial) {
    const Graph g = small_graph(gen);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    const auto delta = cvgnn::graph::random_perturbation(n, gen);
    const Graph gp = cvgnn::graph::perturb_graph(g, delta);
    const Tensor<cdouble> x = random_tensor<cdouble>(Shape{n, 4}, gen);
    const Tensor<double> s = random_tensor<double>(Shape{e, 2}, gen);  // invariant scores
    const Tensor<cdouble> w = random_tensor<cdouble>(Shape{4, 4}, gen);
    const auto orders = RotationOrders::uniform(4, 1);
    const Tensor<cdouble> xp = cvgnn::graph::perturb_node_features(x, delta);
    CHECK(max_abs_diff(attend(Variable<cdouble>(xp), Variable<double>(s), gp).value(),
                       cvgnn::graph::perturb_node_features(
                           attend(Variable<cdouble>(x), Variable<double>(s), g).value(), delta)) <=
          1e-12);
    CHECK(max_abs_diff(gcn(Variable<cdouble>(xp), Variable<cdouble>(w), gp, orders).value(),
                       cvgnn::graph::perturb_node_features(
                           gcn(Variable<cdouble>(x), Variable<cdouble>(w), g, orders).value(),
                           delta)) <= 1e-12);
    GradcheckFn f = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
      return core::add(attend(as_complex(in[0]), as_real(in[1]), g),
                       gcn(as_complex(in[0]), as_complex(in[2]), g, orders));
    };
    expect_gradcheck(f, {x, s, w}, "docs example, trial " + std::to_string(trial));
  }
}

TEST_CASE("gather_source and gather_target are gather by the graph's ends, bit for bit",
          "[aggregations][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 2301);
  for (int trial = 0; trial < 30; ++trial) {
    const Graph g = random_graph(int64_t(gen.below(50)), gen);
    const int64_t n = g.num_nodes(), c = 1 + int64_t(gen.below(9));
    INFO("trial " << trial << ": " << n << " nodes, " << g.num_edges() << " edges, " << c);
    const auto check = [&]<class T>(T) {
      const Tensor<T> xv = random_tensor<T>(Shape{n, c}, gen);
      const Tensor<T> seed = random_tensor<T>(Shape{g.num_edges(), c}, gen);
      for (bool source : {true, false}) {
        Variable<T> a(xv, true), b(xv, true);
        auto fast = source ? cvgnn::graph::gather_source(a, g) : cvgnn::graph::gather_target(a, g);
        auto plain = cvgnn::graph::gather(b, source ? g.src() : g.dst());
        CHECK(differing_elements(fast.value(), plain.value()) == 0);
        fast.backward(seed);
        plain.backward(seed);
        const Tensor<T> ga = a.has_grad() ? a.grad() : Tensor<T>(a.shape());
        const Tensor<T> gb = b.has_grad() ? b.grad() : Tensor<T>(b.shape());
        CHECK(differing_elements(ga, gb) == 0);
      }
    };
    check(float{});
    check(cdouble{});
  }
  const Graph g = random_graph(5, gen);
  CHECK_THROWS_WITH(cvgnn::graph::gather_source(Variable<double>(Tensor<double>({4, 2})), g),
                    Contains("gather_source"));
}
