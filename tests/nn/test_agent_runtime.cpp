// Distributed evaluation: N agents that each know only their own features, incoming rotations
// and neighbours' messages reproduce the batched InvariantGNN to 1e-12.
#include "cvgnn/core/ops.h"
#include "cvgnn/nn/agents/agent_runtime.h"
#include "cvgnn/nn/layers/complex_gat_conv.h"
#include "cvgnn/nn/layers/complex_gcn_conv.h"
#include "cvgnn/nn/framework/equivariance.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "cvgnn/nn/framework/sequential.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

TEST_CASE("agents exchanging messages reproduce the batched model", "[agents]") {
  CVGNN_PROPERTY_GENERATOR(gen, 501);
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t layers = 2 + gen.below(3), width = int64_t(8) << gen.below(3);
    nn::InvariantGNN<double> model(width, layers, gen);
    for (auto& act : model.activations) {
      act->bias.mutable_value() = Tensor<double>::uniform({width}, gen, -1, 1);
      act->phase.mutable_value() = Tensor<double>::uniform({width}, gen, -3, 3);
    }
    auto g = graph::random_graph(cvgnn::testing::random_graph_size(gen, 50), gen);
    auto x = Tensor<cdouble>::randn({g.num_nodes(), 3}, gen);
    NoGradGuard inference;
    auto batched = model.forward(Variable<cdouble>(x), g).value();
    auto distributed = nn::run_agents(model, x, g);
    INFO("trial " << trial << ": " << g.num_nodes() << " nodes, " << g.num_edges() << " edges");
    REQUIRE(distributed.shape() == batched.shape());
    REQUIRE(nn::relative_error(distributed, batched) <= 1e-12);
  }
}

TEST_CASE("an agent refuses messages it cannot use", "[agents][errors]") {
  Generator gen(502);
  nn::InvariantGNN<double> model(8, 2, gen);
  using Agent = nn::InvariantAgent<double>;
  Agent agent(model, 0, std::vector<cdouble>(3), {{1, cdouble(1, 0), std::nullopt, {}}});
  CHECK_THROWS_WITH(agent.receive(2, std::vector<cdouble>(3)),
                    Catch::Contains("not an incoming neighbour"));
  CHECK_THROWS_WITH(agent.receive(1, std::vector<cdouble>(4)), Catch::Contains("length 4"));
  CHECK_THROWS_WITH(agent.advance(), Catch::Contains("no message from 1"));
  CHECK_THROWS_WITH(agent.output(), Catch::Contains("0 of 2 rounds"));
  CHECK_THROWS_WITH(Agent(model, 3, std::vector<cdouble>(2), {}), Catch::Contains("2 features"));
}

namespace {

using graph::RotationOrders;

// A user layer that reads edge attributes: m_ij = [rot_ij x_j a0_ij , a1_ij |x_i|], with a0 of
// order 0 and a1 of order 1 (in i's frame), so both message channels have order 1.
class EdgeAttrConv : public nn::MessagePassing<double> {
 public:
  EdgeAttrConv()
      : nn::MessagePassing<double>(nn::Aggregation::kMean, RotationOrders::uniform(1, 1),
                                   RotationOrders::uniform(2, 1)) {}

 protected:
  nn::Message<cdouble> message(const nn::EdgeInputs<cdouble>& e) const override {
    const auto a = e.edge_attributes();
    const auto first = e.x_j_rotated() * slice_columns(a, 0, 1);
    const auto second = slice_columns(a, 1, 2) * to_complex(abs(e.x_i()));
    return nn::Message<cdouble>::edges(concat<cdouble>({first, second}, 1),
                                       RotationOrders::uniform(2, 1));
  }
};

// A user model: GCN -> gate -> GAT -> edge-attribute layer -> SAGE, as one Sequential.
class UserModel : public nn::GraphModel<double> {
 public:
  explicit UserModel(Generator& gen) {
    nn::GATOptions heads;
    heads.heads = 2;
    layers.emplace_back<nn::ComplexGCNConv<double>>(RotationOrders::uniform(3, 1),
                                                    RotationOrders::uniform(4, 1), gen);
    layers.emplace_back<nn::NormGate<double>>(RotationOrders::uniform(4, 1));
    layers.emplace_back<nn::ComplexGATConv<double>>(RotationOrders::uniform(4, 1),
                                                    RotationOrders::uniform(1, 1), gen, heads);
    layers.emplace_back<nn::PhaseAmplitudeTanh<double>>(2);
    layers.emplace_back<nn::ComplexSAGEConv<double>>(2, 1, gen);
    layers.emplace_back<EdgeAttrConv>();
    this->register_module("layers", layers);
  }
  using nn::GraphModel<double>::forward;
  Variable<cdouble> forward(const Variable<cdouble>& x, const graph::Graph& g) const override {
    return layers.forward(x, g);
  }
  nn::ModelSpec spec() const override { return {"user", 3, 0, 0, 2, {}}; }
  bool complex_features() const override { return true; }
  std::vector<const nn::GraphLayer<double, cdouble>*> complex_stages() const override {
    return layers.stages();
  }
  nn::Sequential<double, cdouble> layers;
};

}  // namespace

