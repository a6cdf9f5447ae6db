// The edge-conditioned layers (SO2TensorProductConv, SO2Conv, InvariantGatedConv,
// PairAttentionConv) and the message form under them (ConditionedSource): assert_equivariant on
// random geometric multigraphs (frames and permutations, isolated nodes, empty graphs), a frame
// mistake shown to fail it, each layer against a direct edge-by-edge computation of its
// definition, parameter and input gradchecks, float against double, the radial basis, and the
// per-agent runtime against the batched model.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <numbers>
#include <vector>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/conditioned_aggregation.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/scatter.h"
#include "cvgnn/nn/agents/agent_runtime.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/framework/parameter_gradcheck.h"
#include "cvgnn/nn/framework/sequential.h"
#include "cvgnn/nn/layers/invariant_gated_conv.h"
#include "cvgnn/nn/layers/pair_attention_conv.h"
#include "cvgnn/nn/layers/radial_basis.h"
#include "cvgnn/nn/layers/so2_conv.h"
#include "cvgnn/nn/layers/so2_tensor_product_conv.h"
#include "support/nn_support.h"

using namespace cvgnn;
using core::cdouble;
using core::cfloat;
using core::Generator;
using core::Shape;
using core::Tensor;
using core::Variable;
using graph::Graph;
using graph::RotationOrders;

namespace {

// A random geometric multigraph: nodes at positions p_i with frames theta_i, random edges (some
// repeated, some self loops, some nodes isolated), rotations exp(i(theta_j - theta_i)), and as
// edge attribute 0 the relative position r_ij = (p_j - p_i) e^{-i theta_i} in the receiver's
// frame (order 1). `nodes` may be 0.
Graph geometric_graph(int64_t nodes, Generator& gen) {
  std::vector<cdouble> p(static_cast<size_t>(nodes));
  std::vector<double> theta(static_cast<size_t>(nodes));
  for (int64_t i = 0; i < nodes; ++i) {
    p[size_t(i)] = {gen.uniform(-1, 1), gen.uniform(-1, 1)};
    theta[size_t(i)] = gen.uniform(-3.14, 3.14);
  }
  std::vector<int64_t> src, dst;
  for (int64_t i = 0; i < nodes; ++i) {
    if (gen.below(7) == 0) continue;  // isolated (as a receiver)
    const int64_t degree = int64_t(gen.below(6));
    for (int64_t k = 0; k < degree; ++k) {
      const int64_t j = int64_t(gen.below(uint64_t(nodes)));
      src.push_back(j);
      dst.push_back(i);
      if (gen.below(5) == 0) {  // a repeated edge
        src.push_back(j);
        dst.push_back(i);
      }
    }
  }
  graph::EdgeList edges{src, dst};
  Graph g = Graph::from_orientations(nodes, std::move(edges), theta);
  Tensor<cdouble> r(Shape{g.num_edges(), 1});
  for (int64_t e = 0; e < g.num_edges(); ++e) {
    const int64_t i = g.dst()[e], j = g.src()[e];
    r[e] = (p[size_t(j)] - p[size_t(i)]) * std::polar(1.0, -theta[size_t(i)]);
  }
  return g.with_edge_attributes(r, RotationOrders::parse("1x1"));
}

nn::RadialBasis basis(nn::RadialBasisKind kind = nn::RadialBasisKind::kBessel) {
  return {kind, 6, 2.0};
}

// The four layers at small random sizes, as one list of (name, layer, in, out).
struct LayerCase {
  std::string name;
  std::unique_ptr<nn::GraphLayer<double, cdouble>> layer;
  RotationOrders in, out;
};
std::vector<LayerCase> layer_cases(Generator& gen) {
  std::vector<LayerCase> cases;
  const RotationOrders in = RotationOrders::parse("2x0+2x1+1x-1+1x2");
  {
    nn::TensorProductOptions o;
    o.radial = basis();
    o.radial_hidden = {5};
    const RotationOrders out = RotationOrders::parse("2x0+3x1+1x2+1x-2");
    cases.push_back({"SO2TensorProductConv",
                     std::make_unique<nn::SO2TensorProductConv<double>>(in, out, gen, o), in, out});
  }
  {
    nn::SO2ConvOptions o;
    o.radial = basis(nn::RadialBasisKind::kGaussian);
    o.radial_hidden = {4};
    o.aggregation = nn::Aggregation::kSum;
    const RotationOrders out = RotationOrders::parse("1x1+2x0+1x3+1x1");
    cases.push_back({"SO2Conv", std::make_unique<nn::SO2Conv<double>>(in, out, gen, o), in, out});
  }
  {
    nn::GatedConvOptions o;
    o.hidden = {6};
    o.use_lengths = true;
    o.radial = basis();
    const RotationOrders out = RotationOrders::parse("3x1+1x0+1x2");
    cases.push_back({"InvariantGatedConv",
                     std::make_unique<nn::InvariantGatedConv<double>>(in, out, gen, o), in, out});
  }
  {
    const RotationOrders head = RotationOrders::parse("1x1+1x0+1x2");
    auto layer = std::make_unique<nn::PairAttentionConv<double>>(in, head, 2, gen);
    const RotationOrders out = layer->out_orders();
    cases.push_back({"PairAttentionConv", std::move(layer), in, out});
  }
  return cases;
}

}  // namespace

