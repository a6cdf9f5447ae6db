// The edge-conditioned aggregations (conditioned_aggregation.h): checks, the segment plan, and
// the forward and backward passes of conditioned_kernels.h.
#include "cvgnn/graph/conditioned_aggregation.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/conditioned_kernels.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/feature_checks.h"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;
using detail::check_edge_weights;
using detail::check_node_features;
using detail::ConditionedPlan;
using detail::EdgeDot;
using detail::in_slots;
using detail::out_slots;
using detail::row_size;
using detail::UnitScale;

[[noreturn]] void fail(const char* op, const std::string& what) {
  throw Error(std::string(op) + ": " + what);
}

// The plan of `orders` in `heads` heads times the attribute's powers, checked against the graph;
// its factor tables kept in Graph::memo under the attribute's constant key, if it has one.
std::shared_ptr<ConditionedPlan> plan_for(const Graph& graph, const RotationOrders& orders,
                                          const EdgeAttributePowers& attribute, int64_t heads,
                                          const char* op) {
  const RotationOrders& powers = attribute.powers;
  const int64_t channels = orders.dim();
  if (powers.dim() != 0 && powers.dim() != channels)
    fail(op, "the attribute powers " + powers.to_string() + " describe " +
                 std::to_string(powers.dim()) + " channels; they must describe the " +
                 std::to_string(channels) + " channels of the features, or none");
  const bool powered = powers.dim() != 0 && !powers.is_invariant();
  const cdouble* r = nullptr;
  if (powered) {
    if (!attribute.attribute)
      fail(op, "the attribute powers " + powers.to_string() +
                   " multiply channels by an edge attribute, and none is given");
    const Shape& as = attribute.attribute->shape();
    if ((as.rank() != 1 && !(as.rank() == 2 && as[1] == 1)) || as[0] != graph.num_edges())
      fail(op, "the edge attribute of shape " + as.to_string() + " must be [" +
                   std::to_string(graph.num_edges()) + "] or [" +
                   std::to_string(graph.num_edges()) + ", 1] (one value per edge)");
    r = attribute.attribute->data();
  }
  const auto table = [&](int order, int power) -> std::shared_ptr<const std::vector<cdouble>> {
    const auto make = [&] { return detail::factor_table(graph, r, order, power); };
    // rot^k alone is a constant of every graph with rotations; with a power, of the graph only
    // under the attribute's constant key.
    if (power == 0)
      return graph.memo<std::vector<cdouble>>("cvgnn.rotation_powers.order" + std::to_string(order),
                                              make);
    if (attribute.constant_key.empty()) return std::make_shared<const std::vector<cdouble>>(make());
    return graph.memo<std::vector<cdouble>>(attribute.constant_key + ".cvgnn.factors.order" +
                                                std::to_string(order) + ".power" +
                                                std::to_string(power),
                                            make);
  };
  return detail::make_conditioned_plan(orders, powered ? powers : RotationOrders{}, heads, graph,
                                       table);
}

// The Graph::memo key of a value derived from column `column` of the graph's edge attributes:
// it names the attributes (EdgeAttributes::id), since graphs that share the memo may carry other
// attributes.
std::string attribute_key(const Graph& graph, const char* what, int64_t column) {
  return std::string("cvgnn.") + what + ".attributes" +
         std::to_string(graph.edge_attributes_ptr()->id) + ".column" + std::to_string(column);
}

// Column `column` of the graph's edge attributes as [E], or its unit vectors, or its lengths.
void check_column(const Graph& graph, int64_t column, const char* op) {
  const Tensor<cdouble>& a = graph.edge_attributes();  // throws if absent
  const int64_t width = a.shape().rank() == 2 ? a.shape()[1] : 1;
  if (column < 0 || column >= width)
    fail(op, "column " + std::to_string(column) + " is outside the graph's " +
                 std::to_string(width) + " edge attribute columns");
}

}  // namespace

RotationOrders conditioned_orders(const RotationOrders& orders,
                                  const RotationOrders& attribute_powers, int attribute_order) {
  if (attribute_powers.dim() == 0) return orders;
  if (attribute_powers.dim() != orders.dim())
    throw Error("conditioned_orders: attribute_powers " + attribute_powers.to_string() +
                " describe " + std::to_string(attribute_powers.dim()) + " channels, the orders " +
                orders.to_string() + " " + std::to_string(orders.dim()));
  const std::vector<int> k = orders.channel_orders(), p = attribute_powers.channel_orders();
  std::vector<OrderBlock> blocks;
  for (size_t c = 0; c < k.size(); ++c) blocks.push_back({1, k[c] + p[c] * attribute_order});
  return RotationOrders(std::move(blocks));
}

