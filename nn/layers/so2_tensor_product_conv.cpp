#include "cvgnn/nn/layers/so2_tensor_product_conv.h"

#include <algorithm>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/conditioned_aggregation.h"

namespace cvgnn::nn {

namespace {

template <class R>
using Path = typename SO2TensorProductConv<R>::Path;

// Every (input block, power) whose order is among the outputs, by power, then by block.
template <class R>
std::vector<Path<R>> tensor_product_paths(const graph::RotationOrders& in,
                                          const graph::RotationOrders& out, int max_power) {
  if (max_power < 0)
    throw core::Error("SO2TensorProductConv: max_power must be >= 0, got " +
                      std::to_string(max_power));
  const std::vector<int> targets = out.distinct_orders();
  std::vector<Path<R>> paths;
  for (int a = -max_power; a <= max_power; ++a)
    for (const graph::OrderSlice& s : in.slices())
      if (std::find(targets.begin(), targets.end(), s.order + a) != targets.end())
        paths.push_back({s.order, a, s.begin, s.end});
  for (int k : targets) {
    bool reached = false;
    for (const auto& p : paths) reached = reached || p.order + p.power == k;
    if (!reached)
      throw core::Error("SO2TensorProductConv: no path reaches the output order " +
                        std::to_string(k) + " from the inputs " + in.to_string() +
                        " with powers |a| <= " + std::to_string(max_power));
  }
  return paths;
}

// The orders of the paths' channels: before the product (k) or after it (k + a), or the powers.
enum class PathPart { kSource, kPower, kProduct };
template <class R>
graph::RotationOrders path_orders_of(const std::vector<Path<R>>& paths, PathPart part) {
  std::vector<graph::OrderBlock> blocks;
  for (const auto& p : paths)
    blocks.push_back({p.end - p.begin, part == PathPart::kSource  ? p.order
                                       : part == PathPart::kPower ? p.power
                                                                  : p.order + p.power});
  return graph::RotationOrders(std::move(blocks));
}

template <class R>
std::vector<int64_t> radial_widths(const std::vector<Path<R>>& paths,
                                   const TensorProductOptions& o) {
  int64_t channels = 0;
  for (const auto& p : paths) channels += p.end - p.begin;
  std::vector<int64_t> widths = radial_network_widths(o.radial, o.radial_hidden, channels);
  widths[0] += static_cast<int64_t>(o.invariant_columns.size());
  return widths;
}

}  // namespace

template <class R>
SO2TensorProductConv<R>::SO2TensorProductConv(graph::RotationOrders in, graph::RotationOrders out,
                                              core::Generator& gen, TensorProductOptions options)
    : MessagePassing<R, C>(mean_or_sum(options.aggregation, "SO2TensorProductConv"), in, out),
      radial(radial_widths<R>(tensor_product_paths<R>(in, out, options.max_power), options), gen),
      linear(path_orders_of<R>(tensor_product_paths<R>(in, out, options.max_power),
                               PathPart::kProduct),
             out, gen),
      options_(std::move(options)),
      paths_(tensor_product_paths<R>(in, out, options_.max_power)),
      source_orders_(path_orders_of<R>(paths_, PathPart::kSource)),
      powers_(path_orders_of<R>(paths_, PathPart::kPower)),
      path_orders_(path_orders_of<R>(paths_, PathPart::kProduct)) {
  this->register_module("radial", radial);
  this->register_module("linear", linear);
}

template <class R>
core::Variable<std::complex<R>> SO2TensorProductConv<R>::forward(const core::Variable<C>& x,
                                                                 const graph::Graph& graph) const {
  this->check_input(x, graph, "SO2TensorProductConv");
  // Each path's input channels, side by side ([N, P]).
  std::vector<core::Variable<C>> parts;
  for (const Path& p : paths_) parts.push_back(core::slice_columns(x, p.begin, p.end));
  const core::Variable<C> inputs = parts.size() == 1 ? parts[0] : core::concat(parts, 1);
  return this->propagate(graph, inputs, source_orders_);
}

template <class R>
Message<std::complex<R>> SO2TensorProductConv<R>::message(const EdgeInputs<C>& edges) const {
  const graph::Graph& g = edges.graph();
  check_relative_position(g, options_.attribute_column, "SO2TensorProductConv");
  const auto basis = edge_radial_basis<R>(g, options_.attribute_column, options_.radial);
  core::Variable<R> inputs(*basis);
  if (!options_.invariant_columns.empty()) {
    // [E, B + K]: the basis, then the real part of each chosen order-0 column.
    const core::Tensor<core::cdouble>& attributes = g.edge_attributes();
    const int64_t e = g.num_edges(), b = basis->shape()[1], d = attributes.shape()[1];
    const int64_t k = static_cast<int64_t>(options_.invariant_columns.size());
    for (int64_t c : options_.invariant_columns)
      if (c < 0 || c >= d || g.edge_attribute_orders().order(c) != 0)
        throw core::Error("SO2TensorProductConv: invariant column " + std::to_string(c) +
                          " is not an order-0 column of the graph's edge attributes " +
                          g.edge_attribute_orders().to_string());
    core::Tensor<R> all(core::Shape{e, b + k});
    for (int64_t r = 0; r < e; ++r) {
      for (int64_t q = 0; q < b; ++q) all[r * (b + k) + q] = (*basis)[r * b + q];
      for (int64_t q = 0; q < k; ++q)
        all[r * (b + k) + b + q] =
            static_cast<R>(attributes[r * d + options_.invariant_columns[q]].real());
    }
    inputs = core::Variable<R>(std::move(all));
  }
  const core::Variable<R> weights = radial.forward(inputs);
  return edges.conditioned_x_j(graph::unit_attribute_powers(g, options_.attribute_column, powers_))
      .weighted(weights);
}

template <class R>
core::Variable<std::complex<R>> SO2TensorProductConv<R>::update(const core::Variable<C>& aggregated,
                                                                const core::Variable<C>&,
                                                                const graph::Graph&) const {
  return linear.forward(aggregated);
}

template class SO2TensorProductConv<float>;
template class SO2TensorProductConv<double>;

}  // namespace cvgnn::nn
