// Activations and selections, with their backward rules. At kinks the gradient is PyTorch's:
// relu'(0) = 0, leaky_relu'(0) = slope, clamp passes the gradient on [lo, hi] (bounds included),
// and maximum / minimum split it in half between equal operands.
#include <algorithm>
#include <cmath>

#include "cvgnn/core/broadcast.h"
#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

using detail::broadcast_strides;
using detail::parallel_for_each_broadcast;
using detail::sum_to;

namespace {

// out = f(a) elementwise; backward grad_a = g * df(a, out) (a real derivative).
template <class R, class F, class DF>
Variable<R> real_unary(const Variable<R>& a, F f, DF df) {
  const Tensor<R>& x = a.value();
  auto out = Tensor<R>::uninitialized(x.shape());
  // Loops over raw pointers per block, so that they vectorise (through Tensor's accessors, one
  // call per element, they did not).
  {
    const R* __restrict xp = x.data();
    R* __restrict op = out.data();
    parallel_for(x.numel(), kElementsPerBlock, [=](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) op[i] = f(xp[i]);
    });
  }
  Node<R>* pa = a.node();
  return make_result<R>(
      std::move(out),
      [pa, df](Node<R>& self) {
        const Tensor<R>& x = pa->value;
        auto gx = Tensor<R>::uninitialized(x.shape());
        const R* __restrict gp = self.grad.data();
        const R* __restrict xp = x.data();
        const R* __restrict yp = self.value.data();
        R* __restrict op = gx.data();
        parallel_for(x.numel(), kElementsPerBlock, [=](int64_t begin, int64_t end) {
          for (int64_t i = begin; i < end; ++i) op[i] = gp[i] * df(xp[i], yp[i]);
        });
        send_grad(pa, std::move(gx));
      },
      a);
}

// maximum (kMax) or minimum with broadcasting; on ties each operand gets half the gradient.
template <class R, bool kMax>
Variable<R> extremum(const Variable<R>& a, const Variable<R>& b, const char* op) {
  const Tensor<R>&x = a.value(), &y = b.value();
  auto out = Tensor<R>::uninitialized(broadcast_shapes(x.shape(), y.shape(), op));
  R* o = out.data();
  const R *px = x.data(), *py = y.data();
  // NaN propagates, as in torch.maximum.
  parallel_for_each_broadcast(
      out.shape(), x.shape(), y.shape(), [&](int64_t i, int64_t ia, int64_t ib) {
        const R u = px[ia], v = py[ib];
        o[i] = std::isnan(u) || std::isnan(v) ? u + v : (kMax ? std::max(u, v) : std::min(u, v));
      });
  Node<R>*pa = a.node(), *pb = b.node();
  return make_result<R>(
      std::move(out),
      [pa, pb](Node<R>& self) {
        const Tensor<R>&g = self.grad, &x = pa->value, &y = pb->value;
        // The share of the gradient that goes to the first operand: 1, 0, or 1/2 on ties.
        const auto share = [](R u, R v) {
          if (u == v) return R(0.5);
          return (kMax ? u > v : u < v) ? R(1) : R(0);
        };
        if (pa == pb) {  // maximum(a, a) = a: shares s and 1 - s of the same element
          send_grad(pa, Tensor<R>(g));
          return;
        }
        for (Node<R>* target : {pa, pb}) {
          if (!target->requires_grad) continue;
          const bool first = target == pa;
          auto full = Tensor<R>::uninitialized(g.shape());
          const R *pg = g.data(), *px = x.data(), *py = y.data();
          R* f = full.data();
          parallel_for_each_broadcast(g.shape(), x.shape(), y.shape(),
                                      [&](int64_t i, int64_t ia, int64_t ib) {
                                        const R s = share(px[ia], py[ib]);
                                        f[i] = pg[i] * (first ? s : R(1) - s);
                                      });
          target->accumulate_grad(sum_to(std::move(full), target->value.shape()));
        }
      },
      a, b);
}

// Calls f(out_flat, c_flat, a_flat, b_flat) over the broadcast of three shapes into `out`.
template <class F>
void for_each_broadcast3(const Shape& out, const Shape& c, const Shape& a, const Shape& b, F&& f) {
  const int64_t n = out.numel();
  if (n == 0) return;
  if (c == out && a == out && b == out) {
    for (int64_t i = 0; i < n; ++i) f(i, i, i, i);
    return;
  }
  const int r = out.rank();
  const auto sc = broadcast_strides(c, out), sa = broadcast_strides(a, out),
             sb = broadcast_strides(b, out);
  std::array<int64_t, kMaxRank> counter{};
  int64_t oc = 0, oa = 0, ob = 0;
  for (int64_t i = 0; i < n; ++i) {
    f(i, oc, oa, ob);
    for (int axis = r - 1; axis >= 0; --axis) {
      oc += sc[axis];
      oa += sa[axis];
      ob += sb[axis];
      if (++counter[axis] < out[axis]) break;
      oc -= sc[axis] * out[axis];
      oa -= sa[axis] * out[axis];
      ob -= sb[axis] * out[axis];
      counter[axis] = 0;
    }
  }
}

}  // namespace

template <class R>
Variable<R> relu(const Variable<R>& a) {
  return real_unary(
      a, [](R x) { return x > 0 ? x : R(0); }, [](R x, R) { return x > 0 ? R(1) : R(0); });
}

