// A new equivariant layer and model from outside the library (docs/extending.md).
//
// The task: every node must output the message of its neighbour with the largest modulus,
// brought into its own frame: y_i = rot_ij* x_j* with j* = argmax_{j -> i} |x_j|. Mean or sum
// aggregation cannot pick one neighbour; attention whose scores see the (invariant) moduli can.
//
// 1. The aggregation and the layer: a softmax over the incoming edges with a learnable
//    temperature, written as a user Aggregator (a Module, so its parameter is the layer's);
//    MessagePassing with it; the message is the lazy rotated source rot_ij x_j (fused kernel),
//    the score |x_j| (order 0, so invariant).
// 2. The model: a GraphModel holding the layer, with a ModelSpec so model files can rebuild it,
//    registered under a name so load_model finds it.
// 3. Checks: assert_equivariant (frames and permutations), gradcheck of the parameters.
// 4. Training with Adam until the loss is below a stated bound; save, load_model, per-agent run.
#include <cvgnn/core/core.h>
#include <cvgnn/graph/attention.h>
#include <cvgnn/graph/frames.h>
#include <cvgnn/graph/rotated_aggregation.h>
#include <cvgnn/nn/nn.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>

using namespace cvgnn;
using core::Variable;
using graph::RotationOrders;

// ---- 1. the aggregation and the layer ----------------------------------------------------------
// a_i = sum_{e -> i} softmax_{e -> i}(s / tau)_e m_e with tau = exp(log_temperature) (kept
// positive): the smaller tau, the more sharply attention picks the largest score.
template <class R>
class TemperedSoftmax : public nn::Aggregator<R> {
 public:
  using C = std::complex<R>;
  TemperedSoftmax() {
    log_temperature = this->register_parameter("log_temperature", core::Tensor<R>::zeros({1}));
  }
  std::string name() const override { return "tempered_softmax"; }
  core::Variable<R> log_temperature;

 protected:
  Variable<C> forward(const nn::Message<C>& m, const graph::Graph& g) const override {
    // The message's logits [E, H], whatever form they were given in, over the temperature.
    const Variable<R> alpha =
        graph::edge_softmax(m.edge_scores(g) * core::exp(-log_temperature), g);
    return m.reduce(g, graph::Reduction::kSum, alpha);  // fused for rotated_x_j: no [E, C] tensor
  }
};

template <class R>
class ModulusAttention : public nn::MessagePassing<R> {
 public:
  using C = std::complex<R>;
  explicit ModulusAttention(int64_t channels)
      : nn::MessagePassing<R>(std::make_unique<TemperedSoftmax<R>>(),
                              RotationOrders::uniform(channels, 1),
                              RotationOrders::uniform(channels, 1)) {}
  // The learned temperature (the layer's parameter "aggregation.log_temperature").
  R temperature() const {
    const auto& softmax = static_cast<const TemperedSoftmax<R>&>(this->aggregator());
    return std::exp(softmax.log_temperature.value()[0]);
  }

 protected:
  nn::Message<C> message(const nn::EdgeInputs<C>& edges) const override {
    // score_e = |x_j| (summed over channels): order 0. Per node first, then gathered.
    const Variable<R> modulus = core::sum(core::abs(edges.x()), 1, /*keepdim=*/true);  // [N, 1]
    return edges.rotated_x_j().scored(edges.gather_source(modulus));
  }
};

// ---- 2. the model
// --------------------------------------------------------------------------------
template <class R>
class PickLargest : public nn::GraphModel<R> {
 public:
  using C = std::complex<R>;
  explicit PickLargest(const nn::ModelSpec& spec) : spec_(spec), attention(spec.in) {
    if (spec.in != spec.out) throw core::Error("PickLargest: in and out must be equal");
    this->register_module("attention", attention);
  }
  nn::ModelSpec spec() const override { return spec_; }
  bool complex_features() const override { return true; }
  std::vector<const nn::GraphLayer<R, C>*> complex_stages() const override { return {&attention}; }

 private:
  nn::ModelSpec spec_;

 public:
  ModulusAttention<R> attention;
};

// The toy task's target, computed directly.
core::Tensor<core::cdouble> largest_neighbour(const core::Tensor<core::cdouble>& x,
                                              const graph::Graph& g) {
  core::Tensor<core::cdouble> y(core::Shape{g.num_nodes(), 1});
  std::vector<double> best(g.num_nodes(), -1);
  for (int64_t e = 0; e < g.num_edges(); ++e) {
    const int64_t j = g.src()[e], i = g.dst()[e];
    if (std::abs(x[j]) > best[i]) {
      best[i] = std::abs(x[j]);
      y[i] = g.rotations()[e] * x[j];
    }
  }
  return y;
}

