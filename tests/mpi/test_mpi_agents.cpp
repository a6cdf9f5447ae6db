// The per-agent runtime over K ranks: on random graphs (isolated nodes, ranks without agents,
// multi-edges and self loops) the outputs equal nn::run_agents and the batched forward bit for
// bit, for invariant and baseline models in double and float (the products are row-invariant,
// core/row_invariant_product.h, so one agent's rows round as they do inside the batch).
#include <algorithm>
#include <cmath>

#include "cvgnn/core/ops.h"
#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/sim/distributed/distributed_agents.h"
#include "support/mpi_support.h"

using namespace cvgnn;

namespace {

graph::Graph random_graph(int64_t n, core::Generator& gen) {
  graph::EdgeList edges;
  const int64_t e = n == 0 ? 0 : static_cast<int64_t>(gen.below(static_cast<uint64_t>(3 * n)));
  for (int64_t k = 0; k < e; ++k) {
    edges.src.push_back(static_cast<int64_t>(gen.below(static_cast<uint64_t>(n))));
    // Every third node receives nothing (isolated or only a sender).
    int64_t i = static_cast<int64_t>(gen.below(static_cast<uint64_t>(n)));
    if (i % 3 == 2) i = (i + 1) % n;
    edges.dst.push_back(i);
  }
  std::vector<double> theta(n);
  for (double& t : theta) t = gen.uniform(-3.0, 3.0);
  return graph::Graph::from_orientations(n, std::move(edges), theta);
}

template <class R, class T>
double check(const nn::GraphModel<R>& model, int64_t n, int64_t in, core::Generator& gen,
             const sim::MpiContext& world) {
  const graph::Graph g = random_graph(n, gen);
  core::Tensor<T> x(core::Shape{n, in});
  for (int64_t k = 0; k < x.numel(); ++k) {
    if constexpr (core::is_complex_v<T>)
      x[k] = T(static_cast<R>(gen.normal()), static_cast<R>(gen.normal()));
    else
      x[k] = static_cast<T>(gen.normal());
  }
  sim::AgentTrafficStats stats;
  const core::Tensor<T> over_ranks = sim::run_agents_over_ranks<R, T>(model, x, g, world, &stats);
  const core::Tensor<T> local = nn::run_agents<R, T>(model, x, g);
  core::NoGradGuard no_grad;
  const core::Tensor<T> batched = model.forward(core::Variable<T>(x), g).value();
  MPI_CHECK(over_ranks.shape() == local.shape());
  MPI_CHECK(over_ranks.shape() == batched.shape());
  double worst = 0;
  for (int64_t k = 0; k < std::min(over_ranks.numel(), local.numel()); ++k) {
    MPI_CHECK(over_ranks[k] == local[k]);
    worst = std::max(worst, static_cast<double>(std::abs(over_ranks[k] - batched[k])));
  }
  MPI_CHECK(stats.rounds == 2);
  return worst;
}

}  // namespace

int main() {
  return cvgnn::testing::run("test_mpi_agents", [] {
    const sim::MpiContext& world = sim::MpiContext::world();
    core::Generator gen(77);  // the same draws on every rank: the same graphs and inputs
    const nn::InvariantGNN<double> invariant(6, 2, gen);
    const nn::BaselineGNN<double> baseline(6, 2, gen);
    const nn::InvariantGNN<float> invariant_f(6, 2, gen);
    for (int64_t n : {1, 2, 3, 7, 20, 45}) {
      MPI_CHECK((check<double, core::cdouble>(invariant, n, 3, gen, world)) == 0.0);
      MPI_CHECK((check<double, double>(baseline, n, 6, gen, world)) == 0.0);
      MPI_CHECK((check<float, core::cfloat>(invariant_f, n, 3, gen, world)) == 0.0);
    }
  });
}
