// Checking equivariance, the property every layer of this toolkit must have (SPEC.md sections
// 1 and 6), as e3nn's assert_equivariant does for O(3):
//
//   frames:        f(delta |> x, delta |> G) = delta |> f(x, G)       for random delta per node,
//                  where delta |> multiplies a channel of order k at node i by e^{-i k delta_i}
//                  and turns rot_ij into e^{i(delta_j - delta_i)} rot_ij (edge attributes by
//                  their orders, in the receiver's frame);
//   permutations:  f(P x, P G) = P f(x, G)                            for random relabellings
//                  of the nodes together with a random reordering of the edges.
//
// Each check returns the largest relative error over its trials and throws core::Error (with
// both errors and the seed) when an error exceeds the tolerance: 1e-10 for double, 1e-4 for
// float by default. Real features are order 0: for them the frame check asks for invariance.
#pragma once

#include <complex>
#include <cstdint>
#include <functional>

#include "cvgnn/core/tensor.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

// max_i |a_i - b_i| / max(max_i |b_i|, floor); throws if the shapes differ.
template <class T>
double relative_error(const core::Tensor<T>& a, const core::Tensor<T>& b, double floor = 1e-30);

struct EquivarianceOptions {
  int trials = 4;
  uint64_t seed = 0;
  double tolerance = -1;  // < 0: 1e-10 for double, 1e-4 for float
  bool frames = true;
  bool permutations = true;
};

struct EquivarianceResult {
  double frame_error = 0;        // largest relative error of the frame check
  double permutation_error = 0;  // of the permutation check
  double tolerance = 0;
  double max_error() const { return frame_error > permutation_error ? frame_error : permutation_error; }
};

template <class T>
using GraphFunction =
    std::function<core::Variable<T>(const core::Variable<T>& x, const graph::Graph& graph)>;

template <class T>
EquivarianceResult assert_equivariant(const GraphFunction<T>& f, const core::Tensor<T>& x,
                                      const graph::Graph& graph,
                                      const graph::RotationOrders& in_orders,
                                      const graph::RotationOrders& out_orders,
                                      const EquivarianceOptions& options = {});

template <class R, class T>
EquivarianceResult assert_equivariant(const GraphLayer<R, T>& layer, const core::Tensor<T>& x,
                                      const graph::Graph& graph,
                                      const graph::RotationOrders& in_orders,
                                      const graph::RotationOrders& out_orders,
                                      const EquivarianceOptions& options = {}) {
  return assert_equivariant<T>(
      [&](const core::Variable<T>& v, const graph::Graph& g) { return layer.forward(v, g); }, x,
      graph, in_orders, out_orders, options);
}

// A graph relabelled by `permutation` (node i becomes permutation[i]) with its edges in the
// order `edge_order` (new edge k is old edge edge_order[k]); frames and attributes follow.
graph::Graph permute_graph(const graph::Graph& graph, const std::vector<int64_t>& permutation,
                           const std::vector<int64_t>& edge_order);

}  // namespace cvgnn::nn