int fail(const char* what, double value) {
  std::printf("FAILED: %s (%g)\n", what, value);
  return 1;
}

int main() {
  nn::register_architecture<PickLargest>("pick_largest");
  nn::ModelSpec spec;
  spec.arch = "pick_largest";
  spec.in = spec.out = 1;
  PickLargest<double> model(spec);
  core::Generator gen(2026);
  // Random graphs (isolated nodes, self loops) without repeated edges: a repeated edge j -> i
  // carries its own random rotation, and "the" neighbour's message would be ambiguous.
  graph::RandomGraphOptions options;
  options.repeat_fraction = 0;

  // ---- 3. equivariance and gradients ----
  graph::Graph probe = graph::random_graph(30, gen, options);
  const auto x_probe = core::Tensor<core::cdouble>::randn({30, 1}, gen);
  const auto report =
      nn::assert_equivariant(model.attention, x_probe, probe, RotationOrders::uniform(1, 1),
                             RotationOrders::uniform(1, 1));
  std::printf("equivariance: frame error %.2e, permutation error %.2e\n", report.frame_error,
              report.permutation_error);
  const auto target_probe = largest_neighbour(x_probe, probe);
  const auto check = nn::gradcheck_parameters(model, [&] {
    return nn::mean_squared_modulus(model.forward(Variable<core::cdouble>(x_probe), probe),
                                    Variable<core::cdouble>(target_probe));
  });
  if (!check.ok) return fail("gradcheck of the parameters", check.max_abs_error);

  // ---- 4. training ----
  nn::Adam<double> adam(model.parameters(), {.learning_rate = 0.3});
  double loss = 0;
  for (int step = 0; step < 600; ++step) {
    const graph::Graph g = graph::random_graph(40, gen, options);
    const auto x = core::Tensor<core::cdouble>::randn({40, 1}, gen);
    adam.zero_grad();
    Variable<double> l = nn::mean_squared_modulus(model.forward(Variable<core::cdouble>(x), g),
                                                  Variable<core::cdouble>(largest_neighbour(x, g)));
    l.backward();
    adam.step();
    loss = 0.9 * loss + 0.1 * l.value()[0];
  }
  // What the mean over neighbours (the paper's aggregation) reaches on the same task: it cannot
  // pick one neighbour. Attention must do several times better.
  double mean_loss = 0;
  for (int k = 0; k < 20; ++k) {
    const graph::Graph g = graph::random_graph(40, gen, options);
    const auto x = core::Tensor<core::cdouble>::randn({40, 1}, gen);
    const auto mean = graph::rotated_mean(Variable<core::cdouble>(x), g);
    mean_loss += nn::mean_squared_modulus(mean, Variable<core::cdouble>(largest_neighbour(x, g)))
                     .value()[0] /
                 20;
  }
  const double bound = 0.15;
  std::printf(
      "training: smoothed loss %.4f (bound %.2f; mean aggregation %.4f), temperature %.3g\n", loss,
      bound, mean_loss, model.attention.temperature());
  if (!(loss < bound)) return fail("the loss did not fall below the bound", loss);
  if (!(loss < mean_loss / 4)) return fail("attention is not far better than the mean", loss);

  // ---- save, reload through the registry, run one agent at a time ----
  const char* path = "pick_largest.json";
  nn::save_model(model, path, {{"task", std::string("largest neighbour")}});
  auto loaded = nn::load_model<double>(path);
  core::NoGradGuard inference;
  const auto y = model.forward(Variable<core::cdouble>(x_probe), probe).value();
  const double reload_error =
      nn::relative_error(loaded->forward(Variable<core::cdouble>(x_probe), probe).value(), y);
  const double agent_error = nn::relative_error(nn::run_agents(*loaded, x_probe, probe), y);
  std::printf("reloaded: error %.2e; per-agent: error %.2e\n", reload_error, agent_error);
  if (!(reload_error == 0)) return fail("the reloaded model differs", reload_error);
  if (!(agent_error <= 1e-12)) return fail("the per-agent run differs", agent_error);
  std::remove(path);
  std::printf("ok\n");
  return 0;
}
