// The paper's theorem as a property test (SPEC.md section 1): for every frame perturbation
// delta, Theta(delta |> G)_i = exp(-i delta_i) Theta(G)_i. Checked on hundreds of random graphs
// (including empty and one-node graphs and isolated nodes) for every invariant layer, the
// activation, and whole InvariantGNNs of every paper size, in double (1e-10 relative) and float
// (1e-4). The same check must fail for the real baseline and for a complex layer with a bias.
#include "cvgnn/core/ops.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/models/paper_models.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using cvgnn::nn::relative_error;

namespace {

template <class R>
constexpr double tolerance() {
  return std::is_same_v<R, double> ? 1e-10 : 1e-4;
}

// One random case: graph, features, perturbation and the perturbed copies.
template <class R>
struct FrameCase {
  graph::Graph g, g_perturbed;
  Tensor<std::complex<R>> x, x_perturbed;
  std::vector<double> delta;

  FrameCase(Generator& gen, int64_t channels, int64_t max_nodes = 60) {
    const int64_t n = cvgnn::testing::random_graph_size(gen, max_nodes);
    g = graph::random_graph(n, gen);
    delta = graph::random_perturbation(n, gen);
    g_perturbed = graph::perturb_graph(g, delta);
    x = cvgnn::testing::random_features<R>(n, channels, gen);
    x_perturbed = graph::perturb_node_features(x, delta);
  }
  // exp(-i delta) applied to an output computed on the unperturbed graph.
  Tensor<std::complex<R>> rotate(const Tensor<std::complex<R>>& y) const {
    return graph::perturb_node_features(y, delta);
  }
};

template <class R>
void check_model_invariance(int64_t layers, int64_t width, int cases, uint64_t salt) {
  CVGNN_PROPERTY_GENERATOR(gen, salt);
  NoGradGuard inference;
  double worst = 0;
  for (int trial = 0; trial < cases; ++trial) {
    nn::InvariantGNN<R> model(width, layers, gen);
    // Random activation biases (some negative, to reach negative saturation) and phases.
    for (auto& act : model.activations) {
      act->bias.mutable_value() = Tensor<R>::uniform({width}, gen, -1.5, 1.5);
      act->phase.mutable_value() = Tensor<R>::uniform({width}, gen, -3.1, 3.1);
    }
    FrameCase<R> c(gen, 3);
    auto y = model.forward(Variable<std::complex<R>>(c.x), c.g).value();
    auto y_perturbed =
        model.forward(Variable<std::complex<R>>(c.x_perturbed), c.g_perturbed).value();
    const double err = relative_error(y_perturbed, c.rotate(y));
    worst = std::max(worst, err);
    INFO("L=" << layers << " W=" << width << " nodes=" << c.g.num_nodes()
              << " edges=" << c.g.num_edges());
    REQUIRE(err <= tolerance<R>());
  }
  INFO("worst relative error " << worst);
  SUCCEED();
}

}  // namespace

TEST_CASE("ComplexSAGEConv is frame-equivariant on random graphs", "[invariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 101);
  for (int trial = 0; trial < 300; ++trial) {
    const int64_t in = 1 + gen.below(6), out = 1 + gen.below(6);
    nn::ComplexSAGEConv<double> conv(in, out, gen);
    FrameCase<double> c(gen, in);
    NoGradGuard inference;
    auto y = conv.forward(Variable<cdouble>(c.x), c.g).value();
    auto yp = conv.forward(Variable<cdouble>(c.x_perturbed), c.g_perturbed).value();
    INFO("trial " << trial << " nodes " << c.g.num_nodes());
    REQUIRE(relative_error(yp, c.rotate(y)) <= 1e-10);
  }
}

TEST_CASE("PhaseAmplitudeTanh commutes with rotations", "[invariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 102);
  for (int trial = 0; trial < 300; ++trial) {
    const int64_t n = gen.below(40), channels = 1 + gen.below(8);
    nn::PhaseAmplitudeTanh<double> act(channels);
    act.bias.mutable_value() = Tensor<double>::uniform({channels}, gen, -2, 2);
    act.phase.mutable_value() = Tensor<double>::uniform({channels}, gen, -3.2, 3.2);
    auto x = Tensor<cdouble>::randn({n, channels}, gen);
    if (n > 0) x[0] = 0;  // sigma(0) = 0 must stay 0
    auto delta = graph::random_perturbation(n, gen);
    NoGradGuard inference;
    auto y = act.forward(Variable<cdouble>(x)).value();
    auto yp = act.forward(Variable<cdouble>(graph::perturb_node_features(x, delta))).value();
    REQUIRE(relative_error(yp, graph::perturb_node_features(y, delta)) <= 1e-12);
  }
}

