// The equivariant toolkit: the MessagePassing base, the shipped layers (EquivariantLinear,
// ComplexGCNConv, ComplexGATConv, NormGate, OrderProduct), containers, assert_equivariant and
// gradcheck_parameters. Every layer is checked against a direct per-node reference computation,
// for equivariance (frames and permutations) on random graphs with empty graphs, isolated nodes,
// multi-edges and self loops, and with gradchecks of its inputs and its own parameters. Broken
// variants (a message without its rotation, the real baseline) must fail assert_equivariant.
#include <map>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/nn/agents/agent_runtime.h"
#include "cvgnn/nn/layers/complex_gat_conv.h"
#include "cvgnn/nn/layers/complex_gcn_conv.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/optim/loss.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "cvgnn/nn/layers/order_product.h"
#include "cvgnn/nn/framework/parameter_gradcheck.h"
#include "cvgnn/nn/framework/sequential.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/graph/scatter.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using Catch::Contains;
using graph::RotationOrders;

namespace {

// ---- user-level layers, written the way a user of the toolkit writes them --------------------

// ComplexSAGEConv through the generic API: mean of rot_ij x_j, then W [x_i ; a_i].
template <class R>
class GenericSAGE : public nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  GenericSAGE(int64_t in, int64_t out, Generator& gen)
      : nn::MessagePassing<R>(nn::Aggregation::kMean, RotationOrders::uniform(in, 1),
                              RotationOrders::uniform(out, 1)) {
    weight = this->register_parameter("weight",
                                      nn::complex_weight<R>(2 * in, out, nn::ComplexInit::He, gen));
  }
  Variable<C> weight;

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& e) const override { return e.rotated_x_j(); }
  Variable<C> update(const Variable<C>& a, const Variable<C>& x,
                     const graph::Graph&) const override {
    return matmul_concat(x, a, weight);
  }
};

// The same with an explicit [E, C] message (gather + rotate): the slow, general path.
template <class R>
class ExplicitSAGE : public GenericSAGE<R> {
 public:
  using GenericSAGE<R>::GenericSAGE;
  using C = std::complex<R>;

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& e) const override {
    return nn::Message<C>::edges(e.x_j_rotated(), e.orders());
  }
};

// A broken layer: it forgets to rotate the message into the receiver's frame.
template <class R>
class UnrotatedSAGE : public GenericSAGE<R> {
 public:
  using GenericSAGE<R>::GenericSAGE;
  using C = std::complex<R>;

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& e) const override {
    return nn::Message<C>::edges(e.gather_source(e.x()), e.orders());
  }
};

// A real layer with max aggregation over neighbours (order-0 features).
template <class R>
class MaxNeighbour : public nn::MessagePassing<R, R> {
 public:
  explicit MaxNeighbour(int64_t c)
      : nn::MessagePassing<R, R>(nn::Aggregation::kMax, RotationOrders::uniform(c, 0),
                                 RotationOrders::uniform(c, 0)) {}

 protected:
  nn::Message<R> message(const nn::EdgeInputs<R>& e) const override {
    return nn::Message<R>::edges(e.gather_source(e.x()), e.orders());
  }
};

template <class R>
using C_ = std::complex<R>;

int64_t graph_size(Generator& gen) {
  return cvgnn::testing::random_graph_size(gen, 30);
}

// Direct references: rot_ij^k per channel.
cdouble power(cdouble rot, int k) {
  return std::pow(rot, k);
}

}  // namespace

