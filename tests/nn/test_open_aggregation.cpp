// Aggregations and message forms written outside the library (nn/framework/aggregator.h,
// message.h): a power mean and a softmax with a learnable temperature, a message form computed
// per edge from sender and receiver rows; each against a direct computation on random graphs
// (empty ones and isolated nodes included), gradchecked and, where it holds, equivariant. The
// built-ins through the interface run the same kernels as before, to the bit.
#include <cmath>
#include <memory>
#include <vector>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/attention.h"
#include "cvgnn/graph/extremes.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/framework/parameter_gradcheck.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using Catch::Contains;
using graph::RotationOrders;

namespace {

// ---- user code, as a user of the library writes it ---------------------------------------------

// a_i = (mean_{e -> i} m_e^p)^(1/p) per channel, for positive order-0 messages; 0 at a node
// without incoming edges.
template <class R>
class PowerMean : public nn::Aggregator<R, R> {
 public:
  explicit PowerMean(double p) : p_(p) {}
  std::string name() const override { return "power_mean"; }

 protected:
  Variable<R> forward(const nn::Message<R>& m, const graph::Graph& g) const override {
    const Variable<R> mean = graph::edge_mean(core::pow(m.edge_values(g), R(p_)), g);
    // pow(0, 1/p) has no finite derivative: an empty node computes (0 + 1)^(1/p) - 1 = 0.
    auto empty = Tensor<R>::zeros({g.num_nodes(), 1});
    for (int64_t i = 0; i < g.num_nodes(); ++i) empty[i] = g.in_degree()[i] == 0 ? R(1) : R(0);
    const Variable<R> shift(std::move(empty));
    return core::pow(mean + shift, R(1 / p_)) - shift;
  }

 private:
  double p_;
};

// Softmax aggregation of scored messages with a learnable temperature tau = exp(log_temperature):
// a_i = sum_e softmax_{e -> i}(s / tau)_e m_e. tau is order 0, so the layer stays equivariant.
template <class R, class T = std::complex<R>>
class TemperedSoftmax : public nn::Aggregator<R, T> {
 public:
  explicit TemperedSoftmax(double log_temperature = 0) {
    log_temperature_ =
        this->register_parameter("log_temperature", Tensor<R>::full({1}, R(log_temperature)));
  }
  std::string name() const override { return "tempered_softmax"; }
  const Variable<R>& log_temperature() const { return log_temperature_; }

 protected:
  Variable<T> forward(const nn::Message<T>& m, const graph::Graph& g) const override {
    const Variable<R> alpha =
        graph::edge_softmax(m.edge_scores(g) * core::exp(-log_temperature_), g);
    return m.reduce(g, graph::Reduction::kSum, alpha);  // fused for rotated_source
  }

 private:
  Variable<R> log_temperature_;
};

// m_e = rot_ij^k v_j + u_i: the sender's row in the receiver's frame plus the receiver's own,
// computed per edge; fused for unweighted sum and mean (rotated_aggregate of v plus u scaled by
// the count), materialised otherwise.
template <class T>
class SenderPlusReceiver : public nn::MessageForm<T> {
 public:
  using R = real_t<T>;
  SenderPlusReceiver(Variable<T> v, Variable<T> u) : v_(std::move(v)), u_(std::move(u)) {}
  std::string name() const override { return "sender_plus_receiver"; }
  void check(const graph::Graph& g, const RotationOrders& orders) const override {
    for (const auto* t : {&v_, &u_})
      if (t->dim(0) != g.num_nodes() || t->dim(1) != orders.dim())
        throw Error("sender_plus_receiver: node rows must be [N, C]");
  }
  Variable<T> materialize(const graph::Graph& g, const RotationOrders& orders) const override {
    Variable<T> vj = graph::gather(v_, g.src());
    if constexpr (is_complex_v<T>)
      if (!orders.is_invariant()) vj = graph::rotate_edges(vj, g, orders);
    return vj + graph::gather(u_, g.dst());
  }
  Variable<T> reduce(const graph::Graph& g, const RotationOrders& orders, graph::Reduction r,
                     const Variable<R>& weights, std::string_view) const override {
    if (weights.defined()) return {};  // no fused path: the aggregation materialises
    auto count = Tensor<T>::zeros({g.num_nodes(), 1});
    for (int64_t i = 0; i < g.num_nodes(); ++i) {
      const double d = g.in_degree()[i];
      count[i] = T(r == graph::Reduction::kSum ? d : (d > 0 ? 1.0 : 0.0));
    }
    return graph::rotated_aggregate(v_, g, orders, r) + u_ * Variable<T>(std::move(count));
  }

