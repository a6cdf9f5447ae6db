// edge_softmax and additive_attention (attention.h): their forward passes (softmax_kernels.h)
// and, here, their backward passes. attention_aggregate is in attention_aggregate.cpp.
#include "cvgnn/graph/attention.h"

#include <cstdint>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/edge_slots.h"
#include "cvgnn/graph/detail/softmax_kernels.h"

namespace cvgnn::graph {

namespace {

using core::Error;
using core::Node;
using core::Shape;
using core::Tensor;
using core::Variable;
using detail::additive_softmax;
using detail::check_paired_logits;
using detail::check_rows;
using detail::check_scores;
using detail::check_slope;
using detail::in_slots;
using detail::row_size;
using detail::SlotArrays;
using detail::softmax_rows;
using detail::target_columns;
using detail::HeadVector;
using detail::lane_positive;
using detail::sum_outgoing_heads;
using detail::with_vector_heads;

// Backward of a softmax over incoming edges, per node i and head (g, alpha in edge order):
//   grad_s_e = alpha_e (g_e - sum_{e' -> i} alpha_e' g_e'),
// handed to emit(k, i, h, grad_s) for every slot k of i.
template <class R, int H, class Emit>
void softmax_backward_rows(const Topology& t, const R* alpha, const R* g, int64_t runtime_heads,
                           const Emit& emit) {
  const int64_t heads = H > 0 ? H : runtime_heads;
  detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
    constexpr int64_t kStack = H > 0 ? H : 1;
    std::vector<R> heap(H > 0 ? 0 : size_t(heads));
    R stack[kStack];
    R* dot = H > 0 ? stack : heap.data();
    for (int64_t i = first; i < last; ++i) {
      for (int64_t h = 0; h < heads; ++h) dot[h] = 0;
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t at = t.in_edge[k] * heads;
        for (int64_t h = 0; h < heads; ++h) dot[h] += alpha[at + h] * g[at + h];
      }
      for (int64_t k = t.in_ptr[i]; k < t.in_ptr[i + 1]; ++k) {
        const int64_t at = t.in_edge[k] * heads;
        for (int64_t h = 0; h < heads; ++h) emit(k, i, h, alpha[at + h] * (g[at + h] - dot[h]));
      }
    }
  });
}

template <class R, class Emit>
void softmax_backward(const Topology& t, const R* alpha, const R* g, int64_t heads,
                      const Emit& emit) {
  switch (heads) {
    case 1:
      return softmax_backward_rows<R, 1>(t, alpha, g, 1, emit);
    case 2:
      return softmax_backward_rows<R, 2>(t, alpha, g, 2, emit);
    case 4:
      return softmax_backward_rows<R, 4>(t, alpha, g, 4, emit);
    case 8:
      return softmax_backward_rows<R, 8>(t, alpha, g, 8, emit);
    default:
      return softmax_backward_rows<R, 0>(t, alpha, g, heads, emit);
  }
}

// additive_softmax_block's backward by destination: grad_s = alpha (g - sum alpha g), then through
// the leaky_relu: graw (edge order) and grad_b_i = sum_{e -> i} graw_e.
template <class R, int H>
void additive_softmax_backward_block(SlotArrays in, const R* alpha, const R* g, const R* av,
                                     const R* bv, int64_t ld, R slope, R* graw, R* gb,
                                     int64_t first, int64_t last) {
  using V = typename HeadVector<R, H>::type;
  const V zero{}, one = zero + R(1);
  for (int64_t i = first; i < last; ++i) {
    const int64_t begin = in.ptr[i], end = in.ptr[i + 1];
    // Sums over the node's slots in two running halves (even and odd slots), as in the forward.
    const auto product = [&](int64_t slot) {
      const int64_t at = in.edge[slot] * H;
      return detail::load<V>(alpha + at) * detail::load<V>(g + at);
    };
    V dot0 = zero, dot1 = zero;
    int64_t k = begin;
    for (; k + 1 < end; k += 2) {
      dot0 += product(k);
      dot1 += product(k + 1);
    }
    if (k < end) dot0 += product(k);
    const V dot = dot0 + dot1;
    const V b = detail::load<V>(bv + i * ld);
    const auto raw = [&](int64_t slot) {
      const int64_t at = in.edge[slot] * H;
      const V grad = detail::load<V>(alpha + at) * (detail::load<V>(g + at) - dot);
      const V x = detail::load<V>(av + in.other[slot] * ld) + b;
      const V positive = lane_positive(x);
      const V gr = grad * (positive + slope * (one - positive));
      detail::store(graw + at, gr);
      return gr;
    };
    V sum0 = zero, sum1 = zero;
    for (k = begin; k + 1 < end; k += 2) {
      sum0 += raw(k);
      sum1 += raw(k + 1);
    }
    if (k < end) sum0 += raw(k);
    detail::store(gb + i * ld, sum0 + sum1);
  }
}

