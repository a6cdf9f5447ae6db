// Sums and means, over all elements or along one axis, with their backward rules
// (the gradient of a sum is the incoming gradient broadcast back; a mean also divides by n).
#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

namespace {

// Splits `s` around `axis` into outer x extent x inner.
struct AxisSplit {
  int64_t outer = 1, extent = 1, inner = 1;
};
AxisSplit split_at(const Shape& s, int axis) {
  AxisSplit p;
  for (int i = 0; i < axis; ++i) p.outer *= s[i];
  p.extent = s[axis];
  for (int i = axis + 1; i < s.rank(); ++i) p.inner *= s[i];
  return p;
}

// Pairwise summation of x[0, n) (NumPy's scheme): halves split on a multiple of kLanes down to
// leaves of at most kLeaf elements; a leaf runs kLanes running sums (element i into sum i mod
// kLanes), folded 16 -> 8 -> 4 -> 2 -> 1, then adds its last n mod kLanes elements in order.
// The rounding error grows with log n instead of n (a sum of one large element and many small
// ones keeps the small ones), and the lanes vectorise without reassociation: the order is the
// source's, so the bits are the same in every build and at every thread count.
template <class T>
T pairwise_sum(const T* x, int64_t n) {
  constexpr int64_t kLanes = 16, kLeaf = 256;
  if (n > kLeaf) {
    const int64_t half = (n / 2 + kLanes - 1) / kLanes * kLanes;
    return pairwise_sum(x, half) + pairwise_sum(x + half, n - half);
  }
  T total(0);
  int64_t i = 0;
  if (n >= kLanes) {
    T lane[kLanes];
    for (int64_t j = 0; j < kLanes; ++j) lane[j] = x[j];
    for (i = kLanes; i + kLanes <= n; i += kLanes)
      for (int64_t j = 0; j < kLanes; ++j) lane[j] += x[i + j];
    for (int64_t width = kLanes / 2; width > 0; width /= 2)
      for (int64_t j = 0; j < width; ++j) lane[j] += lane[j + width];
    total = lane[0];
  }
  for (; i < n; ++i) total += x[i];
  return total;
}

template <class T>
Variable<T> reduce_all(const Variable<T>& a, bool average) {
  const Tensor<T>& x = a.value();
  // A fixed split into blocks, each summed pairwise, the blocks' sums added in block order: the
  // same bits at any thread count.
  T total = parallel_reduce(
      x.numel(), kElementsPerBlock, T(0),
      [&x](int64_t begin, int64_t end) { return pairwise_sum(x.data() + begin, end - begin); },
      [](T a, T b) { return a + b; });
  const real_t<T> scale = average ? real_t<T>(1) / static_cast<real_t<T>>(x.numel()) : 1;
  if (average) total *= scale;  // the mean of no elements is NaN, as in PyTorch
  Node<T>* pa = a.node();
  return make_result<T>(
      Tensor<T>::scalar(total),
      [pa, scale](Node<T>& self) {
        auto g = Tensor<T>::uninitialized(pa->value.shape());
        const T value = self.grad[0] * scale;
        parallel_elementwise(g.numel(), [&](int64_t i) { g[i] = value; });
        send_grad(pa, std::move(g));
      },
      a);
}

template <class T>
Variable<T> reduce_axis(const Variable<T>& a, int axis, bool keepdim, bool average) {
  const Tensor<T>& x = a.value();
  const char* op = average ? "mean" : "sum";
  const int ax = x.shape().normalize_axis(axis, op);
  const AxisSplit p = split_at(x.shape(), ax);
  const Shape out_shape = keepdim ? x.shape().with_dim(ax, 1) : x.shape().without_dim(ax);
  const real_t<T> scale = average ? real_t<T>(1) / static_cast<real_t<T>>(p.extent) : 1;
  Tensor<T> out(out_shape);
  for (int64_t o = 0; o < p.outer; ++o)
    for (int64_t k = 0; k < p.extent; ++k)
      for (int64_t i = 0; i < p.inner; ++i)
        out[o * p.inner + i] += x[(o * p.extent + k) * p.inner + i];
  if (average)
    for (auto& v : out.storage()) v *= scale;
  Node<T>* pa = a.node();
  return make_result<T>(
      std::move(out),
      [pa, p, scale](Node<T>& self) {
        const Tensor<T>& g = self.grad;
        Tensor<T> gx(pa->value.shape());
        for (int64_t o = 0; o < p.outer; ++o)
          for (int64_t k = 0; k < p.extent; ++k)
            for (int64_t i = 0; i < p.inner; ++i)
              gx[(o * p.extent + k) * p.inner + i] = g[o * p.inner + i] * scale;
        send_grad(pa, std::move(gx));
      },
      a);
}

}  // namespace

template <class T>
Variable<T> sum(const Variable<T>& a) {
  return reduce_all(a, false);
}
template <class T>
Variable<T> mean(const Variable<T>& a) {
  return reduce_all(a, true);
}
template <class T>
Variable<T> sum(const Variable<T>& a, int axis, bool keepdim) {
  return reduce_axis(a, axis, keepdim, false);
}
template <class T>
Variable<T> mean(const Variable<T>& a, int axis, bool keepdim) {
  return reduce_axis(a, axis, keepdim, true);
}

#define CVGNN_INSTANTIATE(T)                               \
  template Variable<T> sum(const Variable<T>&);            \
  template Variable<T> mean(const Variable<T>&);           \
  template Variable<T> sum(const Variable<T>&, int, bool); \
  template Variable<T> mean(const Variable<T>&, int, bool);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core
