#include "cvgnn/nn/agent_runtime.h"

#include <algorithm>
#include <cmath>

namespace cvgnn::nn {

template <class R>
InvariantAgent<R>::InvariantAgent(const InvariantGNN<R>& model, int64_t id, std::vector<C> features,
                                  std::vector<IncomingEdge> incoming)
    : model_(&model), id_(id), incoming_(std::move(incoming)), state_(std::move(features)) {
  if (static_cast<int64_t>(state_.size()) != model.spec().in)
    throw core::Error("InvariantAgent " + std::to_string(id) + ": " +
                      std::to_string(state_.size()) + " features given, the model takes " +
                      std::to_string(model.spec().in));
}

template <class R>
void InvariantAgent<R>::receive(int64_t sender, const std::vector<C>& latent) {
  const bool known = std::any_of(incoming_.begin(), incoming_.end(),
                                 [&](const IncomingEdge& e) { return e.sender == sender; });
  if (!known)
    throw core::Error("InvariantAgent " + std::to_string(id_) + ": message from " +
                      std::to_string(sender) + ", which is not an incoming neighbour");
  if (latent.size() != state_.size())
    throw core::Error("InvariantAgent " + std::to_string(id_) + ": message of length " +
                      std::to_string(latent.size()) + " at layer " + std::to_string(layer_) +
                      ", expected " + std::to_string(state_.size()));
  inbox_.emplace_back(sender, latent);
}

template <class R>
void InvariantAgent<R>::advance() {
  if (finished()) throw core::Error("InvariantAgent " + std::to_string(id_) + ": already finished");
  const int64_t k = static_cast<int64_t>(state_.size());
  // a_i = mean over incoming edges of rot_ij * x_j (a multi-edge counts once per edge).
  std::vector<C> aggregate(k, C(0));
  for (const IncomingEdge& e : incoming_) {
    auto it = std::find_if(inbox_.begin(), inbox_.end(),
                           [&](const auto& m) { return m.first == e.sender; });
    if (it == inbox_.end())
      throw core::Error("InvariantAgent " + std::to_string(id_) + ": no message from " +
                        std::to_string(e.sender) + " at layer " + std::to_string(layer_));
    const C rot(static_cast<R>(e.rotation.real()), static_cast<R>(e.rotation.imag()));
    for (int64_t c = 0; c < k; ++c) aggregate[c] += rot * it->second[c];
  }
  if (!incoming_.empty())
    for (auto& a : aggregate) a /= static_cast<R>(incoming_.size());

  // y = W [x_i ; a_i] with W stored [2k, out].
  const auto& w = model_->convs[layer_]->weight.value();
  const int64_t out = w.dim(1);
  std::vector<C> next(out, C(0));
  for (int64_t o = 0; o < out; ++o) {
    C acc(0);
    for (int64_t c = 0; c < k; ++c)
      acc += state_[c] * w[c * out + o] + aggregate[c] * w[(k + c) * out + o];
    next[o] = acc;
  }
  if (layer_ < static_cast<int64_t>(model_->activations.size())) {
    const auto& act = *model_->activations[layer_];
    for (int64_t o = 0; o < out; ++o) {
      const R r = std::abs(next[o]);
      next[o] = r == 0 ? C(0)
                       : std::polar(R(1), act.phase.value()[o]) *
                             (std::tanh(r + act.bias.value()[o]) / r) * next[o];
    }
  }
  state_ = std::move(next);
  inbox_.clear();
  ++layer_;
}

template <class R>
bool InvariantAgent<R>::finished() const {
  return layer_ == static_cast<int64_t>(model_->convs.size());
}

template <class R>
const std::vector<std::complex<R>>& InvariantAgent<R>::output() const {
  if (!finished())
    throw core::Error("InvariantAgent " + std::to_string(id_) + ": output asked after " +
                      std::to_string(layer_) + " of " + std::to_string(model_->convs.size()) +
                      " layers");
  return state_;
}

template <class R>
core::Tensor<std::complex<R>> run_agents(const InvariantGNN<R>& model,
                                         const core::Tensor<std::complex<R>>& x,
                                         const graph::Graph& graph) {
  using C = std::complex<R>;
  const int64_t n = graph.num_nodes(), in = model.spec().in;
  if (x.rank() != 2 || x.dim(0) != n || x.dim(1) != in)
    throw core::Error("run_agents: features must be [" + std::to_string(n) + ", " +
                      std::to_string(in) + "], got " + x.shape().to_string());
  if (!graph.has_rotations()) throw core::Error("run_agents: the graph has no edge rotations");
  // Each agent learns its incoming edges (sender, rotation) and, to know whom to send to,
  // its out-neighbours.
  std::vector<std::vector<typename InvariantAgent<R>::IncomingEdge>> incoming(n);
  std::vector<std::vector<int64_t>> outgoing(n);
  for (int64_t e = 0; e < graph.num_edges(); ++e) {
    const int64_t j = graph.src()[e], i = graph.dst()[e];
    incoming[i].push_back({j, graph.rotations()[e]});
    if (std::find(outgoing[j].begin(), outgoing[j].end(), i) == outgoing[j].end())
      outgoing[j].push_back(i);
  }
  std::vector<InvariantAgent<R>> agents;
  agents.reserve(n);
  for (int64_t i = 0; i < n; ++i)
    agents.emplace_back(model, i, std::vector<C>(x.data() + i * in, x.data() + (i + 1) * in),
                        std::move(incoming[i]));
  for (std::size_t layer = 0; layer < model.convs.size(); ++layer) {
    for (int64_t j = 0; j < n; ++j)  // every agent broadcasts to its out-neighbours
      for (int64_t i : outgoing[j]) agents[i].receive(j, agents[j].message());
    for (auto& agent : agents) agent.advance();
  }
  const int64_t out = model.spec().out;
  core::Tensor<C> result(core::Shape{n, out});
  for (int64_t i = 0; i < n; ++i)
    std::copy(agents[i].output().begin(), agents[i].output().end(), result.data() + i * out);
  return result;
}

template class InvariantAgent<float>;
template class InvariantAgent<double>;
template core::Tensor<std::complex<float>> run_agents(const InvariantGNN<float>&,
                                                      const core::Tensor<std::complex<float>>&,
                                                      const graph::Graph&);
template core::Tensor<std::complex<double>> run_agents(const InvariantGNN<double>&,
                                                       const core::Tensor<std::complex<double>>&,
                                                       const graph::Graph&);

}  // namespace cvgnn::nn
