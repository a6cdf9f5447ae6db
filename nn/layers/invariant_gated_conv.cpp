#include "cvgnn/nn/layers/invariant_gated_conv.h"

#include <string>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/conditioned_aggregation.h"
#include "cvgnn/graph/scatter.h"

namespace cvgnn::nn {

namespace {

std::vector<int64_t> gate_widths(const graph::RotationOrders& in, const graph::RotationOrders& out,
                                 const GatedConvOptions& o) {
  if (o.use_lengths) o.radial.check();
  std::vector<int64_t> widths{3 * in.dim() + (o.use_lengths ? o.radial.count : 0)};
  widths.insert(widths.end(), o.hidden.begin(), o.hidden.end());
  widths.push_back(out.dim());
  if (in.dim() < 1 || out.dim() < 1)
    throw core::Error("InvariantGatedConv: needs at least one input and one output channel");
  return widths;
}

}  // namespace

template <class R>
InvariantGatedConv<R>::InvariantGatedConv(graph::RotationOrders in, graph::RotationOrders out,
                                          core::Generator& gen, GatedConvOptions options)
    : MessagePassing<R, C>(mean_or_sum(options.aggregation, "InvariantGatedConv"), in, out),
      linear(in, out, gen),
      gate(gate_widths(in, out, options), gen),
      options_(std::move(options)) {
  this->register_module("linear", linear);
  this->register_module("gate", gate);
}

namespace {

// The invariants' column blocks: |x_i|, |x_j|, Re(conj(x_i) rot x_j) and the radial basis.
template <class R>
std::vector<core::Variable<R>> invariant_blocks(const core::Variable<std::complex<R>>& x,
                                                const graph::Graph& graph,
                                                const graph::RotationOrders& orders,
                                                const GatedConvOptions& options) {
  const core::Variable<R> modulus = core::abs(x);
  std::vector<core::Variable<R>> parts{
      graph::gather_target(modulus, graph), graph::gather_source(modulus, graph),
      core::real(graph::pair_products(x, x, graph, orders, orders.dim()))};
  if (options.use_lengths) {
    check_relative_position(graph, options.attribute_column, "InvariantGatedConv");
    parts.push_back(
        core::Variable<R>(*edge_radial_basis<R>(graph, options.attribute_column, options.radial)));
  }
  return parts;
}

}  // namespace

template <class R>
core::Variable<R> InvariantGatedConv<R>::edge_invariants(const core::Variable<C>& x,
                                                         const graph::Graph& graph) const {
  return core::concat(invariant_blocks<R>(x, graph, this->in_orders(), options_), 1);
}

template <class R>
core::Variable<std::complex<R>> InvariantGatedConv<R>::forward(const core::Variable<C>& x,
                                                               const graph::Graph& graph) const {
  this->check_input(x, graph, "InvariantGatedConv");
  // Both x (for the gates) and h = x W (the messages) reach message(), side by side.
  return this->propagate(graph,
                         core::concat(std::vector<core::Variable<C>>{x, linear.forward(x)}, 1),
                         this->in_orders() + this->out_orders());
}

template <class R>
Message<std::complex<R>> InvariantGatedConv<R>::message(const EdgeInputs<C>& edges) const {
  const int64_t in = this->in_channels(), out = this->out_channels();
  const core::Variable<C> x = core::slice_columns(edges.x(), 0, in);
  const core::Variable<C> h = core::slice_columns(edges.x(), in, in + out);
  // The gate network's first layer reads the invariants' blocks side by side, unconcatenated.
  const core::Variable<R> gates =
      gate.forward(invariant_blocks<R>(x, edges.graph(), this->in_orders(), options_));
  return Message<C>::conditioned_source(h, this->out_orders(), {}).weighted(gates);
}

template class InvariantGatedConv<float>;
template class InvariantGatedConv<double>;

}  // namespace cvgnn::nn
