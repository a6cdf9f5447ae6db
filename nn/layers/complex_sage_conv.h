// ComplexSAGEConv: the paper's frame-equivariant GraphSAGE layer (Methods, SPEC.md section 2).
//   m_ij = rot_ij * x_j              message from j, rotated into i's frame
//   a_i  = mean_{j -> i} m_ij        0 for a node with no incoming edge
//   y_i  = W [x_i ; a_i]             complex W, no bias (a bias would break equivariance)
// Stored as weight [2 in, out] with rows [self ; neighbour], so y = [x, a] @ weight. A narrowing
// layer on a large enough graph computes the same y as x W_self + mean_j(rot_ij (x_j W_neighbour)),
// which aggregates out channels instead of in (aggregation_order.h).
// Written on MessagePassing (mean aggregation of the lazy message rot_ij x_j, update
// W [x_i ; a_i]), so it runs the same fused kernel a user layer written that way runs.
// ComplexLinear is the same without aggregation.
#pragma once

#include <complex>
#include <vector>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/framework/init.h"
#include "cvgnn/nn/framework/message_passing.h"

namespace cvgnn::nn {

template <class R>
class ComplexLinear : public Module<R> {
 public:
  using C = std::complex<R>;
  ComplexLinear(int64_t in, int64_t out, core::Generator& gen, ComplexInit init = ComplexInit::He);
  core::Variable<C> forward(const core::Variable<C>& x) const;  // [N, in] -> [N, out]
  int64_t in_channels() const { return weight.dim(0); }
  int64_t out_channels() const { return weight.dim(1); }

  core::Variable<C> weight;  // [in, out]
};

template <class R>
class ComplexSAGEConv : public MessagePassing<R, std::complex<R>> {
 public:
  using C = std::complex<R>;
  ComplexSAGEConv(int64_t in, int64_t out, core::Generator& gen,
                  ComplexInit init = ComplexInit::He);
  // x: [N, in] complex features (order 1), each in its node's frame; the graph must carry
  // rotations.
  core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const override;

  // Inference (GraphLayer::fuse): the product joins the row-local stages around it.
  void fuse(core::RowChain<C>& chain, const graph::Graph& graph) const override;

  // The layer as a product with what comes before and after it (what fuse appends).
  // forward(x, graph) is, with the same ops and bits,
  //   transforms_first(graph):  propagate_transformed(x transform_weight(), graph)
  //   otherwise:                [product_inputs(x, graph)] weight  (= [x, a] W).
  bool transforms_first(const graph::Graph& graph) const;
  core::Variable<C> transform_weight() const;  // [W_self | W_neighbour]: [in, 2 out]
  // z_self + mean_j(rot_ij z_n) for z = [z_self | z_n] = x transform_weight(): [N, 2 out].
  core::Variable<C> propagate_transformed(const core::Variable<C>& z,
                                          const graph::Graph& graph) const;
  // {x, a} with a_i = mean_j(rot_ij x_j).
  std::vector<core::Variable<C>> product_inputs(const core::Variable<C>& x,
                                                const graph::Graph& graph) const;

  core::Variable<C> weight;  // [2 in, out]: rows 0..in-1 act on x_i, rows in..2in-1 on a_i

 protected:
  Message<C> message(const EdgeInputs<C>& edges) const override { return edges.rotated_x_j(); }
  core::Variable<C> update(const core::Variable<C>& aggregated, const core::Variable<C>& x,
                           const graph::Graph& graph) const override;
};

extern template class ComplexLinear<float>;
extern template class ComplexLinear<double>;
extern template class ComplexSAGEConv<float>;
extern template class ComplexSAGEConv<double>;

}  // namespace cvgnn::nn
