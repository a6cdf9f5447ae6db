#include "cvgnn/nn/layers/complex_gcn_conv.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::nn {

namespace {
// The layer's Graph::memo keys, one per value and precision.
template <class R>
std::string memo_key(const char* what) {
  return std::string("cvgnn.ComplexGCNConv.") + what + (sizeof(R) == 4 ? ".f32" : ".f64");
}

// Rows of `width` complex numbers per parallel block: about 16k of them (every row is one
// block's, so the bits do not depend on the thread count).
inline int64_t rows_per_block(int64_t width) {
  return std::max<int64_t>(1, 16384 / std::max<int64_t>(width, 1));
}

// y_i = a_i + s_i h_i with s a constant per row ([N]): the self loop's term as one op (a
// broadcast multiply and an add, with their backward, were a sixth of a training step).
// Backward: grad_a = g, grad_h_i = s_i g_i.
template <class R>
core::Variable<std::complex<R>> add_scaled_rows(const core::Variable<std::complex<R>>& a,
                                                const core::Variable<std::complex<R>>& h,
                                                std::shared_ptr<const std::vector<R>> s) {
  using C = std::complex<R>;
  const int64_t n = a.dim(0), width = a.dim(1);
  auto out = core::Tensor<C>::uninitialized(a.shape());
  {
    const C* av = a.value().data();
    const C* hv = h.value().data();
    C* o = out.data();
    const R* sv = s->data();
    core::parallel_for(n, rows_per_block(width), [=](int64_t first, int64_t last) {
      for (int64_t i = first; i < last; ++i)
        for (int64_t c = 0; c < width; ++c)
          o[i * width + c] = av[i * width + c] + sv[i] * hv[i * width + c];
    });
  }
  core::Node<C>* pa = a.node();
  core::Node<C>* ph = h.node();
  auto backward = [pa, ph, s = std::move(s)](core::Node<C>& self) {
    if (pa->requires_grad) core::send_grad(pa, core::Tensor<C>(self.grad));
    if (ph->requires_grad) {
      const int64_t n = self.grad.dim(0), width = self.grad.dim(1);
      auto g = core::Tensor<C>::uninitialized(self.grad.shape());
      const C* gv = self.grad.data();
      const R* sv = s->data();
      C* gp = g.data();
      core::parallel_for(n, rows_per_block(width), [=](int64_t first, int64_t last) {
        for (int64_t i = first; i < last; ++i)
          for (int64_t c = 0; c < width; ++c) gp[i * width + c] = sv[i] * gv[i * width + c];
      });
      core::send_grad(ph, std::move(g));
    }
  };
  return core::make_result<C>(std::move(out), std::move(backward), a, h);
}
}  // namespace

template <class R>
ComplexGCNConv<R>::ComplexGCNConv(graph::RotationOrders in, graph::RotationOrders out,
                                  core::Generator& gen, bool bias)
    : MessagePassing<R, C>(Aggregation::kSum, in, out), linear(in, out, gen) {
  this->register_module("linear", linear);
  if (bias) {
    bias_ = this->register_parameter("bias", core::Tensor<C>(core::Shape{this->out_channels()}));
    bias_mask_ = core::Variable<C>(order_zero_mask<R>(this->out_orders()));
  }
}

template <class R>
core::Variable<std::complex<R>> ComplexGCNConv<R>::forward(const core::Variable<C>& x,
                                                           const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexGCNConv");
  return this->propagate(graph, linear.forward(x), this->out_orders());
}

template <class R>
Message<std::complex<R>> ComplexGCNConv<R>::message(const EdgeInputs<C>& edges) const {
  // w_e = 1 / sqrt(d_i d_j) with d = in-degree + 1, a constant of the graph: computed once per
  // graph (Graph::memo, PyG's cached=True), from s = 1 / sqrt(d) per node and one product per
  // edge (a square root per edge was a sixth of a training step).
  const graph::Graph& g = edges.graph();
  const auto weights = g.memo<core::Tensor<R>>(memo_key<R>("edge_weights"), [&g] {
    const auto& degree = g.in_degree();
    std::vector<R> s(size_t(g.num_nodes()));
    for (int64_t i = 0; i < g.num_nodes(); ++i) s[size_t(i)] = R(1.0 / std::sqrt(degree[i] + 1.0));
    auto w = core::Tensor<R>::uninitialized(core::Shape{g.num_edges(), 1});
    const int64_t* src = g.src().data();
    const int64_t* dst = g.dst().data();
    for (int64_t e = 0; e < g.num_edges(); ++e) w[e] = s[size_t(src[e])] * s[size_t(dst[e])];
    return w;
  });
  // Named as a constant, so that the aggregation keeps its w_e rot_e tables in Graph::memo too.
  return edges.rotated_x_j().weighted(core::Variable<R>(core::Tensor<R>(*weights)),
                                      memo_key<R>("edge_weights"));
}

template <class R>
core::Variable<std::complex<R>> ComplexGCNConv<R>::update(const core::Variable<C>& aggregated,
                                                          const core::Variable<C>& h,
                                                          const graph::Graph& graph) const {
  // h_i / d_i: the self loop's term, also a constant of the graph.
  auto self = graph.memo<std::vector<R>>(memo_key<R>("self_weights"), [&graph] {
    const auto& degree = graph.in_degree();
    std::vector<R> t(size_t(graph.num_nodes()));
    for (int64_t i = 0; i < graph.num_nodes(); ++i) t[size_t(i)] = R(1.0 / (degree[i] + 1.0));
    return t;
  });
  core::Variable<C> y = add_scaled_rows(aggregated, h, std::move(self));
  if (bias_.defined()) y = y + bias_ * bias_mask_;
  return y;
}

template class ComplexGCNConv<float>;
template class ComplexGCNConv<double>;

}  // namespace cvgnn::nn
