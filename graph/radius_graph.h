// radius_graph: the communication graph of points in the plane, edges j -> i for every pair
// with |p_i - p_j| < r (strict), no self loops, symmetric, no neighbour cap (SPEC.md section 4).
// A cell list makes it expected O(n + E); edges come sorted by (dst, src).
#pragma once

#include <complex>
#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/core/tensor.h"

namespace cvgnn::graph {

// Messages flow src -> dst (PyG's "source_to_target"); edge k is src[k] -> dst[k].
struct EdgeList {
  std::vector<int64_t> src, dst;

  int64_t size() const { return static_cast<int64_t>(dst.size()); }
  bool operator==(const EdgeList&) const = default;
};

// Node i's incoming edges of an edge list: slots [ptr[i], ptr[i+1]) (num_nodes + 1 offsets) of
// `order`, which lists edge ids per node in their order in the list (a stable counting sort), or
// of the list itself when it is sorted by destination, as radius_graph's are (then `order` is
// empty and no sort is done). Summing each node's terms over its slots adds them in the order a
// serial pass over the list would, so per-node loops can run in parallel blocks of nodes and
// give the serial loop's bits. Throws core::Error naming the first edge with an endpoint
// outside [0, num_nodes) (`nodes` names what the nodes are in that message).
struct IncomingEdges {
  std::vector<int64_t> ptr, order;
  int64_t edge(int64_t slot) const { return order.empty() ? slot : order[size_t(slot)]; }
};
IncomingEdges incoming_edges(const EdgeList& edges, int64_t num_nodes, const char* nodes = "nodes");

namespace detail {
// The stable counting sort behind incoming_edges and Graph's CSR views: for keys in [0, n)
// (checked by the caller), ptr = n + 1 offsets and order = the positions of each key's entries in
// list order, or empty when the keys are already ascending (the identity; no sort is done).
void stable_key_order(const int64_t* key, int64_t count, int64_t n, std::vector<int64_t>& ptr,
                      std::vector<int64_t>& order);
}  // namespace detail

// The predicate is dx*dx + dy*dy < r*r evaluated in double (float input is widened exactly);
// for r outside [1e-150, 1e150], where squares would underflow or overflow, hypot(dx, dy) < r.
// positions: [N, 2]. r = +inf connects every pair (N * (N - 1) edges, built in O(N^2); as
// torch_cluster's radius_graph with a radius beyond every distance and no neighbour cap). Throws
// core::Error for a wrong shape, r <= 0 or NaN, or a non-finite position (the message names its
// row).
EdgeList radius_graph(const core::Tensor<double>& positions, double r);
EdgeList radius_graph(const core::Tensor<float>& positions, double r);
// The same for points given as complex numbers x + i*y (the simulator's layout).
EdgeList radius_graph(std::span<const std::complex<double>> points, double r);
// The same, written into `out` and reusing its capacity: a loop that rebuilds a graph every step
// then allocates nothing once warm (scratch space is kept per thread as well).
void radius_graph(std::span<const std::complex<double>> points, double r, EdgeList& out);

// Batched: rows ptr[b] .. ptr[b+1]-1 form graph b (ptr = prefix sums of node counts, as in PyG:
// ptr[0] = 0, non-decreasing, ptr.back() = N). Edges never join different graphs and use global
// row indices; the result is still sorted by (dst, src).
EdgeList radius_graph(const core::Tensor<double>& positions, const std::vector<int64_t>& ptr,
                      double r);
EdgeList radius_graph(const core::Tensor<float>& positions, const std::vector<int64_t>& ptr,
                      double r);

}  // namespace cvgnn::graph