 private:
  Variable<T> v_, u_;
};

// Layers using them.
template <class R>
class PowerMeanLayer : public nn::MessagePassing<R, R> {
 public:
  PowerMeanLayer(int64_t c, double p)
      : nn::MessagePassing<R, R>(std::make_unique<PowerMean<R>>(p), RotationOrders::uniform(c, 0),
                                 RotationOrders::uniform(c, 0)) {}

 protected:
  nn::Message<R> message(const nn::EdgeInputs<R>& e) const override {
    // Positive messages: |x_j| + 1/2.
    return nn::Message<R>::rotated_source(core::abs(e.x()) + R(0.5), e.orders());
  }
};

// Attention on complex features of order 1, scored by the senders' moduli (order 0), per head.
template <class R>
class TemperedAttention : public nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  TemperedAttention(int64_t c, int64_t heads, std::unique_ptr<nn::Aggregator<R>> aggregator)
      : nn::MessagePassing<R>(std::move(aggregator), RotationOrders::uniform(c, 1),
                              RotationOrders::uniform(c, 1)),
        heads_(heads) {}

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& e) const override {
    const int64_t c = e.x().dim(1);
    const Variable<R> modulus =
        core::sum(core::reshape(core::abs(e.x()), {e.x().dim(0), heads_, c / heads_}), 2);
    return e.rotated_x_j().scored(e.gather_source(modulus));  // [E, H]
  }

 private:
  int64_t heads_;
};

template <class R>
class ResidualMean : public nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  explicit ResidualMean(int64_t c)
      : nn::MessagePassing<R>(nn::Aggregation::kMean, RotationOrders::uniform(c, 1),
                              RotationOrders::uniform(c, 1)) {}

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& e) const override {
    return nn::Message<C>::of_form(std::make_shared<SenderPlusReceiver<C>>(e.x(), e.x() * C(0.5)),
                                   e.orders());
  }
};

// ---- direct computations ------------------------------------------------------------------------

Tensor<double> direct_power_mean(const Tensor<double>& m, const graph::Graph& g, double p) {
  const int64_t n = g.num_nodes(), c = m.dim(1);
  Tensor<double> out = Tensor<double>::zeros({n, c});
  for (int64_t i = 0; i < n; ++i)
    for (int64_t k = 0; k < c; ++k) {
      double s = 0;
      int64_t count = 0;
      for (int64_t e = 0; e < g.num_edges(); ++e)
        if (g.dst()[e] == i) s += std::pow(m[e * c + k], p), ++count;
      if (count) out[i * c + k] = std::pow(s / double(count), 1 / p);
    }
  return out;
}

// sum_e softmax_e(s[e, h] / tau) rot_e x_j[c] for order-1 channels, head h = c / (C / H).
Tensor<cdouble> direct_tempered_softmax(const Tensor<cdouble>& x, const Tensor<double>& s,
                                        const graph::Graph& g, double tau) {
  const int64_t n = g.num_nodes(), c = x.dim(1), h = s.dim(1);
  Tensor<cdouble> out = Tensor<cdouble>::zeros({n, c});
  for (int64_t i = 0; i < n; ++i)
    for (int64_t k = 0; k < c; ++k) {
      const int64_t head = k / (c / h);
      double top = -INFINITY, z = 0;
      for (int64_t e = 0; e < g.num_edges(); ++e)
        if (g.dst()[e] == i) top = std::max(top, s[e * h + head] / tau);
      for (int64_t e = 0; e < g.num_edges(); ++e)
        if (g.dst()[e] == i) z += std::exp(s[e * h + head] / tau - top);
      for (int64_t e = 0; e < g.num_edges(); ++e)
        if (g.dst()[e] == i)
          out[i * c + k] +=
              std::exp(s[e * h + head] / tau - top) / z * g.rotations()[e] * x[g.src()[e] * c + k];
    }
  return out;
}

