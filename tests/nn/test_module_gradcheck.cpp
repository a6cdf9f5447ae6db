// gradcheck of every module in double: inputs and parameters perturbed by finite differences.
#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/nn/framework/aggregation_order.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/models/paper_models.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {
void expect_ok(const GradcheckResult& r, const std::string& what) {
  INFO(what << "\n" << r.report);
  CHECK(r.ok);
}
}  // namespace

TEST_CASE("gradcheck of PhaseAmplitudeTanh in input, bias and phase", "[gradcheck][modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 401);
  auto f = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return nn::phase_amplitude_tanh(as_complex(in[0]), as_real(in[1]), as_real(in[2]));
  };
  for (int trial = 0; trial < 20; ++trial) {
    const int64_t n = 1 + gen.below(5), c = 1 + gen.below(4);
    // Biases in [-2, 2] cover negative saturation (|c| + b < 0).
    expect_ok(gradcheck(f, {Tensor<cdouble>::randn({n, c}, gen, 2.0),
                            Tensor<double>::uniform({c}, gen, -2, 2),
                            Tensor<double>::uniform({c}, gen, -3, 3)}),
              "trial " + std::to_string(trial));
  }
}

TEST_CASE("PhaseAmplitudeTanh has finite (zero) gradients at c = 0", "[gradcheck][modules]") {
  Variable<cdouble> c(Tensor<cdouble>::zeros({1, 2}), true);
  Variable<double> b(Tensor<double>::from_values({2}, {0.5, -0.5}), true),
      t(Tensor<double>::zeros({2}), true);
  sum(abs2(nn::phase_amplitude_tanh(c, b, t) + Variable<cdouble>(Tensor<cdouble>::ones({1, 2}))))
      .backward();
  CHECK(c.grad().all_finite());
  CHECK(b.grad().all_finite());
  CHECK(c.grad()[0] == cdouble(0, 0));
}

TEST_CASE("gradcheck of ComplexSAGEConv and SAGEConv in input and weights",
          "[gradcheck][modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 402);
  for (int trial = 0; trial < 10; ++trial) {
    auto g = graph::random_graph(1 + gen.below(8), gen);
    const int64_t n = g.num_nodes(), in = 1 + gen.below(3), out = 1 + gen.below(3);
    auto complex_conv = [&](const std::vector<AnyVariable>& v) -> AnyVariable {
      nn::ComplexSAGEConv<double> conv(in, out, gen);
      conv.weight = as_complex(v[1]);
      return conv.forward(as_complex(v[0]), g);
    };
    expect_ok(gradcheck(complex_conv, {Tensor<cdouble>::randn({n, in}, gen),
                                       Tensor<cdouble>::randn({2 * in, out}, gen)}),
              "ComplexSAGEConv");
    const auto angle = nn::edge_angle_mean<double>(g);
    auto real_conv = [&](const std::vector<AnyVariable>& v) -> AnyVariable {
      nn::SAGEConv<double> conv(in, out, gen);
      conv.weight = as_real(v[1]);
      conv.bias = as_real(v[2]);
      return conv.forward(as_real(v[0]), g, angle);
    };
    expect_ok(gradcheck(real_conv, {Tensor<double>::randn({n, in}, gen),
                                    Tensor<double>::randn({2 * in + 1, out}, gen),
                                    Tensor<double>::randn({out}, gen)}),
              "SAGEConv");
  }
}

