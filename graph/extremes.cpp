// Kernels of the per-node extremes (extremes.h): for each output row a column-wise running
// extreme over a CSR's slots, with the winning row kept for the backward pass.
#include "cvgnn/graph/extremes.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/csr_kernels.h"

namespace cvgnn::graph {

namespace {

using core::Node;
using core::Tensor;
using core::Variable;
using detail::check_index;
using detail::check_rows;
using detail::row_size;

// For rows r of a CSR (slots [ptr[r], ptr[r+1]) naming input rows row_of_slot[k] in ascending
// order): out[r][c] = the extreme of in[row][c] over the slots, 0 for none; arg[r][c] = the
// winning input row (the first one on ties), -1 for none. A NaN wins (the first one).
template <class R, bool kMax>
Tensor<R> extreme_rows(const Tensor<R>& in, int64_t rows, const int64_t* ptr,
                       const int64_t* row_of_slot, std::vector<int64_t>& arg) {
  const int64_t len = row_size(in.shape());
  auto out = Tensor<R>::uninitialized(in.shape().with_dim(0, rows));
  arg.resize(size_t(rows * len));
  detail::for_row_blocks(rows, len, [&](int64_t first_row, int64_t last_row) {
    for (int64_t r = first_row; r < last_row; ++r) {
      R* o = out.data() + r * len;
      int64_t* a = arg.data() + r * len;
      const int64_t begin = ptr[r], end = ptr[r + 1];
      if (begin == end) {
        std::fill(o, o + len, R(0));
        std::fill(a, a + len, int64_t(-1));
        continue;
      }
      const int64_t first = row_of_slot[begin];
      std::copy_n(in.data() + first * len, len, o);
      std::fill(a, a + len, first);
      for (int64_t k = begin + 1; k < end; ++k) {
        const int64_t row = row_of_slot[k];
        const R* x = in.data() + row * len;
        for (int64_t c = 0; c < len; ++c) {
          const R best = o[c], v = x[c];
          const bool take = best == best && (kMax ? !(v <= best) : !(v >= best));
          o[c] = take ? v : best;
          a[c] = take ? row : a[c];
        }
      }
    }
  });
  return out;
}

template <class R, bool kMax>
Variable<R> extreme(const Variable<R>& values, int64_t rows, const int64_t* ptr,
                    const int64_t* row_of_slot, const core::Index& index) {
  auto arg = std::make_shared<std::vector<int64_t>>();
  Tensor<R> out = extreme_rows<R, kMax>(values.value(), rows, ptr, row_of_slot, *arg);
  Node<R>* pv = values.node();
  return core::make_result<R>(
      std::move(out),
      [pv, arg, index](Node<R>& self) {
        // Row k of the gradient: g of its node's row where k won, else 0. One write per row.
        const int64_t len = row_size(pv->value.shape());
        auto g = Tensor<R>::uninitialized(pv->value.shape());
        const int64_t* idx = index.data();
        detail::for_row_blocks(index.size(), len, [&](int64_t first, int64_t last) {
          for (int64_t k = first; k < last; ++k) {
            const R* gi = self.grad.data() + idx[k] * len;
            const int64_t* a = arg->data() + idx[k] * len;
            R* o = g.data() + k * len;
            for (int64_t c = 0; c < len; ++c) o[c] = a[c] == k ? gi[c] : R(0);
          }
        });
        core::send_grad(pv, std::move(g));
      },
      values);
}

template <class R, bool kMax>
Variable<R> scatter_extreme(const Variable<R>& src, const core::Index& index, int64_t num_nodes,
                            const char* op) {
  check_rows(src.shape(), index.size(), op, "src");
  check_index(index, num_nodes, op);
  // A stable counting sort of the rows by index: the CSR the extremes walk.
  std::vector<int64_t> ptr(size_t(num_nodes) + 1, 0), rows(size_t(index.size()));
  for (int64_t k = 0; k < index.size(); ++k) ++ptr[size_t(index[k]) + 1];
  for (int64_t i = 0; i < num_nodes; ++i) ptr[i + 1] += ptr[i];
  std::vector<int64_t> next(ptr.begin(), ptr.end() - 1);
  for (int64_t k = 0; k < index.size(); ++k) rows[size_t(next[size_t(index[k])]++)] = k;
  return extreme<R, kMax>(src, num_nodes, ptr.data(), rows.data(), index);
}

template <class R, bool kMax>
Variable<R> edge_extreme(const Variable<R>& values, const Graph& graph, const char* op) {
  check_rows(values.shape(), graph.num_edges(), op, "edge_values");
  const Topology& t = graph.topology();
  return extreme<R, kMax>(values, t.num_nodes, t.in_ptr.data(), t.in_edge.data(), t.dst);
}

}  // namespace

template <class R>
Variable<R> edge_max(const Variable<R>& edge_values, const Graph& graph) {
  return edge_extreme<R, true>(edge_values, graph, "edge_max");
}
template <class R>
Variable<R> edge_min(const Variable<R>& edge_values, const Graph& graph) {
  return edge_extreme<R, false>(edge_values, graph, "edge_min");
}
template <class R>
Variable<R> scatter_max(const Variable<R>& src, const core::Index& index, int64_t num_nodes) {
  return scatter_extreme<R, true>(src, index, num_nodes, "scatter_max");
}
template <class R>
Variable<R> scatter_min(const Variable<R>& src, const core::Index& index, int64_t num_nodes) {
  return scatter_extreme<R, false>(src, index, num_nodes, "scatter_min");
}

#define CVGNN_INSTANTIATE(R)                                                         \
  template Variable<R> edge_max(const Variable<R>&, const Graph&);                   \
  template Variable<R> edge_min(const Variable<R>&, const Graph&);                   \
  template Variable<R> scatter_max(const Variable<R>&, const core::Index&, int64_t); \
  template Variable<R> scatter_min(const Variable<R>&, const core::Index&, int64_t);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