int64_t graph_size(Generator& gen) {
  return cvgnn::testing::random_graph_size(gen, 25);
}

}  // namespace

TEST_CASE("a user power mean equals the direct computation and gradchecks", "[open_aggregation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5101);
  for (int trial = 0; trial < 30; ++trial) {
    // The first trial is the empty graph; random ones have isolated nodes and multi-edges.
    auto g = graph::random_graph(trial == 0 ? 0 : graph_size(gen), gen);
    const int64_t n = g.num_nodes(), c = 1 + gen.below(3);
    const double p = gen.uniform(0.5, 4);
    INFO("trial " << trial << ", " << n << " nodes, " << g.num_edges() << " edges, p = " << p);
    // Positive messages of the form edges, and through a layer with rotated_source.
    const auto m = Tensor<double>::uniform({g.num_edges(), c}, gen, 0.1, 2);
    const PowerMean<double> power(p);
    const auto y = power.aggregate(
        nn::Message<double>::edges(Variable<double>(m), RotationOrders::uniform(c, 0)), g);
    CHECK(nn::relative_error(y.value(), direct_power_mean(m, g, p)) <= 1e-12);

    PowerMeanLayer<double> layer(c, p);
    const auto x = Tensor<double>::randn({n, c}, gen);
    Tensor<double> mx(Shape{g.num_edges(), c});
    for (int64_t e = 0; e < g.num_edges(); ++e)
      for (int64_t k = 0; k < c; ++k) mx[e * c + k] = std::abs(x[g.src()[e] * c + k]) + 0.5;
    CHECK(nn::relative_error(layer.forward(Variable<double>(x), g).value(),
                             direct_power_mean(mx, g, p)) <= 1e-12);
    // Real features are order 0: the frame check asks for invariance, the permutation check
    // for permutation equivariance (a power mean does not depend on the edge order).
    nn::EquivarianceOptions options;
    options.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(layer, x, g, RotationOrders::uniform(c, 0),
                                 RotationOrders::uniform(c, 0), options)
              .max_error() <= 1e-10);
    // Gradients in the messages, finite at isolated nodes.
    auto f = [&](const std::vector<AnyVariable>& v) -> AnyVariable {
      return power.aggregate(
          nn::Message<double>::edges(as_real(v[0]), RotationOrders::uniform(c, 0)), g);
    };
    const auto check = gradcheck(f, {m});
    INFO(check.report);
    CHECK(check.ok);
  }
}

TEST_CASE("a learnable-temperature softmax equals the direct computation", "[open_aggregation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5102);
  for (int trial = 0; trial < 30; ++trial) {
    auto g = graph::random_graph(trial == 0 ? 0 : graph_size(gen), gen);
    const int64_t n = g.num_nodes(), heads = 1 + gen.below(2), c = heads * (1 + gen.below(2));
    const double log_tau = gen.uniform(-1, 1);
    INFO("trial " << trial << ", " << n << " nodes, " << g.num_edges() << " edges, log tau "
                  << log_tau);
    const auto x = Tensor<cdouble>::randn({n, c}, gen);
    const auto s = Tensor<double>::randn({g.num_edges(), heads}, gen, 2.0);
    const TemperedSoftmax<double> softmax(log_tau);
    const auto orders = RotationOrders::uniform(c, 1);
    const auto source = nn::Message<cdouble>::rotated_source(Variable<cdouble>(x), orders);
    const auto lazy = source.scored(Variable<double>(s));
    const auto direct = direct_tempered_softmax(x, s, g, std::exp(log_tau));
    CHECK(nn::relative_error(softmax.aggregate(lazy, g).value(), direct) <= 1e-12);
    // The explicit form of the same messages, and additive scores built from their terms.
    const Variable<cdouble> xj_rotated =
        graph::rotate_edges(graph::gather(Variable<cdouble>(x), g.src()), g, orders);
    CHECK(
        nn::relative_error(
            softmax
                .aggregate(
                    nn::Message<cdouble>::edges(xj_rotated, orders).scored(Variable<double>(s)), g)
                .value(),
            direct) <= 1e-12);
    const auto a = Tensor<double>::randn({n, heads}, gen),
               b = Tensor<double>::randn({n, heads}, gen);
    const auto scores = leaky_relu(
        graph::gather(Variable<double>(a), g.src()) + graph::gather(Variable<double>(b), g.dst()),
        0.2);
    CHECK(nn::relative_error(
              softmax.aggregate(source.scored_additive(Variable<double>(a), Variable<double>(b)), g)
                  .value(),
              direct_tempered_softmax(x, scores.value(), g, std::exp(log_tau))) <= 1e-12);
    // At tau = 1 it is the built-in softmax.
    const TemperedSoftmax<double> unit(0.0);
    CHECK(testing::differing_elements(unit.aggregate(lazy, g).value(),
                                      nn::aggregate(lazy, g, nn::Aggregation::kSoftmax).value()) ==
          0);
  }
}