TEST_CASE("the edge-conditioned layers are equivariant to frames and permutations",
          "[conditioned][layers][property][equivariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3901);
  for (int trial = 0; trial < 12; ++trial) {
    const int64_t nodes = trial == 0 ? 0 : trial == 1 ? 1 : 2 + int64_t(gen.below(40));
    const Graph g = geometric_graph(nodes, gen);
    for (auto& c : layer_cases(gen)) {
      INFO("trial " << trial << " " << c.name << ": " << g.num_nodes() << " nodes, "
                    << g.num_edges() << " edges");
      const auto x = Tensor<cdouble>::randn({g.num_nodes(), c.in.dim()}, gen);
      nn::EquivarianceOptions options;
      options.seed = gen.next_u64();
      options.trials = 3;
      const auto result = nn::assert_equivariant(*c.layer, x, g, c.in, c.out, options);
      CHECK(result.max_error() <= 1e-10);
    }
  }
}

TEST_CASE("layers given frame data that ignores the frame change fail the equivariance check",
          "[conditioned][layers][equivariance]") {
  // Two broken variants of the same layers, which assert_equivariant must catch: the edge
  // rotations dropped (messages left in the sender's frame), and for the layers that read the
  // edge's direction, r_ij measured once and never transformed with the frames.
  CVGNN_PROPERTY_GENERATOR(gen, 3902);
  const Graph g = geometric_graph(30, gen);
  const std::vector<cdouble> ones(size_t(g.num_edges()), cdouble(1.0));
  int caught = 0, cases = 0;
  for (auto& c : layer_cases(gen)) {
    const Tensor<cdouble> fixed = g.edge_attributes();
    std::vector<nn::GraphFunction<cdouble>> broken{[&](const Variable<cdouble>& v, const Graph& h) {
      return c.layer->forward(v, h.with_edge_frames(ones));
    }};
    if (c.name == "SO2TensorProductConv" || c.name == "SO2Conv")
      broken.push_back([&](const Variable<cdouble>& v, const Graph& h) {
        return c.layer->forward(v, h.with_edge_attributes(fixed, h.edge_attribute_orders()));
      });
    const auto x = Tensor<cdouble>::randn({g.num_nodes(), c.in.dim()}, gen);
    nn::EquivarianceOptions options;
    options.permutations = false;
    for (const auto& f : broken) {
      ++cases;
      try {
        nn::assert_equivariant(f, x, g, c.in, c.out, options);
      } catch (const core::Error&) {
        ++caught;
      }
    }
  }
  CHECK(cases == 6);
  CHECK(caught == cases);
}

namespace {

cdouble harmonic(cdouble u, int a) {
  return a >= 0 ? std::pow(u, a) : std::pow(std::conj(u), -a);
}

// The radial network's output for every edge, [E, P], straight from the module.
Tensor<double> radial_of(const nn::InvariantMLP<double>& mlp, const Graph& g,
                         const nn::RadialBasis& b) {
  return mlp.forward(Variable<double>(*nn::edge_radial_basis<double>(g, 0, b))).value();
}

}  // namespace

TEST_CASE("SO2TensorProductConv is its tensor product, edge by edge", "[conditioned][layers]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3903);
  for (int trial = 0; trial < 8; ++trial) {
    const Graph g = geometric_graph(1 + int64_t(gen.below(30)), gen);
    nn::TensorProductOptions o;
    o.radial = basis();
    o.max_power = 1 + int(gen.below(2));
    const RotationOrders in = RotationOrders::parse("2x0+1x1+2x-1");
    const RotationOrders out = RotationOrders::parse("1x0+2x1+1x-2");
    nn::SO2TensorProductConv<double> layer(in, out, gen, o);
    const auto x = Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, gen);
    const auto y = layer.forward(Variable<cdouble>(x), g).value();
    // a_i[p, u] = mean_e R_{p,u}(l) Y_a(r / |r|) rot^k x_j[u], then the linear map.
    const auto w = radial_of(layer.radial, g, o.radial);
    const int64_t n = g.num_nodes(), pc = layer.path_orders().dim();
    Tensor<cdouble> a(Shape{n, pc});
    std::vector<double> count(size_t(n), 0);
    for (int64_t e = 0; e < g.num_edges(); ++e) count[size_t(g.dst()[e])] += 1;
    for (int64_t e = 0; e < g.num_edges(); ++e) {
      const int64_t i = g.dst()[e], j = g.src()[e];
      const cdouble r = g.edge_attributes()[e];
      const cdouble u = std::abs(r) > 0 ? r / std::abs(r) : cdouble(0);
      int64_t col = 0;
      for (const auto& p : layer.paths())
        for (int64_t c = p.begin; c < p.end; ++c, ++col)
          a[i * pc + col] += w[e * pc + col] * harmonic(u, p.power) *
                             std::pow(g.rotations()[size_t(e)], p.order) * x[j * in.dim() + c] /
                             std::max(count[size_t(i)], 1.0);
    }
    const auto want = layer.linear.forward(Variable<cdouble>(a)).value();
    INFO("trial " << trial);
    CHECK(nn::relative_error(y, want) <= 1e-12);
  }
}

