#include "cvgnn/sim/distributed/distributed_agents.h"

#include <algorithm>
#include <optional>

#include "cvgnn/core/error.h"

namespace cvgnn::sim {

template <class R, class T>
core::Tensor<T> run_agents_over_ranks(const nn::GraphModel<R>& model, const core::Tensor<T>& x,
                                      const graph::Graph& graph, const MpiContext& context,
                                      AgentTrafficStats* stats) {
  using AgentT = nn::Agent<R, T>;
  const int64_t n = graph.num_nodes();
  const int k = context.size(), me = context.rank();
  auto first_of = [&](int r) { return n * r / k; };
  auto owner = [&](int64_t i) {
    // The r with first_of(r) <= i < first_of(r + 1).
    int r = static_cast<int>(i * k / std::max<int64_t>(n, 1));
    while (r + 1 < k && first_of(r + 1) <= i) ++r;
    while (r > 0 && first_of(r) > i) --r;
    return r;
  };
  const int64_t begin = first_of(me), end = first_of(me + 1);
  if (x.rank() != 2 || x.dim(0) != n)
    throw core::Error("run_agents_over_ranks: features must have " + std::to_string(n) +
                      " rows, got " + x.shape().to_string());
  const int64_t in = x.dim(1);
  if (graph.has_edge_attributes())
    throw core::Error("run_agents_over_ranks: edge attributes are not supported");
  std::vector<std::vector<typename AgentT::IncomingEdge>> incoming(end - begin);
  std::vector<std::vector<int64_t>> outgoing(n);  // distinct out-neighbours of every node
  for (int64_t e = 0; e < graph.num_edges(); ++e) {
    const int64_t j = graph.src()[e], i = graph.dst()[e];
    if (i >= begin && i < end) {
      typename AgentT::IncomingEdge edge{j, std::nullopt, std::nullopt, {}};
      if (graph.has_rotations()) edge.rotation = graph.rotations()[e];
      if (graph.has_angles()) edge.angle = graph.angles()[e];
      incoming[i - begin].push_back(std::move(edge));
    }
    if (j != i && std::find(outgoing[j].begin(), outgoing[j].end(), i) == outgoing[j].end())
      outgoing[j].push_back(i);
  }
  std::vector<AgentT> agents;
  agents.reserve(end - begin);
  for (int64_t i = begin; i < end; ++i)
    agents.emplace_back(model, i, std::vector<T>(x.data() + i * in, x.data() + (i + 1) * in),
                        std::move(incoming[i - begin]));
  const int64_t bytes_before = context.bytes_sent();

  // Delivers what `send(j)` packs for every owned sender j to the owners of j's out-neighbours,
  // and hands each received item to `deliver(j, reader)` on the receiving rank.
  auto exchange = [&](const auto& pack, const auto& deliver) {
    std::vector<ByteWriter> to_rank(k);
    for (int64_t j = begin; j < end; ++j) {
      std::vector<char> wants(k, 0);
      for (int64_t i : outgoing[j]) wants[owner(i)] = 1;
      for (int r = 0; r < k; ++r)
        if (wants[r]) {
          to_rank[r].put<int64_t>(j);
          pack(j, to_rank[r]);
        }
    }
    std::vector<std::string> bytes(k);
    for (int r = 0; r < k; ++r) bytes[r] = std::move(to_rank[r].bytes());
    const auto from = context.alltoall(bytes);
    for (int r = 0; r < k; ++r) {
      ByteReader in(from[r]);
      while (!in.done()) {
        const auto j = in.get<int64_t>();
        if (j < 0 || j >= n)
          throw core::Error("run_agents_over_ranks: a message from node " + std::to_string(j));
        deliver(j, in);
      }
    }
  };
  auto for_owned_receivers = [&](int64_t j, const auto& f) {
    for (int64_t i : outgoing[j])
      if (i >= begin && i < end) f(agents[i - begin]);
  };
  exchange([&](int64_t j, ByteWriter& w) { w.put<int64_t>(agents[j - begin].in_degree()); },
           [&](int64_t j, ByteReader& in) {
             const auto degree = in.get<int64_t>();
             for_owned_receivers(j, [&](AgentT& a) { a.receive_degree(j, degree); });
           });
  // Every rank knows the round count from the model, also ranks without agents.
  int64_t rounds = agents.empty() ? 0 : agents.front().rounds();
  rounds = context.allreduce_max(rounds);
  for (int64_t round = 0; round < rounds; ++round) {
    exchange([&](int64_t j,
                 ByteWriter& w) { w.put_span(std::span<const T>(agents[j - begin].message())); },
             [&](int64_t j, ByteReader& in) {
               const std::vector<T> state = in.get_vector<T>();
               for_owned_receivers(j, [&](AgentT& a) { a.receive(j, state); });
             });
    for (auto& agent : agents) agent.advance();
  }
  ByteWriter mine;
  for (const AgentT& a : agents) mine.put_span(std::span<const T>(a.output()));
  const int64_t out = model.out_channels();
  int64_t row = 0;
  std::vector<T> all;
  for (const std::string& bytes : context.allgather(mine.bytes())) {
    ByteReader in(bytes);
    while (!in.done()) {
      const std::vector<T> y = in.get_vector<T>();
      if (static_cast<int64_t>(y.size()) != out)
        throw core::Error("run_agents_over_ranks: an agent output of " + std::to_string(y.size()) +
                          " channels, not " + std::to_string(out));
      all.insert(all.end(), y.begin(), y.end());
      ++row;
    }
  }
  if (row != n) throw core::Error("run_agents_over_ranks: " + std::to_string(row) + " outputs");
  core::Tensor<T> result(core::Shape{n, out});
  std::copy(all.begin(), all.end(), result.data());
  if (stats) {
    stats->rounds = rounds;
    stats->bytes_sent = context.bytes_sent() - bytes_before;
  }
  return result;
}

#define CVGNN_INSTANTIATE(R, T)                                                                 \
  template core::Tensor<T> run_agents_over_ranks<R, T>(                                         \
      const nn::GraphModel<R>&, const core::Tensor<T>&, const graph::Graph&, const MpiContext&, \
      AgentTrafficStats*);
CVGNN_INSTANTIATE(float, float)
CVGNN_INSTANTIATE(double, double)
CVGNN_INSTANTIATE(float, std::complex<float>)
CVGNN_INSTANTIATE(double, std::complex<double>)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::sim
