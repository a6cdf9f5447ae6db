// docs/extending.md's GAT of your own (outside_gat.h), checked as a user would: equivariant,
// its gradients right, and, given the shipped ComplexGATConv's parameters, the same layer.
#include "outside_gat.h"

#include <cvgnn/graph/frames.h>

#include <cstdio>

using namespace cvgnn;
using core::cdouble;
using core::Variable;
using graph::RotationOrders;

int fail(const char* what, double value) {
  std::printf("FAILED: %s (%g)\n", what, value);
  return 1;
}

int main() {
  core::Generator gen(7);
  const int64_t heads = 4, per_head = 2, in = 3;
  OutsideGATConv<double> outside(RotationOrders::uniform(in, 1),
                                 RotationOrders::uniform(per_head, 1), heads, gen);
  nn::GATOptions options;
  options.heads = heads;
  options.self_loops = false;
  options.bias = false;
  nn::ComplexGATConv<double> shipped(RotationOrders::uniform(in, 1),
                                     RotationOrders::uniform(per_head, 1), gen, options);

  // The shipped layer's parameters in the outside layer's form.
  outside.linear.weight.mutable_value() = shipped.linear.weight.value();
  auto& a = outside.attention.mutable_value();
  for (int64_t c = 0; c < heads * per_head; ++c) {
    a[c * 2 * heads + c / per_head] = shipped.attention_source.value()[c];
    a[c * 2 * heads + heads + c / per_head] = shipped.attention_target.value()[c];
  }

  const graph::Graph g = graph::random_graph(60, gen);  // isolated nodes, self loops included
  const auto x = core::Tensor<cdouble>::randn({60, in}, gen);
  const double difference = nn::relative_error(outside.forward(Variable<cdouble>(x), g).value(),
                                               shipped.forward(Variable<cdouble>(x), g).value());
  std::printf("outside GAT vs ComplexGATConv: relative difference %.2e\n", difference);
  if (!(difference < 1e-12)) return fail("the outside GAT differs from ComplexGATConv", difference);

  const auto report =
      nn::assert_equivariant(outside, x, g, RotationOrders::uniform(in, 1), outside.out_orders());
  std::printf("equivariance: frame error %.2e, permutation error %.2e\n", report.frame_error,
              report.permutation_error);
  const auto target = core::Tensor<cdouble>::randn({60, heads * per_head}, gen);
  const auto check = nn::gradcheck_parameters(outside, [&] {
    return nn::mean_squared_modulus(outside.forward(Variable<cdouble>(x), g),
                                    Variable<cdouble>(target));
  });
  if (!check.ok) return fail("gradcheck of the parameters", check.max_abs_error);
  std::printf("ok\n");
  return 0;
}
