// Inference fusion is a protocol of GraphLayer (graph_model.h, GraphLayer::fuse): under a
// NoGradGuard any chain of layers, a Sequential of the toolkit's layers, a user's model written
// as in docs/extending.md or the paper's models, runs through it, and must give the bits of its
// op-by-op forward (the one autodiff records), on random graphs (empty, one node, isolated nodes,
// and graphs large enough for a narrowing layer to transform first), at 1 and 2 threads.

#include <memory>
#include <optional>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/framework/sequential.h"
#include "cvgnn/nn/layers/activations.h"
#include "cvgnn/nn/layers/complex_gat_conv.h"
#include "cvgnn/nn/layers/complex_gcn_conv.h"
#include "cvgnn/nn/layers/complex_sage_conv.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "cvgnn/nn/layers/phase_amplitude_tanh.h"
#include "cvgnn/nn/layers/sage_conv.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;
using graph::RotationOrders;

namespace {

// Random activation parameters, so that a map applied twice or skipped would show.
template <class R>
void randomise(nn::PhaseAmplitudeTanh<R>& act, Generator& gen) {
  act.bias.mutable_value() = Tensor<R>::uniform({act.channels()}, gen, -1.5, 1.5);
  act.phase.mutable_value() = Tensor<R>::uniform({act.channels()}, gen, -3.1, 3.1);
}

// A user layer as in docs/extending.md: attention over rotated neighbours, scored by modulus.
// It does not override fuse, so it joins the chain through the default.
template <class R>
class ModulusAttention : public nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  explicit ModulusAttention(int64_t channels)
      : nn::MessagePassing<R>(nn::Aggregation::kSoftmax, RotationOrders::uniform(channels, 1),
                              RotationOrders::uniform(channels, 1)) {
    sharpness = this->register_parameter("sharpness", Tensor<R>::full({1}, R(0.7)));
  }
  Variable<R> sharpness;

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& edges) const override {
    auto modulus = core::sum(core::abs(edges.x()), 1, /*keepdim=*/true);
    return edges.rotated_x_j().scored(edges.gather_source(modulus * sharpness));
  }
};

// A user model as in docs/extending.md: a GraphModel that is a chain of layers (its stages), with
// no forward of its own, so GraphModel's forward runs the stages.
template <class R>
class UserModel : public nn::GraphModel<R> {
 public:
  using C = std::complex<R>;
  UserModel(int64_t width, Generator& gen)
      : first(3, width, gen), act(width), attention(width), last(width, 1, gen) {
    this->register_module("first", first);
    this->register_module("act", act);
    this->register_module("attention", attention);
    this->register_module("last", last);
    randomise(act, gen);
  }
  nn::ModelSpec spec() const override { return nn::ModelSpec("user", 3, 0, 0, 1); }
  bool complex_features() const override { return true; }
  std::vector<const nn::GraphLayer<R, C>*> complex_stages() const override {
    return {&first, &act, &attention, &last};
  }
  nn::ComplexSAGEConv<R> first;
  nn::PhaseAmplitudeTanh<R> act;
  ModulusAttention<R> attention;
  nn::ComplexSAGEConv<R> last;
};

// Every toolkit layer in one Sequential, order-1 features throughout, with a nested Sequential.
template <class R>
std::unique_ptr<nn::Sequential<R, std::complex<R>>> toolkit_chain(int64_t width, Generator& gen) {
  const auto orders = [](int64_t c) { return RotationOrders::uniform(c, 1); };
  auto owned = std::make_unique<nn::Sequential<R, std::complex<R>>>();
  auto& chain = *owned;
  chain.template emplace_back<nn::EquivariantLinear<R>>(orders(3), orders(width), gen);
  chain.template emplace_back<nn::ComplexSAGEConv<R>>(width, width, gen);
  randomise(chain.template emplace_back<nn::PhaseAmplitudeTanh<R>>(width), gen);
  chain.template emplace_back<nn::ComplexGCNConv<R>>(orders(width), orders(width), gen);
  chain.template emplace_back<nn::NormGate<R>>(orders(width));
  auto inner = std::make_unique<nn::Sequential<R, std::complex<R>>>();
  inner->template emplace_back<nn::ComplexSAGEConv<R>>(width, 4, gen);  // narrowing
  randomise(inner->template emplace_back<nn::PhaseAmplitudeTanh<R>>(4), gen);
  chain.push_back(std::move(inner));
  nn::GATOptions gat;
  gat.heads = 2;
  chain.template emplace_back<nn::ComplexGATConv<R>>(orders(4), orders(2), gen, gat);
  chain.template emplace_back<nn::ComplexSAGEConv<R>>(4, 1, gen);
  return owned;
}

// The real chain: SAGEConv with tanh between, and a ReLU, which fuses through the default.
template <class R>
std::unique_ptr<nn::Sequential<R, R>> real_chain(int64_t width, Generator& gen) {
  auto owned = std::make_unique<nn::Sequential<R, R>>();
  auto& chain = *owned;
  chain.template emplace_back<nn::SAGEConv<R>>(6, width, gen);
  chain.template emplace_back<nn::Activation<R>>(nn::ActivationKind::kTanh, width);
  chain.template emplace_back<nn::SAGEConv<R>>(width, width, gen);
  chain.template emplace_back<nn::Activation<R>>(nn::ActivationKind::kReLU, width);
  chain.template emplace_back<nn::SAGEConv<R>>(width, 2, gen);
  return owned;
}