TEST_CASE("SO2TensorProductConv feeds order-0 edge attributes to its radial network",
          "[conditioned][layers]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3911);
  for (int trial = 0; trial < 6; ++trial) {
    const Graph base = geometric_graph(2 + int64_t(gen.below(25)), gen);
    // Edge attributes [r_ij (order 1), s_ij (order 0, real)]: the layer reads s through
    // invariant_columns = {1}.
    const int64_t e = base.num_edges();
    const auto with_scalar = [&](double scale) {
      Tensor<cdouble> a(Shape{e, 2});
      for (int64_t k = 0; k < e; ++k) {
        a[2 * k] = base.edge_attributes()[k];
        a[2 * k + 1] = scale * (1.0 + 0.1 * double(k % 7));
      }
      return base.with_edge_attributes(a, RotationOrders::parse("1x1+1x0"));
    };
    nn::TensorProductOptions o;
    o.radial = basis();
    o.invariant_columns = {1};
    const RotationOrders in = RotationOrders::parse("1x0+2x1"),
                         out = RotationOrders::parse("2x0+1x1");
    nn::SO2TensorProductConv<double> layer(in, out, gen, o);
    CHECK(layer.radial.widths().front() == o.radial.count + 1);
    const auto x = Tensor<cdouble>::randn({base.num_nodes(), in.dim()}, gen);
    const Graph g = with_scalar(1.0);
    nn::EquivarianceOptions eq;
    eq.seed = 3911 + uint64_t(trial);
    CHECK_NOTHROW(nn::assert_equivariant(layer, x, g, in, out, eq));
    // The scalar enters the messages: another s gives other outputs wherever a node has edges.
    const auto y1 = layer.forward(Variable<cdouble>(x), g).value();
    const auto y2 = layer.forward(Variable<cdouble>(x), with_scalar(-2.0)).value();
    if (e > 0) CHECK(nn::relative_error(y1, y2) > 1e-6);
    // A column that is not of order 0 is refused by name.
    nn::TensorProductOptions bad = o;
    bad.invariant_columns = {0};
    nn::SO2TensorProductConv<double> wrong(in, out, gen, bad);
    if (e > 0)
      CHECK_THROWS_WITH(wrong.forward(Variable<cdouble>(x), g),
                        Catch::Contains("invariant column 0 is not an order-0 column"));
  }
}

TEST_CASE("SO2Conv equals rotating into the edge frame, mixing, and rotating back",
          "[conditioned][layers]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3904);
  for (int trial = 0; trial < 8; ++trial) {
    // Self loops have no direction: the layer takes the identity there (checked below).
    const Graph g = geometric_graph(2 + int64_t(gen.below(30)), gen);
    nn::SO2ConvOptions o;
    o.radial = basis();
    o.max_order_change = int(gen.below(4));
    const RotationOrders in = RotationOrders::parse("2x0+2x1+1x2");
    const RotationOrders out = RotationOrders::parse("2x1+1x0+1x2");
    nn::SO2Conv<double> layer(in, out, gen, o);
    const auto x = Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, gen);
    const auto y = layer.forward(Variable<cdouble>(x), g).value();
    // Per edge: z = conj(u)^k rot^k x_j (edge frame), W mixes k -> k' (the layer's weights, by
    // path), each output channel scaled by R, times u^{k'}; the mean over incoming edges.
    const auto w = radial_of(layer.radial, g, o.radial);
    const Tensor<cdouble>& W = layer.linear.weight.value();  // [C_in, paths' channels]
    const int64_t n = g.num_nodes(), pc = W.dim(1);
    const std::vector<int> kin = in.channel_orders(), kout = out.channel_orders();
    Tensor<cdouble> want(Shape{n, out.dim()});
    std::vector<double> count(size_t(n), 0);
    for (int64_t e = 0; e < g.num_edges(); ++e) count[size_t(g.dst()[e])] += 1;
    for (int64_t e = 0; e < g.num_edges(); ++e) {
      const int64_t i = g.dst()[e], j = g.src()[e];
      const cdouble r = g.edge_attributes()[e], rot = g.rotations()[size_t(e)];
      const cdouble u = std::abs(r) > 0 ? r / std::abs(r) : cdouble(0);
      int64_t col = 0;
      for (const auto& p : layer.paths()) {
        // This path's channels are the output's channels of order k', in order.
        for (int64_t oc = 0; oc < out.dim(); ++oc) {
          if (kout[size_t(oc)] != p.out_order) continue;
          // In the edge frame; at r = 0 (a self loop) the layer takes the identity instead.
          cdouble mixed = 0, plain = 0;
          for (int64_t c = 0; c < in.dim(); ++c)
            if (kin[size_t(c)] == p.in_order) {
              const cdouble v = W[c * pc + col] * std::pow(rot, p.in_order) * x[j * in.dim() + c];
              mixed += harmonic(std::conj(u), p.in_order) * v;
              plain += v;
            }
          cdouble back = harmonic(u, p.out_order) * w[e * pc + col] * mixed;
          if (std::abs(r) == 0) back = p.in_order == p.out_order ? w[e * pc + col] * plain : 0.0;
          want[i * out.dim() + oc] += back / std::max(count[size_t(i)], 1.0);
          ++col;
        }
      }
    }
    INFO("trial " << trial << " max order change " << o.max_order_change);
    CHECK(nn::relative_error(y, want) <= 1e-12);
  }
}