TEST_CASE("InvariantGNN of every paper size is frame-invariant (double)", "[invariance]") {
  for (int64_t layers : {2, 3, 4})
    for (int64_t width : {8, 16, 32})
      check_model_invariance<double>(layers, width, 40, 200 + 10 * layers + width);
}

TEST_CASE("InvariantGNN of every paper size is frame-invariant (float)", "[invariance]") {
  for (int64_t layers : {2, 3, 4})
    for (int64_t width : {8, 16, 32})
      check_model_invariance<float>(layers, width, 25, 300 + 10 * layers + width);
}

TEST_CASE("weight gradients of a frame-invariant loss do not depend on the frames",
          "[invariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 103);
  for (int trial = 0; trial < 60; ++trial) {
    nn::InvariantGNN<double> model(8, 2 + gen.below(3), gen);
    FrameCase<double> c(gen, 3, 40);
    if (c.g.num_nodes() == 0) continue;  // the mean over no nodes has no gradient
    // Targets are geometric too: they rotate with the frames, so the loss is frame-invariant.
    auto target = Tensor<cdouble>::randn({c.g.num_nodes(), 1}, gen);
    auto loss_and_grads = [&](const Tensor<cdouble>& x, const graph::Graph& g,
                              const Tensor<cdouble>& t) {
      model.zero_grad();
      auto loss =
          nn::mean_squared_modulus(model.forward(Variable<cdouble>(x), g), Variable<cdouble>(t));
      loss.backward();
      std::vector<Tensor<cdouble>> grads;
      for (auto& p : model.parameters())
        std::visit(
            [&](auto& v) {
              Tensor<cdouble> as_complex(v.shape());
              for (int64_t k = 0; k < v.numel(); ++k) as_complex[k] = cdouble(v.grad()[k]);
              grads.push_back(as_complex);
            },
            p);
      return std::pair{loss.value().item(), grads};
    };
    auto [l0, g0] = loss_and_grads(c.x, c.g, target);
    auto [l1, g1] = loss_and_grads(c.x_perturbed, c.g_perturbed, c.rotate(target));
    REQUIRE(l1 == Approx(l0).epsilon(1e-10));
    for (std::size_t k = 0; k < g0.size(); ++k)
      REQUIRE(relative_error(g1[k], g0[k], 1e-12) <= 1e-9);
  }
}

TEST_CASE("the invariance check fails for the real SAGEConv baseline", "[invariance][negative]") {
  CVGNN_PROPERTY_GENERATOR(gen, 104);
  int detected = 0, total = 0;
  double smallest = 1e300;
  for (int trial = 0; trial < 60; ++trial) {
    nn::BaselineGNN<double> model(8, 2 + gen.below(3), gen);
    FrameCase<double> c(gen, 3, 60);
    if (c.g.num_edges() < 4) continue;  // typical inputs: graphs with edges
    NoGradGuard inference;
    auto run = [&](const Tensor<cdouble>& x, const graph::Graph& g) {
      auto y = model.forward(Variable<double>(cvgnn::testing::as_real_pairs(x)), g).value();
      return cvgnn::testing::as_complex_pairs(y);  // the 2 outputs read as one planar vector
    };
    const double err = relative_error(run(c.x_perturbed, c.g_perturbed), c.rotate(run(c.x, c.g)));
    smallest = std::min(smallest, err);
    ++total;
    if (err > 1e-2) ++detected;
  }
  INFO("smallest baseline error " << smallest << ", detected " << detected << " of " << total);
  REQUIRE(total >= 30);
  CHECK(detected == total);
}

TEST_CASE("the invariance check fails for a complex layer with a bias", "[invariance][negative]") {
  // Adding a constant in the local frame is exactly what the paper's Methods rule out.
  CVGNN_PROPERTY_GENERATOR(gen, 105);
  nn::ComplexSAGEConv<double> conv(3, 4, gen);
  Variable<cdouble> bias(Tensor<cdouble>::randn({4}, gen));
  FrameCase<double> c(gen, 3);
  while (c.g.num_nodes() < 5) c = FrameCase<double>(gen, 3);
  NoGradGuard inference;
  auto y = (conv.forward(Variable<cdouble>(c.x), c.g) + bias).value();
  auto yp = (conv.forward(Variable<cdouble>(c.x_perturbed), c.g_perturbed) + bias).value();
  CHECK(relative_error(yp, c.rotate(y)) > 1e-2);
}
