// edge_softmax and additive_attention (attention.h) on their forward kernels (softmax_kernels.h)
// and backward kernels (attention_kernels.h). attention_aggregate is in attention_aggregate.cpp.
#include "cvgnn/graph/attention.h"

#include <cstdint>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/graph/detail/attention_kernels.h"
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
using detail::additive_softmax_backward;
using detail::check_paired_logits;
using detail::check_rows;
using detail::check_scores;
using detail::check_slope;
using detail::row_size;
using detail::softmax_backward;
using detail::softmax_rows;
using detail::target_columns;

}  // namespace

namespace {

// edge_softmax's scores [E, H]: slot k's score of head h, and (for a compile-time H) the row of
// its H scores, which the softmax kernel reads as one vector.
template <class R, int H>
struct EdgeScores {
  const R* sv;
  const int64_t* in_edge;
  int64_t heads;
  R operator()(int64_t k, int64_t, int64_t h) const {
    return sv[in_edge[k] * (H > 0 ? H : heads) + h];
  }
  const R* row(int64_t k) const requires(H > 0) { return sv + in_edge[k] * H; }
};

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
      [&]<int H>() CVGNN_KERNEL_INLINE {
        return EdgeScores<R, H>{sv, in_edge, heads};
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
