// docs/nn.md's worked example: build a frame-invariant GNN from cvgnn's parts, train it on a toy
// task, and check that its outputs rotate with the frames.
//
// Toy task: every node should output the mean of its neighbours' first feature, expressed in its
// own frame (a_i = mean_{j->i} rot_ij x_j0). That target is itself frame-equivariant, so an
// invariant model can learn it from any frames.
#include <cmath>
#include <cstdio>
#include <numbers>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/graph_batch.h"
#include "cvgnn/graph/radius_graph.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/nn/nn.h"

using namespace cvgnn;
using namespace cvgnn::core;

// A random geometric graph: 40 points in a 4 x 4 square, edges closer than 1, random frames.
graph::Graph random_swarm_graph(Generator& gen) {
  const int64_t n = 40;
  auto positions = Tensor<double>::uniform({n, 2}, gen, 0.0, 4.0);
  std::vector<double> theta(n);
  for (auto& t : theta) t = gen.uniform(0, 2 * std::numbers::pi);
  return graph::Graph::from_orientations(n, graph::radius_graph(positions, 1.0), theta);
}

int main() {
  Generator gen(7);
  nn::InvariantGNN<double> model(/*width=*/8, /*layers=*/2, gen);
  nn::Adam<double> adam(model.parameters(), {/*learning_rate=*/0.01});

  // Training data: 16 graphs collated into one disjoint graph, features N(0, 1).
  std::vector<graph::Graph> graphs;
  for (int b = 0; b < 16; ++b) graphs.push_back(random_swarm_graph(gen));
  const graph::GraphBatch batch(graphs);
  const graph::Graph& g = batch.graph();
  const Variable<cdouble> x(Tensor<cdouble>::randn({g.num_nodes(), 3}, gen));
  // The target uses feature 0 only: x[:, 0] as an [N, 1] column.
  Tensor<cdouble> first(Shape{g.num_nodes(), 1});
  for (int64_t i = 0; i < g.num_nodes(); ++i) first[i] = x.value().at({i, 0});
  const Variable<cdouble> target = graph::rotated_mean(Variable<cdouble>(first), g);

  double first_loss = 0, loss_value = 0;
  for (int step = 0; step < 300; ++step) {
    adam.zero_grad();
    auto loss = nn::mean_squared_modulus(model.forward(x, g), target);
    loss.backward();
    adam.step();
    loss_value = loss.value().item();
    if (step == 0) first_loss = loss_value;
    if (step % 100 == 0) std::printf("step %3d  loss %.4f\n", step, loss_value);
  }
  std::printf("loss %.4f -> %.4f\n", first_loss, loss_value);

  // Invariance: rotate every frame by a random delta_i; the outputs must rotate by exp(-i delta_i).
  const auto delta = graph::random_perturbation(g.num_nodes(), gen);
  NoGradGuard inference;
  const auto y = model.forward(x, g).value();
  const auto y_rotated =
      model
          .forward(Variable<cdouble>(graph::perturb_node_features(x.value(), delta)),
                   graph::perturb_graph(g, delta))
          .value();
  const auto expected = graph::perturb_node_features(y, delta);
  double err = 0;
  for (int64_t i = 0; i < y.numel(); ++i) err = std::max(err, std::abs(y_rotated[i] - expected[i]));
  std::printf("max |Theta(delta |> G) - exp(-i delta) Theta(G)| = %.2e\n", err);
  return (loss_value < 0.5 * first_loss && err < 1e-10) ? 0 : 1;
}
