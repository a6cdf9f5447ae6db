#include "cvgnn/nn/complex_gat_conv.h"

#include <algorithm>
#include <memory>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/graph/aggregations.h"
#include "cvgnn/graph/graph_transforms.h"
#include "cvgnn/graph/message_passing.h"

namespace cvgnn::nn {

namespace {
graph::RotationOrders repeated(const graph::RotationOrders& orders, int64_t times) {
  graph::RotationOrders all;
  for (int64_t h = 0; h < times; ++h) all = all + orders;
  return all;
}
graph::RotationOrders layer_out(const graph::RotationOrders& head, const GATOptions& o) {
  if (o.heads < 1) throw core::Error("ComplexGATConv: heads must be >= 1");
  return o.concat ? repeated(head, o.heads) : head;
}

// The attention scores of every edge e = j -> i and head h, as one op:
//   p_src[n, h] = sum_{c in h} a_src[c] |h_n[c]|,   p_dst likewise with a_dst,
//   s[e, h] = leaky_relu(p_src[j, h] + p_dst[i, h]).
// Composed from abs, mul, reshape, sum, two gathers, add and leaky_relu it was ten nodes and a
// quarter of a GAT training step; fused, the per-node projections stay in one pass and the
// backward sums scatter straight into per-node buffers. Gradients as the composition's:
//   d s / d raw = 1 if raw > 0 else slope, grad p_src[j] = sum_{e from j} g_raw[e], ...,
//   grad a_src[c] = sum_n grad p_src[n, h(c)] |h_n[c]|,
//   grad h_n[c] = (grad p_src[n, h(c)] a_src[c] + grad p_dst[n, h(c)] a_dst[c]) sgn(h_n[c]).
template <class R>
core::Variable<R> attention_scores(const core::Variable<std::complex<R>>& h,
                                   const core::Variable<R>& a_src, const core::Variable<R>& a_dst,
                                   const graph::Graph& graph, int64_t heads, R slope) {
  using C = std::complex<R>;
  const core::Tensor<C>& hv = h.value();
  const int64_t n = hv.dim(0), width = hv.dim(1), per_head = width / heads;
  const int64_t e = graph.num_edges();
  const int64_t* src = graph.src().data();
  const int64_t* dst = graph.dst().data();
  const R* as = a_src.value().data();
  const R* ad = a_dst.value().data();
  auto modulus = std::make_shared<core::Tensor<R>>(core::Tensor<R>::uninitialized({n, width}));
  auto p_src = core::Tensor<R>::uninitialized({n, heads});
  auto p_dst = core::Tensor<R>::uninitialized({n, heads});
  {
    const C* __restrict z = hv.data();
    R* __restrict m = modulus->data();
    for (int64_t k = 0, total = n * width; k < total; ++k) m[k] = core::detail::modulus(z[k]);
  }
  for (int64_t i = 0; i < n; ++i) {
    const R* m = modulus->data() + i * width;
    for (int64_t hd = 0; hd < heads; ++hd) {
      R u = 0, v = 0;
      for (int64_t c = hd * per_head; c < (hd + 1) * per_head; ++c) {
        u += as[c] * m[c];
        v += ad[c] * m[c];
      }
      p_src[i * heads + hd] = u;
      p_dst[i * heads + hd] = v;
    }
  }
  auto raw = std::make_shared<core::Tensor<R>>(core::Tensor<R>::uninitialized({e, heads}));
  auto out = core::Tensor<R>::uninitialized({e, heads});
  for (int64_t k = 0; k < e; ++k)
    for (int64_t hd = 0; hd < heads; ++hd) {
      const R x = p_src[src[k] * heads + hd] + p_dst[dst[k] * heads + hd];
      (*raw)[k * heads + hd] = x;
      // max(x, 0) + slope min(x, 0): leaky_relu without a branch (the sign of a score is
      // unpredictable, and a mispredicted branch per edge cost more than the arithmetic).
      out[k * heads + hd] = std::max(x, R(0)) + slope * std::min(x, R(0));
    }
  core::Node<C>* ph = h.node();
  core::Node<R>*ps = a_src.node(), *pd = a_dst.node();
  auto backward = [ph, ps, pd, modulus, raw, heads, slope, src_index = graph.src(),
                   dst_index = graph.dst()](core::Node<R>& self) {
    const int64_t n = ph->value.dim(0), width = ph->value.dim(1), per_head = width / heads;
    const int64_t e = src_index.size();
    const R* g = self.grad.data();
    core::Tensor<R> g_src({n, heads}), g_dst({n, heads});
    for (int64_t k = 0; k < e; ++k)
      for (int64_t hd = 0; hd < heads; ++hd) {
        const R x = (*raw)[k * heads + hd];
        const R gr = g[k * heads + hd] * (R(x > 0) + slope * R(x <= 0));
        g_src[src_index[k] * heads + hd] += gr;
        g_dst[dst_index[k] * heads + hd] += gr;
      }
    const R* m = modulus->data();
    if (ps->requires_grad || pd->requires_grad) {
      core::Tensor<R> gas({width}), gad({width});
      R* __restrict us = gas.data();
      R* __restrict ud = gad.data();
      for (int64_t i = 0; i < n; ++i)
        for (int64_t hd = 0; hd < heads; ++hd) {
          const R gi_src = g_src[i * heads + hd], gi_dst = g_dst[i * heads + hd];
          const R* mi = m + i * width;
          for (int64_t c = hd * per_head; c < (hd + 1) * per_head; ++c) {
            us[c] += gi_src * mi[c];
            ud[c] += gi_dst * mi[c];
          }
        }
      core::send_grad(ps, std::move(gas));
      core::send_grad(pd, std::move(gad));
    }
    if (ph->requires_grad) {
      const R* as = ps->value.data();
      const R* ad = pd->value.data();
      auto gh = core::Tensor<C>::uninitialized(ph->value.shape());
      const R* __restrict z = reinterpret_cast<const R*>(ph->value.data());
      R* __restrict out = reinterpret_cast<R*>(gh.data());
      for (int64_t i = 0; i < n; ++i)
        for (int64_t hd = 0; hd < heads; ++hd) {
          const R gi_src = g_src[i * heads + hd], gi_dst = g_dst[i * heads + hd];
          for (int64_t c = hd * per_head; c < (hd + 1) * per_head; ++c) {
            const int64_t k = i * width + c;
            // sgn(z) = z / |z|, 0 at z = 0 (as core::abs); the select keeps the loop branch-free
            const R r = m[k];
            const R scale = (gi_src * as[c] + gi_dst * ad[c]) / (r > 0 ? r : R(1));
            out[2 * k] = r > 0 ? scale * z[2 * k] : R(0);
            out[2 * k + 1] = r > 0 ? scale * z[2 * k + 1] : R(0);
          }
        }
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
      linear(in, repeated(out_per_head, options.heads), gen),
      options_(options),
      head_orders_(std::move(out_per_head)),
      all_heads_(repeated(head_orders_, options.heads)) {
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
  // Per node and head a . |h| (order 0, so invariant), summed over the edge's two ends.
  return edges.rotated_x_j().scored(attention_scores(edges.x(), attention_source, attention_target,
                                                     edges.graph(), options_.heads,
                                                     R(options_.negative_slope)));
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
