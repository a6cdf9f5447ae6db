#include "cvgnn/nn/layers/complex_gat_conv.h"

#include <algorithm>
#include <memory>
#include <vector>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/kernels/dispatch.h"
#include "cvgnn/core/kernels/head_logits.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/graph_transforms.h"

namespace cvgnn::nn {

namespace {
graph::RotationOrders layer_out(const graph::RotationOrders& head, const GATOptions& o) {
  if (o.heads < 1) throw core::Error("ComplexGATConv: heads must be >= 1");
  return o.concat ? head.repeated(o.heads) : head;
}

// The per-node attention logits of each head for both ends of an edge, as one op: columns
// 0..H-1 and H..2H-1 of
//   p[n, h] = sum_{c in h} a_src[c] |h_n[c]|,   q[n, h] = sum_{c in h} a_dst[c] |h_n[c]|
// (order 0: |.| is invariant). Gradients as the composition abs -> mul -> reshape -> sum would
// give, for both at once (one pass and one [N, HC] gradient of h, not two):
//   grad a_src[c] = sum_n g_p[n, h(c)] |h_n[c]|  (a_dst likewise with g_q),
//   grad h_n[c] = (g_p[n, h(c)] a_src[c] + g_q[n, h(c)] a_dst[c]) sgn(h_n[c]).
template <class R>
core::Variable<R> head_logits(const core::Variable<std::complex<R>>& h,
                              const core::Variable<R>& a_src, const core::Variable<R>& a_dst,
                              int64_t heads) {
  using C = std::complex<R>;
  const core::Tensor<C>& hv = h.value();
  const int64_t n = hv.dim(0), width = hv.dim(1), per_head = width / heads;
  // |h|, kept for the backward.
  auto modulus = std::make_shared<core::Tensor<R>>(core::Tensor<R>::uninitialized({n, width}));
  {
    const C* __restrict z = hv.data();
    R* __restrict m = modulus->data();
    for (int64_t k = 0, total = n * width; k < total; ++k) m[k] = core::detail::modulus(z[k]);
  }
  const R* as = a_src.value().data();
  const R* ad = a_dst.value().data();
  auto out = core::Tensor<R>::uninitialized({n, 2 * heads});
  // P = the channels per head for 1, 2, 4 or 8, else 0 (the kernel then reads it at run time).
  const auto dots = [&]<int P>() CVGNN_KERNEL_INLINE {
    core::kernels::head_logits::head_dots<R, P>(modulus->data(), as, ad, n, width, heads,
                                                out.data());
  };
  if (!core::kernels::dispatch_value<1, 2, 4, 8>(per_head, dots)) dots.template operator()<0>();
  core::Node<C>* ph = h.node();
  core::Node<R>* ps = a_src.node();
  core::Node<R>* pd = a_dst.node();
  auto backward = [ph, ps, pd, modulus = std::move(modulus), heads](core::Node<R>& self) {
    const int64_t n = ph->value.dim(0), width = ph->value.dim(1);
    const R* g = self.grad.data();
    const R* m = modulus->data();
    const R* as = ps->value.data();
    const R* ad = pd->value.data();
    // Two vector loops (a division per element inside per-head loops was most of the op).
    core::Tensor<R> gs({width}), gd({width});
    const bool want_h = ph->requires_grad;
    auto scale = core::Tensor<R>::uninitialized(core::Shape{want_h ? n * width : 0});
    const auto sums = [&]<int P>() CVGNN_KERNEL_INLINE {
      core::kernels::head_logits::accumulate_gradients<R, P>(
          g, m, as, ad, n, width, heads, gs.data(), gd.data(), want_h ? scale.data() : nullptr);
    };
    if (!core::kernels::dispatch_value<1, 2, 4, 8>(width / heads, sums))
      sums.template operator()<0>();
    if (ps->requires_grad) core::send_grad(ps, std::move(gs));
    if (pd->requires_grad) core::send_grad(pd, std::move(gd));
    if (want_h) {
      auto gh = core::Tensor<C>::uninitialized(ph->value.shape());
      core::kernels::head_logits::scale_by_phase(scale.data(), m,
                                                 reinterpret_cast<const R*>(ph->value.data()),
                                                 reinterpret_cast<R*>(gh.data()), n * width);
      core::send_grad(ph, std::move(gh));
    }
  };
  return core::make_result<R>(std::move(out), std::move(backward), h, a_src, a_dst);
}
}  // namespace

template <class R>
ComplexGATConv<R>::ComplexGATConv(graph::RotationOrders in, graph::RotationOrders out_per_head,
                                  core::Generator& gen, GATOptions options)
    : MessagePassing<R, C>(Aggregation::kSoftmax, in, layer_out(out_per_head, options)),
      linear(in, out_per_head.repeated(options.heads), gen),
      options_(options),
      head_orders_(std::move(out_per_head)),
      all_heads_(head_orders_.repeated(options.heads)) {
  if (head_orders_.dim() < 1) throw core::Error("ComplexGATConv: a head needs >= 1 channel");
  this->register_module("linear", linear);
  const int64_t hc = all_heads_.dim();
  const double bound = 1.0 / std::sqrt(double(head_orders_.dim()));
  attention_source = this->register_parameter(
      "attention_source", core::Tensor<R>::uniform({hc}, gen, R(-bound), R(bound)));
  attention_target = this->register_parameter(
      "attention_target", core::Tensor<R>::uniform({hc}, gen, R(-bound), R(bound)));
  if (options_.bias) {
    bias_ = this->register_parameter("bias", core::Tensor<C>(core::Shape{this->out_channels()}));
    bias_mask_ = core::Variable<C>(order_zero_mask<R>(this->out_orders()));
  }
}

template <class R>
core::Variable<std::complex<R>> ComplexGATConv<R>::forward(const core::Variable<C>& x,
                                                           const graph::Graph& graph) const {
  this->check_input(x, graph, "ComplexGATConv");
  const core::Variable<C> h = linear.forward(x);
  if (options_.self_loops) return this->propagate(graph::add_self_loops(graph), h, all_heads_);
  return this->propagate(graph, h, all_heads_);
}

template <class R>
Message<std::complex<R>> ComplexGATConv<R>::message(const EdgeInputs<C>& edges) const {
  // Per node and head a . |h| (order 0, so invariant); the score of edge j -> i is
  // leaky_relu(p_src[j] + p_dst[i]), which the softmax aggregation computes in its own pass,
  // from the [N, 2H] logits as they are (p_src in the first H columns, p_dst in the others).
  const core::Variable<R> logits =
      head_logits(edges.x(), attention_source, attention_target, options_.heads);
  return edges.rotated_x_j().scored_additive(logits, options_.negative_slope);
}

template <class R>
core::Variable<std::complex<R>> ComplexGATConv<R>::update(const core::Variable<C>& aggregated,
                                                          const core::Variable<C>&,
                                                          const graph::Graph&) const {
  core::Variable<C> y = aggregated;
  if (!options_.concat && options_.heads > 1)
    y = core::mean(core::reshape(y, {y.dim(0), options_.heads, head_orders_.dim()}), 1);
  if (bias_.defined()) y = y + bias_ * bias_mask_;
  return y;
}

template class ComplexGATConv<float>;
template class ComplexGATConv<double>;

}  // namespace cvgnn::nn
