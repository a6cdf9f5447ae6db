// Under a NoGradGuard, InvariantGNN and BaselineGNN run each layer's product with the row-local
// stages after it as one core::RowChain (GraphLayer::fuse). That inference path must give the bits
// of the op-by-op forward that training records, on random graphs (empty, one node, isolated
// nodes, multi-edges, and graphs large enough for a narrowing layer to transform first), for
// 1 to 4 layers, float and double, at 1 and 2 threads. And the activation's row map must be the
// activation.

#include <optional>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/models/paper_models.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {

template <class R>
void check_invariant_inference(Generator& gen, int& transformed_first) {
  using C = std::complex<R>;
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t layers = 1 + int64_t(gen.below(4)), width = int64_t(1) << (1 + gen.below(5));
    nn::InvariantGNN<R> model(width, layers, gen);
    for (auto& act : model.activations) {
      act->bias.mutable_value() = Tensor<R>::uniform({width}, gen, -1.5, 1.5);
      act->phase.mutable_value() = Tensor<R>::uniform({width}, gen, -3.1, 3.1);
    }
    const graph::Graph g = testing::inference_case_graph(gen, trial);
    for (const auto& conv : model.convs) transformed_first += conv->transforms_first(g);
    const Variable<C> x(testing::random_features<R>(g.num_nodes(), 3, gen));
    INFO("layers " << layers << ", width " << width << ", nodes " << g.num_nodes() << ", edges "
                   << g.num_edges());
    const Tensor<C> recorded = model.forward(x, g).value();  // grad mode: op by op
    for (int threads : {1, 2}) {
      ScopedThreadCount use(threads);
      NoGradGuard inference;
      CHECK(testing::differing_elements(model.forward(x, g).value(), recorded) == 0);
    }
  }
}

template <class R>
void check_baseline_inference(Generator& gen, int& transformed_first) {
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t layers = 1 + int64_t(gen.below(4)), width = int64_t(1) << (1 + gen.below(5));
    nn::BaselineGNN<R> model(width, layers, gen);
    const graph::Graph g = testing::inference_case_graph(gen, trial);
    for (const auto& conv : model.convs) transformed_first += conv->transforms_first(g);
    const Variable<R> x(Tensor<R>::randn({g.num_nodes(), 6}, gen));
    INFO("layers " << layers << ", width " << width << ", nodes " << g.num_nodes() << ", edges "
                   << g.num_edges());
    const Tensor<R> recorded = model.forward(x, g).value();
    for (int threads : {1, 2}) {
      ScopedThreadCount use(threads);
      NoGradGuard inference;
      CHECK(testing::differing_elements(model.forward(x, g).value(), recorded) == 0);
    }
  }
}

}  // namespace

TEST_CASE("a model's inference forward has the bits of its recorded forward", "[inference]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5201);
  int transformed_first = 0;
  check_invariant_inference<float>(gen, transformed_first);
  check_invariant_inference<double>(gen, transformed_first);
  check_baseline_inference<float>(gen, transformed_first);
  check_baseline_inference<double>(gen, transformed_first);
  // Both forms of a layer were chained: narrowing layers that transform first, and the others.
  CHECK(transformed_first >= 10);
}

TEST_CASE("the activation's row map is the activation", "[inference]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5202);
  for (int trial = 0; trial < 50; ++trial) {
    const int64_t channels = 1 + int64_t(gen.below(40)), rows = int64_t(gen.below(200));
    nn::PhaseAmplitudeTanh<float> act(channels);
    act.bias.mutable_value() = Tensor<float>::uniform({channels}, gen, -1.5, 1.5);
    act.phase.mutable_value() = Tensor<float>::uniform({channels}, gen, -3.1, 3.1);
    auto x = Tensor<cfloat>::randn({rows, channels}, gen);
    if (rows > 0) x[0] = 0;  // sigma(0) = 0
    const Tensor<cfloat> reference = act.forward(Variable<cfloat>(x)).value();
    auto mapped = Tensor<cfloat>::uninitialized({rows, channels});
    act.row_map()(x.data(), mapped.data(), rows);
    INFO("channels " << channels << ", rows " << rows);
    CHECK(testing::differing_elements(mapped, reference) == 0);
  }
  CHECK_THROWS_WITH(nn::phase_amplitude_tanh_map(Variable<float>(Tensor<float>::zeros({3})),
                                                 Variable<float>(Tensor<float>::zeros({4}))),
                    Catch::Matchers::Contains("bias and phase must be [C]"));
}

TEST_CASE("inference names a wrong input as the recorded forward does", "[inference][errors]") {
  Generator gen(3);
  nn::InvariantGNN<float> invariant(8, 2, gen);
  nn::BaselineGNN<float> baseline(8, 2, gen);
  const graph::Graph g = graph::random_graph(10, gen);
  using Catch::Matchers::Contains;
  for (const bool recorded : {true, false}) {
    INFO((recorded ? "recorded forward" : "inference"));
    std::optional<NoGradGuard> inference;
    if (!recorded) inference.emplace();
    CHECK_THROWS_WITH(invariant.forward(Variable<cfloat>(Tensor<cfloat>::zeros({10, 2})), g),
                      Contains("ComplexSAGEConv: expects input [N, 3], got [10, 2]"));
    CHECK_THROWS_WITH(invariant.forward(Variable<cfloat>(Tensor<cfloat>::zeros({9, 3})), g),
                      Contains("input has 9 rows but the graph has 10 nodes"));
    CHECK_THROWS_WITH(baseline.forward(Variable<float>(Tensor<float>::zeros({10, 5})), g),
                      Contains("SAGEConv: expects input [10, 6] for this graph, got [10, 5]"));
    CHECK_THROWS_WITH(baseline.forward(Variable<float>(Tensor<float>::zeros({9, 6})), g),
                      Contains("SAGEConv: expects input [10, 6] for this graph, got [9, 6]"));
  }
}