TEST_CASE("agents run any chain of message-passing layers like the batched model",
          "[agents][toolkit]") {
  CVGNN_PROPERTY_GENERATOR(gen, 503);
  for (int trial = 0; trial < 40; ++trial) {
    UserModel model(gen);
    auto g = graph::random_graph(cvgnn::testing::random_graph_size(gen, 40), gen);
    auto attr = Tensor<cdouble>::randn({g.num_edges(), 2}, gen);
    for (int64_t e = 0; e < g.num_edges(); ++e) attr[2 * e] = attr[2 * e].real();  // a0 real
    g = g.with_edge_attributes(attr, RotationOrders::parse("1x0+1x1"));
    auto x = Tensor<cdouble>::randn({g.num_nodes(), 3}, gen);
    NoGradGuard inference;
    auto batched = model.forward(Variable<cdouble>(x), g).value();
    auto distributed = nn::run_agents(model, x, g);
    INFO("trial " << trial << ": " << g.num_nodes() << " nodes, " << g.num_edges() << " edges");
    REQUIRE(distributed.shape() == batched.shape());
    REQUIRE(nn::relative_error(distributed, batched) <= 1e-12);
  }
}

TEST_CASE("agents run the real baseline like the batched model", "[agents]") {
  CVGNN_PROPERTY_GENERATOR(gen, 504);
  for (int trial = 0; trial < 30; ++trial) {
    nn::BaselineGNN<double> model(8, 2 + gen.below(2), gen);
    auto g = graph::random_graph(cvgnn::testing::random_graph_size(gen, 40), gen);
    auto x = Tensor<double>::randn({g.num_nodes(), 6}, gen);
    NoGradGuard inference;
    auto batched = model.forward(Variable<double>(x), g).value();
    auto distributed = nn::run_agents(model, x, g);
    REQUIRE(nn::relative_error(distributed, batched) <= 1e-12);
  }
}

TEST_CASE("a second message from one sender in a round is an error", "[agents][errors]") {
  Generator gen(505);
  nn::InvariantGNN<double> model(8, 2, gen);
  nn::InvariantAgent<double> agent(model, 0, std::vector<cdouble>(3),
                                   {{1, cdouble(1, 0), std::nullopt, {}}});
  agent.receive_degree(1, 1);
  CHECK_THROWS_WITH(agent.receive_degree(1, 1), Catch::Contains("a second degree from 1"));
  agent.receive(1, std::vector<cdouble>(3));
  CHECK_THROWS_WITH(agent.receive(1, std::vector<cdouble>(3)),
                    Catch::Contains("a second message from 1 in round 0"));
  agent.advance();
  CHECK(agent.rounds_done() == 1);
  CHECK_FALSE(agent.finished());
  CHECK_THROWS_WITH(agent.advance(), Catch::Contains("no message from 1 in round 1"));
  agent.receive(1, std::vector<cdouble>(8));
  agent.advance();
  CHECK(agent.finished());
  CHECK(agent.output().size() == 1);
  // A model that is not a chain of layers cannot run per agent.
  class Opaque : public nn::GraphModel<double> {
   public:
    nn::ModelSpec spec() const override { return {"opaque", 3, 0, 0, 1, {}}; }
    bool complex_features() const override { return true; }
  } opaque;
  CHECK_THROWS_WITH(
      nn::run_agents(opaque, Tensor<cdouble>(Shape{2, 3}), graph::random_graph(2, gen)),
      Catch::Contains("not a chain"));
}
