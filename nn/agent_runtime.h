// Per-agent evaluation of an InvariantGNN: what each robot runs on board.
//
// An InvariantAgent knows only its own input features, the senders and rotations of its
// incoming edges (rot_ij, from i's own sensing of j's relative orientation) and the latent
// vectors its neighbours send it. Layer by layer it publishes its current latent vector,
// receives its neighbours', and computes its next layer with the shared weights. Because every
// message is rotated into the receiver's frame, no agent needs a common frame.
#pragma once

#include <complex>
#include <cstdint>
#include <vector>

#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/models.h"

namespace cvgnn::nn {

template <class R>
class InvariantAgent {
 public:
  using C = std::complex<R>;
  struct IncomingEdge {
    int64_t sender;
    std::complex<double> rotation;  // rot_ij for the edge sender -> this agent
  };

  InvariantAgent(const InvariantGNN<R>& model, int64_t id, std::vector<C> features,
                 std::vector<IncomingEdge> incoming);

  int64_t id() const { return id_; }
  const std::vector<IncomingEdge>& incoming() const { return incoming_; }
  // The latent vector this agent sends to its out-neighbours for the current layer.
  const std::vector<C>& message() const { return state_; }
  // Delivers the current-layer message of `sender` (one of the incoming senders).
  void receive(int64_t sender, const std::vector<C>& latent);
  // Computes the next layer from the received messages (all incoming senders must have sent).
  void advance();
  int64_t layers_done() const { return layer_; }
  bool finished() const;
  // The model's output for this agent (after all layers): its action in its own frame.
  const std::vector<C>& output() const;

 private:
  const InvariantGNN<R>* model_;
  int64_t id_;
  std::vector<IncomingEdge> incoming_;
  std::vector<C> state_;
  std::vector<std::pair<int64_t, std::vector<C>>> inbox_;
  int64_t layer_ = 0;
};

// Runs one agent per node of `graph`, exchanging messages in synchronous rounds (one per
// layer), and returns the outputs as an [N, out] tensor. x is [N, in].
template <class R>
core::Tensor<std::complex<R>> run_agents(const InvariantGNN<R>& model,
                                         const core::Tensor<std::complex<R>>& x,
                                         const graph::Graph& graph);

extern template class InvariantAgent<float>;
extern template class InvariantAgent<double>;

}  // namespace cvgnn::nn
