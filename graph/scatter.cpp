// Kernels of the scatters and edge reductions (scatter.h). edge_sum and edge_mean stream the
// graph's CSR of incoming edge ids (csr_kernels.h); the scatters run core's index ops.
#include "cvgnn/graph/scatter.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/graph/detail/csr_kernels.h"

namespace cvgnn::graph {

namespace {

using core::Node;
using core::Tensor;
using core::Variable;
using detail::check_index;
using detail::check_rows;
using detail::kLanes;
using detail::reals;
using detail::row_size;

}  // namespace

// External linkage, as the two ops' own bodies had: the instances of the CSR row kernel it runs
// are then not merged across the ops and element types (as instances of file-local functions
// would be), and each is inlined into its one caller.
namespace detail {

// edge_sum and edge_mean: out_i = s_i sum over incoming edges k of e_k, in CSR order, with
// s_i = 1 (kMean false) or 1 / max(count_i, 1). Backward: each edge row is its destination's
// gradient row times s_i (a copy for the sum), one write per edge.
template <class T, bool kMean>
Variable<T> edge_reduce(const Variable<T>& edge_values, const Graph& graph, const char* op) {
  using R = core::real_t<T>;
  const Tensor<T>& ev = edge_values.value();
  check_rows(ev.shape(), graph.num_edges(), op, "edge_values");
  const int64_t len = kLanes<T> * row_size(ev.shape());
  const Topology& t = graph.topology();
  auto out = Tensor<T>::uninitialized(ev.shape().with_dim(0, t.num_nodes));
  const auto run = [&](auto row_scale) {
    detail::csr_real_weighted<R>(
        t.num_nodes, t.in_ptr.data(), t.in_edge.data(), [](int64_t) { return R(1); }, row_scale,
        reals(ev.data()), reals(out.data()), len);
  };
  if constexpr (kMean) {
    const double* inv = t.inv_in_count.data();
    run([inv](int64_t r) { return R(inv[r]); });
  } else {
    run([](int64_t) { return R(1); });
  }
  Node<T>* pe = edge_values.node();
  return core::make_result<T>(
      std::move(out),
      [pe, topo = graph.topology_ptr(), len](Node<T>& self) {
        auto g = Tensor<T>::uninitialized(pe->value.shape());
        const R* gi = reals(self.grad.data());
        R* ge = reals(g.data());
        const int64_t* dst = topo->dst.data();
        detail::for_row_blocks(topo->num_edges(), len, [&](int64_t first, int64_t last) {
          for (int64_t k = first; k < last; ++k) {
            if constexpr (kMean) {
              const R s = R(topo->inv_in_count[dst[k]]);
              const R* row = gi + dst[k] * len;
              for (int64_t c = 0; c < len; ++c) ge[k * len + c] = s * row[c];
            } else {
              std::copy_n(gi + dst[k] * len, len, ge + k * len);
            }
          }
        });
        core::send_grad(pe, std::move(g));
      },
      edge_values);
}

// gather_source (kSource) and gather_target: out[e] = x[end(e)]; backward, per node, the sum of
// the gradient rows of its outgoing (incoming) edges in edge order, through the CSR.
template <class T, bool kSource>
Variable<T> graph_gather(const Variable<T>& x, const Graph& graph, const char* op) {
  using R = core::real_t<T>;
  const Tensor<T>& xv = x.value();
  check_rows(xv.shape(), graph.num_nodes(), op, "x");
  const int64_t len = kLanes<T> * row_size(xv.shape());
  auto out = Tensor<T>::uninitialized(xv.shape().with_dim(0, graph.num_edges()));
  {
    const int64_t* end = (kSource ? graph.src() : graph.dst()).data();
    const R* in = reals(xv.data());
    R* o = reals(out.data());
    detail::for_row_blocks(graph.num_edges(), len, [&](int64_t first, int64_t last) {
      for (int64_t e = first; e < last; ++e) std::copy_n(in + end[e] * len, len, o + e * len);
    });
  }
  Node<T>* px = x.node();
  return core::make_result<T>(
      std::move(out),
      [px, topo = graph.topology_ptr(), len](Node<T>& self) {
        const Topology& t = *topo;
        auto g = Tensor<T>::uninitialized(px->value.shape());
        detail::csr_real_weighted<R>(
            t.num_nodes, kSource ? t.out_ptr.data() : t.in_ptr.data(),
            kSource ? t.out_edge.data() : t.in_edge.data(), [](int64_t) { return R(1); },
            [](int64_t) { return R(1); }, reals(self.grad.data()), reals(g.data()), len);
        core::send_grad(px, std::move(g));
      },
      x);
}

}  // namespace detail

template <class T>
Variable<T> gather_source(const Variable<T>& x, const Graph& graph) {
  return detail::graph_gather<T, true>(x, graph, "gather_source");
}

template <class T>
Variable<T> gather_target(const Variable<T>& x, const Graph& graph) {
  return detail::graph_gather<T, false>(x, graph, "gather_target");
}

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
Variable<T> edge_sum(const Variable<T>& edge_values, const Graph& graph) {
  return detail::edge_reduce<T, false>(edge_values, graph, "edge_sum");
}

template <class T>
Variable<T> edge_mean(const Variable<T>& edge_values, const Graph& graph) {
  return detail::edge_reduce<T, true>(edge_values, graph, "edge_mean");
}

#define CVGNN_INSTANTIATE(T)                                                          \
  template Variable<T> gather(const Variable<T>&, const core::Index&);                \
  template Variable<T> gather_source(const Variable<T>&, const Graph&);               \
  template Variable<T> gather_target(const Variable<T>&, const Graph&);               \
  template Variable<T> scatter_sum(const Variable<T>&, const core::Index&, int64_t);  \
  template Variable<T> scatter_mean(const Variable<T>&, const core::Index&, int64_t); \
  template Variable<T> edge_sum(const Variable<T>&, const Graph&);                    \
  template Variable<T> edge_mean(const Variable<T>&, const Graph&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(core::cfloat)
CVGNN_INSTANTIATE(core::cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
