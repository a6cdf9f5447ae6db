// Kernels of the rotated aggregations (rotated_aggregation.h). rotated_mean and mean_aggregate
// stream a CSR: for each output row, a short list of (input row, weight) pairs (csr_kernels.h).
// rotated_aggregate's general case runs the segment kernels of rotated_kernels.h and, for its
// weights, rotated_weight_gradient.h.
#include "cvgnn/graph/rotated_aggregation.h"

#include <algorithm>
#include <complex>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/rotated_kernels.h"
#include "cvgnn/graph/detail/rotated_weight_gradient.h"

namespace cvgnn::graph {

namespace {

using core::cdouble;
using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;
using detail::aggregate_input_gradient;
using detail::aggregate_rows;
using detail::check_node_features;
using detail::check_orders_dtype;
using detail::check_orders_fit;
using detail::check_rows;
using detail::coefficient_table;
using detail::csr_complex_weighted;
using detail::csr_real_weighted;
using detail::kLanes;
using detail::make_plan;
using detail::Plan;
using detail::reals;
using detail::row_size;
using detail::Segment;
using detail::UnitScale;
using detail::uses_coefficient_table;
using detail::weight_gradient;

// A CSR with its rows stored in the order the kernels visit them: windows of kWindow rows, each
// window's rows by their number of slots (a counting sort, so stable). Consecutive rows then
// loop over as many slots as each other, and the loop's exit is predicted; the slots stay one
// sequential stream. `row[i]` is the node of position i. A row's sum is formed exactly as in the
// graph's own CSR (the same slots in the same order), so the results keep their bits.
struct OrderedCsr {
  static constexpr int64_t kWindow = 1024, kBins = 64, kMinNodes = int64_t(1) << 14;
  std::vector<int64_t> ptr, other, row;
  std::vector<std::complex<float>> coefficient;

