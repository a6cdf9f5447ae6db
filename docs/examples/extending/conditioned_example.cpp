// docs/extending.md's edge-conditioned layers of your own (outside_conditioned.h), checked as a
// user would: each equivariant to frames and permutations on a graph with relative positions,
// and its parameter gradients right.
#include "outside_conditioned.h"

#include <cvgnn/graph/frames.h>

#include <cstdio>
#include <vector>

using namespace cvgnn;
using core::cdouble;
using core::Variable;
using graph::RotationOrders;

int fail(const char* what, double value) {
  std::printf("FAILED: %s (%g)\n", what, value);
  return 1;
}

// Nodes at random positions and frames, edges closer than 1.2, and r_ij, the relative position
// in the receiver's frame, as edge attribute 0 (order 1).
graph::Graph geometric_graph(int64_t n, core::Generator& gen) {
  std::vector<cdouble> p(n);
  std::vector<double> theta(n);
  core::Tensor<double> positions({n, 2});
  for (int64_t i = 0; i < n; ++i) {
    p[i] = {gen.uniform(-2, 2), gen.uniform(-2, 2)};
    positions[2 * i] = p[i].real();
    positions[2 * i + 1] = p[i].imag();
    theta[i] = gen.uniform(-3.1, 3.1);
  }
  const graph::Graph g =
      graph::Graph::from_orientations(n, graph::radius_graph(positions, 1.2), theta);
  core::Tensor<cdouble> r({g.num_edges(), 1});
  for (int64_t e = 0; e < g.num_edges(); ++e) {
    const int64_t i = g.dst()[e], j = g.src()[e];
    r[e] = (p[j] - p[i]) * std::polar(1.0, -theta[i]);
  }
  return g.with_edge_attributes(r, RotationOrders::parse("1x1"));
}

template <class Layer>
int check(const char* name, const Layer& layer, const graph::Graph& g, core::Generator& gen) {
  const RotationOrders in = layer.in_orders(), out = layer.out_orders();
  const auto x = core::Tensor<cdouble>::randn({g.num_nodes(), in.dim()}, gen);
  const auto report = nn::assert_equivariant(layer, x, g, in, out);  // throws if not
  std::printf("%s: frame error %.2e, permutation error %.2e\n", name, report.frame_error,
              report.permutation_error);
  const auto target = core::Tensor<cdouble>::randn({g.num_nodes(), out.dim()}, gen);
  const auto grads = nn::gradcheck_parameters(layer, [&] {
    return nn::mean_squared_modulus(layer.forward(Variable<cdouble>(x), g),
                                    Variable<cdouble>(target));
  });
  if (!grads.ok) return fail("gradcheck of the parameters", grads.max_abs_error);
  return 0;
}

int main() {
  core::Generator gen(11);
  const graph::Graph g = geometric_graph(40, gen);
  const RotationOrders vectors = RotationOrders::uniform(4, 1);
  OutsideScoredGAT<double> scored(vectors, RotationOrders::uniform(2, 1), 2, gen);
  OutsidePairScoreGAT<double> pairs(vectors, RotationOrders::uniform(2, 1), 2, gen);
  OutsideEdgeTensorProduct<double> product(2, gen);
  int failures = check("scored GAT", scored, g, gen) + check("pair-score GAT", pairs, g, gen) +
                 check("edge tensor product", product, g, gen);
  if (failures) return 1;
  std::printf("ok\n");
  return 0;
}
