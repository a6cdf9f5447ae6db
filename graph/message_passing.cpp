// Kernels of the message-passing primitives. The fused aggregations stream a CSR: for each
// output row, a short list of (input row, weight) pairs (csr_kernels.h).
#include "cvgnn/graph/message_passing.h"

#include <algorithm>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/detail/csr_kernels.h"

namespace cvgnn::graph {

namespace {

using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;

using detail::check_index;
using detail::check_rows;
using detail::csr_complex_weighted;
using detail::csr_real_weighted;
using detail::kLanes;
using detail::reals;
using detail::row_size;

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

}  // namespace

template <class T>
Variable<T> gather(const Variable<T>& x, const core::Index& index) {
  return core::index_select(x, index);
}

template <class T>
Variable<T> scatter_sum(const Variable<T>& src, const core::Index& index, int64_t num_nodes) {
  const Tensor<T>& s = src.value();
  check_rows(s.shape(), index.size(), "scatter_sum", "src");
  check_index(index, num_nodes, "scatter_sum");
  // index_add into zeros: the same sums (each node's rows in index order), and its backward, a
  // gather, is scatter_sum's.
  return core::index_add(Variable<T>(Tensor<T>(s.shape().with_dim(0, num_nodes))), index, src);
}

template <class T>
Variable<T> scatter_mean(const Variable<T>& src, const core::Index& index, int64_t num_nodes) {
  using R = core::real_t<T>;
  const Tensor<T>& s = src.value();
  check_rows(s.shape(), index.size(), "scatter_mean", "src");
  check_index(index, num_nodes, "scatter_mean");
  auto count = std::make_shared<std::vector<R>>(num_nodes, R(0));
  for (int64_t k = 0, e = index.size(); k < e; ++k) (*count)[index.data()[k]] += R(1);
  for (R& c : *count) c = std::max(c, R(1));  // now the divisor
  const Variable<T> sum =
      core::index_add(Variable<T>(Tensor<T>(s.shape().with_dim(0, num_nodes))), index, src);
  // Each node's row divided by its divisor; the backward divides the incoming rows the same way
  // (the sum's backward then gathers them to the sources).
  const int64_t row = row_size(s.shape());
  const auto divide_rows = [row, count](const Tensor<T>& in) {
    auto out = Tensor<T>::uninitialized(in.shape());
    detail::for_row_blocks(int64_t(count->size()), row, [&](int64_t first, int64_t last) {
      for (int64_t i = first; i < last; ++i)
        for (int64_t c = 0; c < row; ++c) out[i * row + c] = in[i * row + c] / (*count)[i];
    });
    return out;
  };
  Node<T>* ps = sum.node();
  return core::make_result<T>(
      divide_rows(sum.value()),
      [ps, divide_rows](Node<T>& self) { core::send_grad(ps, divide_rows(self.grad)); }, sum);
}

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
  // Large float graphs only: in the 3200-node batches the rows' exits were predicted anyway (a
  // graph seen step after step) and the ordered rows' scattered writes cost more (8-14%).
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
Variable<T> edge_mean(const Variable<T>& edge_values, const Graph& graph) {
  using R = core::real_t<T>;
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), "edge_mean", "edge_values");
  const int64_t len = kLanes<T> * row_size(ev.shape());
  const Topology& t = graph.topology();
  auto out = Tensor<T>::uninitialized(ev.shape().with_dim(0, t.num_nodes));
  const double* inv = t.inv_in_count.data();
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_edge.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(ev.data()), reals(out.data()), len);
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      std::move(out),
      [pe, topo = graph.topology_ptr(), len](Node<T>& self) {
        // Each edge row is the gradient of its destination's row, scaled: one write per edge.
        auto g = Tensor<T>::uninitialized(pe->value.shape());
        const R* gi = reals(self.grad.data());
        R* ge = reals(g.data());
        const int64_t* dst = topo->dst.data();
        detail::for_row_blocks(topo->num_edges(), len, [&](int64_t first, int64_t last) {
          for (int64_t k = first; k < last; ++k) {
            const R s = R(topo->inv_in_count[dst[k]]);
            const R* row = gi + dst[k] * len;
            for (int64_t c = 0; c < len; ++c) ge[k * len + c] = s * row[c];
          }
        });
        core::send_grad(pe, std::move(g));
      },
      edge_values);
}

#define CVGNN_INSTANTIATE(T)                                                          \
  template Variable<T> gather(const Variable<T>&, const core::Index&);                \
  template Variable<T> scatter_sum(const Variable<T>&, const core::Index&, int64_t);  \
  template Variable<T> scatter_mean(const Variable<T>&, const core::Index&, int64_t); \
  template Variable<T> mean_aggregate(const Variable<T>&, const Graph&);              \
  template Variable<T> edge_mean(const Variable<T>&, const Graph&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE
template Variable<core::cfloat> rotated_mean(const Variable<core::cfloat>&, const Graph&);
template Variable<core::cdouble> rotated_mean(const Variable<core::cdouble>&, const Graph&);

}  // namespace cvgnn::graph
