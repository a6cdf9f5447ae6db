// Frame utilities (SPEC.md section 1): wrap_angle, perturbations that match the definition via
// orientations, compose and invert; rotated_mean is frame-equivariant and mean_aggregate is not;
// the random test-graph generator; the docs/graph.md example layers; every error path.
#include "cvgnn/graph/frames.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <set>
#include <utility>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"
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
using cvgnn::graph::EdgeList;
using cvgnn::graph::mean_aggregate;
using cvgnn::graph::perturb_graph;
using cvgnn::graph::perturb_node_features;
using cvgnn::graph::random_graph;
using cvgnn::graph::random_perturbation;
using cvgnn::graph::RandomGraphOptions;
using cvgnn::graph::rotated_mean;
using cvgnn::graph::wrap_angle;

namespace {

constexpr double kPi = std::numbers::pi;

std::vector<double> add(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> c(a.size());
  for (size_t i = 0; i < a.size(); ++i) c[i] = a[i] + b[i];
  return c;
}
std::vector<double> negate(std::vector<double> a) {
  for (double& x : a) x = -x;
  return a;
}

// Largest difference between two graphs' rotations, and between their angles modulo 2*pi.
std::pair<double, double> frame_distance(const Graph& a, const Graph& b) {
  REQUIRE(a.num_edges() == b.num_edges());
  REQUIRE(a.has_rotations() == b.has_rotations());
  REQUIRE(a.has_angles() == b.has_angles());
  double rot = 0, ang = 0;
  for (size_t k = 0; k < a.rotations().size(); ++k)
    rot = std::max(rot, std::abs(a.rotations()[k] - b.rotations()[k]));
  for (size_t k = 0; k < a.angles().size(); ++k)
    ang = std::max(ang, std::abs(wrap_angle(a.angles()[k] - b.angles()[k])));
  return {rot, ang};
}

// ---- the docs/graph.md example layers (kept here so that the documented code compiles) ----

using cvgnn::graph::edge_mean;

// ComplexSAGEConv (SPEC.md section 2): y_i = W [x_i ; a_i] with a_i = mean_{j->i} rot_ij x_j.
// x: [N, k]; w: [2k, m] acts on the row [x_i, a_i] (it is W transposed); no bias.
Variable<cdouble> complex_sage(const Variable<cdouble>& x, const Graph& g,
                               const Variable<cdouble>& w) {
  Variable<cdouble> a = rotated_mean(x, g);
  return core::matmul(core::concat<cdouble>({x, a}, 1), w);
}

// The real SAGEConv baseline: m_ij = [x_j ; phi_ij], y_i = W [x_i ; mean_{j->i} m_ij] + b.
// The mean of a stacked message is the stack of the means, so no [E, k+1] tensor is built.
Variable<double> real_sage(const Variable<double>& x, const Graph& g, const Variable<double>& w,
                           const Variable<double>& b) {
  Variable<double> phi(g.angle_tensor());  // [E, 1]
  Variable<double> a = core::concat<double>({mean_aggregate(x, g), edge_mean(phi, g)}, 1);
  return core::matmul(core::concat<double>({x, a}, 1), w) + b;
}

// [N, 1] complex <-> [N, 2] real (Re, Im), the real baseline's view of one geometric feature.
Tensor<double> as_xy(const Tensor<cdouble>& z) {
  Tensor<double> t(Shape{z.dim(0), 2});
  for (int64_t i = 0; i < z.dim(0); ++i) {
    t[2 * i] = z[i].real();
    t[2 * i + 1] = z[i].imag();
  }
  return t;
}
Tensor<cdouble> as_z(const Tensor<double>& t) {
  Tensor<cdouble> z(Shape{t.dim(0), 1});
  for (int64_t i = 0; i < t.dim(0); ++i) z[i] = cdouble(t[2 * i], t[2 * i + 1]);
  return z;
}

}  // namespace