TEST_CASE("EquivariantLinear mixes equal orders only and checks them", "[toolkit]") {
  Generator gen(4001);
  const RotationOrders in = RotationOrders::parse("2x0+3x1+2x2");
  const RotationOrders out = RotationOrders::parse("1x2+2x1+1x0");
  nn::EquivariantLinear<double> lin(in, out, gen, /*bias=*/true);
  const auto ki = in.channel_orders(), ko = out.channel_orders();
  const auto& w = lin.weight.value();
  for (int64_t c = 0; c < in.dim(); ++c)
    for (int64_t o = 0; o < out.dim(); ++o)
      if (ki[c] != ko[o]) CHECK(w[c * out.dim() + o] == cdouble(0));
  CHECK_THROWS_WITH(nn::EquivariantLinear<double>(RotationOrders::parse("3x1"),
                                                  RotationOrders::parse("1x1+1x2"), gen),
                    Contains("output order 2 has no input channel"));
  // Even with weights set between orders (e.g. by a loaded file), they do not act.
  lin.weight.mutable_value() = Tensor<cdouble>::randn({in.dim(), out.dim()}, gen);
  lin.bias.mutable_value() = Tensor<cdouble>::randn({out.dim()}, gen);
  CVGNN_PROPERTY_GENERATOR(pgen, 4002);
  for (int trial = 0; trial < 40; ++trial) {
    auto g = graph::random_graph(graph_size(pgen), pgen);
    auto x = Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, pgen);
    nn::EquivarianceOptions opt;
    opt.seed = pgen.next_u64();
    const auto r = nn::assert_equivariant(lin, x, g, in, out, opt);
    CHECK(r.max_error() <= 1e-10);
  }
  // Masked weights get no gradient.
  auto g = graph::random_graph(6, gen);
  auto x = Variable<cdouble>(Tensor<cdouble>::randn({6, in.dim()}, gen));
  lin.zero_grad();
  abs2(sum(lin.forward(x, g))).backward();
  for (int64_t c = 0; c < in.dim(); ++c)
    for (int64_t o = 0; o < out.dim(); ++o)
      if (ki[c] != ko[o]) CHECK(lin.weight.grad()[c * out.dim() + o] == cdouble(0));
}

TEST_CASE("a SAGE layer on the generic API equals ComplexSAGEConv", "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4003);
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t in = 1 + gen.below(5), out = 1 + gen.below(5);
    Generator a(trial), b(trial), c(trial);
    nn::ComplexSAGEConv<double> fused(in, out, a);
    GenericSAGE<double> generic(in, out, b);
    ExplicitSAGE<double> explicit_path(in, out, c);
    REQUIRE(generic.weight.value().to_vector() == fused.weight.value().to_vector());
    auto g = graph::random_graph(graph_size(gen), gen);
    auto x = Tensor<cdouble>::randn({g.num_nodes(), in}, gen);
    NoGradGuard inference;
    auto y = fused.forward(Variable<cdouble>(x), g).value();
    CHECK(nn::relative_error(generic.forward(Variable<cdouble>(x), g).value(), y) <= 1e-12);
    CHECK(nn::relative_error(explicit_path.forward(Variable<cdouble>(x), g).value(), y) <= 1e-12);
  }
}

TEST_CASE("assert_equivariant catches broken layers", "[toolkit][equivariance]") {
  Generator gen(4004);
  auto g = graph::random_graph(20, gen);
  REQUIRE(g.num_edges() > 0);
  UnrotatedSAGE<double> broken(3, 2, gen);
  auto x = Tensor<cdouble>::randn({20, 3}, gen);
  CHECK_THROWS_WITH(nn::assert_equivariant(broken, x, g, RotationOrders::uniform(3, 1),
                                           RotationOrders::uniform(2, 1)),
                    Contains("not equivariant under frame changes"));
  // Node permutations alone do not break it (it is a well-formed message-passing layer).
  nn::EquivarianceOptions perms;
  perms.frames = false;
  CHECK_NOTHROW(nn::assert_equivariant(broken, x, g, RotationOrders::uniform(3, 1),
                                       RotationOrders::uniform(2, 1), perms));
  // A function that mixes nodes is caught by the permutation check.
  nn::GraphFunction<cdouble> mixes = [](const Variable<cdouble>& v, const graph::Graph&) {
    return v +
           core::slice(concat<cdouble>({slice(v, 1, v.dim(0)), slice(v, 0, 1)}, 0), 0, v.dim(0));
  };
  nn::EquivarianceOptions no_frames;
  no_frames.frames = false;
  CHECK_THROWS_WITH(nn::assert_equivariant(mixes, x, g, RotationOrders::uniform(3, 0),
                                           RotationOrders::uniform(3, 0), no_frames),
                    Contains("node permutations"));
  // The real baseline, seen as a map of planar vectors, is not frame-equivariant.
  nn::BaselineGNN<double> baseline(8, 2, gen);
  nn::GraphFunction<cdouble> as_complex = [&](const Variable<cdouble>& v, const graph::Graph& gr) {
    auto xr = cvgnn::testing::as_real_pairs(v.value());
    return Variable<cdouble>(
        cvgnn::testing::as_complex_pairs(baseline.forward(Variable<double>(xr), gr).value()));
  };
  CHECK_THROWS_WITH(nn::assert_equivariant(as_complex, x, g, RotationOrders::uniform(3, 1),
                                           RotationOrders::uniform(1, 1)),
                    Contains("frame changes"));
  // A wrong output shape for the declared orders.
  CHECK_THROWS_WITH(nn::assert_equivariant(broken, x, g, RotationOrders::uniform(3, 1),
                                           RotationOrders::uniform(5, 1)),
                    Contains("expected [20, 5]"));
}

