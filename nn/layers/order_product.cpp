#include "cvgnn/nn/layers/order_product.h"

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

template <class R>
OrderProduct<R>::OrderProduct(graph::RotationOrders left, graph::RotationOrders right,
                              ProductKind kind, bool conjugate_right)
    : left_(std::move(left)),
      right_(std::move(right)),
      kind_(kind),
      conjugate_right_(conjugate_right) {
  const std::vector<int> ka = left_.channel_orders(), kb = right_.channel_orders();
  const int sign = conjugate_right_ ? -1 : 1;
  std::vector<graph::OrderBlock> blocks;
  if (kind_ == ProductKind::kElementwise) {
    if (ka.size() != kb.size())
      throw core::Error("OrderProduct: elementwise products need equal channel counts, got " +
                        left_.to_string() + " and " + right_.to_string());
    for (std::size_t c = 0; c < ka.size(); ++c) blocks.push_back({1, ka[c] + sign * kb[c]});
  } else {
    for (int a : ka)
      for (int b : kb) blocks.push_back({1, a + sign * b});
  }
  out_ = graph::RotationOrders(std::move(blocks));
}

template <class R>
OrderProduct<R>::OrderProduct(graph::RotationOrders self_orders, ProductKind kind,
                              bool conjugate_right)
    : OrderProduct(self_orders, self_orders, kind, conjugate_right) {
  self_ = true;
}

template <class R>
int64_t OrderProduct<R>::in_channels() const {
  return self_ ? left_.dim() : left_.dim() + right_.dim();
}

template <class R>
core::Variable<std::complex<R>> OrderProduct<R>::forward(const core::Variable<C>& a,
                                                         const core::Variable<C>& b) const {
  if (a.value().rank() != 2 || a.dim(1) != left_.dim() || b.value().rank() != 2 ||
      b.dim(1) != right_.dim() || a.dim(0) != b.dim(0))
    throw core::Error("OrderProduct: expects [N, " + std::to_string(left_.dim()) + "] and [N, " +
                      std::to_string(right_.dim()) + "], got " + a.shape().to_string() + " and " +
                      b.shape().to_string());
  const core::Variable<C> rb = conjugate_right_ ? core::conj(b) : b;
  if (kind_ == ProductKind::kElementwise) return a * rb;
  const int64_t n = a.dim(0);
  return core::reshape(
      core::reshape(a, {n, left_.dim(), 1}) * core::reshape(rb, {n, 1, right_.dim()}),
      {n, out_.dim()});
}

template <class R>
core::Variable<std::complex<R>> OrderProduct<R>::forward(const core::Variable<C>& x,
                                                         const graph::Graph& graph) const {
  this->check_input(x, graph, "OrderProduct");
  if (self_) return forward(x, x);
  return forward(core::slice_columns(x, 0, left_.dim()),
                 core::slice_columns(x, left_.dim(), left_.dim() + right_.dim()));
}

template class OrderProduct<float>;
template class OrderProduct<double>;

}  // namespace cvgnn::nn
