// SO2TensorProductConv: the planar tensor-product convolution, NequIP's and e3nn's
// FullyConnectedTensorProduct convolution reduced to SO(2). Node features of orders k (any
// orders) are multiplied by the spherical harmonics of the edge's direction, the powers
// Y_a(u_ij) = u_ij^a (a >= 0) or conj(u_ij)^{-a} (a < 0) of the unit relative position u_ij
// (order 1, in the receiver's frame) for |a| <= max_power, the planar Clebsch-Gordan product
// of orders k and a being order k + a. Each path (input block of order k, power a) whose order
// k + a is among the outputs carries its block's channels (e3nn's "uvu" paths); each channel
// of each path is weighted by a radial network of the edge length l_ij = |r_ij|:
//   m_e[p, u] = R_{p,u}(l_ij) Y_{a_p}(u_ij) rot_ij^{k_p} x_j[u]        (channel u of path p)
//   a_i       = mean (or sum) over e = j -> i of m_e                    orders k_p + a_p
//   y_i       = a_i W                                                  (EquivariantLinear)
// with R = InvariantMLP(radial basis of l (radial_basis.h), and any order-0 edge attributes
// chosen by invariant_columns -> hidden -> one weight per path channel). The edge attribute column
// `attribute_column` of the graph is r_ij itself (order 1, any length; a zero vector has Y_a = 0
// for a != 0). The message is one fused pass (graph::conditioned_aggregate): no [E, C] tensor
// beyond the radial weights.
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/graph/rotation_orders.h"
#include "cvgnn/nn/framework/message_passing.h"
#include "cvgnn/nn/layers/equivariant_linear.h"
#include "cvgnn/nn/layers/invariant_mlp.h"
#include "cvgnn/nn/layers/radial_basis.h"

namespace cvgnn::nn {

struct TensorProductOptions {
  int max_power = 2;                          // the powers a of the edge direction, |a| <= this
  int64_t attribute_column = 0;               // r_ij among the graph's edge attributes
  RadialBasis radial;                         // of l_ij = |r_ij|
  std::vector<int64_t> radial_hidden = {16};  // the radial network's hidden widths
  // Order-0 edge attribute columns (their real parts) appended to the radial network's input,
  // e.g. a per-edge target distance or the sender's charge: the weights become a learned
  // function R(b(l_ij), s_ij) of all the edge's invariants, as e3nn's radial MLPs take any
  // scalar edge features.
  std::vector<int64_t> invariant_columns;
  Aggregation aggregation = Aggregation::kMean;  // kMean or kSum
};

template <class R>
class SO2TensorProductConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  // One path of the product: input channels [begin, end) of order `order`, times Y_power.
  struct Path {
    int order, power;
    int64_t begin, end;
  };
  // Throws core::Error if an output order is reached by no path, for max_power < 0, or for an
  // aggregation other than mean and sum.
  SO2TensorProductConv(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
                       TensorProductOptions options = {});
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;
  const TensorProductOptions& options() const { return options_; }
  const std::vector<Path>& paths() const { return paths_; }
  // The orders of the path channels before and after the product (k_p and k_p + a_p).
  const graph::RotationOrders& path_orders() const { return path_orders_; }

  InvariantMLP<R> radial;       // radial basis -> one weight per path channel
  EquivariantLinear<R> linear;  // path channels -> outputs

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override;
  core::Variable<C> update(const core::Variable<C>& aggregated, const core::Variable<C>& x,
                           const graph::Graph& graph) const override;

 private:
  TensorProductOptions options_;
  std::vector<Path> paths_;
  graph::RotationOrders source_orders_, powers_, path_orders_;
};

extern template class SO2TensorProductConv<float>;
extern template class SO2TensorProductConv<double>;

}  // namespace cvgnn::nn
