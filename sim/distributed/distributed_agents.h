// The per-agent runtime (nn/agents/agent_runtime.h) over MPI ranks: each rank runs the Agents of a
// contiguous block of nodes (rank r holds nodes [N r / K, N (r + 1) / K)), and the degrees and
// per-round states an agent sends to out-neighbours on other ranks travel as MPI messages (one
// copy of a state per receiving rank and round, delivered there to each of its out-neighbours).
// nn stays free of MPI: this file only moves the messages the Agents produce and consume.
#pragma once

#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/agents/agent_runtime.h"
#include "cvgnn/sim/distributed/mpi_context.h"

namespace cvgnn::sim {

struct AgentTrafficStats {
  int64_t rounds = 0;      // communication rounds (degrees not counted)
  int64_t bytes_sent = 0;  // by this rank
};

// nn::run_agents over `context`'s ranks (collective; every rank passes the same model, features
// and graph, and gets the whole [N, out] output). Equal to nn::run_agents bit for bit.
template <class R, class T>
core::Tensor<T> run_agents_over_ranks(const nn::GraphModel<R>& model, const core::Tensor<T>& x,
                                      const graph::Graph& graph, const MpiContext& context,
                                      AgentTrafficStats* stats = nullptr);

}  // namespace cvgnn::sim