TEST_CASE("a layer registers a user aggregator's parameters; gradcheck of the temperature",
          "[open_aggregation][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5103);
  TemperedAttention<double> layer(4, 2, std::make_unique<TemperedSoftmax<double>>(0.3));
  const auto names = layer.named_parameters();
  REQUIRE(names.size() == 1);
  CHECK(names[0].name == "aggregation.log_temperature");
  CHECK(layer.aggregator().name() == "tempered_softmax");
  CHECK_THROWS_WITH(layer.aggregation(), Contains("\"tempered_softmax\" is not a built-in"));
  for (int trial = 0; trial < 8; ++trial) {
    auto g = graph::random_graph(trial == 0 ? 0 : graph_size(gen), gen);
    const auto x = Tensor<cdouble>::randn({g.num_nodes(), 4}, gen, 1.5);
    const auto target = Tensor<cdouble>::randn({g.num_nodes(), 4}, gen);
    const auto check = nn::gradcheck_parameters(layer, [&] {
      return sum(abs2(layer.forward(Variable<cdouble>(x), g) - Variable<cdouble>(target)));
    });
    INFO("trial " << trial << ", " << g.num_nodes() << " nodes\n" << check.report);
    CHECK(check.ok);
    // Scores from moduli, a temperature of order 0: equivariant.
    nn::EquivarianceOptions options;
    options.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(layer, x, g, RotationOrders::uniform(4, 1),
                                 RotationOrders::uniform(4, 1), options)
              .max_error() <= 1e-10);
  }
}

TEST_CASE("a user message form through every built-in aggregation equals Message::edges",
          "[open_aggregation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5104);
  const RotationOrders orders = RotationOrders::parse("2x1+2x0");  // two heads of two channels
  for (int trial = 0; trial < 30; ++trial) {
    auto g = graph::random_graph(trial == 0 ? 0 : graph_size(gen), gen);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    INFO("trial " << trial << ", " << n << " nodes, " << e << " edges");
    const Variable<cdouble> v(Tensor<cdouble>::randn({n, 4}, gen)),
        u(Tensor<cdouble>::randn({n, 4}, gen));
    const auto form = std::make_shared<SenderPlusReceiver<cdouble>>(v, u);
    const auto user = nn::Message<cdouble>::of_form(form, orders);
    const auto explicit_m = nn::Message<cdouble>::edges(
        graph::rotate_edges(graph::gather(v, g.src()), g, orders) + graph::gather(u, g.dst()),
        orders);
    const Variable<double> w(Tensor<double>::uniform({e, 2}, gen, 0.1, 1));
    const Variable<double> s(Tensor<double>::randn({e, 2}, gen));
    for (auto a : {nn::Aggregation::kSum, nn::Aggregation::kMean}) {
      // The fused path (unweighted) and the materialised one (weighted).
      CHECK(nn::relative_error(nn::aggregate(user, g, a).value(),
                               nn::aggregate(explicit_m, g, a).value()) <= 1e-13);
      CHECK(testing::differing_elements(nn::aggregate(user.weighted(w), g, a).value(),
                                        nn::aggregate(explicit_m.weighted(w), g, a).value()) == 0);
    }
    CHECK(testing::differing_elements(
              nn::aggregate(user.scored(s), g, nn::Aggregation::kSoftmax).value(),
              nn::aggregate(explicit_m.scored(s), g, nn::Aggregation::kSoftmax).value()) == 0);
    // A user form through a user aggregation.
    const TemperedSoftmax<double> tempered(0.5);
    CHECK(testing::differing_elements(tempered.aggregate(user.scored(s), g).value(),
                                      tempered.aggregate(explicit_m.scored(s), g).value()) == 0);
    // Real order-0 forms through max and min, and through the power mean.
    const Variable<double> vr(Tensor<double>::uniform({n, 3}, gen, 0.1, 1)),
        ur(Tensor<double>::uniform({n, 3}, gen, 0.1, 1));
    const auto real_user = nn::Message<double>::of_form(
        std::make_shared<SenderPlusReceiver<double>>(vr, ur), RotationOrders::uniform(3, 0));
    const auto real_explicit = nn::Message<double>::edges(
        graph::gather(vr, g.src()) + graph::gather(ur, g.dst()), RotationOrders::uniform(3, 0));
    for (auto a : {nn::Aggregation::kMax, nn::Aggregation::kMin})
      CHECK(testing::differing_elements(nn::aggregate(real_user, g, a).value(),
                                        nn::aggregate(real_explicit, g, a).value()) == 0);
    const PowerMean<double> power(3);
    CHECK(testing::differing_elements(power.aggregate(real_user, g).value(),
                                      power.aggregate(real_explicit, g).value()) == 0);
    // A layer built on the form is equivariant (both terms are in the receiver's frame).
    ResidualMean<double> layer(4);
    CHECK(layer.aggregation() == nn::Aggregation::kMean);  // the enum names the built-in
    CHECK(layer.aggregator().name() == "mean");
    const auto x = Tensor<cdouble>::randn({n, 4}, gen);
    nn::EquivarianceOptions options;
    options.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(layer, x, g, RotationOrders::uniform(4, 1),
                                 RotationOrders::uniform(4, 1), options)
              .max_error() <= 1e-10);
  }
}