  // c: the per-slot coefficients to carry along, or null.
  OrderedCsr(const std::vector<int64_t>& p, const std::vector<int64_t>& o,
             const std::complex<float>* c = nullptr) {
    const int64_t n = int64_t(p.size()) - 1;
    row.resize(size_t(std::max<int64_t>(n, 0)));
    for (int64_t w0 = 0; w0 < n; w0 += kWindow) {
      const int64_t w1 = std::min(n, w0 + kWindow);
      int64_t start[kBins + 2] = {};  // bins 0 .. kBins (kBins slots or more)
      for (int64_t r = w0; r < w1; ++r) ++start[std::min(p[r + 1] - p[r], kBins) + 1];
      for (int64_t b = 0; b <= kBins; ++b) start[b + 1] += start[b];
      int64_t* out = row.data() + w0;
      for (int64_t r = w0; r < w1; ++r) out[start[std::min(p[r + 1] - p[r], kBins)]++] = r;
      std::stable_sort(out + start[kBins - 1], out + (w1 - w0),
                       [&p](int64_t a, int64_t b) { return p[a + 1] - p[a] < p[b + 1] - p[b]; });
    }
    ptr.resize(size_t(n + 1));
    other.resize(o.size());
    if (c) coefficient.resize(o.size());
    int64_t at = 0;
    for (int64_t i = 0; i < n; ++i) {
      ptr[size_t(i)] = at;
      for (int64_t k = p[row[i]]; k < p[row[i] + 1]; ++k, ++at) {
        other[size_t(at)] = o[size_t(k)];
        if (c) coefficient[size_t(at)] = c[k];
      }
    }
    if (n >= 0) ptr[size_t(n)] = at;
  }
};

// The coefficient tables (segmented_csr's one-segment path) of weights that are a constant of
// the graph, from Graph::memo under `key`: built on first use exactly as segmented_csr builds
// them per call, so the same bits. Both null when there is no key or the plan has no table.
template <class R>
struct CachedTables {
  std::shared_ptr<const core::Storage<R>> in, out;
};

template <class T>
CachedTables<core::real_t<T>> cached_tables(const Graph& graph, const Plan& plan, bool mean,
                                            const core::real_t<T>* w, std::string_view key) {
  using R = core::real_t<T>;
  using Table = core::Storage<R>;
  CachedTables<R> tables;
  if (key.empty() || !uses_coefficient_table<T>(plan)) return tables;
  const Topology& t = graph.topology();
  const Segment& seg = plan.segments[0];
  const std::string base = std::string(key) + ".cvgnn.coefficients.order" +
                           std::to_string(seg.order) + (sizeof(R) == 4 ? ".f32" : ".f64");
  tables.in = graph.memo<Table>(base + ".in", [&] {
    return coefficient_table<R>(seg, false, t.num_edges(), t.in_edge.data(), w, UnitScale{});
  });
  tables.out = graph.memo<Table>(base + (mean ? ".out.mean" : ".out.sum"), [&] {
    const double* inv = t.inv_in_count.data();
    const int64_t* out_dst = t.out_dst.data();
    if (mean)
      return coefficient_table<R>(seg, true, t.num_edges(), t.out_edge.data(), w,
                                  [inv, out_dst](int64_t k) { return inv[out_dst[k]]; });
    return coefficient_table<R>(seg, true, t.num_edges(), t.out_edge.data(), w, UnitScale{});
  });
  return tables;
}

template <class T, bool kWeighted>
Variable<T> rotated_aggregate_general(const Variable<T>& x, const Graph& graph,
                                      std::shared_ptr<Plan> plan, Reduction reduction,
                                      const Variable<core::real_t<T>>& weights,
                                      std::string_view constant_weights_key = {}) {
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  const int64_t channels = row_size(xv.shape());
  const bool mean = reduction == Reduction::kMean;
  const R* wv = kWeighted ? weights.value().data() : nullptr;
  CachedTables<R> tables;
  if constexpr (kWeighted) tables = cached_tables<T>(graph, *plan, mean, wv, constant_weights_key);
  auto out = Tensor<T>::uninitialized(xv.shape());
  aggregate_rows<T, kWeighted>(*plan, graph.topology(), mean, wv, xv.data(), out.data(), channels,
                               tables.in ? tables.in->data() : nullptr);
  Node<T>* px = x.node();
  Node<R>* pw = kWeighted ? weights.node() : nullptr;
  auto backward = [px, pw, plan = std::move(plan), topo = graph.topology_ptr(),
                   frames = graph.edge_frames_ptr(), mean, channels,
                   out_table = std::move(tables.out)](Node<T>& self) {
    const Topology& t = *topo;
    const R* w = kWeighted ? pw->value.data() : nullptr;
    if (px->requires_grad) {
      auto g = Tensor<T>::uninitialized(px->value.shape());
      aggregate_input_gradient<T, kWeighted>(*plan, t, mean, w, self.grad.data(), g.data(),
                                             channels, out_table ? out_table->data() : nullptr);
      core::send_grad(px, std::move(g));
    }
    if constexpr (kWeighted) {
      if (pw->requires_grad) {
        auto gw = Tensor<R>::uninitialized(pw->value.shape());
        weight_gradient<T>(*plan, t, mean ? t.inv_in_count.data() : nullptr, self.grad.data(),
                           px->value.data(), gw.data(), channels);
        core::send_grad(pw, std::move(gw));
      }
    }
  };
  if constexpr (kWeighted)
    return core::make_result<T>(std::move(out), std::move(backward), x, weights);
  else
    return core::make_result<T>(std::move(out), std::move(backward), x);
}

}  // namespace

template <class T>
Variable<T> rotated_mean(const Variable<T>& x, const Graph& graph) {
  static_assert(core::is_complex_v<T>, "rotated_mean needs complex node features");
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  check_rows(xv.shape(), graph.num_nodes(), "rotated_mean", "x");
  if (!graph.has_rotations())
    throw Error(
        "rotated_mean: the graph has no edge rotations (build it with rotations or "
        "Graph::from_orientations)");
  const int64_t channels = row_size(xv.shape());
  const Topology& t = graph.topology();
  const EdgeFrames& f = graph.edge_frames();
  auto out = Tensor<T>::uninitialized(xv.shape());
  const double* inv = t.inv_in_count.data();
  // The per-slot rotations (forward) and weights (backward): for float rows the graph's rounded
  // copies, the same values as rounding each slot's complex<double>.
  const auto* rounded = std::is_same_v<R, float> ? &graph.float_rotations() : nullptr;
  // out_i = inv_i sum over CSR slots k of row i of rot[k] x_other[k], over the graph's in-CSR or
  // its ordered copy (rows stored in visiting order; `order` names each position's row).
  const auto run = [&](const int64_t* ptr, const int64_t* other, const auto* rot,
                       detail::RowOrder order) {
    csr_complex_weighted<R>(
        t.num_nodes, ptr, other, [rot](int64_t k) { return rot[k]; },
        [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), channels,
        2 * channels, order);
  };
  // Large float graphs only: in the 3200-node batches the rows' exits are predicted anyway (a
  // graph seen step after step) and the ordered rows' scattered writes cost more than they save.
  std::shared_ptr<const OrderedCsr> in_ordered, out_ordered;
  if (rounded && t.num_nodes >= OrderedCsr::kMinNodes) {
    in_ordered = graph.memo<OrderedCsr>("rotated_mean.in", [&] {
      return OrderedCsr(t.in_ptr, t.in_src, rounded->in_rotation.data());
    });
    // The out-CSR's copy only for a backward to come (an inference pass never builds it).
    if (core::grad_enabled() && x.requires_grad())
      out_ordered = graph.memo<OrderedCsr>("rotated_mean.out", [&] {
        return OrderedCsr(t.out_ptr, t.out_dst, rounded->out_weight.data());
      });
    run(in_ordered->ptr.data(), in_ordered->other.data(), in_ordered->coefficient.data(),
        {in_ordered->row.data()});
  } else if (rounded) {
    run(t.in_ptr.data(), t.in_src.data(), rounded->in_rotation.data(), {});
  } else {
    run(t.in_ptr.data(), t.in_src.data(), f.in_rotation.data(), {});
  }
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), frames = graph.edge_frames_ptr(), rounded, channels,
       out_ordered](Node<T>& self) {
        // grad_x_j = sum over edges j -> i of conj(rot_ij) / max(count_i, 1) * g_i
        auto g = Tensor<T>::uninitialized(px->value.shape());
        const auto run = [&](const int64_t* ptr, const int64_t* other, const auto* w,
                             detail::RowOrder order) {
          csr_complex_weighted<R>(
              topo->num_nodes, ptr, other, [w](int64_t k) { return w[k]; },
              [](int64_t) { return R(1); }, reals(self.grad.data()), reals(g.data()), channels,
              2 * channels, order);
        };
        if (out_ordered)
          run(out_ordered->ptr.data(), out_ordered->other.data(), out_ordered->coefficient.data(),
              {out_ordered->row.data()});
        else if (rounded)  // owned by *frames, which the closure holds
          run(topo->out_ptr.data(), topo->out_dst.data(), rounded->out_weight.data(), {});
        else
          run(topo->out_ptr.data(), topo->out_dst.data(), frames->out_weight.data(), {});
        core::send_grad(px, std::move(g));
      },
      x);
}