TEST_CASE("ComplexGCNConv matches its definition and is equivariant", "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4005);
  for (int trial = 0; trial < 50; ++trial) {
    const RotationOrders in = RotationOrders::parse("1x0+2x1+1x-1"),
                         out = RotationOrders::parse("1x0+1x1+2x-1");
    nn::ComplexGCNConv<double> conv(in, out, gen, /*bias=*/true);
    auto g = graph::random_graph(graph_size(gen), gen);
    auto x = Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, gen);
    NoGradGuard inference;
    const auto y = conv.forward(Variable<cdouble>(x), g).value();
    const auto h = conv.linear.forward(Variable<cdouble>(x)).value();
    // y_i = h_i / d_i + sum_{j -> i} rot^k h_j / sqrt(d_i d_j), d = in-degree + 1
    const auto ko = out.channel_orders();
    Tensor<cdouble> ref(Shape{g.num_nodes(), out.dim()});
    const auto& deg = g.in_degree();
    for (int64_t i = 0; i < g.num_nodes(); ++i)
      for (int64_t c = 0; c < out.dim(); ++c)
        ref[i * out.dim() + c] = h[i * out.dim() + c] / (deg[i] + 1);
    for (int64_t e = 0; e < g.num_edges(); ++e) {
      const int64_t j = g.src()[e], i = g.dst()[e];
      for (int64_t c = 0; c < out.dim(); ++c)
        ref[i * out.dim() + c] += power(g.rotations()[e], ko[c]) * h[j * out.dim() + c] /
                                  std::sqrt((deg[i] + 1) * (deg[j] + 1));
    }
    CHECK(nn::relative_error(y, ref) <= 1e-12);
    nn::EquivarianceOptions opt;
    opt.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(conv, x, g, in, out, opt).max_error() <= 1e-10);
  }
}

TEST_CASE("ComplexGATConv matches its definition and is equivariant", "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4006);
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t heads = 1 + gen.below(3);
    const bool concat_heads = gen.below(2) == 0;
    const RotationOrders head = RotationOrders::parse("2x1+1x2");
    nn::GATOptions options;
    options.heads = heads;
    options.concat = concat_heads;
    nn::ComplexGATConv<double> gat(RotationOrders::parse("2x1+1x0+1x2"), head, gen, options);
    const RotationOrders in_orders = gat.in_orders(), out_orders = gat.out_orders();
    auto g = graph::random_graph(graph_size(gen), gen);
    auto x = Tensor<cdouble>::randn({g.num_nodes(), in_orders.dim()}, gen);
    NoGradGuard inference;
    const auto y = gat.forward(Variable<cdouble>(x), g).value();
    // Reference: per node and head, softmax over incoming edges of
    // leaky_relu(a_src . |h_j| + a_dst . |h_i|), then the weighted sum of rot^k h_j.
    const auto h = gat.linear.forward(Variable<cdouble>(x)).value();
    const int64_t ch = head.dim(), hc = heads * ch, n = g.num_nodes();
    const auto ko = head.channel_orders();
    const auto& as = gat.attention_source.value();
    const auto& at = gat.attention_target.value();
    Tensor<cdouble> ref(Shape{n, concat_heads ? hc : ch});
    for (int64_t i = 0; i < n; ++i) {
      for (int64_t k = 0; k < heads; ++k) {
        std::vector<std::pair<double, int64_t>> scores;
        for (int64_t e = 0; e < g.num_edges(); ++e) {
          if (g.dst()[e] != i) continue;
          const int64_t j = g.src()[e];
          double s = 0;
          for (int64_t c = 0; c < ch; ++c)
            s += as[k * ch + c] * std::abs(h[j * hc + k * ch + c]) +
                 at[k * ch + c] * std::abs(h[i * hc + k * ch + c]);
          scores.emplace_back(s > 0 ? s : 0.2 * s, e);
        }
        double mx = -1e300, total = 0;
        for (auto& [s, e] : scores) mx = std::max(mx, s);
        for (auto& [s, e] : scores) total += std::exp(s - mx);
        for (auto& [s, e] : scores) {
          const int64_t j = g.src()[e];
          const double alpha = std::exp(s - mx) / total;
          for (int64_t c = 0; c < ch; ++c) {
            const cdouble m = alpha * power(g.rotations()[e], ko[c]) * h[j * hc + k * ch + c];
            if (concat_heads)
              ref[i * hc + k * ch + c] += m;
            else
              ref[i * ch + c] += m / double(heads);
          }
        }
      }
    }
    INFO("heads " << heads << " concat " << concat_heads << " nodes " << n);
    CHECK(nn::relative_error(y, ref) <= 1e-12);
    nn::EquivarianceOptions opt;
    opt.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(gat, x, g, in_orders, out_orders, opt).max_error() <= 1e-10);
  }
}