TEST_CASE("wrap_angle returns -pi < w <= pi and keeps the angle modulo 2 pi", "[frames]") {
  CHECK(wrap_angle(0.0) == 0.0);
  CHECK(wrap_angle(kPi) == kPi);
  CHECK(wrap_angle(-kPi) == kPi);
  CHECK(wrap_angle(1.0) == 1.0);
  CHECK(wrap_angle(-1.0) == -1.0);
  CHECK(std::abs(wrap_angle(2 * kPi)) < 1e-15);
  CHECK(std::abs(wrap_angle(3 * kPi) - kPi) < 1e-14);
  CHECK(std::abs(wrap_angle(-3 * kPi) - kPi) < 1e-14);
  CHECK(std::abs(wrap_angle(kPi + 0.5) - (0.5 - kPi)) < 1e-15);
  CHECK(std::isnan(wrap_angle(std::numeric_limits<double>::quiet_NaN())));
  CHECK(std::isnan(wrap_angle(std::numeric_limits<double>::infinity())));
  CVGNN_PROPERTY_GENERATOR(gen, 401);
  for (int trial = 0; trial < 20000; ++trial) {
    const double a = trial % 2 ? gen.uniform(-10.0, 10.0) : gen.uniform(-1e6, 1e6);
    const double w = wrap_angle(a);
    INFO("a = " << a << " wrapped " << w);
    CHECK(w > -kPi);
    CHECK(w <= kPi);
    CHECK(std::abs(std::exp(cdouble(0, w)) - std::exp(cdouble(0, a))) < 1e-9);
    if (a > -kPi && a <= kPi) CHECK(w == a);
  }
  // The fast path (one exact shift by 2 pi) agrees with the exact remainder everywhere.
  for (int trial = 0; trial < 20000; ++trial) {
    double a = gen.uniform(-13.0, 13.0);
    if (trial < 8)
      a = std::vector<double>{kPi,
                              -kPi,
                              3 * kPi,
                              -3 * kPi,
                              4 * kPi,
                              -4 * kPi,
                              std::nextafter(kPi, 4.0),
                              std::nextafter(-kPi, -4.0)}[trial];
    double r = std::remainder(a, 2 * kPi);
    if (r <= -kPi) r += 2 * kPi;
    INFO("a = " << a);
    CHECK(wrap_angle(a) == r);
  }
}

TEST_CASE("random_perturbation draws one angle 0 <= delta < 2 pi per node", "[frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 402);
  const auto d = random_perturbation(5000, gen);
  REQUIRE(d.size() == 5000);
  double lo = 10, hi = -10, mean = 0;
  for (double x : d) {
    lo = std::min(lo, x);
    hi = std::max(hi, x);
    mean += x / d.size();
  }
  CHECK(lo >= 0.0);
  CHECK(hi < 2 * kPi);
  CHECK(lo < 0.01);
  CHECK(hi > 2 * kPi - 0.01);
  CHECK(std::abs(mean - kPi) < 0.1);
  CHECK(random_perturbation(0, gen).empty());
  CHECK_THROWS_WITH(random_perturbation(-1, gen), Contains("num_nodes = -1 is negative"));
}

TEST_CASE("perturb_graph is the graph of the perturbed orientations", "[frames][property]") {
  // theta'_i = theta_i + delta_i gives rot'_ij = exp(i(theta'_j - theta'_i)): the formula of
  // SPEC.md section 1 must reproduce it.
  CVGNN_PROPERTY_GENERATOR(gen, 403);
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t n = random_size(gen);
    const Graph topology = random_graph(n, gen);
    const EdgeList edges{topology.src().values(), topology.dst().values()};
    std::vector<double> theta(n);
    for (double& t : theta) t = gen.uniform(0.0, 2 * kPi);
    const auto delta = random_perturbation(n, gen);
    const Graph g = Graph::from_orientations(n, edges, theta);
    const auto [rot, ang] = frame_distance(perturb_graph(g, delta),
                                           Graph::from_orientations(n, edges, add(theta, delta)));
    CHECK(rot < 1e-12);
    CHECK(ang < 1e-12);
    bool cross = false;  // only an edge between distinct nodes can change
    for (int64_t k = 0; k < g.num_edges(); ++k) cross = cross || g.src()[k] != g.dst()[k];
    if (cross) {
      // and the perturbation did change something
      const auto [moved, _] = frame_distance(perturb_graph(g, delta), g);
      CHECK(moved > 1e-3);
    }
  }
}