TEST_CASE("InvariantGatedConv and PairAttentionConv are their definitions, edge by edge",
          "[conditioned][layers]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3905);
  for (int trial = 0; trial < 8; ++trial) {
    const Graph g = geometric_graph(1 + int64_t(gen.below(30)), gen);
    const RotationOrders in = RotationOrders::parse("1x0+2x1+1x-2");
    const int64_t n = g.num_nodes(), ci = in.dim();
    const auto x = Tensor<cdouble>::randn({n, ci}, gen);
    const std::vector<int> kin = in.channel_orders();
    std::vector<double> count(size_t(n), 0);
    for (int64_t e = 0; e < g.num_edges(); ++e) count[size_t(g.dst()[e])] += 1;
    INFO("trial " << trial);
    {
      nn::GatedConvOptions o;
      o.hidden = {7};
      const RotationOrders out = RotationOrders::parse("2x1+1x0");
      nn::InvariantGatedConv<double> layer(in, out, gen, o);
      const auto y = layer.forward(Variable<cdouble>(x), g).value();
      const auto h = layer.linear.forward(Variable<cdouble>(x)).value();
      // s_e = [|x_i|, |x_j|, Re(conj(x_i) rot^k x_j)], one edge at a time through the MLP.
      Tensor<double> s(Shape{g.num_edges(), 3 * ci});
      for (int64_t e = 0; e < g.num_edges(); ++e) {
        const int64_t i = g.dst()[e], j = g.src()[e];
        for (int64_t c = 0; c < ci; ++c) {
          s[e * 3 * ci + c] = std::abs(x[i * ci + c]);
          s[e * 3 * ci + ci + c] = std::abs(x[j * ci + c]);
          s[e * 3 * ci + 2 * ci + c] =
              (std::conj(x[i * ci + c]) * std::pow(g.rotations()[size_t(e)], kin[size_t(c)]) *
               x[j * ci + c])
                  .real();
        }
      }
      const auto gates = layer.gate.forward(Variable<double>(s)).value();
      const std::vector<int> kout = out.channel_orders();
      Tensor<cdouble> want(Shape{n, out.dim()});
      for (int64_t e = 0; e < g.num_edges(); ++e) {
        const int64_t i = g.dst()[e], j = g.src()[e];
        for (int64_t c = 0; c < out.dim(); ++c)
          want[i * out.dim() + c] += gates[e * out.dim() + c] *
                                     std::pow(g.rotations()[size_t(e)], kout[size_t(c)]) *
                                     h[j * out.dim() + c] / std::max(count[size_t(i)], 1.0);
      }
      CHECK(nn::relative_error(y, want) <= 1e-12);
    }
    {
      const RotationOrders head = RotationOrders::parse("1x1+1x-2");
      const int64_t heads = 3, d = head.dim(), w = heads * d;
      nn::PairAttentionConv<double> layer(in, head, heads, gen);
      const auto y = layer.forward(Variable<cdouble>(x), g).value();
      const auto qkv = layer.linear.forward(Variable<cdouble>(x)).value();
      const std::vector<int> k = layer.out_orders().channel_orders();
      // s[e, h] = Re(sum_{c in h} conj(q_i) rot^k k_j) / sqrt(D); softmax per node and head.
      Tensor<double> s(Shape{g.num_edges(), heads});
      for (int64_t e = 0; e < g.num_edges(); ++e) {
        const int64_t i = g.dst()[e], j = g.src()[e];
        for (int64_t c = 0; c < w; ++c)
          s[e * heads + c / d] +=
              (std::conj(qkv[i * 3 * w + c]) * std::pow(g.rotations()[size_t(e)], k[size_t(c)]) *
               qkv[j * 3 * w + w + c])
                  .real() /
              std::sqrt(double(d));
      }
      std::vector<double> top(size_t(n * heads), -1e300), total(size_t(n * heads), 0);
      for (int64_t e = 0; e < g.num_edges(); ++e)
        for (int64_t h = 0; h < heads; ++h)
          top[size_t(g.dst()[e] * heads + h)] =
              std::max(top[size_t(g.dst()[e] * heads + h)], s[e * heads + h]);
      for (int64_t e = 0; e < g.num_edges(); ++e)
        for (int64_t h = 0; h < heads; ++h)
          total[size_t(g.dst()[e] * heads + h)] +=
              std::exp(s[e * heads + h] - top[size_t(g.dst()[e] * heads + h)]);
      Tensor<cdouble> want(Shape{n, w});
      for (int64_t e = 0; e < g.num_edges(); ++e) {
        const int64_t i = g.dst()[e], j = g.src()[e];
        for (int64_t c = 0; c < w; ++c) {
          const size_t at = size_t(i * heads + c / d);
          const double alpha = std::exp(s[e * heads + c / d] - top[at]) / total[at];
          want[i * w + c] +=
              alpha * std::pow(g.rotations()[size_t(e)], k[size_t(c)]) * qkv[j * 3 * w + 2 * w + c];
        }
      }
      CHECK(nn::relative_error(y, want) <= 1e-12);
    }
  }
}

