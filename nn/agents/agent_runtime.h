// Per-agent evaluation of any model built as a chain of GraphLayers (graph_model.h): what each
// robot runs on board.
//
// An Agent knows only its own input features, its incoming edges (sender, rot_ij and phi_ij as
// it senses them, edge attributes in its own frame) and what its neighbours send it. Before the
// first layer every agent tells its out-neighbours its in-degree (layers such as GCN normalise
// by it). Then, for every stage that uses neighbours, each agent publishes its current state,
// receives its in-neighbours' states, and computes its next state with the shared weights;
// stages that act on an agent's own row (activations) run without a round.
//
// An agent computes a stage by running the layer itself on its local star graph: node 0 is the
// agent, nodes 1..S its distinct senders with the states they sent, every incoming edge an edge
// sender -> 0, and each sender padded with incoming edges from one placeholder node so that its
// in-degree is the degree it announced. By the GraphLayer locality contract, row 0 of that
// forward is the agent's row of the batched forward. Because every message is rotated into the
// receiver's frame by the layer, no agent needs a common frame.
#pragma once

#include <complex>
#include <cstdint>
#include <optional>
#include <vector>

#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

template <class R, class T>
class Agent {
 public:
  struct IncomingEdge {
    int64_t sender;
    std::optional<std::complex<double>> rotation;  // rot_ij for the edge sender -> this agent
    std::optional<double> angle;                   // phi_ij
    std::vector<std::complex<double>> attributes;  // the edge's attributes (frame of this agent)
  };

  // The stages of `model` for features of type T (complex_stages or real_stages); throws if the
  // model is not a chain of GraphLayers of that type. The model must outlive the agent.
  // attribute_orders: the rotation orders of the edge attributes (empty: edges carry none).
  Agent(const GraphModel<R>& model, int64_t id, std::vector<T> features,
        std::vector<IncomingEdge> incoming, graph::RotationOrders attribute_orders = {});
  Agent(std::vector<const GraphLayer<R, T>*> stages, int64_t id, std::vector<T> features,
        std::vector<IncomingEdge> incoming, graph::RotationOrders attribute_orders = {});

  int64_t id() const { return id_; }
  const std::vector<IncomingEdge>& incoming() const { return incoming_; }
  int64_t in_degree() const { return static_cast<int64_t>(incoming_.size()); }

  // Before the first round: an in-neighbour's announced in-degree (once per sender).
  void receive_degree(int64_t sender, int64_t degree);
  // The state this agent sends to its out-neighbours for the current round.
  const std::vector<T>& message() const { return state_; }
  // Delivers the current-round state of `sender` (an incoming neighbour, once per round).
  void receive(int64_t sender, const std::vector<T>& state);
  // Computes the next neighbour-using stage from the received states (every sender must have
  // sent) and the local stages after it.
  void advance();
  int64_t rounds() const;  // neighbour-using stages: communication rounds needed
  int64_t rounds_done() const { return round_; }
  bool finished() const { return next_stage_ == stages_.size(); }
  // The model's output for this agent (after all rounds): its action in its own frame.
  const std::vector<T>& output() const;

 private:
  void run_local_stages();
  std::string who() const;

  std::vector<const GraphLayer<R, T>*> stages_;
  int64_t id_;
  std::vector<IncomingEdge> incoming_;
  graph::RotationOrders attribute_orders_;
  std::vector<int64_t> senders_;  // distinct, in order of first incoming edge
  std::vector<std::optional<int64_t>> sender_degree_;
  std::vector<std::optional<std::vector<T>>> inbox_;  // per distinct sender, this round
  std::vector<T> state_;
  std::size_t next_stage_ = 0;
  int64_t round_ = 0;
};

template <class R>
using InvariantAgent = Agent<R, std::complex<R>>;

// Runs one agent per node of `graph`, exchanging degrees and then states in synchronous rounds,
// and returns the outputs as an [N, out] tensor; x is [N, in], complex or real as the model
// takes. Equal to model.forward(x, graph) up to rounding.
template <class R, class T>
core::Tensor<T> run_agents(const GraphModel<R>& model, const core::Tensor<T>& x,
                           const graph::Graph& graph);

extern template class Agent<float, float>;
extern template class Agent<double, double>;
extern template class Agent<float, std::complex<float>>;
extern template class Agent<double, std::complex<double>>;

}  // namespace cvgnn::nn
