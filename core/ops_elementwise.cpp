// Elementwise arithmetic and analytic functions, with their backward rules.
// For complex z and incoming gradient g (= dL/dRe + i dL/dIm), a holomorphic f has
// grad_z = g * conj(f'(z)); the rules below are written that way for every dtype.
#include <cmath>

#include "cvgnn/core/broadcast.h"
#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

using detail::parallel_for_each_broadcast;
using detail::sum_to;

namespace {

// out = f(a, b) with broadcasting.
template <class T, class F>
Tensor<T> broadcast_apply(const Tensor<T>& a, const Tensor<T>& b, const char* op, F f) {
  auto out = Tensor<T>::uninitialized(broadcast_shapes(a.shape(), b.shape(), op));
  T* o = out.data();
  const T *pa = a.data(), *pb = b.data();
  parallel_for_each_broadcast(out.shape(), a.shape(), b.shape(),
                              [&](int64_t i, int64_t ia, int64_t ib) { o[i] = f(pa[ia], pb[ib]); });
  return out;
}

// Gradient for one operand of a broadcast op: sum_to(h(g, a, b), operand shape).
template <class T, class H>
Tensor<T> broadcast_grad(const Tensor<T>& g, const Tensor<T>& a, const Tensor<T>& b,
                         const Shape& target, H h) {
  auto full = Tensor<T>::uninitialized(g.shape());
  T* o = full.data();
  const T *pg = g.data(), *pa = a.data(), *pb = b.data();
  parallel_for_each_broadcast(
      g.shape(), a.shape(), b.shape(),
      [&](int64_t i, int64_t ia, int64_t ib) { o[i] = h(pg[i], pa[ia], pb[ib]); });
  return sum_to(std::move(full), target);
}

// out = f(a) elementwise; backward grad_a = df(g, a, out).
template <class T, class F, class DF>
Variable<T> unary(const Variable<T>& a, F f, DF df) {
  const Tensor<T>& x = a.value();
  auto out = Tensor<T>::uninitialized(x.shape());
  parallel_elementwise(x.numel(), [&](int64_t i) { out[i] = f(x[i]); });
  Node<T>* pa = a.node();
  return make_result<T>(
      std::move(out),
      [pa, df](Node<T>& self) {
        const Tensor<T>&g = self.grad, &x = pa->value, &y = self.value;
        auto gx = Tensor<T>::uninitialized(x.shape());
        parallel_elementwise(x.numel(), [&](int64_t i) { gx[i] = df(g[i], x[i], y[i]); });
        send_grad(pa, std::move(gx));
      },
      a);
}

// Sends g, summed down to the input's shape, to an input of add or sub. An input of g's own shape
// takes g itself (copied only when it has no gradient yet).
template <class T>
void send_broadcast_grad(Node<T>* input, const Tensor<T>& g) {
  if (!input->requires_grad) return;
  if (input->value.shape() == g.shape())
    input->accumulate_grad(g);
  else
    input->accumulate_grad(sum_to(g, input->value.shape()));
}

}  // namespace

template <class T>
Variable<T> add(const Variable<T>& a, const Variable<T>& b) {
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      broadcast_apply(a.value(), b.value(), "add", [](T x, T y) { return x + y; }),
      [pa, pb](Node<T>& self) {
        send_broadcast_grad(pa, self.grad);
        send_broadcast_grad(pb, self.grad);
      },
      a, b);
}

template <class T>
Variable<T> sub(const Variable<T>& a, const Variable<T>& b) {
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      broadcast_apply(a.value(), b.value(), "sub", [](T x, T y) { return x - y; }),
      [pa, pb](Node<T>& self) {
        send_broadcast_grad(pa, self.grad);
        if (pb->requires_grad) {
          const Tensor<T>& g = self.grad;
          auto negated = Tensor<T>::uninitialized(g.shape());
          parallel_elementwise(g.numel(), [&](int64_t i) { negated[i] = -g[i]; });
          pb->accumulate_grad(sum_to(std::move(negated), pb->value.shape()));
        }
      },
      a, b);
}