TEST_CASE("gradchecks of the edge-conditioned layers in their parameters and input",
          "[conditioned][layers][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3906);
  for (int trial = 0; trial < 2; ++trial) {
    const Graph g = geometric_graph(3 + int64_t(gen.below(6)), gen);
    for (auto& c : layer_cases(gen)) {
      INFO("trial " << trial << " " << c.name << ": " << g.num_edges() << " edges");
      const auto x = Tensor<cdouble>::randn({g.num_nodes(), c.in.dim()}, gen);
      const auto seed = Tensor<cdouble>::randn({g.num_nodes(), c.out.dim()}, gen);
      const auto loss = [&] {
        return core::real(
            core::sum(c.layer->forward(Variable<cdouble>(x), g) * Variable<cdouble>(seed)));
      };
      const auto params = nn::gradcheck_parameters(*c.layer, loss);
      INFO(params.report);
      CHECK(params.ok);
      const auto input = core::gradcheck(
          [&](const std::vector<core::AnyVariable>& in) -> core::AnyVariable {
            return c.layer->forward(core::as_complex(in[0]), g);
          },
          {x});
      INFO(input.report);
      CHECK(input.ok);
    }
  }
}

TEST_CASE("the edge-conditioned layers in float follow double", "[conditioned][layers]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3907);
  const Graph g = geometric_graph(40, gen);
  const RotationOrders in = RotationOrders::parse("2x0+2x1+1x2");
  const uint64_t seed = gen.next_u64();
  nn::TensorProductOptions tp;
  tp.radial = basis();
  Generator gd(seed), gf(seed);
  nn::SO2TensorProductConv<double> d(in, RotationOrders::parse("2x1+1x0"), gd, tp);
  nn::SO2TensorProductConv<float> f(in, RotationOrders::parse("2x1+1x0"), gf, tp);
  Generator gd2(seed), gf2(seed);
  nn::PairAttentionConv<double> ad(in, RotationOrders::parse("2x1"), 2, gd2);
  nn::PairAttentionConv<float> af(in, RotationOrders::parse("2x1"), 2, gf2);
  const auto x = Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, gen);
  Tensor<cfloat> xf(x.shape());
  for (int64_t k = 0; k < x.numel(); ++k) xf[k] = cfloat(x[k]);
  const auto cast = [](const Tensor<cfloat>& t) {
    Tensor<cdouble> out(t.shape());
    for (int64_t k = 0; k < t.numel(); ++k) out[k] = cdouble(t[k]);
    return out;
  };
  CHECK(nn::relative_error(cast(f.forward(Variable<cfloat>(xf), g).value()),
                           d.forward(Variable<cdouble>(x), g).value()) <= 1e-4);
  CHECK(nn::relative_error(cast(af.forward(Variable<cfloat>(xf), g).value()),
                           ad.forward(Variable<cdouble>(x), g).value()) <= 1e-4);
}

TEST_CASE("radial bases: values, the cutoff, and parsing", "[conditioned][layers]") {
  Tensor<double> l(Shape{5, 1});
  const double ls[] = {0.0, 0.3, 1.0, 1.9999, 2.5};
  for (int k = 0; k < 5; ++k) l[k] = ls[k];
  const nn::RadialBasis b{nn::RadialBasisKind::kBessel, 3, 2.0};
  const auto v = nn::radial_basis<double>(l, b);
  REQUIRE(v.shape() == Shape{5, 3});
  for (int k = 0; k < 5; ++k)
    for (int n = 1; n <= 3; ++n) {
      const double w = n * std::numbers::pi / 2.0;
      const double raw =
          ls[k] > 0 ? std::sqrt(2.0 / 2.0) * std::sin(w * ls[k]) / ls[k] : std::sqrt(2.0 / 2.0) * w;
      CHECK(std::abs(v[k * 3 + n - 1] - raw * nn::radial_cutoff(ls[k], 2.0)) <= 1e-14);
    }
  CHECK(nn::radial_cutoff(0.0, 2.0) == 1.0);
  CHECK(nn::radial_cutoff(2.0, 2.0) == 0.0);
  CHECK(nn::radial_cutoff(2.5, 2.0) == 0.0);
  CHECK(std::abs(nn::radial_cutoff(1.9999, 2.0)) < 1e-9);  // smooth at the cutoff
  CHECK(nn::RadialBasis::parse(b.to_string()).to_string() == b.to_string());
  CHECK(nn::RadialBasis::parse("gaussian:4:1.5").kind == nn::RadialBasisKind::kGaussian);
  CHECK_THROWS_WITH(nn::RadialBasis::parse("cosine:4:1"), Catch::Contains("names no basis"));
  CHECK_THROWS_WITH(nn::RadialBasis::parse("bessel:0:1"), Catch::Contains("count must be >= 1"));
  CHECK_THROWS_WITH(nn::RadialBasis::parse("bessel:4"), Catch::Contains("three parts"));
  Tensor<double> bad(Shape{1, 1});
  bad[0] = std::nan("");
  CHECK_THROWS_WITH(nn::radial_basis<double>(bad, b), Catch::Contains("finite and >= 0"));
}