TEST_CASE("NormGate equals p z, p = sigmoid(w |z| + b), values and gradients, at every tile width",
          "[toolkit]") {
  // The gate runs over tiles of whole rows when the channel count divides 64 (one row a tile
  // otherwise), and sums the parameter gradients per tile position: every count from 1 to 66
  // and row counts that leave a partial tile, against a direct loop in long double.
  CVGNN_PROPERTY_GENERATOR(gen, 4011);
  for (int64_t c = 1; c <= 66; ++c) {
    const int64_t n = 1 + int64_t(gen.below(40));
    nn::NormGate<float> gate(RotationOrders::uniform(c, 1));
    gate.scale.mutable_value() = Tensor<float>::uniform({c}, gen, -2, 2);
    gate.bias.mutable_value() = Tensor<float>::uniform({c}, gen, -1, 1);
    Variable<cfloat> z(Tensor<cfloat>::randn({n, c}, gen), true);
    const Tensor<cfloat> gy = Tensor<cfloat>::randn({n, c}, gen);
    gate.zero_grad();
    auto y = gate.forward(z);
    y.backward(gy);
    std::vector<long double> gw(static_cast<size_t>(c)), gb(static_cast<size_t>(c));
    double worst_y = 0, worst_z = 0;
    for (int64_t i = 0; i < n; ++i)
      for (int64_t k = 0; k < c; ++k) {
        const std::complex<long double> zz(z.value()[i * c + k].real(),
                                           z.value()[i * c + k].imag());
        const std::complex<long double> g(gy[i * c + k].real(), gy[i * c + k].imag());
        const long double w = gate.scale.value()[k], b = gate.bias.value()[k];
        const long double r = std::abs(zz), p = 1 / (1 + std::exp(-(w * r + b)));
        const long double s = p * (1 - p), q = (std::conj(g) * zz).real();
        gw[size_t(k)] += s * r * q;
        gb[size_t(k)] += s * q;
        const std::complex<long double> yy = p * zz, gz = p * g + (s * w * q / r) * zz;
        const cfloat got_y = y.value()[i * c + k], got_z = z.grad()[i * c + k];
        worst_y = std::max(
            worst_y, double(std::abs(std::complex<long double>(got_y.real(), got_y.imag()) - yy)));
        worst_z = std::max(
            worst_z, double(std::abs(std::complex<long double>(got_z.real(), got_z.imag()) - gz)));
      }
    double worst_w = 0;
    for (int64_t k = 0; k < c; ++k)
      worst_w = std::max({worst_w, double(std::abs(gate.scale.grad()[k] - gw[size_t(k)])),
                          double(std::abs(gate.bias.grad()[k] - gb[size_t(k)]))});
    INFO("channels " << c << " rows " << n);
    CHECK(worst_y <= 1e-5);
    CHECK(worst_z <= 1e-4);
    CHECK(worst_w <= 1e-4 * double(n));
  }
}