TEST_CASE("the built-in aggregators run the graph kernels they name, to the bit",
          "[open_aggregation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5105);
  const RotationOrders orders = RotationOrders::parse("2x1+2x-1+2x0");  // three heads of two
  for (int trial = 0; trial < 20; ++trial) {
    auto g = graph::random_graph(trial == 0 ? 0 : graph_size(gen), gen);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    INFO("trial " << trial << ", " << n << " nodes, " << e << " edges");
    const Variable<cdouble> x(Tensor<cdouble>::randn({n, 6}, gen));
    const Variable<cdouble> edges(Tensor<cdouble>::randn({e, 6}, gen));
    const Variable<double> w(Tensor<double>::uniform({e, 3}, gen, 0.1, 1));
    const Variable<double> s(Tensor<double>::randn({e, 3}, gen));
    const Variable<double> ab(Tensor<double>::randn({n, 6}, gen));
    const auto lazy = nn::Message<cdouble>::rotated_source(x, orders);
    const auto explicit_m = nn::Message<cdouble>::edges(edges, orders);
    auto same = [](const Variable<cdouble>& a, const Variable<cdouble>& b) {
      return testing::differing_elements(a.value(), b.value()) == 0;
    };
    using graph::Reduction;
    for (auto [a, r] : {std::pair{nn::Aggregation::kSum, Reduction::kSum},
                        std::pair{nn::Aggregation::kMean, Reduction::kMean}}) {
      CHECK(same(nn::aggregate(lazy, g, a), graph::rotated_aggregate(x, g, orders, r)));
      CHECK(same(nn::aggregate(lazy.weighted(w), g, a),
                 graph::rotated_aggregate(x, g, orders, r, w)));
      CHECK(same(nn::aggregate(explicit_m.weighted(w), g, a),
                 r == Reduction::kSum ? graph::edge_sum(nn::scale_heads(edges, w), g)
                                      : graph::edge_mean(nn::scale_heads(edges, w), g)));
    }
    const auto alpha = graph::edge_softmax(s, g);
    CHECK(same(nn::aggregate(lazy.scored(s), g, nn::Aggregation::kSoftmax),
               graph::rotated_aggregate(x, g, orders, Reduction::kSum, alpha)));
    CHECK(same(nn::aggregate(lazy.scored_additive(ab, 0.3), g, nn::Aggregation::kSoftmax),
               graph::attention_aggregate(x, ab, g, orders, 0.3)));
    CHECK(
        same(nn::aggregate(lazy.weighted(w).scored_additive(ab, 0.3), g, nn::Aggregation::kSoftmax),
             graph::rotated_aggregate(x, g, orders, Reduction::kSum,
                                      w * graph::additive_attention(ab, g, 0.3))));
    CHECK(same(nn::aggregate(explicit_m.scored(s), g, nn::Aggregation::kSoftmax),
               graph::edge_sum(nn::scale_heads(edges, alpha), g)));
    // A layer's own aggregator is the same built-in.
    for (auto a : {nn::Aggregation::kSum, nn::Aggregation::kMean, nn::Aggregation::kSoftmax}) {
      const auto mine = nn::make_aggregator<double>(a);
      CHECK(mine->name() == nn::aggregation_name(a));
      const auto m = a == nn::Aggregation::kSoftmax ? lazy.scored(s) : lazy;
      CHECK(same(mine->aggregate(m, g), nn::aggregate(m, g, a)));
    }
    const Variable<double> xr(Tensor<double>::randn({n, 3}, gen));
    const auto real_lazy = nn::Message<double>::rotated_source(xr, RotationOrders::uniform(3, 0));
    CHECK(testing::differing_elements(nn::aggregate(real_lazy, g, nn::Aggregation::kMax).value(),
                                      graph::edge_max(graph::gather(xr, g.src()), g).value()) == 0);
    CHECK(testing::differing_elements(nn::aggregate(real_lazy, g, nn::Aggregation::kMin).value(),
                                      graph::edge_min(graph::gather(xr, g.src()), g).value()) == 0);
  }
}

