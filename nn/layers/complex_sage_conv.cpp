#include "cvgnn/nn/layers/complex_sage_conv.h"

#include "cvgnn/core/ops.h"
#include "cvgnn/nn/framework/aggregation_order.h"

namespace cvgnn::nn {

namespace {
template <class C>
void check_input(const core::Variable<C>& x, int64_t in, const char* layer) {
  if (x.value().rank() != 2 || x.dim(1) != in)
    throw core::Error(std::string(layer) + ": expects input [N, " + std::to_string(in) + "], got " +
                      x.shape().to_string());
}
}  // namespace

template <class R>
ComplexLinear<R>::ComplexLinear(int64_t in, int64_t out, core::Generator& gen, ComplexInit init) {
  weight = this->register_parameter("weight", complex_weight<R>(in, out, init, gen));
}

template <class R>
core::Variable<std::complex<R>> ComplexLinear<R>::forward(const core::Variable<C>& x) const {
  check_input(x, in_channels(), "ComplexLinear");
  return core::matmul(x, weight);
}

template <class R>
ComplexSAGEConv<R>::ComplexSAGEConv(int64_t in, int64_t out, core::Generator& gen, ComplexInit init)
    : MessagePassing<R, C>(Aggregation::kMean, graph::RotationOrders::uniform(in, 1),
                           graph::RotationOrders::uniform(out, 1)) {
  // fan_in of W is 2 in: it sees [x_i ; a_i].
  weight = this->register_parameter("weight", complex_weight<R>(2 * in, out, init, gen));
}

template <class R>
bool ComplexSAGEConv<R>::transforms_first(const graph::Graph& graph) const {
  return transform_before_aggregation(graph.num_edges(), this->in_channels(), this->out_channels());
}

template <class R>
core::Variable<std::complex<R>> ComplexSAGEConv<R>::transform_weight() const {
  const int64_t in = this->in_channels();
  return core::concat<C>({core::slice(weight, 0, in), core::slice(weight, in, 2 * in)}, 1);
}

template <class R>
core::Variable<std::complex<R>> ComplexSAGEConv<R>::propagate_transformed(
    const core::Variable<C>& z, const graph::Graph& graph) const {
  const int64_t out = this->out_channels();
  if (z.value().rank() != 2 || z.dim(0) != graph.num_nodes() || z.dim(1) != 2 * out)
    throw core::Error("ComplexSAGEConv: propagate_transformed expects z [" +
                      std::to_string(graph.num_nodes()) + ", " + std::to_string(2 * out) +
                      "], got " + z.shape().to_string());
  const auto neighbour =
      Message<C>::rotated_source(core::slice_columns(z, out, 2 * out), this->out_orders());
  return core::slice_columns(z, 0, out) + aggregate(neighbour, graph, this->aggregation());
}

template <class R>
std::vector<core::Variable<std::complex<R>>> ComplexSAGEConv<R>::product_inputs(
    const core::Variable<C>& x, const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexSAGEConv");
  return {x,
          aggregate(Message<C>::rotated_source(x, this->in_orders()), graph, this->aggregation())};
}

template <class R>
core::Variable<std::complex<R>> ComplexSAGEConv<R>::forward(const core::Variable<C>& x,
                                                            const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexSAGEConv");
  // mean_j(rot_ij x_j) W_n = mean_j(rot_ij (x_j W_n)): transformed first, the mean runs over out
  // channels. One GEMM with [W_self | W_neighbour] reads x once; the propagated tensor is x W_n.
  if (transforms_first(graph))
    return propagate_transformed(core::matmul(x, transform_weight()), graph);
  return this->propagate(graph, x);
}

template <class R>
void ComplexSAGEConv<R>::fuse(core::RowChain<C>& chain, const graph::Graph& graph) const {
  this->check_input(chain, graph, "ComplexSAGEConv");
  if (transforms_first(graph)) {
    // x W is the last stage of the pending chain; only [z_self | z_n] is written.
    chain.then_product(transform_weight());
    chain = core::RowChain<C>({propagate_transformed(chain.run(), graph)});
  } else {
    // [x, a] W is the first stage of the next chain, which the layers after it extend.
    chain = core::RowChain<C>(product_inputs(chain.run(), graph));
    chain.then_product(weight);
  }
}

template <class R>
core::Variable<std::complex<R>> ComplexSAGEConv<R>::update(const core::Variable<C>& aggregated,
                                                           const core::Variable<C>& x,
                                                           const graph::Graph&) const {
  return core::matmul_concat(x, aggregated, weight);
}

template class ComplexLinear<float>;
template class ComplexLinear<double>;
template class ComplexSAGEConv<float>;
template class ComplexSAGEConv<double>;

}  // namespace cvgnn::nn
