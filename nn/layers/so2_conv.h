// SO2Conv: the eSCN / EquiformerV2 "SO(2) convolution" in the plane. Each message is rotated into
// the frame of its edge (the direction u_ij of the relative position), where every order is
// invariant, mixed by complex linear maps from each input order k to each output order k', with
// each output channel scaled by a radial network of the edge length, and rotated back:
//   m_e[k'] = u_ij^{k'} sum_k R_{k'k}(l_ij) * (W_{k'k} conj(u_ij)^k rot_ij^k x_j[k])
// For a unit u the rotations into and out of the edge frame meet in one factor
// u^{k'} conj(u)^k = Y_{k'-k}(u) (so-called "edge-frame" powers), and the complex map commutes with
// them, so the layer computes, exactly and without an [E, C] tensor,
//   h^{k'k} = x[k] W_{k'k}                    (per node: one EquivariantLinear onto the paths)
//   a_i^{k'k} = mean_{e = j -> i} R_{k'k}(l_ij) Y_{k'-k}(u_ij) rot_ij^k h_j^{k'k}   (fused)
//   y_i[k'] = sum_k a_i^{k'k}
// (at a zero relative position, where the edge frame is undefined, Y_0 = 1 and Y_a = 0 for
// a != 0). |k' - k| is limited to max_order_change (default: every pair of orders). This is the
// cheap equivalent of SO2TensorProductConv with full mixing: O(C C') per node and O(C') per
// edge instead of a product per edge. The edge attribute column `attribute_column` of the
// graph holds r_ij (order 1).
#pragma once

#include <climits>
#include <cstdint>
#include <vector>

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/layers/invariant_mlp.h"
#include "cvgnn/nn/layers/radial_basis.h"

namespace cvgnn::nn {

struct SO2ConvOptions {
  int max_order_change = INT_MAX;                // |k' - k| of the mixed pairs
  int64_t attribute_column = 0;                  // r_ij among the graph's edge attributes
  RadialBasis radial;                            // of l_ij = |r_ij|
  std::vector<int64_t> radial_hidden = {16};     // the radial network's hidden widths
  Aggregation aggregation = Aggregation::kMean;  // kMean or kSum
};

template <class R>
class SO2Conv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  // One pair of orders: input order k to output order k'.
  struct Path {
    int in_order, out_order;
  };
  // Throws core::Error if an output order is reached by no pair, or for an aggregation other
  // than mean and sum.
  SO2Conv(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
          SO2ConvOptions options = {});
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  const SO2ConvOptions& options() const { return options_; }
  const std::vector<Path>& paths() const { return paths_; }

  EquivariantLinear<R> linear;  // the maps W_{k'k}, onto every path's channels
  InvariantMLP<R> radial;       // radial basis -> one scale per path channel

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;
  core::Variable<C> update(const core::Variable<C>& aggregated, const core::Variable<C>& x,
                           const graph::Graph& graph) const override;

 private:
  SO2ConvOptions options_;
  std::vector<Path> paths_;
  graph::RotationOrders path_source_, powers_;
};

extern template class SO2Conv<float>;
extern template class SO2Conv<double>;

}  // namespace cvgnn::nn