template <class T>
Variable<T> mean_aggregate(const Variable<T>& x, const Graph& graph) {
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  check_rows(xv.shape(), graph.num_nodes(), "mean_aggregate", "x");
  const int64_t len = kLanes<T> * row_size(xv.shape());
  const Topology& t = graph.topology();
  auto out = Tensor<T>::uninitialized(xv.shape());
  const double* inv = t.inv_in_count.data();
  // Large float graphs in the rows' visiting order, as rotated_mean.
  std::shared_ptr<const OrderedCsr> in_ordered, out_ordered;
  if (std::is_same_v<R, float> && t.num_nodes >= OrderedCsr::kMinNodes) {
    in_ordered =
        graph.memo<OrderedCsr>("mean_aggregate.in", [&] { return OrderedCsr(t.in_ptr, t.in_src); });
    if (core::grad_enabled() && x.requires_grad())
      out_ordered = graph.memo<OrderedCsr>("mean_aggregate.out",
                                           [&] { return OrderedCsr(t.out_ptr, t.out_dst); });
  }
  const auto& in_csr = in_ordered ? in_ordered->ptr : t.in_ptr;
  const auto& in_other = in_ordered ? in_ordered->other : t.in_src;
  csr_real_weighted<R>(
      t.num_nodes, in_csr.data(), in_other.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), len, len,
      {in_ordered ? in_ordered->row.data() : nullptr});
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), len, out_ordered](Node<T>& self) {
        auto g = Tensor<T>::uninitialized(px->value.shape());
        const double* inv = topo->inv_in_count.data();
        const int64_t* out_ptr = out_ordered ? out_ordered->ptr.data() : topo->out_ptr.data();
        const int64_t* out_dst = out_ordered ? out_ordered->other.data() : topo->out_dst.data();
        csr_real_weighted<R>(
            topo->num_nodes, out_ptr, out_dst,
            [inv, out_dst](int64_t k) { return R(inv[out_dst[k]]); }, [](int64_t) { return R(1); },
            reals(self.grad.data()), reals(g.data()), len, len,
            {out_ordered ? out_ordered->row.data() : nullptr});
        core::send_grad(px, std::move(g));
      },
      x);
}