TEST_CASE("frame perturbations compose and invert", "[frames][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 404);
  for (int trial = 0; trial < 150; ++trial) {
    const int64_t n = random_size(gen);
    const Graph g = random_graph(n, gen);
    const auto d1 = random_perturbation(n, gen), d2 = random_perturbation(n, gen);
    INFO("trial " << trial << " nodes " << n);
    // Graph: d1 then d2 equals d1 + d2; d then -d is the identity.
    const auto [rot_c, ang_c] =
        frame_distance(perturb_graph(perturb_graph(g, d1), d2), perturb_graph(g, add(d1, d2)));
    CHECK(rot_c < 1e-12);
    CHECK(ang_c < 1e-12);
    const auto [rot_i, ang_i] = frame_distance(perturb_graph(perturb_graph(g, d1), negate(d1)), g);
    CHECK(rot_i < 1e-12);
    CHECK(ang_i < 1e-12);
    const auto [rot_0, ang_0] = frame_distance(perturb_graph(g, std::vector<double>(n, 0.0)), g);
    CHECK(rot_0 == 0.0);
    CHECK(ang_0 == 0.0);
    // Node features: the same laws, and g'_i = exp(-i delta_i) g_i.
    const auto x = random_tensor<cdouble>(Shape{n, 3}, gen);
    const auto x1 = perturb_node_features(x, d1);
    for (int64_t i = 0; i < n; ++i)
      CHECK(std::abs(x1[3 * i + 2] - std::exp(cdouble(0, -d1[i])) * x[3 * i + 2]) < 1e-15);
    CHECK(max_abs_diff(perturb_node_features(x1, d2), perturb_node_features(x, add(d1, d2))) <
          1e-12);
    CHECK(max_abs_diff(perturb_node_features(x1, negate(d1)), x) < 1e-12);
    // complex<float> features are rotated in their own precision.
    const auto xf = cast_tensor<cfloat>(x);
    CHECK(max_abs_diff(perturb_node_features(xf, d1), cast_tensor<cfloat>(x1)) < 1e-6);
  }
}

TEST_CASE("rotated_mean is frame-equivariant and mean_aggregate is not", "[frames][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 405);
  double worst_rotated = 0, worst_plain_breach = 0;
  auto check_type = [&]<class T>(const Graph& g, int64_t c, const std::vector<double>& delta,
                                 double tol) {
    const auto x = cast_tensor<T>(random_tensor<cdouble>(Shape{g.num_nodes(), c}, gen));
    const Graph gd = perturb_graph(g, delta);
    const Variable<T> xd(perturb_node_features(x, delta));
    // Theta(delta |> G)_i vs exp(-i delta_i) Theta(G)_i
    const auto lhs = rotated_mean(xd, gd).value();
    const auto rhs = perturb_node_features(rotated_mean(Variable<T>(x), g).value(), delta);
    const double err = max_abs_diff(lhs, rhs);
    CHECK(err <= tol);
    worst_rotated = std::max(worst_rotated, err);
    const auto plain_lhs = mean_aggregate(xd, gd).value();
    const auto plain_rhs = perturb_node_features(mean_aggregate(Variable<T>(x), g).value(), delta);
    return max_abs_diff(plain_lhs, plain_rhs);
  };
  int graphs_with_cross_edges = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t n = random_size(gen);
    const Graph g = random_graph(n, gen);
    const auto delta = random_perturbation(n, gen);
    const int64_t c = 1 + int64_t(gen.below(4));
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    const double plain_d = check_type.operator()<cdouble>(g, c, delta, 1e-12);
    const double plain_f = check_type.operator()<cfloat>(g, c, delta, 1e-5);
    bool cross = false;  // an edge between two distinct nodes: only there can the plain mean fail
    for (int64_t k = 0; k < g.num_edges(); ++k) cross = cross || g.src()[k] != g.dst()[k];
    if (cross) {
      ++graphs_with_cross_edges;
      CHECK(plain_d > 1e-2);  // the same check fails for the non-equivariant aggregation
      CHECK(plain_f > 1e-2);
      worst_plain_breach = std::max(worst_plain_breach, plain_d);
    }
  }
  CHECK(graphs_with_cross_edges > 30);
  INFO("rotated_mean worst error " << worst_rotated << ", mean_aggregate worst breach "
                                   << worst_plain_breach);
  CHECK(worst_plain_breach > 0.5);
}

