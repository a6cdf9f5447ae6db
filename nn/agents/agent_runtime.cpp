#include "cvgnn/nn/agents/agent_runtime.h"

#include <algorithm>

namespace cvgnn::nn {

namespace {

template <class R, class T>
std::vector<const GraphLayer<R, T>*> model_stages(const GraphModel<R>& model) {
  std::vector<const GraphLayer<R, T>*> stages;
  if constexpr (core::is_complex_v<T>)
    stages = model.complex_stages();
  else
    stages = model.real_stages();
  if (stages.empty())
    throw core::Error("Agent: " + model.spec().to_string() + " is not a chain of " +
                      (core::is_complex_v<T> ? "complex" : "real") +
                      " GraphLayers, so it cannot run one agent at a time");
  return stages;
}

}  // namespace

template <class R, class T>
Agent<R, T>::Agent(const GraphModel<R>& model, int64_t id, std::vector<T> features,
                   std::vector<IncomingEdge> incoming, graph::RotationOrders attribute_orders)
    : Agent(model_stages<R, T>(model), id, std::move(features), std::move(incoming),
            std::move(attribute_orders)) {}

template <class R, class T>
Agent<R, T>::Agent(std::vector<const GraphLayer<R, T>*> stages, int64_t id,
                   std::vector<T> features, std::vector<IncomingEdge> incoming,
                   graph::RotationOrders attribute_orders)
    : stages_(std::move(stages)),
      id_(id),
      incoming_(std::move(incoming)),
      attribute_orders_(std::move(attribute_orders)),
      state_(std::move(features)) {
  if (stages_.empty()) throw core::Error(who() + ": no stages to run");
  if (static_cast<int64_t>(state_.size()) != stages_.front()->in_channels())
    throw core::Error(who() + ": " + std::to_string(state_.size()) +
                      " features given, the model takes " +
                      std::to_string(stages_.front()->in_channels()));
  for (const IncomingEdge& e : incoming_) {
    if (int64_t(e.attributes.size()) != attribute_orders_.dim())
      throw core::Error(who() + ": an edge from " + std::to_string(e.sender) + " has " +
                        std::to_string(e.attributes.size()) + " attributes, expected " +
                        std::to_string(attribute_orders_.dim()));
    if (e.rotation.has_value() != incoming_.front().rotation.has_value() ||
        e.angle.has_value() != incoming_.front().angle.has_value())
      throw core::Error(who() + ": either every incoming edge has a rotation (angle) or none");
    if (e.sender != id_ && std::find(senders_.begin(), senders_.end(), e.sender) == senders_.end())
      senders_.push_back(e.sender);
  }
  sender_degree_.assign(senders_.size(), std::nullopt);
  inbox_.assign(senders_.size(), std::nullopt);
  run_local_stages();
}

template <class R, class T>
std::string Agent<R, T>::who() const {
  return "Agent " + std::to_string(id_);
}

template <class R, class T>
void Agent<R, T>::receive_degree(int64_t sender, int64_t degree) {
  auto it = std::find(senders_.begin(), senders_.end(), sender);
  if (it == senders_.end()) {
    if (sender == id_) return;  // a self loop: this agent knows its own degree
    throw core::Error(who() + ": degree from " + std::to_string(sender) +
                      ", which is not an incoming neighbour");
  }
  auto& slot = sender_degree_[it - senders_.begin()];
  if (slot) throw core::Error(who() + ": a second degree from " + std::to_string(sender));
  if (degree < 0) throw core::Error(who() + ": negative degree from " + std::to_string(sender));
  slot = degree;
}

template <class R, class T>
void Agent<R, T>::receive(int64_t sender, const std::vector<T>& state) {
  auto it = std::find(senders_.begin(), senders_.end(), sender);
  if (it == senders_.end()) {
    if (sender == id_) return;  // a self loop reads this agent's own state
    throw core::Error(who() + ": message from " + std::to_string(sender) +
                      ", which is not an incoming neighbour");
  }
  if (finished()) throw core::Error(who() + ": message after the last round");
  if (state.size() != state_.size())
    throw core::Error(who() + ": message of length " + std::to_string(state.size()) +
                      " in round " + std::to_string(round_) + ", expected " +
                      std::to_string(state_.size()));
  auto& slot = inbox_[it - senders_.begin()];
  if (slot)
    throw core::Error(who() + ": a second message from " + std::to_string(sender) + " in round " +
                      std::to_string(round_));
  slot = state;
}

template <class R, class T>
void Agent<R, T>::run_local_stages() {
  while (next_stage_ < stages_.size() && !stages_[next_stage_]->uses_neighbours()) {
    const GraphLayer<R, T>& stage = *stages_[next_stage_];
    core::NoGradGuard inference;
    const int64_t c = static_cast<int64_t>(state_.size());
    core::Tensor<T> x(core::Shape{1, c});
    std::copy(state_.begin(), state_.end(), x.data());
    const core::Tensor<T> y = stage.forward(core::Variable<T>(std::move(x)), graph::Graph(1, graph::EdgeList{})).value();
    state_.assign(y.data(), y.data() + y.numel());
    ++next_stage_;
  }
}

template <class R, class T>
void Agent<R, T>::advance() {
  if (finished()) throw core::Error(who() + ": already finished");
  const int64_t s = static_cast<int64_t>(senders_.size());
  for (int64_t k = 0; k < s; ++k) {
    if (!inbox_[k])
      throw core::Error(who() + ": no message from " + std::to_string(senders_[k]) +
                        " in round " + std::to_string(round_));
    if (!sender_degree_[k])
      throw core::Error(who() + ": no degree from " + std::to_string(senders_[k]));
  }
  // The local star graph: 0 = this agent, 1..s = senders, s + 1 = placeholder for the
  // senders' other incoming edges.
  std::vector<int64_t> src, dst;
  std::vector<core::cdouble> rotations;
  std::vector<double> angles;
  std::vector<core::cdouble> attributes;
  const bool with_rotations = !incoming_.empty() && incoming_.front().rotation.has_value();
  const bool with_angles = !incoming_.empty() && incoming_.front().angle.has_value();
  const int64_t d = attribute_orders_.dim();
  auto add_edge = [&](int64_t from, int64_t to, core::cdouble rot, double angle,
                      const std::vector<core::cdouble>* attr) {
    src.push_back(from);
    dst.push_back(to);
    if (with_rotations) rotations.push_back(rot);
    if (with_angles) angles.push_back(angle);
    for (int64_t c = 0; c < d; ++c) attributes.push_back(attr ? (*attr)[c] : core::cdouble(0));
  };
  for (const IncomingEdge& e : incoming_) {
    const int64_t from =
        e.sender == id_ ? 0 : 1 + (std::find(senders_.begin(), senders_.end(), e.sender) -
                                   senders_.begin());
    add_edge(from, 0, e.rotation.value_or(1.0), e.angle.value_or(0.0), &e.attributes);
  }
  const int64_t placeholder = s + 1;
  for (int64_t k = 0; k < s; ++k)
    for (int64_t m = 0; m < *sender_degree_[k]; ++m) add_edge(placeholder, 1 + k, 1.0, 0.0, nullptr);
  const int64_t nodes = s + 2, c = static_cast<int64_t>(state_.size());
  const int64_t edges = static_cast<int64_t>(src.size());
  graph::Graph local(nodes, graph::EdgeList{std::move(src), std::move(dst)}, std::move(rotations),
                     std::move(angles));
  if (d > 0) {
    core::Tensor<core::cdouble> attr(core::Shape{edges, d});
    std::copy(attributes.begin(), attributes.end(), attr.data());
    local = local.with_edge_attributes(std::move(attr), attribute_orders_);
  }
  core::Tensor<T> x(core::Shape{nodes, c});  // the placeholder row stays 0
  std::copy(state_.begin(), state_.end(), x.data());
  for (int64_t k = 0; k < s; ++k) std::copy(inbox_[k]->begin(), inbox_[k]->end(), x.data() + (1 + k) * c);

  const GraphLayer<R, T>& stage = *stages_[next_stage_];
  core::NoGradGuard inference;
  const core::Tensor<T> y = stage.forward(core::Variable<T>(std::move(x)), local).value();
  state_.assign(y.data(), y.data() + y.dim(1));  // row 0
  ++next_stage_;
  ++round_;
  for (auto& slot : inbox_) slot.reset();
  run_local_stages();
}

template <class R, class T>
int64_t Agent<R, T>::rounds() const {
  return std::count_if(stages_.begin(), stages_.end(),
                       [](const auto* stage) { return stage->uses_neighbours(); });
}

template <class R, class T>
const std::vector<T>& Agent<R, T>::output() const {
  if (!finished())
    throw core::Error(who() + ": output asked after " + std::to_string(round_) + " of " +
                      std::to_string(rounds()) + " rounds");
  return state_;
}

template <class R, class T>
core::Tensor<T> run_agents(const GraphModel<R>& model, const core::Tensor<T>& x,
                           const graph::Graph& graph) {
  using AgentT = Agent<R, T>;
  const auto stages = model_stages<R, T>(model);
  const int64_t n = graph.num_nodes(), in = stages.front()->in_channels();
  if (x.rank() != 2 || x.dim(0) != n || x.dim(1) != in)
    throw core::Error("run_agents: features must be [" + std::to_string(n) + ", " +
                      std::to_string(in) + "], got " + x.shape().to_string());
  // Each agent learns its incoming edges and, to know whom to send to, its out-neighbours.
  const bool with_attributes = graph.has_edge_attributes();
  const graph::RotationOrders orders =
      with_attributes ? graph.edge_attribute_orders() : graph::RotationOrders();
  const int64_t d = orders.dim();
  std::vector<std::vector<typename AgentT::IncomingEdge>> incoming(n);
  std::vector<std::vector<int64_t>> outgoing(n);
  for (int64_t e = 0; e < graph.num_edges(); ++e) {
    const int64_t j = graph.src()[e], i = graph.dst()[e];
    typename AgentT::IncomingEdge edge{j, std::nullopt, std::nullopt, {}};
    if (graph.has_rotations() && graph.num_edges() > 0) edge.rotation = graph.rotations()[e];
    if (graph.has_angles() && graph.num_edges() > 0) edge.angle = graph.angles()[e];
    if (with_attributes) {
      const auto* row = graph.edge_attributes().data() + e * d;
      edge.attributes.assign(row, row + d);
    }
    incoming[i].push_back(std::move(edge));
    if (j != i && std::find(outgoing[j].begin(), outgoing[j].end(), i) == outgoing[j].end())
      outgoing[j].push_back(i);
  }
  std::vector<AgentT> agents;
  agents.reserve(n);
  for (int64_t i = 0; i < n; ++i)
    agents.emplace_back(stages, i, std::vector<T>(x.data() + i * in, x.data() + (i + 1) * in),
                        std::move(incoming[i]), orders);
  for (int64_t j = 0; j < n; ++j)
    for (int64_t i : outgoing[j]) agents[i].receive_degree(j, agents[j].in_degree());
  const int64_t rounds = n > 0 ? agents.front().rounds() : 0;
  for (int64_t round = 0; round < rounds; ++round) {
    for (int64_t j = 0; j < n; ++j)  // every agent sends its state to its out-neighbours
      for (int64_t i : outgoing[j]) agents[i].receive(j, agents[j].message());
    for (auto& agent : agents) agent.advance();
  }
  const int64_t out = stages.back()->out_channels();
  core::Tensor<T> result(core::Shape{n, out});
  for (int64_t i = 0; i < n; ++i)
    std::copy(agents[i].output().begin(), agents[i].output().end(), result.data() + i * out);
  return result;
}

template class Agent<float, float>;
template class Agent<double, double>;
template class Agent<float, std::complex<float>>;
template class Agent<double, std::complex<double>>;
#define CVGNN_INSTANTIATE(R, T)                                                             \
  template core::Tensor<T> run_agents<R, T>(const GraphModel<R>&, const core::Tensor<T>&, \
                                            const graph::Graph&);
CVGNN_INSTANTIATE(float, float)
CVGNN_INSTANTIATE(double, double)
CVGNN_INSTANTIATE(float, std::complex<float>)
CVGNN_INSTANTIATE(double, std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