TEST_CASE("the edge-conditioned layers name bad input", "[conditioned][layers][errors]") {
  Generator gen(3908);
  const RotationOrders in = RotationOrders::parse("2x1");
  nn::TensorProductOptions tp;
  tp.max_power = 0;
  CHECK_THROWS_WITH(nn::SO2TensorProductConv<double>(in, RotationOrders::parse("1x2"), gen, tp),
                    Catch::Contains("no path reaches the output order 2"));
  tp.max_power = 1;
  tp.aggregation = nn::Aggregation::kMax;
  CHECK_THROWS_WITH(nn::SO2TensorProductConv<double>(in, in, gen, tp),
                    Catch::Contains("must be mean or sum"));
  nn::SO2ConvOptions so2;
  so2.max_order_change = 0;
  CHECK_THROWS_WITH(nn::SO2Conv<double>(in, RotationOrders::parse("1x3"), gen, so2),
                    Catch::Contains("within 0 of the output order 3"));
  CHECK_THROWS_WITH(nn::PairAttentionConv<double>(in, in, 0, gen),
                    Catch::Contains("heads must be >= 1"));
  // A graph without the relative position, or with it of the wrong order.
  nn::SO2TensorProductConv<double> layer(in, in, gen, {});
  Graph g = geometric_graph(6, gen);
  const auto x = Variable<cdouble>(Tensor<cdouble>::randn({6, 2}, gen));
  CHECK_THROWS_WITH(layer.forward(x, g.without_edge_attributes()),
                    Catch::Contains("needs edge attributes holding the relative position"));
  CHECK_THROWS_WITH(
      layer.forward(x, g.with_edge_attributes(g.edge_attributes(), RotationOrders::parse("1x0"))),
      Catch::Contains("has order 0; the relative position has order 1"));
  CHECK_THROWS_WITH(layer.forward(Variable<cdouble>(Tensor<cdouble>::randn({5, 2}, gen)), g),
                    Catch::Contains("SO2TensorProductConv"));
}

namespace {

// A model of the four layers, for the per-agent runtime.
class ConditionedModel : public nn::GraphModel<double> {
 public:
  explicit ConditionedModel(Generator& gen) {
    nn::TensorProductOptions tp;
    tp.radial = basis();
    nn::SO2ConvOptions so2;
    so2.radial = basis();
    nn::GatedConvOptions gated;
    gated.use_lengths = true;
    gated.radial = basis();
    layers.emplace_back<nn::SO2TensorProductConv<double>>(
        RotationOrders::uniform(3, 1), RotationOrders::parse("2x0+2x1+1x2"), gen, tp);
    layers.emplace_back<nn::PairAttentionConv<double>>(RotationOrders::parse("2x0+2x1+1x2"),
                                                       RotationOrders::parse("1x1+1x0"), 2, gen);
    layers.emplace_back<nn::InvariantGatedConv<double>>(
        RotationOrders::parse("1x1+1x0+1x1+1x0"), RotationOrders::parse("2x1+1x0"), gen, gated);
    layers.emplace_back<nn::SO2Conv<double>>(RotationOrders::parse("2x1+1x0"),
                                             RotationOrders::uniform(1, 1), gen, so2);
    this->register_module("layers", layers);
  }
  using nn::GraphModel<double>::forward;
  Variable<cdouble> forward(const Variable<cdouble>& x, const Graph& g) const override {
    return layers.forward(x, g);
  }
  nn::ModelSpec spec() const override { return {"conditioned", 3, 0, 0, 4, {}}; }
  bool complex_features() const override { return true; }
  std::vector<const nn::GraphLayer<double, cdouble>*> complex_stages() const override {
    return layers.stages();
  }
  nn::Sequential<double, cdouble> layers;
};

}  // namespace

