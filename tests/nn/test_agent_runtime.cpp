// Distributed evaluation: N agents that each know only their own features, incoming rotations
// and neighbours' messages reproduce the batched InvariantGNN to 1e-12.
#include "cvgnn/core/ops.h"
#include "cvgnn/nn/agent_runtime.h"
#include "nn_test_support.h"
#include "test_support.h"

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
    REQUIRE(cvgnn::testing::relative_error(distributed, batched) <= 1e-12);
  }
}

TEST_CASE("an agent refuses messages it cannot use", "[agents][errors]") {
  Generator gen(502);
  nn::InvariantGNN<double> model(8, 2, gen);
  using Agent = nn::InvariantAgent<double>;
  Agent agent(model, 0, std::vector<cdouble>(3), {{1, cdouble(1, 0)}});
  CHECK_THROWS_WITH(agent.receive(2, std::vector<cdouble>(3)),
                    Catch::Contains("not an incoming neighbour"));
  CHECK_THROWS_WITH(agent.receive(1, std::vector<cdouble>(4)), Catch::Contains("length 4"));
  CHECK_THROWS_WITH(agent.advance(), Catch::Contains("no message from 1"));
  CHECK_THROWS_WITH(agent.output(), Catch::Contains("0 of 2 layers"));
  CHECK_THROWS_WITH(Agent(model, 3, std::vector<cdouble>(2), {}), Catch::Contains("2 features"));
}