TEST_CASE("NormGate and OrderProduct keep and add orders", "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4007);
  const RotationOrders orders = RotationOrders::parse("1x0+2x1+1x-2+1x3");
  nn::NormGate<double> gate(orders);
  gate.scale.mutable_value() = Tensor<double>::uniform({orders.dim()}, gen, -2, 2);
  gate.bias.mutable_value() = Tensor<double>::uniform({orders.dim()}, gen, -1, 1);
  nn::OrderProduct<double> outer(RotationOrders::parse("1x1+1x2"),
                                 RotationOrders::parse("1x-1+1x1"));
  CHECK(outer.out_orders() == RotationOrders::parse("1x0+1x2+1x1+1x3"));
  nn::OrderProduct<double> conj_product(RotationOrders::parse("2x1"), RotationOrders::parse("2x1"),
                                        nn::ProductKind::kElementwise, /*conjugate_right=*/true);
  CHECK(conj_product.out_orders() == RotationOrders::parse("2x0"));
  nn::OrderProduct<double> self(RotationOrders::parse("1x1+1x2"));
  CHECK(self.out_orders() == RotationOrders::parse("1x2+2x3+1x4"));
  CHECK_THROWS_WITH(
      nn::OrderProduct<double>(RotationOrders::parse("2x1"), RotationOrders::parse("3x1"),
                               nn::ProductKind::kElementwise),
      Contains("equal channel counts"));
  for (int trial = 0; trial < 40; ++trial) {
    auto g = graph::random_graph(graph_size(gen), gen);
    nn::EquivarianceOptions opt;
    opt.seed = gen.next_u64();
    auto x = Tensor<cdouble>::randn({g.num_nodes(), orders.dim()}, gen);
    CHECK(nn::assert_equivariant(gate, x, g, orders, orders, opt).max_error() <= 1e-10);
    auto xo = Tensor<cdouble>::randn({g.num_nodes(), 4}, gen);
    CHECK(nn::assert_equivariant(outer, xo, g, RotationOrders::parse("1x1+1x2+1x-1+1x1"),
                                 outer.out_orders(), opt)
              .max_error() <= 1e-10);
    CHECK(nn::assert_equivariant(conj_product, xo, g, RotationOrders::parse("4x1"),
                                 conj_product.out_orders(), opt)
              .max_error() <= 1e-10);
    auto xs = Tensor<cdouble>::randn({g.num_nodes(), 2}, gen);
    CHECK(nn::assert_equivariant(self, xs, g, RotationOrders::parse("1x1+1x2"), self.out_orders(),
                                 opt)
              .max_error() <= 1e-10);
  }
  // The gate is 0 at 0 with finite gradients there.
  auto zero = Variable<cdouble>(Tensor<cdouble>(Shape{1, orders.dim()}), true);
  auto y = gate.forward(zero);
  CHECK(y.value().to_vector() == std::vector<cdouble>(orders.dim(), cdouble(0)));
  abs2(sum(y)).backward();
  CHECK(zero.grad().all_finite());
}