TEST_CASE("agents running the edge-conditioned layers reproduce the batched model",
          "[conditioned][layers][agents]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3909);
  for (int trial = 0; trial < 12; ++trial) {
    ConditionedModel model(gen);
    const Graph g = geometric_graph(testing::random_graph_size(gen, 30), gen);
    const auto x = Tensor<cdouble>::randn({g.num_nodes(), 3}, gen);
    core::NoGradGuard inference;
    const auto batched = model.forward(Variable<cdouble>(x), g).value();
    const auto distributed = nn::run_agents(model, x, g);
    INFO("trial " << trial << ": " << g.num_nodes() << " nodes, " << g.num_edges() << " edges");
    REQUIRE(distributed.shape() == batched.shape());
    CHECK(nn::relative_error(distributed, batched) <= 1e-12);
  }
}

TEST_CASE("ConditionedSource: the fused reduction equals its materialized messages",
          "[conditioned][message]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3910);
  for (int trial = 0; trial < 20; ++trial) {
    const Graph g = geometric_graph(int64_t(gen.below(30)), gen);
    const RotationOrders orders = RotationOrders::parse("2x1+2x0+2x-1");
    const RotationOrders powers = RotationOrders::parse("1x0+1x1+1x2+1x-1+1x1+1x0");
    const auto attribute = graph::unit_attribute_powers(g, 0, powers);
    const int64_t n = g.num_nodes(), e = g.num_edges();
    const Variable<cdouble> v(Tensor<cdouble>::randn({n, 6}, gen));
    const Variable<cdouble> u(Tensor<cdouble>::randn({e, 3}, gen));
    const Variable<double> w(Tensor<double>::uniform({e, gen.below(2) ? 3 : 1}, gen, -1, 1));
    const auto plain = nn::Message<cdouble>::conditioned_source(v, orders, attribute);
    const auto complex = nn::Message<cdouble>::conditioned_source(v, orders, attribute, u);
    CHECK(plain.orders() == graph::conditioned_orders(orders, attribute));
    for (const auto& m : {plain, plain.weighted(w), complex, complex.weighted(w)}) {
      for (auto reduction : {graph::Reduction::kSum, graph::Reduction::kMean}) {
        const auto fused = m.reduce(g, reduction).value();
        const auto edges = m.edge_values(g);
        const auto want = (reduction == graph::Reduction::kMean ? graph::edge_mean(edges, g)
                                                                : graph::edge_sum(edges, g))
                              .value();
        INFO("trial " << trial << " weighted " << m.weights().defined());
        CHECK(nn::relative_error(fused, want, 1e-300) <= 1e-12);
      }
    }
  }
  CHECK_THROWS_WITH(
      nn::Message<double>::conditioned_source(Variable<double>(Tensor<double>({2, 1})),
                                              RotationOrders::uniform(1, 0), {}),
      Catch::Contains("for complex features"));
}

TEST_CASE("a layer on graphs that share frames but not edge attributes reads each one's",
          "[conditioned][layers]") {
  // with_edge_attributes shares the frames (and Graph::memo); the radial bases and the edge
  // directions kept there must follow the attributes.
  CVGNN_PROPERTY_GENERATOR(gen, 3911);
  const Graph g = geometric_graph(30, gen);
  Tensor<cdouble> moved = Tensor<cdouble>::randn({g.num_edges(), 1}, gen);
  for (int64_t e = 0; e < moved.numel(); ++e) moved[e] *= 0.5;  // within the cutoff
  const Graph other = g.with_edge_attributes(moved, g.edge_attribute_orders());
  nn::TensorProductOptions o;
  o.radial = basis();
  nn::SO2TensorProductConv<double> layer(RotationOrders::parse("2x1"), RotationOrders::parse("2x1"),
                                         gen, o);
  const auto x = Variable<cdouble>(Tensor<cdouble>::randn({g.num_nodes(), 2}, gen));
  const auto y_g = layer.forward(x, g).value();
  const auto y_other = layer.forward(x, other).value();
  // The same graphs rebuilt with frames of their own (nothing shared) give the same results.
  const auto rebuild = [](const Graph& h) {
    return Graph(h.num_nodes(), h.src(), h.dst(), h.rotations(), h.angles())
        .with_edge_attributes(h.edge_attributes(), h.edge_attribute_orders());
  };
  CHECK(nn::relative_error(y_other, layer.forward(x, rebuild(other)).value()) <= 1e-14);
  CHECK(nn::relative_error(y_g, layer.forward(x, rebuild(g)).value()) <= 1e-14);
  CHECK(nn::relative_error(y_g, y_other) > 1e-3);
}