template <class T>
Variable<T> rotated_aggregate(const Variable<T>& x, const Graph& graph,
                              const RotationOrders& orders, Reduction reduction,
                              const Variable<core::real_t<T>>& edge_weights,
                              std::string_view constant_weights_key) {
  const char* op = "rotated_aggregate";
  const Tensor<T>& xv = x.value();
  const int64_t channels = check_node_features(xv, graph, orders, op);
  const bool mean = reduction == Reduction::kMean;
  if (!constant_weights_key.empty() && (!edge_weights.defined() || edge_weights.requires_grad()))
    throw Error(std::string(op) + ": constant_weights_key \"" + std::string(constant_weights_key) +
                "\" names weights that are a constant of the graph, but the edge_weights " +
                (edge_weights.defined() ? "require grad" : "are undefined"));
  if (!edge_weights.defined()) {
    if constexpr (core::is_complex_v<T>)
      if (mean && orders.is_uniform(1)) return rotated_mean(x, graph);
    if (mean && orders.is_invariant()) return mean_aggregate(x, graph);
    return rotated_aggregate_general<T, false>(x, graph, make_plan(orders, 1, graph), reduction,
                                               edge_weights);
  }
  const int64_t heads = detail::check_edge_weights(edge_weights.shape(), graph, channels, op);
  return rotated_aggregate_general<T, true>(x, graph, make_plan(orders, heads, graph), reduction,
                                            edge_weights, constant_weights_key);
}

template <class T>
Variable<T> rotate_edges(const Variable<T>& edge_values, const Graph& graph,
                         const RotationOrders& orders) {
  const char* op = "rotate_edges";
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), op, "edge_values");
  const int64_t channels = row_size(ev.shape());
  check_orders_fit(orders, channels, op, "edge_values");
  check_orders_dtype<T>(orders, graph, op);
  // y[e, c] = a_e * v[e, c] per block, a_e = rot_e^k (conj'd for the gradient).
  auto rotate = [orders, channels](const Tensor<T>& v, const std::vector<cdouble>& rot,
                                   bool conjugate) {
    static_cast<void>(channels);  // unused for real T (orders are then all 0)
    Tensor<T> out = v;
    if constexpr (core::is_complex_v<T>) {
      detail::for_row_blocks(out.dim(0), 2 * channels, [&](int64_t first, int64_t last) {
        for (int64_t e = first; e < last; ++e) {
          T* row = out.data() + e * channels;
          for (const OrderBlock& b : orders.blocks()) {
            if (b.order != 0) {
              const cdouble a = detail::unit_power(rot[e], conjugate ? -b.order : b.order);
              const T ac(a);
              for (int64_t c = 0; c < b.multiplicity; ++c) row[c] *= ac;
            }
            row += b.multiplicity;
          }
        }
      });
    }
    return out;
  };
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      rotate(ev, graph.rotations(), false),
      [pe, rotate, frames = graph.edge_frames_ptr()](Node<T>& self) {
        core::send_grad(pe, rotate(self.grad, frames->rotations, true));
      },
      edge_values);
}

#define CVGNN_INSTANTIATE(T)                                                                      \
  template Variable<T> mean_aggregate(const Variable<T>&, const Graph&);                          \
  template Variable<T> rotated_aggregate(const Variable<T>&, const Graph&, const RotationOrders&, \
                                         Reduction, const Variable<core::real_t<T>>&,             \
                                         std::string_view);                                       \
  template Variable<T> rotate_edges(const Variable<T>&, const Graph&, const RotationOrders&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE
template Variable<core::cfloat> rotated_mean(const Variable<core::cfloat>&, const Graph&);
template Variable<core::cdouble> rotated_mean(const Variable<core::cdouble>&, const Graph&);

}  // namespace cvgnn::graph