TEST_CASE("max aggregation over real features and its errors", "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4008);
  MaxNeighbour<double> layer(3);
  for (int trial = 0; trial < 30; ++trial) {
    auto g = graph::random_graph(graph_size(gen), gen);
    auto x = Tensor<double>::randn({g.num_nodes(), 3}, gen);
    NoGradGuard inference;
    auto y = layer.forward(Variable<double>(x), g).value();
    for (int64_t i = 0; i < g.num_nodes(); ++i)
      for (int64_t c = 0; c < 3; ++c) {
        double best = 0;
        bool any = false;
        for (int64_t e = 0; e < g.num_edges(); ++e)
          if (g.dst()[e] == i) {
            const double v = x[g.src()[e] * 3 + c];
            best = any ? std::max(best, v) : v;
            any = true;
          }
        CHECK(y[i * 3 + c] == best);  // 0 for a node without incoming edges
      }
    nn::EquivarianceOptions opt;
    opt.seed = gen.next_u64();
    CHECK(nn::assert_equivariant(layer, x, g, RotationOrders::uniform(3, 0),
                                 RotationOrders::uniform(3, 0), opt)
              .max_error() <= 1e-10);
  }
  // Complex features have no order: max aggregation of them is refused.
  auto g = graph::random_graph(5, gen);
  auto m = nn::Message<cdouble>::edges(Variable<cdouble>(Tensor<cdouble>(Shape{g.num_edges(), 1})),
                                       RotationOrders::uniform(1, 0));
  CHECK_THROWS_WITH(nn::aggregate(m, g, nn::Aggregation::kMax), Contains("needs real"));
  CHECK_THROWS_WITH(nn::aggregate(m, g, nn::Aggregation::kSoftmax), Contains("Message::scored"));
  CHECK_THROWS_WITH(nn::Message<double>::edges(Variable<double>(Tensor<double>(Shape{3, 2})),
                                               RotationOrders::uniform(2, 1)),
                    Contains("real features must have order 0"));
  CHECK_THROWS_WITH(m.weighted(Variable<double>(Tensor<double>(Shape{g.num_edges(), 2}))),
                    Contains("H dividing 1"));
}