TEST_CASE("user forms and aggregators are checked", "[open_aggregation]") {
  Generator gen(5106);
  auto g = graph::random_graph(6, gen);
  REQUIRE(g.num_edges() != g.num_nodes());  // for the aggregator that returns edge rows
  const Variable<double> v(Tensor<double>::randn({6, 2}, gen));
  // A form whose tensors do not fit the graph, caught before any aggregation runs.
  const auto wrong =
      nn::Message<double>::of_form(std::make_shared<SenderPlusReceiver<double>>(
                                       v, Variable<double>(Tensor<double>(Shape{5, 2}))),
                                   RotationOrders::uniform(2, 0));
  CHECK_THROWS_WITH(nn::aggregate(wrong, g, nn::Aggregation::kMean), Contains("[N, C]"));
  CHECK_THROWS_WITH(nn::Message<double>::of_form(nullptr, RotationOrders::uniform(2, 0)),
                    Contains("no form"));
  CHECK_THROWS_WITH(nn::Message<double>::of_form(std::make_shared<SenderPlusReceiver<double>>(v, v),
                                                 RotationOrders::uniform(2, 1)),
                    Contains("real features must have order 0"));
  const auto user = nn::Message<double>::of_form(std::make_shared<SenderPlusReceiver<double>>(v, v),
                                                 RotationOrders::uniform(2, 0));
  CHECK_THROWS_WITH(user.values(), Contains("\"sender_plus_receiver\""));
  CHECK(user.is_lazy());
  // Scores are for a softmax, built-in or not; an unscored message has none to give.
  CHECK_THROWS_WITH(
      nn::aggregate(user.scored(Variable<double>(Tensor<double>(Shape{g.num_edges(), 1}))), g,
                    nn::Aggregation::kMax),
      Contains("scores are used only by softmax"));
  const TemperedSoftmax<double, double> tempered;
  CHECK_THROWS_WITH(tempered.aggregate(user, g), Contains("not scored"));
  // An aggregator must return one row per node.
  struct Broken : nn::Aggregator<double, double> {
    std::string name() const override { return "broken"; }
    Variable<double> forward(const nn::Message<double>& m,
                             const graph::Graph& graph) const override {
      return m.edge_values(graph);
    }
  };
  CHECK_THROWS_WITH(
      Broken().aggregate(
          nn::Message<double>::edges(Variable<double>(Tensor<double>(Shape{g.num_edges() + 1, 2})),
                                     RotationOrders::uniform(2, 0)),
          g),
      Contains("edge values"));
  CHECK_THROWS_WITH(
      Broken().aggregate(
          nn::Message<double>::edges(Variable<double>(Tensor<double>(Shape{g.num_edges(), 2})),
                                     RotationOrders::uniform(2, 0)),
          g),
      Contains("the broken aggregation returned"));
}