RotationOrders conditioned_orders(const RotationOrders& orders,
                                  const EdgeAttributePowers& attribute) {
  return conditioned_orders(orders, attribute.powers, attribute.order);
}

std::shared_ptr<const Tensor<cdouble>> edge_attribute_column(const Graph& graph, int64_t column) {
  check_column(graph, column, "edge_attribute_column");
  return graph.memo<Tensor<cdouble>>(attribute_key(graph, "edge_attribute", column), [&] {
    const Tensor<cdouble>& a = graph.edge_attributes();
    const int64_t e = graph.num_edges(), width = a.numel() / std::max<int64_t>(e, 1);
    Tensor<cdouble> out(Shape{e});
    for (int64_t k = 0; k < e; ++k) out[k] = a[k * width + column];
    return out;
  });
}

std::shared_ptr<const Tensor<cdouble>> unit_edge_attribute(const Graph& graph, int64_t column) {
  check_column(graph, column, "unit_edge_attribute");
  return graph.memo<Tensor<cdouble>>(attribute_key(graph, "unit_edge_attribute", column), [&] {
    Tensor<cdouble> out = *edge_attribute_column(graph, column);
    for (int64_t k = 0; k < out.numel(); ++k) {
      const double length = std::abs(out[k]);
      out[k] = length > 0 ? out[k] / length : cdouble(0.0, 0.0);
    }
    return out;
  });
}

std::shared_ptr<const Tensor<double>> edge_attribute_length(const Graph& graph, int64_t column) {
  check_column(graph, column, "edge_attribute_length");
  return graph.memo<Tensor<double>>(attribute_key(graph, "edge_attribute_length", column), [&] {
    const Tensor<cdouble>& r = *edge_attribute_column(graph, column);
    Tensor<double> out(Shape{r.numel(), 1});
    for (int64_t k = 0; k < r.numel(); ++k) out[k] = std::abs(r[k]);
    return out;
  });
}

EdgeAttributePowers unit_attribute_powers(const Graph& graph, int64_t column,
                                          RotationOrders powers) {
  auto unit = unit_edge_attribute(graph, column);
  return {std::move(unit), std::move(powers), attribute_key(graph, "unit_edge_attribute", column),
          graph.edge_attribute_orders().order(column)};
}

template <class T, class W>
Variable<T> conditioned_aggregate(const Variable<T>& x, const Graph& graph,
                                  const RotationOrders& orders, Reduction reduction,
                                  const Variable<W>& edge_weights,
                                  const EdgeAttributePowers& attribute) {
  static_assert(core::is_complex_v<T>, "conditioned_aggregate: complex node features");
  static_assert(std::is_same_v<W, T> || std::is_same_v<W, core::real_t<T>>,
                "conditioned_aggregate: real or complex weights of the features' precision");
  using R = core::real_t<T>;
  const char* op = "conditioned_aggregate";
  const Tensor<T>& xv = x.value();
  const int64_t channels = check_node_features(xv, graph, orders, op, "x");
  const bool weighted = edge_weights.defined();
  const int64_t heads =
      weighted ? check_edge_weights(edge_weights.shape(), graph, channels, op) : 1;
  auto plan = plan_for(graph, orders, attribute, heads, op);
  const bool mean = reduction == Reduction::kMean;
  const Topology& t = graph.topology();
  const double* inv = t.inv_in_count.data();
  const W* wv = weighted ? edge_weights.value().data() : nullptr;
  auto out = Tensor<T>::uninitialized(xv.shape());
  const auto row_scale = [inv, mean](int64_t r) { return mean ? inv[r] : 1.0; };
  detail::conditioned_rows<R, false, false>(*plan, t.num_nodes, in_slots(t), wv, UnitScale{},
                                            row_scale, xv.data(), out.data(), channels);
  Node<T>* px = x.node();
  Node<W>* pw = weighted ? edge_weights.node() : nullptr;
  auto backward = [px, pw, plan = std::move(plan), topo = graph.topology_ptr(),
                   frames = graph.edge_frames_ptr(), mean, channels](Node<T>& self) {
    const Topology& t = *topo;
    const double* inv = t.inv_in_count.data();
    const W* w = pw ? pw->value.data() : nullptr;
    if (px->requires_grad) {
      auto g = Tensor<T>::uninitialized(px->value.shape());
      const int64_t* out_dst = t.out_dst.data();
      const auto run = [&](auto slot_scale) {
        detail::conditioned_rows<R, true, true>(*plan, t.num_nodes, out_slots(t), w, slot_scale,
                                                UnitScale{}, self.grad.data(), g.data(), channels);
      };
      if (mean)
        run([inv, out_dst](int64_t k) { return inv[out_dst[k]]; });
      else
        run(UnitScale{});
      core::send_grad(px, std::move(g));
    }
    if (pw && pw->requires_grad) {
      auto gw = Tensor<W>::uninitialized(pw->value.shape());
      const auto row_scale = [inv, mean](int64_t r) { return mean ? inv[r] : 1.0; };
      detail::edge_dots<R, EdgeDot::kWeightGradient>(*plan, t.num_nodes, in_slots(t), row_scale,
                                                     self.grad.data(), px->value.data(), gw.data(),
                                                     channels);
      core::send_grad(pw, std::move(gw));
    }
  };
  if (weighted) return core::make_result<T>(std::move(out), std::move(backward), x, edge_weights);
  return core::make_result<T>(std::move(out), std::move(backward), x);
}