TEST_CASE("the gradient of an invariant loss through rotated_mean is equivariant",
          "[frames][property]") {
  // L = sum_i |rotated_mean(x, G)_i - t_i|^2 is invariant when t is perturbed too, so
  // grad_x' = exp(-i delta) grad_x.
  CVGNN_PROPERTY_GENERATOR(gen, 406);
  for (int trial = 0; trial < 20; ++trial) {
    const int64_t n = random_size(gen);
    const Graph g = random_graph(n, gen);
    const auto delta = random_perturbation(n, gen);
    const auto x0 = random_tensor<cdouble>(Shape{n, 2}, gen);
    const auto t0 = random_tensor<cdouble>(Shape{n, 2}, gen);
    auto loss_grad = [](const Tensor<cdouble>& xv, const Tensor<cdouble>& tv, const Graph& gr) {
      Variable<cdouble> x(xv, true);
      auto r = core::sub(rotated_mean(x, gr), Variable<cdouble>(tv));
      auto loss = core::sum(core::abs2(r));
      loss.backward();
      return std::make_pair(loss.value().item(), x.grad());
    };
    const auto [l0, g0] = loss_grad(x0, t0, g);
    const auto [l1, g1] = loss_grad(perturb_node_features(x0, delta),
                                    perturb_node_features(t0, delta), perturb_graph(g, delta));
    CHECK(std::abs(l1 - l0) <= 1e-12 * (1 + l0));
    CHECK(max_abs_diff(g1, perturb_node_features(g0, delta)) <= 1e-12 * (1 + max_abs(g0)));
  }
}

TEST_CASE("random_graph makes multigraphs with isolated nodes and unit rotations", "[frames]") {
  CVGNN_PROPERTY_GENERATOR(gen, 407);
  int with_multi = 0, with_isolated = 0, with_self = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t n = 5 + int64_t(gen.below(100));
    const Graph g = random_graph(n, gen);
    std::set<std::pair<int64_t, int64_t>> pairs;
    bool self = false;
    for (int64_t k = 0; k < g.num_edges(); ++k) {
      pairs.insert({g.src()[k], g.dst()[k]});
      self = self || g.src()[k] == g.dst()[k];
      CHECK(std::abs(std::abs(g.rotations()[k]) - 1.0) < 1e-15);
      CHECK(std::abs(g.rotations()[k] - std::exp(cdouble(0, g.angles()[k]))) < 1e-15);
    }
    with_multi += int64_t(pairs.size()) < g.num_edges();
    with_self += self;
    const auto& t = g.topology();
    for (int64_t i = 0; i < n; ++i)
      if (t.in_ptr[i] == t.in_ptr[i + 1] && t.out_ptr[i] == t.out_ptr[i + 1]) {
        ++with_isolated;
        break;
      }
  }
  CHECK(with_multi > 50);
  CHECK(with_isolated > 50);
  CHECK(with_self > 20);

  // Same seed, same graph; options switch parts off.
  core::Generator a(7), b(7);
  const Graph ga = random_graph(50, a), gb = random_graph(50, b);
  CHECK(ga.src().values() == gb.src().values());
  CHECK(ga.dst().values() == gb.dst().values());
  CHECK(ga.rotations() == gb.rotations());
  RandomGraphOptions opts;
  opts.self_loops = false;
  opts.rotations = false;
  opts.angles = false;
  opts.isolated_fraction = 0.0;
  opts.mean_in_degree = 10;
  for (int trial = 0; trial < 20; ++trial) {
    const Graph g = random_graph(20, gen, opts);
    for (int64_t k = 0; k < g.num_edges(); ++k) CHECK(g.src()[k] != g.dst()[k]);
    if (g.num_edges() > 0) {
      CHECK_FALSE(g.has_rotations());
      CHECK_FALSE(g.has_angles());
    }
  }
  opts.self_loops = true;
  const Graph one = random_graph(1, gen, opts);  // only self loops are possible
  for (int64_t k = 0; k < one.num_edges(); ++k) CHECK(one.src()[k] == 0);
  opts.self_loops = false;
  CHECK(random_graph(1, gen, opts).num_edges() == 0);
  CHECK(random_graph(0, gen).num_nodes() == 0);
  CHECK_THROWS_WITH(random_graph(-3, gen), Contains("num_nodes = -3 is negative"));
}

