#include "cvgnn/nn/layers/sage_conv.h"

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/rotated_aggregation.h"
#include "cvgnn/nn/framework/aggregation_order.h"
#include "cvgnn/nn/framework/init.h"

namespace cvgnn::nn {

template <class R>
SAGEConv<R>::SAGEConv(int64_t in, int64_t out, core::Generator& gen) {
  if (in <= 0 || out <= 0) throw core::Error("SAGEConv: channel counts must be positive");
  core::Tensor<R> root = linear_uniform<R>({in, out}, in, gen);
  core::Tensor<R> neighbour = linear_uniform<R>({in + 1, out}, in + 1, gen);
  weight = this->register_parameter("weight", core::Tensor<R>::concat({root, neighbour}, 0));
  bias = this->register_parameter("bias", linear_uniform<R>({out}, in + 1, gen));
}

namespace {
template <class R>
void check_angle_mean(const graph::Graph& graph, const core::Variable<R>& angle_mean) {
  if (angle_mean.shape() != core::Shape{graph.num_nodes(), 1})
    throw core::Error("SAGEConv: angle_mean must be [N, 1], got " + angle_mean.shape().to_string());
}
}  // namespace

template <class R>
void SAGEConv<R>::check_inputs(const core::Variable<R>& x, const graph::Graph& graph,
                               const core::Variable<R>& angle_mean) const {
  const int64_t in = in_channels();
  if (x.value().rank() != 2 || x.dim(1) != in || x.dim(0) != graph.num_nodes())
    throw core::Error("SAGEConv: expects input [" + std::to_string(graph.num_nodes()) + ", " +
                      std::to_string(in) + "] for this graph, got " + x.shape().to_string());
  check_angle_mean(graph, angle_mean);
}

template <class R>
bool SAGEConv<R>::transforms_first(const graph::Graph& graph) const {
  return transform_before_aggregation(graph.num_edges(), in_channels(), out_channels());
}

template <class R>
core::Variable<R> SAGEConv<R>::transform_weight() const {
  const int64_t in = in_channels();
  return core::concat<R>({core::slice(weight, 0, in), core::slice(weight, in, 2 * in)}, 1);
}

template <class R>
core::Variable<R> SAGEConv<R>::propagate_transformed(const core::Variable<R>& z,
                                                     const graph::Graph& graph,
                                                     const core::Variable<R>& angle_mean) const {
  const int64_t in = in_channels(), out = out_channels();
  if (z.value().rank() != 2 || z.dim(0) != graph.num_nodes() || z.dim(1) != 2 * out)
    throw core::Error("SAGEConv: propagate_transformed expects z [" +
                      std::to_string(graph.num_nodes()) + ", " + std::to_string(2 * out) +
                      "], got " + z.shape().to_string());
  check_angle_mean(graph, angle_mean);
  const core::Variable<R> angle = core::slice(weight, 2 * in, 2 * in + 1);  // [1, out]
  return core::slice_columns(z, 0, out) +
         graph::mean_aggregate(core::slice_columns(z, out, 2 * out), graph) + angle_mean * angle +
         bias;
}

template <class R>
std::vector<core::Variable<R>> SAGEConv<R>::product_inputs(
    const core::Variable<R>& x, const graph::Graph& graph,
    const core::Variable<R>& angle_mean) const {
  check_inputs(x, graph, angle_mean);
  const core::Variable<R> ones(core::Tensor<R>::ones(core::Shape{x.dim(0), 1}));
  return {x, graph::mean_aggregate(x, graph), angle_mean, ones};
}

template <class R>
core::Variable<R> SAGEConv<R>::product_weight() const {
  return core::concat<R>({weight, core::reshape(bias, core::Shape{1, out_channels()})}, 0);
}

template <class R>
core::Variable<R> SAGEConv<R>::forward(const core::Variable<R>& x, const graph::Graph& graph,
                                       const core::Variable<R>& angle_mean) const {
  check_inputs(x, graph, angle_mean);
  // mean_j(x_j) W_n = mean_j(x_j W_n): transformed first, the mean runs over out channels. One
  // GEMM with [W_root | W_neighbour] reads x once.
  if (transforms_first(graph))
    return propagate_transformed(core::matmul(x, transform_weight()), graph, angle_mean);
  // [x_i ; a_i ; phi_i ; 1] [W ; b] without building the concatenation: the bias is the
  // product's last term, 1 b = b added to the sum, so the value has the bits of the product
  // plus b, without a pass over the [N, out] output to add it (nor one over its gradient to
  // sum it: the weight gradient's kernel sums b's gradient in the same pass).
  return core::matmul_concat<R>(product_inputs(x, graph, angle_mean), product_weight());
}

template <class R>
core::Variable<R> SAGEConv<R>::forward(const core::Variable<R>& x,
                                       const graph::Graph& graph) const {
  return forward(x, graph, edge_angle_mean<R>(graph));
}

template <class R>
void SAGEConv<R>::fuse(core::RowChain<R>& chain, const graph::Graph& graph) const {
  const core::Variable<R> angle_mean = edge_angle_mean<R>(graph);
  // Checked as forward checks it, on the input itself (a chain without stages holds just that).
  if (chain.empty() || chain.rows() != graph.num_nodes() || chain.cols() != in_channels())
    check_inputs(chain.run(), graph, angle_mean);
  if (transforms_first(graph)) {
    chain.then_product(transform_weight());
    chain = core::RowChain<R>({propagate_transformed(chain.run(), graph, angle_mean)});
  } else {
    chain = core::RowChain<R>(product_inputs(chain.run(), graph, angle_mean));
    chain.then_product(product_weight());
  }
}

template <class R>
core::Variable<R> edge_angle_mean(const graph::Graph& graph) {
  // The graph computes the mean once with its frames; this only casts it.
  const std::vector<double>& mean = graph.in_angle_mean();
  auto cast = core::Tensor<R>::uninitialized(core::Shape{graph.num_nodes(), 1});
  for (int64_t i = 0; i < graph.num_nodes(); ++i) cast[i] = static_cast<R>(mean[i]);
  return core::Variable<R>(std::move(cast));
}

template class SAGEConv<float>;
template class SAGEConv<double>;
template core::Variable<float> edge_angle_mean<float>(const graph::Graph&);
template core::Variable<double> edge_angle_mean<double>(const graph::Graph&);

}  // namespace cvgnn::nn
