// Module bookkeeping, initialisation statistics, shapes and input errors of the layers.
#include <cmath>
#include <cstring>
#include <limits>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/nn/framework/aggregation_order.h"
#include "cvgnn/nn/models/paper_models.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

TEST_CASE("models list their parameters by name in a fixed order", "[modules]") {
  Generator gen(1);
  nn::InvariantGNN<double> inv(8, 3, gen);
  std::vector<std::string> names;
  for (const auto& np : inv.named_parameters()) names.push_back(np.name);
  CHECK(names == std::vector<std::string>{"convs.0.weight", "activations.0.bias",
                                          "activations.0.phase", "convs.1.weight",
                                          "activations.1.bias", "activations.1.phase",
                                          "convs.2.weight"});
  // 2*(3*2*8) + 2*(8*2*8) + 2*(8*2*1) complex weights as reals, plus 2*(8+8) activation reals
  CHECK(inv.parameter_count() == 2 * (6 * 8 + 16 * 8 + 16 * 1) + 32);
  nn::BaselineGNN<float> base(16, 2, gen);
  CHECK(base.parameter_count() == (13 * 16 + 16) + (33 * 2 + 2));
  CHECK(base.spec().to_string() == "baseline 6->16->2, 2 layers");
}

TEST_CASE("the same seed builds the same model; zero_grad clears every gradient", "[modules]") {
  Generator g1(5), g2(5);
  nn::InvariantGNN<float> a(16, 2, g1), b(16, 2, g2);
  auto pa = a.parameters(), pb = b.parameters();
  for (std::size_t k = 0; k < pa.size(); ++k)
    std::visit(
        [&](const auto& va) {
          using V = std::decay_t<decltype(va)>;
          CHECK(va.value().to_vector() == std::get<V>(pb[k]).value().to_vector());
        },
        pa[k]);
  auto g = graph::random_graph(10, g1);
  auto y = a.forward(Variable<cfloat>(Tensor<cfloat>::randn({10, 3}, g1)), g);
  sum(abs2(y)).backward();
  CHECK(std::get<Variable<cfloat>>(pa[0]).has_grad());
  a.zero_grad();
  for (auto& p : pa) std::visit([](const auto& v) { CHECK_FALSE(v.has_grad()); }, p);
}

TEST_CASE("complex He and Glorot initialisation have the requested variance", "[modules]") {
  Generator gen(2);
  auto check = [](const Tensor<cdouble>& w, double variance) {
    double power = 0, re2 = 0;
    for (auto z : w.storage()) {
      power += std::norm(z);
      re2 += z.real() * z.real();
    }
    power /= w.numel();
    re2 /= w.numel();
    CHECK(power == Approx(variance).epsilon(0.03));
    CHECK(re2 == Approx(variance / 2).epsilon(0.05));  // real and imaginary parts share it
  };
  check(nn::complex_weight<double>(200, 300, nn::ComplexInit::He, gen), 1.0 / 200);
  check(nn::complex_weight<double>(200, 300, nn::ComplexInit::Glorot, gen), 2.0 / 500);
  auto u = nn::linear_uniform<double>({400, 100}, 25, gen);
  for (auto x : u.storage()) REQUIRE(std::abs(x) <= 0.2);
}

TEST_CASE("layers reject inputs of the wrong shape and bad sizes", "[modules][errors]") {
  Generator gen(3);
  auto g = graph::random_graph(5, gen);
  nn::ComplexSAGEConv<double> conv(3, 4, gen);
  CHECK_THROWS_WITH(conv.forward(Variable<cdouble>(Tensor<cdouble>::zeros({5, 2})), g),
                    Catch::Contains("[N, 3]"));
  CHECK_THROWS_WITH(conv.forward(Variable<cdouble>(Tensor<cdouble>::zeros({6, 3})), g),
                    Catch::Contains("6 rows"));
  nn::SAGEConv<double> sage(6, 4, gen);
  auto angle = nn::edge_angle_mean<double>(g);
  CHECK_THROWS_WITH(sage.forward(Variable<double>(Tensor<double>::zeros({5, 5})), g, angle),
                    Catch::Contains("[5, 6]"));
  CHECK_THROWS_WITH(nn::InvariantGNN<double>(0, 2, gen), Catch::Contains("positive"));
  CHECK_THROWS_WITH(nn::BaselineGNN<double>(8, 0, gen), Catch::Contains("layers >= 1"));
  CHECK_THROWS_WITH(nn::PhaseAmplitudeTanh<double>(0), Catch::Contains("positive"));
  nn::PhaseAmplitudeTanh<double> act(4);
  CHECK_THROWS_WITH(act.forward(Variable<cdouble>(Tensor<cdouble>::zeros({2, 3}))),
                    Catch::Contains("[2, 3]"));
  // A graph without rotations cannot feed the invariant layer.
  graph::Graph bare(2, Index{0}, Index{1});
  CHECK_THROWS(conv.forward(Variable<cdouble>(Tensor<cdouble>::zeros({2, 3})), bare));
}