// forward under a NoGradGuard (fused) against forward with autodiff recording (op by op).
template <class T, class Forward>
void check_fused(const Forward& forward, const Variable<T>& x) {
  const Tensor<T> recorded = forward(x).value();
  for (int threads : {1, 2}) {
    ScopedThreadCount use(threads);
    NoGradGuard inference;
    CHECK(testing::differing_elements(forward(x).value(), recorded) == 0);
  }
}

template <class R>
void check_chains(Generator& gen) {
  using C = std::complex<R>;
  for (int trial = 0; trial < 24; ++trial) {
    const int64_t width = int64_t(1) << (1 + gen.below(5));
    const graph::Graph g = testing::inference_case_graph(gen, trial);
    INFO("width " << width << ", nodes " << g.num_nodes() << ", edges " << g.num_edges());
    const auto toolkit = toolkit_chain<R>(width, gen);
    const Variable<C> x(testing::random_features<R>(g.num_nodes(), 3, gen));
    check_fused<C>([&](const Variable<C>& v) { return toolkit->forward(v, g); }, x);
    const UserModel<R> user(width, gen);
    check_fused<C>([&](const Variable<C>& v) { return user.forward(v, g); }, x);
    const auto real = real_chain<R>(width, gen);
    const Variable<R> xr(Tensor<R>::randn({g.num_nodes(), 6}, gen));
    check_fused<R>([&](const Variable<R>& v) { return real->forward(v, g); }, xr);
  }
}

// A layer whose fuse appends a map: counts how often the chain ran it, so the test sees that the
// framework called fuse (and not forward) under a NoGradGuard.
template <class R>
class CountingScale : public nn::GraphLayer<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  explicit CountingScale(int64_t channels) : channels_(channels) {}
  Variable<C> forward(const Variable<C>& x, const graph::Graph& graph) const override {
    this->check_input(x, graph, "CountingScale");
    ++forwards;
    return x * Variable<C>(Tensor<C>::full({1}, C(2)));
  }
  void fuse(core::RowChain<C>& chain, const graph::Graph& graph) const override {
    this->check_input(chain, graph, "CountingScale");
    ++fusions;
    const int64_t c = channels_;
    chain.then_map([c](const C* in, C* out, int64_t rows) {
      for (int64_t i = 0; i < rows * c; ++i) out[i] = in[i] * C(2);
    });
  }
  int64_t in_channels() const override { return channels_; }
  int64_t out_channels() const override { return channels_; }
  bool uses_neighbours() const override { return false; }
  mutable int forwards = 0, fusions = 0;

 private:
  int64_t channels_;
};

}  // namespace

TEST_CASE(
    "a Sequential of toolkit layers and a user model infer fused with the bits of their "
    "recorded forward",
    "[inference][fusion]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5301);
  check_chains<float>(gen);
  check_chains<double>(gen);
}

TEST_CASE("the framework fuses through GraphLayer::fuse, a user layer's own included",
          "[inference][fusion]") {
  Generator gen(7);
  nn::Sequential<double, cdouble> chain;
  chain.emplace_back<nn::ComplexSAGEConv<double>>(3, 4, gen);
  auto& scale = chain.emplace_back<CountingScale<double>>(4);
  chain.emplace_back<nn::ComplexSAGEConv<double>>(4, 2, gen);
  const graph::Graph g = graph::random_graph(30, gen);
  const Variable<cdouble> x(testing::random_features<double>(30, 3, gen));
  const Tensor<cdouble> recorded = chain.forward(x, g).value();
  CHECK(scale.forwards == 1);
  CHECK(scale.fusions == 0);
  NoGradGuard inference;
  CHECK(testing::differing_elements(chain.forward(x, g).value(), recorded) == 0);
  CHECK(scale.forwards == 1);
  CHECK(scale.fusions == 1);
}

TEST_CASE("fused inference names a wrong input as the recorded forward does",
          "[inference][fusion][errors]") {
  Generator gen(3);
  const auto chain = toolkit_chain<float>(8, gen);
  const graph::Graph g = graph::random_graph(10, gen);
  using Catch::Matchers::Contains;
  for (const bool recorded : {true, false}) {
    INFO((recorded ? "recorded forward" : "inference"));
    std::optional<NoGradGuard> inference;
    if (!recorded) inference.emplace();
    CHECK_THROWS_WITH(chain->forward(Variable<cfloat>(Tensor<cfloat>::zeros({9, 3})), g),
                      Contains("input has 9 rows but the graph has 10 nodes"));
    CHECK_THROWS_WITH(chain->forward(Variable<cfloat>(Tensor<cfloat>::zeros({10})), g),
                      Contains("expects input [N, 3]"));
    nn::Sequential<float, cfloat> empty;
    CHECK_THROWS_WITH(empty.forward(Variable<cfloat>(Tensor<cfloat>::zeros({10, 3})), g),
                      Contains("Sequential: no layers"));
  }
}