// gradcheck's graphs are too small for a layer to transform first (nn::aggregation_order.h), so
// that path's gradients are checked against the aggregate-first form, written out in core ops:
// [x ; mean(x)] W (complex, rotated) and [x ; mean(x) ; phi ; 1] [W ; b] (real).
// Gaps relative to the larger of 1 and the reference's largest element (nn::relative_error).
TEST_CASE("transforming first gives the gradients of the aggregate-first form",
          "[gradcheck][modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 404);
  graph::RandomGraphOptions options;
  options.mean_in_degree = 12.0;
  for (int trial = 0; trial < 6; ++trial) {
    const int64_t out = 1 + gen.below(2), in = out + 2 + gen.below(4);
    // E is drawn uniformly up to 2 x 12 N: redraw the few graphs with too few edges.
    graph::Graph g = graph::random_graph(700 + gen.below(400), gen, options);
    for (int redraw = 0; redraw < 100 && !nn::transform_before_aggregation(g.num_edges(), in, out);
         ++redraw)
      g = graph::random_graph(700 + gen.below(400), gen, options);
    const int64_t n = g.num_nodes();
    INFO("trial " << trial << ": " << n << " nodes, " << g.num_edges() << " edges, " << in << " -> "
                  << out);
    REQUIRE(nn::transform_before_aggregation(g.num_edges(), in, out));
    {
      nn::ComplexSAGEConv<double> conv(in, out, gen);
      const auto xt = Tensor<cdouble>::randn({n, in}, gen);
      const Variable<cdouble> r(Tensor<cdouble>::randn({n, out}, gen));
      Variable<cdouble> x(xt, true), xr(xt, true), w(conv.weight.value(), true);
      sum(abs2(conv.forward(x, g) + r)).backward();
      sum(abs2(matmul_concat<cdouble>({xr, graph::rotated_mean(xr, g)}, w) + r)).backward();
      CHECK(nn::relative_error(x.grad(), xr.grad(), 1.0) < 1e-12);
      CHECK(nn::relative_error(conv.weight.grad(), w.grad(), 1.0) < 1e-12);
    }
    {
      nn::SAGEConv<double> conv(in, out, gen);
      const auto xt = Tensor<double>::randn({n, in}, gen);
      const Variable<double> r(Tensor<double>::randn({n, out}, gen));
      const auto angle = nn::edge_angle_mean<double>(g);
      const Variable<double> ones(Tensor<double>::ones({n, 1}));
      Variable<double> x(xt, true), xr(xt, true), w(conv.weight.value(), true),
          b(conv.bias.value(), true);
      sum(square(conv.forward(x, g, angle) + r)).backward();
      const auto wb = concat<double>({w, reshape(b, Shape{1, out})}, 0);
      sum(square(matmul_concat<double>({xr, graph::mean_aggregate(xr, g), angle, ones}, wb) + r))
          .backward();
      CHECK(nn::relative_error(x.grad(), xr.grad(), 1.0) < 1e-12);
      CHECK(nn::relative_error(conv.weight.grad(), w.grad(), 1.0) < 1e-12);
      CHECK(nn::relative_error(conv.bias.grad(), b.grad(), 1.0) < 1e-12);
    }
  }
}

TEST_CASE("gradcheck of whole models with respect to their inputs", "[gradcheck][modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 403);
  for (int trial = 0; trial < 4; ++trial) {
    auto g = graph::random_graph(2 + gen.below(8), gen);
    nn::InvariantGNN<double> inv(4, 2 + trial % 2, gen);
    for (auto& act : inv.activations)
      act->bias.mutable_value() = Tensor<double>::uniform({4}, gen, -1, 1);
    nn::BaselineGNN<double> base(4, 2 + trial % 2, gen);
    auto f_inv = [&](const std::vector<AnyVariable>& v) -> AnyVariable {
      return inv.forward(as_complex(v[0]), g);
    };
    auto f_base = [&](const std::vector<AnyVariable>& v) -> AnyVariable {
      return base.forward(as_real(v[0]), g);
    };
    expect_ok(gradcheck(f_inv, {Tensor<cdouble>::randn({g.num_nodes(), 3}, gen)}), "InvariantGNN");
    expect_ok(gradcheck(f_base, {Tensor<double>::randn({g.num_nodes(), 6}, gen)}), "BaselineGNN");
  }
}

TEST_CASE("gradcheck of the losses", "[gradcheck][modules]") {
  CVGNN_PROPERTY_GENERATOR(gen, 404);
  auto msm = [](const std::vector<AnyVariable>& v) -> AnyVariable {
    return nn::mean_squared_modulus(as_complex(v[0]), as_complex(v[1]));
  };
  auto msn = [](const std::vector<AnyVariable>& v) -> AnyVariable {
    return nn::mean_squared_norm(as_real(v[0]), as_real(v[1]));
  };
  expect_ok(
      gradcheck(msm, {Tensor<cdouble>::randn({5, 1}, gen), Tensor<cdouble>::randn({5, 1}, gen)}),
      "msm");
  expect_ok(
      gradcheck(msn, {Tensor<double>::randn({5, 2}, gen), Tensor<double>::randn({5, 2}, gen)}),
      "msn");
  // The real and complex losses agree on the same planar actions.
  auto u = Tensor<cdouble>::randn({7, 1}, gen), t = Tensor<cdouble>::randn({7, 1}, gen);
  Tensor<double> ur({7, 2}), tr({7, 2});
  for (int i = 0; i < 7; ++i) {
    ur[2 * i] = u[i].real(), ur[2 * i + 1] = u[i].imag();
    tr[2 * i] = t[i].real(), tr[2 * i + 1] = t[i].imag();
  }
  CHECK(nn::mean_squared_modulus(Variable<cdouble>(u), Variable<cdouble>(t)).value().item() ==
        Approx(nn::mean_squared_norm(Variable<double>(ur), Variable<double>(tr)).value().item()));
  CHECK(
      nn::mse(Variable<double>(ur), Variable<double>(tr)).value().item() ==
      Approx(nn::mean_squared_norm(Variable<double>(ur), Variable<double>(tr)).value().item() / 2));
  CHECK_THROWS_WITH(nn::mse(Variable<double>(ur), Variable<double>(Tensor<double>::zeros({7, 3}))),
                    Catch::Contains("[7, 3]"));
}
