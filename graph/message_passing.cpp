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
#include "cvgnn/graph/csr_kernels.h"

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
  const auto run = [&](const auto* rot) {
    csr_complex_weighted<R>(
        t.num_nodes, t.in_ptr.data(), t.in_src.data(), [rot](int64_t k) { return rot[k]; },
        [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), channels,
        2 * channels);
  };
  if (rounded)
    run(rounded->in_rotation.data());
  else
    run(f.in_rotation.data());
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), frames = graph.edge_frames_ptr(), rounded,
       channels](Node<T>& self) {
        // grad_x_j = sum over edges j -> i of conj(rot_ij) / max(count_i, 1) * g_i
        auto g = Tensor<T>::uninitialized(px->value.shape());
        const auto run = [&](const auto* w) {
          csr_complex_weighted<R>(
              topo->num_nodes, topo->out_ptr.data(), topo->out_dst.data(),
              [w](int64_t k) { return w[k]; }, [](int64_t) { return R(1); },
              reals(self.grad.data()), reals(g.data()), channels, 2 * channels);
        };
        if (rounded)  // owned by *frames, which the closure holds
          run(rounded->out_weight.data());
        else
          run(frames->out_weight.data());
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
  csr_real_weighted<R>(
      t.num_nodes, t.in_ptr.data(), t.in_src.data(), [](int64_t) { return R(1); },
      [inv](int64_t r) { return R(inv[r]); }, reals(xv.data()), reals(out.data()), len);
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), len](Node<T>& self) {
        auto g = Tensor<T>::uninitialized(px->value.shape());
        const double* inv = topo->inv_in_count.data();
        const int64_t* out_dst = topo->out_dst.data();
        csr_real_weighted<R>(
            topo->num_nodes, topo->out_ptr.data(), out_dst,
            [inv, out_dst](int64_t k) { return R(inv[out_dst[k]]); }, [](int64_t) { return R(1); },
            reals(self.grad.data()), reals(g.data()), len);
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