TEST_CASE("frame utilities validate their inputs", "[frames][errors]") {
  const Graph g(3, EdgeList{{0, 1}, {1, 2}}, {cdouble(1, 0), cdouble(0, 1)});
  CHECK_THROWS_WITH(perturb_graph(g, std::vector<double>{0.0, 1.0}),
                    Contains("perturb_graph: 2 perturbation angles for 3 nodes"));
  CHECK_THROWS_WITH(perturb_graph(g, std::vector<double>{0.0, NAN, 1.0}),
                    Contains("perturbation angle of node 1 is not finite"));
  const Tensor<cdouble> x(Shape{3, 2});
  CHECK_THROWS_WITH(perturb_node_features(x, std::vector<double>{0.0}),
                    Contains("perturb_node_features: 1 perturbation angles for 3 nodes"));
  CHECK_THROWS_WITH(perturb_node_features(Tensor<cdouble>::scalar(1.0), std::vector<double>{}),
                    Contains("have no node axis"));
  CHECK_THROWS_WITH(perturb_node_features(
                        x, std::vector<double>{0.0, 1.0, std::numeric_limits<double>::infinity()}),
                    Contains("perturbation angle of node 2 is not finite"));
  // A graph without rotations perturbs to a graph without rotations.
  const Graph bare(3, EdgeList{{0, 1}, {1, 2}});
  CHECK_FALSE(perturb_graph(bare, std::vector<double>{1, 2, 3}).has_rotations());
}

TEST_CASE("the docs/graph.md example layers", "[frames][docs]") {
  CVGNN_PROPERTY_GENERATOR(gen, 408);
  const Graph g = random_graph(12, gen);
  REQUIRE(g.num_edges() > 0);
  const int64_t k = 2, m = 3;
  // Both layers pass gradcheck in all their inputs.
  GradcheckFn complex_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
    return complex_sage(as_complex(in[0]), g, as_complex(in[1]));
  };
  auto rc = core::gradcheck(complex_fn, {random_tensor<cdouble>(Shape{12, k}, gen),
                                         random_tensor<cdouble>(Shape{2 * k, m}, gen)});
  INFO(rc.report);
  CHECK(rc.ok);
  GradcheckFn real_fn = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
    return real_sage(as_real(in[0]), g, as_real(in[1]), as_real(in[2]));
  };
  auto rr = core::gradcheck(
      real_fn, {random_tensor<double>(Shape{12, 2}, gen), random_tensor<double>(Shape{5, 2}, gen),
                random_tensor<double>(Shape{1, 2}, gen)});
  INFO(rr.report);
  CHECK(rr.ok);

  // The complex layer is equivariant; the real baseline, on (Re, Im) of the same feature, not.
  const auto delta = random_perturbation(12, gen);
  const Graph gd = perturb_graph(g, delta);
  const Variable<cdouble> w(random_tensor<cdouble>(Shape{2, 1}, gen));
  const auto z = random_tensor<cdouble>(Shape{12, 1}, gen);
  const auto zd = perturb_node_features(z, delta);
  const auto y = complex_sage(Variable<cdouble>(z), g, w).value();
  const auto yd = complex_sage(Variable<cdouble>(zd), gd, w).value();
  CHECK(max_abs_diff(yd, perturb_node_features(y, delta)) < 1e-12);
  const Variable<double> wr(random_tensor<double>(Shape{5, 2}, gen));
  const Variable<double> br(random_tensor<double>(Shape{1, 2}, gen));
  const auto yr = as_z(real_sage(Variable<double>(as_xy(z)), g, wr, br).value());
  const auto yrd = as_z(real_sage(Variable<double>(as_xy(zd)), gd, wr, br).value());
  CHECK(max_abs_diff(yrd, perturb_node_features(yr, delta)) > 1e-2);
}