TEST_CASE("a model refuses non-finite node features, naming row, column and value",
          "[modules][errors]") {
  Generator gen(4);
  auto g = graph::random_graph(5, gen);
  nn::InvariantGNN<double> inv(4, 2, gen);
  Tensor<cdouble> x = Tensor<cdouble>::zeros({5, 3});
  CHECK_NOTHROW(inv.forward(Variable<cdouble>(x), g));
  x[3 * 3 + 2] = {std::numeric_limits<double>::infinity(), 0.0};
  CHECK_THROWS_WITH(inv.forward(Variable<cdouble>(x), g),
                    Catch::Contains("invariant 3->4->1") && Catch::Contains("row 3, column 2") &&
                        Catch::Contains("(inf,0)") && Catch::Contains("must be finite"));
  {
    NoGradGuard no_grad;  // the fused inference path checks the same input
    CHECK_THROWS_WITH(inv.forward(Variable<cdouble>(x), g), Catch::Contains("row 3, column 2"));
  }
  nn::BaselineGNN<float> base(4, 2, gen);
  Tensor<float> r = Tensor<float>::zeros({5, 6});
  r[6 * 1 + 5] = std::nanf("");
  CHECK_THROWS_WITH(base.forward(Variable<float>(r), g),
                    Catch::Contains("row 1, column 5") && Catch::Contains("nan"));
}

TEST_CASE("PhaseAmplitudeTanh computes the paper's formula", "[modules]") {
  nn::PhaseAmplitudeTanh<double> act(2);
  act.bias.mutable_value() = Tensor<double>::from_values({2}, {0.5, -2.0});
  act.phase.mutable_value() = Tensor<double>::from_values({2}, {0.3, 0.0});
  auto x = Tensor<cdouble>::from_values(
      {2, 2}, {cdouble(3, 4), cdouble(0.6, 0.8), cdouble(0, 0), cdouble(-1, 0)});
  auto y = act.forward(Variable<cdouble>(x)).value();
  CHECK(std::abs(y[0] - std::polar(1.0, 0.3) * std::tanh(5.5) * cdouble(0.6, 0.8)) < 1e-14);
  // |c| + b = 1 - 2 < 0: negative saturation flips the direction
  CHECK(std::abs(y[1] - std::tanh(-1.0) * cdouble(0.6, 0.8)) < 1e-14);
  CHECK(y[2] == cdouble(0, 0));
  CHECK(std::abs(y[3] - std::tanh(-1.0) * cdouble(-1, 0)) < 1e-14);
  // No channels (and no rows): an empty output, and a backward through it that does nothing.
  for (const int64_t rows : {int64_t(0), int64_t(5)}) {
    Variable<cfloat> c(Tensor<cfloat>::zeros({rows, 0}), true);
    Variable<float> bias(Tensor<float>::zeros({0}), true), phase(Tensor<float>::zeros({0}), true);
    auto out = nn::phase_amplitude_tanh(c, bias, phase);
    CHECK(out.shape() == Shape{rows, 0});
    CHECK_NOTHROW(core::sum(core::abs2(out)).backward());
  }
}