// The backward's driver, rows as in additive_softmax_heads.
template <class R, int H>
void additive_softmax_heads_backward(const Topology& t, const R* alpha, const R* g, const R* av,
                                     const R* bv, int64_t ld, R slope, R* graw, R* gb) {
  const SlotArrays in = in_slots(t);
  detail::for_row_blocks(t.num_nodes, 8 * H, [=](int64_t first, int64_t last) {
    additive_softmax_backward_block<R, H>(in, alpha, g, av, bv, ld, slope, graw, gb, first, last);
  });
}

// additive_softmax's backward: grad_raw_e = leaky_relu'(a_j + b_i) grad_s_e (slope at 0, as
// PyTorch), then
//   grad_b_i = sum_{e -> i} grad_raw_e   (by destination, in the same pass; into gb, rows ld apart)
//   grad_a_j = sum_{e from j} grad_raw_e (by source, over the transposed CSR; into ga if not null).
// gb must be zero on entry.
template <class R>
void additive_softmax_backward(const Topology& t, const R* alpha, const R* g, const R* av,
                               const R* bv, int64_t ld, int64_t heads, R slope, R* ga, R* gb) {
  const int64_t* in_src = t.in_src.data();
  const int64_t* in_edge = t.in_edge.data();
  auto raw = Tensor<R>::uninitialized(Shape{t.num_edges(), heads});  // grad_raw, edge order
  R* graw = raw.data();
  bool vectorised = false;
  vectorised = with_vector_heads(heads, [&]<int H>() {
    additive_softmax_heads_backward<R, H>(t, alpha, g, av, bv, ld, slope, graw, gb);
  });
  if (!vectorised)
    softmax_backward<R>(t, alpha, g, heads, [=](int64_t k, int64_t i, int64_t h, R grad) {
      const R x = av[in_src[k] * ld + h] + bv[i * ld + h];
      const R gr = grad * (R(x > 0) + slope * R(x <= 0));
      graw[in_edge[k] * heads + h] = gr;
      gb[i * ld + h] += gr;
    });
  if (!ga) return;
  bool summed = false;
  summed = with_vector_heads(heads, [&]<int H>() { sum_outgoing_heads<R, H>(t, graw, ga, ld); });
  if (!summed)
    detail::for_row_blocks(t.num_nodes, 8 * heads, [&](int64_t first, int64_t last) {
      for (int64_t j = first; j < last; ++j) {
        R* row = ga + j * ld;
        for (int64_t h = 0; h < heads; ++h) row[h] = 0;
        for (int64_t k = t.out_ptr[j]; k < t.out_ptr[j + 1]; ++k) {
          const R* gr = graw + t.out_edge[k] * heads;
          for (int64_t h = 0; h < heads; ++h) row[h] += gr[h];
        }
      }
    });
}

}  // namespace

template <class R>
Variable<R> edge_softmax(const Variable<R>& scores, const Graph& graph) {
  const char* op = "edge_softmax";
  const Tensor<R>& s = scores.value();
  check_rows(s.shape(), graph.num_edges(), op, "scores");
  if (s.rank() > 2)
    throw Error(std::string(op) + ": scores of shape " + s.shape().to_string() +
                " must be [E] or [E, H]");
  const int64_t heads = row_size(s.shape());
  check_scores(s, heads, op, "score", "edge");
  const Topology& t = graph.topology();
  auto out = Tensor<R>::uninitialized(s.shape());
  const R* sv = s.data();
  const int64_t* in_edge = t.in_edge.data();
  softmax_rows<R>(
      t,
      [&]<int H>() {
        return [sv, in_edge, heads](int64_t k, int64_t, int64_t h) {
          const int64_t hs = H > 0 ? H : heads;
          return sv[in_edge[k] * hs + h];
        };
      },
      out.data(), heads);
  Node<R>* ps = scores.node();
  return core::make_result<R>(
      std::move(out),
      [ps, topo = graph.topology_ptr(), heads](Node<R>& self) {
        const Topology& t = *topo;
        auto gs = Tensor<R>::uninitialized(ps->value.shape());
        R* out = gs.data();
        const int64_t* in_edge = t.in_edge.data();
        softmax_backward<R>(t, self.value.data(), self.grad.data(), heads,
                            [out, in_edge, heads](int64_t k, int64_t, int64_t h, R grad) {
                              out[in_edge[k] * heads + h] = grad;
                            });
        core::send_grad(ps, std::move(gs));
      },
      scores);
}