TEST_CASE("rotated_product: the product of two rotated messages, fused", "[conditioned][message]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3912);
  for (int trial = 0; trial < 10; ++trial) {
    const Graph g = geometric_graph(int64_t(gen.below(25)), gen);
    const RotationOrders ka = RotationOrders::parse("1x0+2x1+1x-1"),
                         kb = RotationOrders::parse("1x1+1x1+1x-2+1x2");
    const int64_t n = g.num_nodes();
    const Variable<cdouble> a(Tensor<cdouble>::randn({n, 4}, gen)),
        b(Tensor<cdouble>::randn({n, 4}, gen));
    const auto m = nn::Message<cdouble>::rotated_product(a, ka, b, kb);
    CHECK(m.orders() == RotationOrders::parse("1x1+1x2+1x-1+1x1"));
    // Against the two messages rotated edge by edge and multiplied.
    const auto want = graph::rotate_edges(graph::gather_source(a, g), g, ka) *
                      graph::rotate_edges(graph::gather_source(b, g), g, kb);
    INFO("trial " << trial);
    CHECK(nn::relative_error(m.edge_values(g).value(), want.value(), 1e-300) <= 1e-13);
    const auto summed = m.reduce(g, graph::Reduction::kMean).value();
    CHECK(nn::relative_error(summed, graph::edge_mean(want, g).value(), 1e-300) <= 1e-13);
  }
  const Variable<cdouble> a(Tensor<cdouble>::randn({3, 2}, gen)),
      b(Tensor<cdouble>::randn({3, 3}, gen));
  CHECK_THROWS_WITH(nn::Message<cdouble>::rotated_product(a, RotationOrders::parse("2x1"), b,
                                                          RotationOrders::parse("3x1")),
                    Catch::Contains("must have one shape"));
}

namespace {

// The four layers in float, at the sizes of layer_cases.
std::vector<std::unique_ptr<nn::GraphLayer<float, cfloat>>> float_layers(uint64_t seed) {
  Generator gen(seed);
  std::vector<std::unique_ptr<nn::GraphLayer<float, cfloat>>> layers;
  const RotationOrders in = RotationOrders::parse("2x0+2x1+1x-1+1x2");
  nn::TensorProductOptions tp;
  tp.radial = basis();
  layers.push_back(std::make_unique<nn::SO2TensorProductConv<float>>(
      in, RotationOrders::parse("2x0+3x1+1x2+1x-2"), gen, tp));
  nn::SO2ConvOptions so2;
  so2.radial = basis(nn::RadialBasisKind::kGaussian);
  layers.push_back(
      std::make_unique<nn::SO2Conv<float>>(in, RotationOrders::parse("1x1+2x0+1x3"), gen, so2));
  nn::GatedConvOptions gated;
  gated.use_lengths = true;
  gated.radial = basis();
  layers.push_back(std::make_unique<nn::InvariantGatedConv<float>>(
      in, RotationOrders::parse("3x1+1x0+1x2"), gen, gated));
  layers.push_back(std::make_unique<nn::PairAttentionConv<float>>(
      in, RotationOrders::parse("1x1+1x0+1x2"), 2, gen));
  return layers;
}

}  // namespace

TEST_CASE("the edge-conditioned layers in float are equivariant",
          "[conditioned][layers][equivariance]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3913);
  for (int trial = 0; trial < 6; ++trial) {
    const Graph g = geometric_graph(int64_t(gen.below(40)), gen);
    for (const auto& layer : float_layers(gen.next_u64())) {
      const auto x = Tensor<cfloat>::randn({g.num_nodes(), layer->in_channels()}, gen);
      const auto* mp = dynamic_cast<const nn::MessagePassing<float, cfloat>*>(layer.get());
      REQUIRE(mp);
      nn::EquivarianceOptions options;
      options.seed = gen.next_u64();
      INFO("trial " << trial << ", " << g.num_edges() << " edges");
      CHECK(nn::assert_equivariant(*layer, x, g, mp->in_orders(), mp->out_orders(), options)
                .max_error() <= 1e-4);
    }
  }
}

TEST_CASE("the edge-conditioned layers give the same bits at 1 and 2 threads",
          "[conditioned][layers][threads][determinism]") {
  testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 3914);
  // Large enough for several blocks of every pass.
  const Graph g = geometric_graph(3000, gen);
  const uint64_t seed = gen.next_u64();
  const auto x = Tensor<cfloat>::randn({g.num_nodes(), 6}, gen);
  std::vector<std::vector<Tensor<cfloat>>> outputs;
  std::vector<std::vector<Tensor<float>>> weight_grads;
  for (int threads : {1, 2}) {
    core::set_num_threads(threads);
    auto& out = outputs.emplace_back();
    auto& grads = weight_grads.emplace_back();
    for (const auto& layer : float_layers(seed)) {
      Variable<cfloat> xv(x, true);
      auto y = layer->forward(xv, g);
      core::real(core::sum(y * core::conj(y))).backward();
      out.push_back(y.value());
      out.push_back(xv.grad());
      for (const auto& p : layer->named_parameters()) {
        if (const auto* v = std::get_if<Variable<float>>(&p.parameter)) grads.push_back(v->grad());
        if (const auto* v = std::get_if<Variable<cfloat>>(&p.parameter)) out.push_back(v->grad());
      }
    }
  }
  REQUIRE(outputs[0].size() == outputs[1].size());
  for (size_t k = 0; k < outputs[0].size(); ++k)
    CHECK(testing::differing_elements(outputs[0][k], outputs[1][k]) == 0);
  REQUIRE(weight_grads[0].size() == weight_grads[1].size());
  REQUIRE(!weight_grads[0].empty());
  for (size_t k = 0; k < weight_grads[0].size(); ++k)
    CHECK(testing::differing_elements(weight_grads[0][k], weight_grads[1][k]) == 0);
}