template <class R>
Variable<R> leaky_relu(const Variable<R>& a, std::type_identity_t<R> slope) {
  // Both sides computed, then selected: a select, not a branch on the sign (which mispredicts
  // on mixed signs and keeps the loops from vectorising). The same values as x > 0 ? x : s x
  // and g * (x > 0 ? 1 : s).
  const Tensor<R>& x = a.value();
  auto out = Tensor<R>::uninitialized(x.shape());
  {
    const R* __restrict xp = x.data();
    R* __restrict op = out.data();
    parallel_for(x.numel(), kElementsPerBlock, [=](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        const R v = xp[i], scaled = slope * v;
        op[i] = v > 0 ? v : scaled;
      }
    });
  }
  Node<R>* pa = a.node();
  return make_result<R>(
      std::move(out),
      [pa, slope](Node<R>& self) {
        const Tensor<R>& x = pa->value;
        auto gx = Tensor<R>::uninitialized(x.shape());
        const R* __restrict gp = self.grad.data();
        const R* __restrict xp = x.data();
        R* __restrict op = gx.data();
        parallel_for(x.numel(), kElementsPerBlock, [=](int64_t begin, int64_t end) {
          for (int64_t i = begin; i < end; ++i) {
            const R g = gp[i], scaled = g * slope;
            op[i] = xp[i] > 0 ? g : scaled;
          }
        });
        send_grad(pa, std::move(gx));
      },
      a);
}

template <class R>
Variable<R> sigmoid(const Variable<R>& a) {
  return real_unary(
      a,
      [](R x) {
        // exp of a non-positive number only: no overflow for large |x|; branch-free, so the
        // loop vectorises.
        const R e = detail::real_exp(-std::abs(x));
        return (x >= 0 ? R(1) : e) / (R(1) + e);
      },
      [](R, R y) { return y * (R(1) - y); });
}

namespace {
// sigmoid(x) for any x without overflow, branch-free (sigmoid's and silu's).
template <class R>
inline R stable_sigmoid(R x) {
  const R e = detail::real_exp(-std::abs(x));
  return (x >= 0 ? R(1) : e) / (R(1) + e);
}
}  // namespace

template <class R>
Variable<R> silu(const Variable<R>& a) {
  // d/dx x s(x) = s + x s (1 - s), with s recomputed (one exp) rather than kept.
  return real_unary(
      a, [](R x) { return x * stable_sigmoid(x); },
      [](R x, R) {
        const R s = stable_sigmoid(x);
        return s + x * (s * (R(1) - s));
      });
}

template <class R>
Variable<R> clamp(const Variable<R>& a, std::type_identity_t<R> lo, std::type_identity_t<R> hi) {
  if (!(lo <= hi))
    throw Error("clamp: lo = " + std::to_string(double(lo)) +
                " must not exceed hi = " + std::to_string(double(hi)));
  return real_unary(
      a, [lo, hi](R x) { return std::isnan(x) ? x : std::clamp(x, lo, hi); },
      [lo, hi](R x, R) { return x >= lo && x <= hi ? R(1) : R(0); });
}

template <class R>
Variable<R> maximum(const Variable<R>& a, const Variable<R>& b) {
  return extremum<R, true>(a, b, "maximum");
}

template <class R>
Variable<R> minimum(const Variable<R>& a, const Variable<R>& b) {
  return extremum<R, false>(a, b, "minimum");
}

template <class T>
Variable<T> where(const Tensor<real_t<T>>& condition, const Variable<T>& a, const Variable<T>& b) {
  const Tensor<T>&x = a.value(), &y = b.value();
  const Shape shape =
      broadcast_shapes(broadcast_shapes(condition.shape(), x.shape(), "where"), y.shape(), "where");
  auto out = Tensor<T>::uninitialized(shape);
  {
    const real_t<T>* c = condition.data();
    const T *px = x.data(), *py = y.data();
    T* o = out.data();
    for_each_broadcast3(shape, condition.shape(), x.shape(), y.shape(),
                        [&](int64_t i, int64_t ic, int64_t ia, int64_t ib) {
                          o[i] = c[ic] != 0 ? px[ia] : py[ib];
                        });
  }
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      std::move(out),
      [pa, pb, condition](Node<T>& self) {
        // The gradient goes to the operand that was selected; 0 to the other.
        const Tensor<T>& g = self.grad;
        if (pa == pb) {  // where(c, a, a): every element selects a
          if (pa->requires_grad) pa->accumulate_grad(sum_to(g, pa->value.shape()));
          return;
        }
        const real_t<T>* c = condition.data();
        for (Node<T>* target : {pa, pb}) {
          if (!target->requires_grad) continue;
          const bool want = target == pa;
          auto full = Tensor<T>::uninitialized(g.shape());
          const T* pg = g.data();
          T* f = full.data();
          for_each_broadcast3(g.shape(), condition.shape(), g.shape(), g.shape(),
                              [&](int64_t i, int64_t ic, int64_t, int64_t) {
                                f[i] = (c[ic] != 0) == want ? pg[i] : T(0);
                              });
          target->accumulate_grad(sum_to(std::move(full), target->value.shape()));
        }
      },
      a, b);
}

#define CVGNN_INSTANTIATE(R)                                                    \
  template Variable<R> relu(const Variable<R>&);                                \
  template Variable<R> leaky_relu(const Variable<R>&, std::type_identity_t<R>); \
  template Variable<R> sigmoid(const Variable<R>&);                             \
  template Variable<R> silu(const Variable<R>&);                                \
  template Variable<R> clamp(const Variable<R>&, std::type_identity_t<R>,       \
                             std::type_identity_t<R>);                          \
  template Variable<R> maximum(const Variable<R>&, const Variable<R>&);         \
  template Variable<R> minimum(const Variable<R>&, const Variable<R>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE
#define CVGNN_INSTANTIATE(T) \
  template Variable<T> where(const Tensor<real_t<T>>&, const Variable<T>&, const Variable<T>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core