template <class R>
Variable<R> additive_attention(const Variable<R>& source_logits, const Variable<R>& target_logits,
                               const Graph& graph, std::type_identity_t<R> negative_slope) {
  const char* op = "additive_attention";
  const Tensor<R>& a = source_logits.value();
  const Tensor<R>& b = target_logits.value();
  const int64_t n = graph.num_nodes();
  if (a.rank() != 2 || a.dim(0) != n || a.dim(1) < 1)
    throw Error(std::string(op) + ": source_logits of shape " + a.shape().to_string() +
                " must be [" + std::to_string(n) + ", H] (one row per node)");
  if (b.shape() != a.shape())
    throw Error(std::string(op) + ": target_logits of shape " + b.shape().to_string() +
                " must match source_logits " + a.shape().to_string());
  check_slope(negative_slope, op);
  const int64_t heads = a.dim(1);
  check_scores(a, heads, op, "source logit", "node");
  check_scores(b, heads, op, "target logit", "node");
  const R slope = negative_slope;
  Tensor<R> out = additive_softmax(graph.topology(), a.data(), b.data(), heads, heads, slope);
  Node<R>*pa = source_logits.node(), *pb = target_logits.node();
  auto backward = [pa, pb, topo = graph.topology_ptr(), heads, slope](Node<R>& self) {
    Tensor<R> gb(pb->value.shape());
    auto ga = Tensor<R>::uninitialized(pa->requires_grad ? pa->value.shape() : Shape{0});
    additive_softmax_backward(*topo, self.value.data(), self.grad.data(), pa->value.data(),
                              pb->value.data(), heads, heads, slope,
                              pa->requires_grad ? ga.data() : nullptr, gb.data());
    if (pa->requires_grad) core::send_grad(pa, std::move(ga));
    core::send_grad(pb, std::move(gb));
  };
  return core::make_result<R>(std::move(out), std::move(backward), source_logits, target_logits);
}

template <class R>
Variable<R> additive_attention(const Variable<R>& logits, const Graph& graph,
                               std::type_identity_t<R> negative_slope) {
  const char* op = "additive_attention";
  const Tensor<R>& ab = logits.value();
  const int64_t heads = check_paired_logits(ab, graph.num_nodes(), R(negative_slope), op);
  const R slope = negative_slope;
  const auto targets = target_columns(heads);
  Tensor<R> out =
      additive_softmax(graph.topology(), ab.data(), targets(ab.data()), 2 * heads, heads, slope);
  Node<R>* pl = logits.node();
  auto backward = [pl, topo = graph.topology_ptr(), heads, slope, targets](Node<R>& self) {
    Tensor<R> g(pl->value.shape());  // zeros: the target half is summed into
    const R* ab = pl->value.data();
    additive_softmax_backward(*topo, self.value.data(), self.grad.data(), ab, targets(ab),
                              2 * heads, heads, slope, g.data(), targets(g.data()));
    core::send_grad(pl, std::move(g));
  };
  return core::make_result<R>(std::move(out), std::move(backward), logits);
}

#define CVGNN_INSTANTIATE(R)                                                                    \
  template Variable<R> edge_softmax(const Variable<R>&, const Graph&);                          \
  template Variable<R> additive_attention(const Variable<R>&, const Variable<R>&, const Graph&, \
                                          std::type_identity_t<R>);                             \
  template Variable<R> additive_attention(const Variable<R>&, const Graph&,                     \
                                          std::type_identity_t<R>);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::graph