template <class T>
Variable<T> mul(const Variable<T>& a, const Variable<T>& b) {
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      broadcast_apply(a.value(), b.value(), "mul", [](T x, T y) { return x * y; }),
      [pa, pb](Node<T>& self) {
        const Tensor<T>&g = self.grad, &x = pa->value, &y = pb->value;
        // d(ab): grad_a = g * conj(b), grad_b = g * conj(a)
        if (pa->requires_grad)
          pa->accumulate_grad(
              broadcast_grad(g, x, y, x.shape(), [](T gi, T, T yi) { return gi * conj_of(yi); }));
        if (pb->requires_grad)
          pb->accumulate_grad(
              broadcast_grad(g, x, y, y.shape(), [](T gi, T xi, T) { return gi * conj_of(xi); }));
      },
      a, b);
}

template <class T>
Variable<T> div(const Variable<T>& a, const Variable<T>& b) {
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      broadcast_apply(a.value(), b.value(), "div", [](T x, T y) { return x / y; }),
      [pa, pb](Node<T>& self) {
        const Tensor<T>&g = self.grad, &x = pa->value, &y = pb->value;
        // d(a/b): grad_a = g / conj(b), grad_b = -g * conj(a / b^2)
        if (pa->requires_grad)
          pa->accumulate_grad(
              broadcast_grad(g, x, y, x.shape(), [](T gi, T, T yi) { return gi / conj_of(yi); }));
        if (pb->requires_grad)
          pb->accumulate_grad(broadcast_grad(
              g, x, y, y.shape(), [](T gi, T xi, T yi) { return -gi * conj_of(xi / (yi * yi)); }));
      },
      a, b);
}

template <class T>
Variable<T> neg(const Variable<T>& a) {
  return unary(
      a, [](T x) { return -x; }, [](T g, T, T) { return -g; });
}

template <class T>
Variable<T> add_scalar(const Variable<T>& a, T s) {
  return unary(
      a, [s](T x) { return x + s; }, [](T g, T, T) { return g; });
}

template <class T>
Variable<T> mul_scalar(const Variable<T>& a, T s) {
  return unary(
      a, [s](T x) { return x * s; }, [s](T g, T, T) { return g * conj_of(s); });
}

template <class T>
Variable<T> exp(const Variable<T>& a) {
  return unary(
      a, [](T x) { return std::exp(x); }, [](T g, T, T y) { return g * conj_of(y); });
}

template <class T>
Variable<T> log(const Variable<T>& a) {
  return unary(
      a, [](T x) { return std::log(x); }, [](T g, T x, T) { return g / conj_of(x); });
}

template <class T>
Variable<T> sqrt(const Variable<T>& a) {
  return unary(
      a, [](T x) { return std::sqrt(x); }, [](T g, T, T y) { return g / (T(2) * conj_of(y)); });
}

template <class T>
Variable<T> tanh(const Variable<T>& a) {
  return unary(
      a,
      [](T x) {
        if constexpr (is_complex_v<T>)
          return std::tanh(x);
        else
          return detail::real_tanh(x);
      },
      [](T g, T, T y) { return g * conj_of(T(1) - y * y); });
}

template <class T>
Variable<T> square(const Variable<T>& a) {
  return unary(
      a, [](T x) { return x * x; }, [](T g, T x, T) { return g * conj_of(T(2) * x); });
}

template <class T>
Variable<T> pow(const Variable<T>& a, real_t<T> p) {
  using R = real_t<T>;
  return unary(
      a, [p](T x) { return T(std::pow(x, p)); },
      [p](T g, T x, T) {
        if (p == R(0)) return T(0);
        return g * conj_of(T(p) * T(std::pow(x, p - R(1))));
      });
}

#define CVGNN_INSTANTIATE(T)                                        \
  template Variable<T> add(const Variable<T>&, const Variable<T>&); \
  template Variable<T> sub(const Variable<T>&, const Variable<T>&); \
  template Variable<T> mul(const Variable<T>&, const Variable<T>&); \
  template Variable<T> div(const Variable<T>&, const Variable<T>&); \
  template Variable<T> neg(const Variable<T>&);                     \
  template Variable<T> add_scalar(const Variable<T>&, T);           \
  template Variable<T> mul_scalar(const Variable<T>&, T);           \
  template Variable<T> exp(const Variable<T>&);                     \
  template Variable<T> log(const Variable<T>&);                     \
  template Variable<T> sqrt(const Variable<T>&);                    \
  template Variable<T> tanh(const Variable<T>&);                    \
  template Variable<T> square(const Variable<T>&);                  \
  template Variable<T> pow(const Variable<T>&, real_t<T>);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core