TEST_CASE("scored_additive aggregates as scored(leaky_relu(a_j + b_i)) and checks its logits",
          "[toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4010);
  const RotationOrders orders = RotationOrders::parse("2x1+2x-1+2x0");  // 3 heads of 2 channels
  for (int trial = 0; trial < 30; ++trial) {
    auto g = graph::random_graph(graph_size(gen), gen);
    const int64_t n = g.num_nodes();
    const double slope = gen.uniform(0, 0.5);
    Variable<cdouble> x(Tensor<cdouble>::randn({n, orders.dim()}, gen), true);
    Variable<double> a(Tensor<double>::randn({n, 3}, gen), true);
    Variable<double> b(Tensor<double>::randn({n, 3}, gen), true);
    const auto scores = leaky_relu(graph::gather(a, g.src()) + graph::gather(b, g.dst()), slope);
    // Lazy (rotated source) and explicit [E, C] messages alike.
    for (bool lazy : {true, false}) {
      const auto m = lazy ? nn::Message<cdouble>::rotated_source(x, orders)
                          : nn::Message<cdouble>::edges(
                                graph::rotate_edges(graph::gather(x, g.src()), g, orders), orders);
      auto fused = nn::aggregate(m.scored_additive(a, b, slope), g, nn::Aggregation::kSoftmax);
      auto composed = nn::aggregate(m.scored(scores), g, nn::Aggregation::kSoftmax);
      CHECK(nn::relative_error(fused.value(), composed.value()) <= 1e-13);
      const auto gy = Tensor<cdouble>::randn(fused.shape(), gen);
      for (auto* v : {&a, &b}) v->zero_grad();
      x.zero_grad();
      fused.backward(gy, /*retain_graph=*/true);
      const Tensor<cdouble> gx = x.grad();
      const Tensor<double> ga = a.grad(), gb = b.grad();
      for (auto* v : {&a, &b}) v->zero_grad();
      x.zero_grad();
      composed.backward(gy, /*retain_graph=*/true);
      CHECK(nn::relative_error(gx, x.grad()) <= 1e-12);
      CHECK(nn::relative_error(ga, a.grad()) <= 1e-12);
      CHECK(nn::relative_error(gb, b.grad()) <= 1e-12);
    }
  }
  auto g = graph::random_graph(6, gen);
  const auto m = nn::Message<cdouble>::rotated_source(
      Variable<cdouble>(Tensor<cdouble>(Shape{6, orders.dim()})), orders);
  const Variable<double> ok(Tensor<double>(Shape{6, 3}));
  CHECK_THROWS_WITH(m.scored_additive(Variable<double>(Tensor<double>(Shape{6, 4})),
                                      Variable<double>(Tensor<double>(Shape{6, 4}))),
                    Contains("additive logits must be [N, H] with H dividing 6"));
  CHECK_THROWS_WITH(m.scored_additive(ok, Variable<double>(Tensor<double>(Shape{6, 1}))),
                    Contains("differ"));
  CHECK_THROWS_WITH(m.scored_additive(ok, ok, NAN), Contains("negative_slope nan"));
  // Both terms in one [N, 2H] tensor: the same errors, and the same aggregation as the pair.
  CHECK_THROWS_WITH(m.scored_additive(Variable<double>(Tensor<double>(Shape{6, 3}))),
                    Contains("paired additive logits must be [N, 2H] with H dividing 6"));
  CHECK_THROWS_WITH(m.scored_additive(Variable<double>(Tensor<double>(Shape{6, 8}))),
                    Contains("paired additive logits must be [N, 2H] with H dividing 6"));
  CHECK_THROWS_WITH(m.scored_additive(Variable<double>(Tensor<double>(Shape{6, 6})), NAN),
                    Contains("negative_slope nan"));
  CHECK_THROWS_WITH(
      m.scored_additive(Variable<double>(Tensor<double>(Shape{6, 6}))).scored_additive(ok, ok),
      Contains("already scored"));
  {
    const auto a = Tensor<double>::randn({6, 3}, gen), b = Tensor<double>::randn({6, 3}, gen);
    Tensor<double> ab(Shape{6, 6});
    for (int64_t i = 0; i < 6; ++i)
      for (int64_t h = 0; h < 3; ++h) {
        ab[i * 6 + h] = a[i * 3 + h];
        ab[i * 6 + 3 + h] = b[i * 3 + h];
      }
    const auto mx = nn::Message<cdouble>::rotated_source(
        Variable<cdouble>(Tensor<cdouble>::randn({6, orders.dim()}, gen)), orders);
    const auto pair = nn::aggregate(mx.scored_additive(Variable<double>(a), Variable<double>(b)), g,
                                    nn::Aggregation::kSoftmax);
    const auto whole =
        nn::aggregate(mx.scored_additive(Variable<double>(ab)), g, nn::Aggregation::kSoftmax);
    CHECK(nn::relative_error(whole.value(), pair.value()) == 0.0);
  }
  CHECK_THROWS_WITH(
      m.scored_additive(ok, ok).scored(Variable<double>(Tensor<double>(Shape{g.num_edges(), 3}))),
      Contains("already scored"));
  CHECK_THROWS_WITH(nn::aggregate(m.scored_additive(ok, ok), g, nn::Aggregation::kSum),
                    Contains("scores are used only by softmax aggregation"));
  const Variable<double> short_rows(Tensor<double>(Shape{5, 3}));
  CHECK_THROWS_WITH(
      nn::aggregate(m.scored_additive(short_rows, short_rows), g, nn::Aggregation::kSoftmax),
      Contains("source_logits"));
  // Weights named as a constant of the graph: the same aggregation, and their errors.
  {
    const auto mx = nn::Message<cdouble>::rotated_source(
        Variable<cdouble>(Tensor<cdouble>::randn({6, orders.dim()}, gen)), orders);
    const Variable<double> w(Tensor<double>::uniform(Shape{g.num_edges(), 1}, gen));
    for (auto a : {nn::Aggregation::kSum, nn::Aggregation::kMean}) {
      const auto plain = nn::aggregate(mx.weighted(w), g, a);
      const auto named = nn::aggregate(mx.weighted(w, "test.toolkit.constant"), g, a);
      CHECK(nn::relative_error(named.value(), plain.value()) == 0.0);
    }
    CHECK_THROWS_WITH(mx.weighted(w, ""), Contains("the constant's key is empty"));
    CHECK_THROWS_WITH(mx.weighted(Variable<double>(w.value(), true), "test.toolkit.constant"),
                      Contains("\"test.toolkit.constant\") must not require grad"));
  }
}

