// Frame utilities (SPEC.md section 1). A frame perturbation delta turns every body frame
// theta_i into theta'_i = theta_i + delta_i; then
//   g'_i     = exp(-i delta_i) * g_i                     (geometric node features and outputs)
//   rot'_ij  = exp(i(delta_j - delta_i)) * rot_ij         (edge j -> i)
//   phi'_ij  = wrap(phi_ij + delta_j - delta_i)
// and a basis-invariant model Theta satisfies Theta(delta |> G)_i = exp(-i delta_i) Theta(G)_i.
// Also: random perturbations and random test graphs for property tests.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "cvgnn/core/random.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/angle.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"

namespace cvgnn::graph {

// g'_i = exp(-i delta_i) * g_i for every row i of a complex tensor [N, ...]; delta has N entries.
template <class T>
core::Tensor<T> perturb_node_features(const core::Tensor<T>& g, std::span<const double> delta);

// Features of mixed rotation orders: channel c of row i (rows of orders.dim() channels) becomes
// exp(-i k_c delta_i) * g_i[c] (SPEC.md section 6). A real tensor must have invariant orders (it
// is returned unchanged).
template <class T>
core::Tensor<T> perturb_node_features(const core::Tensor<T>& g, std::span<const double> delta,
                                      const RotationOrders& orders);

// delta |> G: the same topology with rotations and angles (whichever the graph has) perturbed,
// and edge attributes (which live in the receiver's frame) transformed by their orders: a
// channel of order k on edge j -> i is multiplied by exp(-i k delta_i).
Graph perturb_graph(const Graph& graph, std::span<const double> delta);

// delta_i ~ U[0, 2*pi), one per node.
std::vector<double> random_perturbation(int64_t num_nodes, core::Generator& gen);

struct RandomGraphOptions {
  double mean_in_degree = 4.0;      // E ~ U{0 .. 2 * mean_in_degree * (connected nodes)}
  double isolated_fraction = 0.15;  // each node has no edges at all with this probability
  double repeat_fraction = 0.2;     // each edge repeats an earlier one (multi-edge) this often
  bool self_loops = true;           // allow i -> i
  bool rotations = true;            // random unit rotations exp(i phi), phi ~ U(-pi, pi]
  bool angles = true;               // phi_ij, consistent with the rotations
};

// A random multigraph on num_nodes nodes for tests: edges in random order, multi-edges,
// isolated nodes, and (by default) an independent random rotation and matching angle per edge.
Graph random_graph(int64_t num_nodes, core::Generator& gen, const RandomGraphOptions& options = {});

}  // namespace cvgnn::graph
