// SAGEConv: the real GraphSAGE baseline of the paper, with the edge angle appended to each
// message so that it is not deprived of frame information (SPEC.md section 2):
//   m_ij = [x_j ; phi_ij],  a_i = mean_{j -> i} m_ij,  y_i = W [x_i ; a_i] + b.
// Stored as weight [2 in + 1, out] with rows [self ; neighbour mean ; angle mean] and bias [out].
// A narrowing layer on a large enough graph computes the same y with the neighbour mean taken
// after its linear map (aggregation_order.h).
// Initialised like PyG's SAGEConv (two nn.Linear: the root part with fan_in = in, the
// aggregated part and the bias with fan_in = in + 1). It is not frame-invariant.
#pragma once

#include <vector>

#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

template <class R>
class SAGEConv : public GraphLayer<R, R> {
 public:
  SAGEConv(int64_t in, int64_t out, core::Generator& gen);
  // As a graph stage: the angle mean comes from the graph (computed once per graph).
  core::Variable<R> forward(const core::Variable<R>& x, const graph::Graph& graph) const override;
  // x: [N, in] real. angle_mean: [N, 1], the mean incoming edge angle of each node
  // (edge_angle_mean(graph)); it is the same for every layer, so a model computes it once.
  core::Variable<R> forward(const core::Variable<R>& x, const graph::Graph& graph,
                            const core::Variable<R>& angle_mean) const;
  // Throws core::Error unless x is [graph.num_nodes(), in_channels()] and angle_mean [N, 1].
  void check_inputs(const core::Variable<R>& x, const graph::Graph& graph,
                    const core::Variable<R>& angle_mean) const;
  int64_t in_channels() const override { return (weight.dim(0) - 1) / 2; }
  int64_t out_channels() const override { return weight.dim(1); }

  // Inference (GraphLayer::fuse): the product joins the row-local stages around it.
  void fuse(core::RowChain<R>& chain, const graph::Graph& graph) const override;

  // The layer as a product with what comes before and after it (what fuse appends).
  // forward(x, graph, angle_mean) is, with the same ops and bits,
  //   transforms_first(graph):  propagate_transformed(x transform_weight(), graph, angle_mean)
  //   otherwise:                [product_inputs(x, graph, angle_mean)] product_weight()
  //                             (= [x, a, phi, 1] [W ; b]).
  bool transforms_first(const graph::Graph& graph) const;
  core::Variable<R> transform_weight() const;  // [W_root | W_neighbour]: [in, 2 out]
  // z_root + mean_j(z_n) + phi w_phi + b for z = [z_root | z_n] = x transform_weight().
  core::Variable<R> propagate_transformed(const core::Variable<R>& z, const graph::Graph& graph,
                                          const core::Variable<R>& angle_mean) const;
  // {x, a, phi, 1}: a_i = mean_j(x_j), phi = angle_mean, a column of ones for the bias.
  std::vector<core::Variable<R>> product_inputs(const core::Variable<R>& x,
                                                const graph::Graph& graph,
                                                const core::Variable<R>& angle_mean) const;
  core::Variable<R> product_weight() const;  // [W ; b]: [2 in + 2, out]

  core::Variable<R> weight;  // [2 in + 1, out]
  core::Variable<R> bias;    // [out]
};

// mean_{j -> i} phi_ij as an [N, 1] constant (0 for nodes without incoming edges).
template <class R>
core::Variable<R> edge_angle_mean(const graph::Graph& graph);

extern template class SAGEConv<float>;
extern template class SAGEConv<double>;

}  // namespace cvgnn::nn