// y_i = [x_i ; a_i] W with a_i = mean_{j -> i} w_ij x_j, evaluated directly from the edge list
// (w_ij = rot_ij for the complex layer; 1 for the real one, whose a_i also has the angle mean).
TEST_CASE("both aggregation orders compute y = [x, a] W", "[modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 88);
  int transform_first = 0, aggregate_first = 0;
  for (int trial = 0; trial < 60; ++trial) {
    // Small graphs aggregate first; every third trial is large enough for a narrowing layer to
    // transform first (nn::transform_before_aggregation).
    graph::RandomGraphOptions options;
    options.mean_in_degree = trial % 3 == 0 ? 12.0 : 4.0;
    auto g = graph::random_graph(
        trial % 3 == 0 ? 800 + gen.below(400) : testing::random_graph_size(gen, 30), gen, options);
    const int64_t n = g.num_nodes(), in = 1 + gen.below(6), out = 1 + gen.below(6);
    INFO("trial " << trial << ": " << n << " nodes, " << g.num_edges() << " edges, " << in << " -> "
                  << out);
    (nn::transform_before_aggregation(g.num_edges(), in, out) ? transform_first
                                                              : aggregate_first)++;
    std::vector<double> count(n, 0.0);
    for (int64_t k = 0; k < g.num_edges(); ++k) count[g.dst()[k]] += 1;
    {
      nn::ComplexSAGEConv<double> conv(in, out, gen);
      const auto x = Tensor<cdouble>::randn({n, in}, gen);
      const auto y = conv.forward(Variable<cdouble>(x), g).value();
      Tensor<cdouble> features(Shape{n, 2 * in});
      for (int64_t i = 0; i < n; ++i)
        for (int64_t c = 0; c < in; ++c) features[i * 2 * in + c] = x[i * in + c];
      for (int64_t k = 0; k < g.num_edges(); ++k) {
        const int64_t i = g.dst()[k], j = g.src()[k];
        for (int64_t c = 0; c < in; ++c)
          features[i * 2 * in + in + c] += g.rotations()[k] * x[j * in + c] / count[i];
      }
      const Tensor<cdouble>& w = conv.weight.value();
      double worst = 0;
      for (int64_t i = 0; i < n; ++i)
        for (int64_t o = 0; o < out; ++o) {
          cdouble ref = 0;
          for (int64_t c = 0; c < 2 * in; ++c) ref += features[i * 2 * in + c] * w[c * out + o];
          worst = std::max(worst, std::abs(y[i * out + o] - ref));
        }
      CHECK(worst < 1e-12);
    }
    {
      nn::SAGEConv<double> conv(in, out, gen);
      const auto x = Tensor<double>::randn({n, in}, gen);
      const auto angle = nn::edge_angle_mean<double>(g);
      const auto y = conv.forward(Variable<double>(x), g, angle).value();
      const int64_t k_in = 2 * in + 1;
      Tensor<double> features(Shape{n, k_in});
      for (int64_t i = 0; i < n; ++i) {
        for (int64_t c = 0; c < in; ++c) features[i * k_in + c] = x[i * in + c];
        features[i * k_in + 2 * in] = angle.value()[i];
      }
      for (int64_t k = 0; k < g.num_edges(); ++k) {
        const int64_t i = g.dst()[k], j = g.src()[k];
        for (int64_t c = 0; c < in; ++c) features[i * k_in + in + c] += x[j * in + c] / count[i];
      }
      const Tensor<double>&w = conv.weight.value(), &b = conv.bias.value();
      double worst = 0;
      for (int64_t i = 0; i < n; ++i)
        for (int64_t o = 0; o < out; ++o) {
          double ref = b[o];
          for (int64_t c = 0; c < k_in; ++c) ref += features[i * k_in + c] * w[c * out + o];
          worst = std::max(worst, std::abs(y[i * out + o] - ref));
        }
      CHECK(worst < 1e-12);
      // Aggregating first, the bias is the product's last term: the bits of product + bias.
      if (!nn::transform_before_aggregation(g.num_edges(), in, out)) {
        const Variable<double> xv(x);
        const auto separate =
            (core::matmul_concat<double>({xv, graph::mean_aggregate(xv, g), angle}, conv.weight) +
             conv.bias)
                .value();
        CHECK(separate.shape() == y.shape());
        // memcmp takes no null pointer, even for 0 bytes (a graph of no nodes)
        if (y.numel() > 0)
          CHECK(std::memcmp(separate.data(), y.data(), sizeof(double) * size_t(y.numel())) == 0);
      }
    }
  }
  CHECK(transform_first >= 5);
  CHECK(aggregate_first >= 5);
}

TEST_CASE("each paper model reads only the frame part it declares", "[modules][frames]") {
  // The DAgger trainer builds only frame_parts() of every batch graph: a model that read the
  // other part would throw there (no wrong numbers), and must compute the same as on a full graph.
  using Parts = graph::Graph::FrameParts;
  CVGNN_PROPERTY_GENERATOR(gen, 120);
  nn::InvariantGNN<double> inv(8, 3, gen);
  nn::BaselineGNN<double> base(8, 3, gen);
  CHECK(inv.frame_parts() == Parts::kRotations);
  CHECK(base.frame_parts() == Parts::kAngles);
  for (int trial = 0; trial < 20; ++trial) {
    const int64_t n = 1 + int64_t(gen.below(60));
    const graph::Graph g = graph::random_graph(n, gen);
    REQUIRE(g.num_edges() > 0);
    std::vector<double> theta(n);
    for (double& t : theta) t = gen.uniform(0.0, 6.283185307179586);
    const graph::EdgeList edges{g.src().values(), g.dst().values()};
    const auto full = graph::Graph::from_orientations(n, edges, theta);
    const auto rotations = graph::Graph::from_orientations(n, edges, theta, Parts::kRotations);
    const auto angles = graph::Graph::from_orientations(n, edges, theta, Parts::kAngles);
    const Variable<cdouble> z(Tensor<cdouble>::randn({n, 3}, gen));
    const Variable<double> x(Tensor<double>::randn({n, 6}, gen));
    INFO("trial " << trial << " nodes " << n << " edges " << g.num_edges());
    CHECK(inv.forward(z, rotations).value().to_vector() ==
          inv.forward(z, full).value().to_vector());
    CHECK(base.forward(x, angles).value().to_vector() == base.forward(x, full).value().to_vector());
    CHECK_THROWS_WITH(inv.forward(z, angles), Catch::Contains("rotation"));
    CHECK_THROWS_WITH(base.forward(x, rotations), Catch::Contains("no edge angles"));
  }
}