TEST_CASE("layers gradcheck in their inputs and their own parameters", "[toolkit][gradcheck]") {
  Generator gen(4009);
  auto g = graph::random_graph(7, gen);
  const RotationOrders in = RotationOrders::parse("1x0+2x1"),
                       out = RotationOrders::parse("1x0+1x1");
  nn::ComplexGCNConv<double> gcn(in, out, gen, true);
  nn::GATOptions two_heads;
  two_heads.heads = 2;
  nn::ComplexGATConv<double> gat(in, out, gen, two_heads);
  nn::NormGate<double> gate(in);
  nn::EquivariantLinear<double> lin(in, out, gen, true);
  const auto x = Tensor<cdouble>::randn({7, in.dim()}, gen);
  auto check_layer = [&](const nn::GraphLayer<double, cdouble>& layer, const char* name) {
    INFO(name);
    const auto target = Tensor<cdouble>::randn({7, layer.out_channels()}, gen);
    auto loss = [&] {
      return nn::mean_squared_modulus(layer.forward(Variable<cdouble>(x), g),
                                      Variable<cdouble>(target));
    };
    auto r = nn::gradcheck_parameters(layer, loss);
    INFO(r.report);
    CHECK(r.ok);
    auto ri = gradcheck(
        [&](const std::vector<AnyVariable>& v) -> AnyVariable {
          return layer.forward(as_complex(v[0]), g);
        },
        {x});
    INFO(ri.report);
    CHECK(ri.ok);
  };
  check_layer(gcn, "ComplexGCNConv");
  check_layer(gat, "ComplexGATConv");
  check_layer(gate, "NormGate");
  check_layer(lin, "EquivariantLinear");
  // gradcheck_parameters catches a wrong gradient: a loss that hides a parameter's effect from
  // backward (detach) while finite differences still see it.
  nn::NormGate<double> g2(in);
  auto cheating = [&] {
    Variable<cdouble> z(x);
    auto gated = z * to_complex(sigmoid(abs(z) * g2.scale.detach() + g2.bias));
    return real(sum(gated * conj(gated)));
  };
  CHECK_FALSE(nn::gradcheck_parameters(g2, cheating).ok);
}

TEST_CASE("Sequential chains graph layers and checks widths", "[toolkit]") {
  Generator gen(4010);
  nn::Sequential<double, cdouble> seq;
  seq.emplace_back<nn::ComplexGCNConv<double>>(RotationOrders::uniform(3, 1),
                                               RotationOrders::uniform(8, 1), gen);
  seq.emplace_back<nn::NormGate<double>>(RotationOrders::uniform(8, 1));
  seq.emplace_back<nn::ComplexSAGEConv<double>>(8, 1, gen);
  CHECK_THROWS_WITH(seq.emplace_back<nn::NormGate<double>>(RotationOrders::uniform(2, 1)),
                    Contains("takes 2 channels, the previous one returns 1"));
  CHECK(seq.stages().size() == 3);
  CHECK(seq.named_parameters().front().name == "0.linear.weight");
  auto g = graph::random_graph(12, gen);
  auto x = Tensor<cdouble>::randn({12, 3}, gen);
  CHECK(nn::assert_equivariant(seq, x, g, RotationOrders::uniform(3, 1),
                               RotationOrders::uniform(1, 1))
            .max_error() <= 1e-10);
  nn::ModuleList<double> list;
  list.emplace_back<nn::NormGate<double>>(RotationOrders::uniform(2, 1));
  list.emplace_back<nn::NormGate<double>>(RotationOrders::uniform(3, 1));
  CHECK(list.size() == 2);
  CHECK(list.named_parameters()[2].name == "1.scale");
}

TEST_CASE("permute_graph relabels nodes and edges and checks its permutations", "[toolkit]") {
  Generator gen(4011);
  auto g = graph::random_graph(6, gen);
  std::vector<int64_t> p{5, 4, 3, 2, 1, 0}, order(g.num_edges());
  for (int64_t k = 0; k < g.num_edges(); ++k) order[k] = g.num_edges() - 1 - k;
  const auto moved = nn::permute_graph(g, p, order);
  for (int64_t k = 0; k < g.num_edges(); ++k) {
    CHECK(moved.src()[k] == p[g.src()[order[k]]]);
    CHECK(moved.rotations()[k] == g.rotations()[order[k]]);
  }
  CHECK_THROWS_WITH(nn::permute_graph(g, {0, 1, 2, 3, 4, 6}, order), Contains("not a permutation"));
  CHECK_THROWS_WITH(nn::permute_graph(g, {0, 0, 2, 3, 4, 5}, order), Contains("not a permutation"));
  if (g.num_edges() > 1) {
    order[0] = order[1];
    CHECK_THROWS_WITH(nn::permute_graph(g, p, order), Contains("edge order"));
  }
}
