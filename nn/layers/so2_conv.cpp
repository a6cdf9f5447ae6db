#include "cvgnn/nn/layers/so2_conv.h"

#include <algorithm>
#include <cstdlib>
#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/conditioned_aggregation.h"

namespace cvgnn::nn {

namespace {

template <class R>
using Path = typename SO2Conv<R>::Path;

// Every (k, k') with |k' - k| <= the limit, by output order, then input order.
template <class R>
std::vector<Path<R>> so2_paths(const graph::RotationOrders& in, const graph::RotationOrders& out,
                               int max_change) {
  if (max_change < 0)
    throw core::Error("SO2Conv: max_order_change must be >= 0, got " + std::to_string(max_change));
  std::vector<Path<R>> paths;
  for (int kp : out.distinct_orders()) {
    bool reached = false;
    for (int k : in.distinct_orders())
      if (std::abs(int64_t(kp) - k) <= max_change) {
        paths.push_back({k, kp});
        reached = true;
      }
    if (!reached)
      throw core::Error("SO2Conv: no input order of " + in.to_string() + " is within " +
                        std::to_string(max_change) + " of the output order " + std::to_string(kp));
  }
  return paths;
}

// Path p's channels: out.count(k'_p) of them, of order k_p (before) or k'_p - k_p (the powers).
template <class R>
graph::RotationOrders path_orders_of(const std::vector<Path<R>>& paths,
                                     const graph::RotationOrders& out, bool powers) {
  std::vector<graph::OrderBlock> blocks;
  for (const auto& p : paths)
    blocks.push_back({out.count(p.out_order), powers ? p.out_order - p.in_order : p.in_order});
  return graph::RotationOrders(std::move(blocks));
}

template <class R>
std::vector<int64_t> radial_widths(const std::vector<Path<R>>& paths,
                                   const graph::RotationOrders& out, const SO2ConvOptions& o) {
  int64_t channels = 0;
  for (const auto& p : paths) channels += out.count(p.out_order);
  return radial_network_widths(o.radial, o.radial_hidden, channels);
}

}  // namespace

template <class R>
SO2Conv<R>::SO2Conv(graph::RotationOrders in, graph::RotationOrders out, core::Generator& gen,
                    SO2ConvOptions options)
    : MessagePassing<R, C>(mean_or_sum(options.aggregation, "SO2Conv"), in, out),
      linear(in, path_orders_of<R>(so2_paths<R>(in, out, options.max_order_change), out, false),
             gen),
      radial(radial_widths<R>(so2_paths<R>(in, out, options.max_order_change), out, options), gen),
      options_(std::move(options)),
      paths_(so2_paths<R>(in, out, options_.max_order_change)),
      path_source_(path_orders_of<R>(paths_, out, false)),
      powers_(path_orders_of<R>(paths_, out, true)) {
  this->register_module("linear", linear);
  this->register_module("radial", radial);
}

template <class R>
core::Variable<std::complex<R>> SO2Conv<R>::forward(const core::Variable<C>& x,
                                                    const graph::Graph& graph) const {
  this->check_input(x, graph, "SO2Conv");
  return this->propagate(graph, linear.forward(x), path_source_);
}

template <class R>
Message<std::complex<R>> SO2Conv<R>::message(const EdgeInputs<C>& edges) const {
  const graph::Graph& g = edges.graph();
  check_relative_position(g, options_.attribute_column, "SO2Conv");
  const auto basis = edge_radial_basis<R>(g, options_.attribute_column, options_.radial);
  const core::Variable<R> scales = radial.forward(core::Variable<R>(*basis));
  return edges.conditioned_x_j(graph::unit_attribute_powers(g, options_.attribute_column, powers_))
      .weighted(scales);
}

template <class R>
core::Variable<std::complex<R>> SO2Conv<R>::update(const core::Variable<C>& aggregated,
                                                   const core::Variable<C>&,
                                                   const graph::Graph&) const {
  // y[k'] = sum over the paths into k' of their channels; then the output's blocks in order.
  const graph::RotationOrders& out = this->out_orders();
  const std::vector<int> orders = out.distinct_orders();
  // Paths are stored by output order, so the channel offsets follow the paths in order.
  std::vector<core::Variable<C>> summed(orders.size());
  int64_t at = 0;
  for (const Path& p : paths_) {
    const size_t o = size_t(std::find(orders.begin(), orders.end(), p.out_order) - orders.begin());
    const core::Variable<C> part = core::slice_columns(aggregated, at, at + out.count(p.out_order));
    summed[o] = summed[o].defined() ? core::Variable<C>(summed[o] + part) : part;
    at += out.count(p.out_order);
  }
  // The output's channels of order k' are summed[k'] in order; its blocks take them in turn.
  std::vector<core::Variable<C>> blocks;
  std::vector<int64_t> used(orders.size(), 0);
  for (const graph::OrderSlice& s : out.slices()) {
    const size_t o = size_t(std::find(orders.begin(), orders.end(), s.order) - orders.begin());
    blocks.push_back(out.count(s.order) == s.size()
                         ? summed[o]
                         : core::slice_columns(summed[o], used[o], used[o] + s.size()));
    used[o] += s.size();
  }
  return blocks.size() == 1 ? blocks[0] : core::concat(blocks, 1);
}

template class SO2Conv<float>;
template class SO2Conv<double>;

}  // namespace cvgnn::nn