template <class T>
Variable<T> pair_products(const Variable<T>& q, const Variable<T>& p, const Graph& graph,
                          const RotationOrders& orders, int64_t heads,
                          const EdgeAttributePowers& attribute) {
  static_assert(core::is_complex_v<T>, "pair_products: complex node features");
  using R = core::real_t<T>;
  const char* op = "pair_products";
  const Tensor<T>& pv = p.value();
  const int64_t channels = check_node_features(pv, graph, orders, op, "p");
  if (q.shape() != p.shape())
    fail(op, "q of shape " + q.shape().to_string() + " and p of shape " + p.shape().to_string() +
                 " must have the same shape");
  if (heads < 1 || channels % heads != 0)
    fail(op, std::to_string(heads) + " heads must be at least 1 and divide the " +
                 std::to_string(channels) + " channels");
  auto plan = plan_for(graph, orders, attribute, heads, op);
  const Topology& t = graph.topology();
  auto z = Tensor<T>::uninitialized(Shape{graph.num_edges(), heads});
  detail::edge_dots<R, EdgeDot::kPairProduct>(*plan, t.num_nodes, in_slots(t), UnitScale{},
                                              q.value().data(), pv.data(), z.data(), channels);
  Node<T>* pq = q.node();
  Node<T>* pp = p.node();
  auto backward = [pq, pp, plan = std::move(plan), topo = graph.topology_ptr(),
                   frames = graph.edge_frames_ptr(), channels](Node<T>& self) {
    const Topology& t = *topo;
    const T* gz = self.grad.data();
    // z = sum conj(q_i) t p_j: grad q_i = sum_{e -> i} conj(gz_e) t_e p_j (by destination),
    // grad p_j = sum_{e: j ->} gz_e conj(t_e) q_i (by source).
    if (pq->requires_grad) {
      auto g = Tensor<T>::uninitialized(pq->value.shape());
      detail::conditioned_rows<R, false, true>(*plan, t.num_nodes, in_slots(t), gz, UnitScale{},
                                               UnitScale{}, pp->value.data(), g.data(), channels);
      core::send_grad(pq, std::move(g));
    }
    if (pp->requires_grad) {
      auto g = Tensor<T>::uninitialized(pp->value.shape());
      detail::conditioned_rows<R, true, false>(*plan, t.num_nodes, out_slots(t), gz, UnitScale{},
                                               UnitScale{}, pq->value.data(), g.data(), channels);
      core::send_grad(pp, std::move(g));
    }
  };
  return core::make_result<T>(std::move(z), std::move(backward), q, p);
}

#define CVGNN_INSTANTIATE(T)                                                                       \
  template Variable<T> conditioned_aggregate(const Variable<T>&, const Graph&,                     \
                                             const RotationOrders&, Reduction, const Variable<T>&, \
                                             const EdgeAttributePowers&);                          \
  template Variable<T> conditioned_aggregate(                                                      \
      const Variable<T>&, const Graph&, const RotationOrders&, Reduction,                          \
      const Variable<core::real_t<T>>&, const EdgeAttributePowers&);                               \
  template Variable<T> pair_products(const Variable<T>&, const Variable<T>&, const Graph&,         \
                                     const RotationOrders&, int64_t, const EdgeAttributePowers&);
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
