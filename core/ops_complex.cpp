// Complex parts, moduli and the polar form, with PyTorch's backward rules (SPEC.md section 3).
// Functions of z that are not holomorphic (conj, abs, sgn, angle) use
// grad_z = conj(g) * ds/dconj(z) + g * conj(ds/dz); the closed forms are written out below.
#include <cmath>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/thread_pool.h"

namespace cvgnn::core {

namespace {

// out[i] = f(x[i]) with a result dtype U; backward grad_x[i] = df(g[i], x[i], out[i]).
template <class U, class T, class F, class DF>
Variable<U> map(const Variable<T>& a, F f, DF df) {
  const Tensor<T>& x = a.value();
  auto out = Tensor<U>::uninitialized(x.shape());
  parallel_elementwise(x.numel(), [&](int64_t i) { out[i] = f(x[i]); });
  Node<T>* pa = a.node();
  return make_result<U>(
      std::move(out),
      [pa, df](Node<U>& self) {
        const Tensor<U>&g = self.grad, &y = self.value;
        const Tensor<T>& x = pa->value;
        auto gx = Tensor<T>::uninitialized(x.shape());
        parallel_elementwise(x.numel(), [&](int64_t i) { gx[i] = df(g[i], x[i], y[i]); });
        send_grad(pa, std::move(gx));
      },
      a);
}

template <class T>
T sgn_of(T z) {
  if constexpr (is_complex_v<T>) {
    real_t<T> r = detail::modulus(z);
    return r == 0 ? T(0) : z / r;
  } else {
    return z > 0 ? T(1) : (z < 0 ? T(-1) : T(0));
  }
}

}  // namespace

template <class T>
Variable<T> conj(const Variable<T>& a) {
  return map<T>(
      a, [](T z) { return conj_of(z); }, [](T g, T, T) { return conj_of(g); });
}

template <class T>
Variable<real_t<T>> real(const Variable<T>& a) {
  using R = real_t<T>;
  return map<R>(
      a, [](T z) { return real_of_value(z); }, [](R g, T, R) { return T(g); });
}

template <class T>
Variable<real_t<T>> imag(const Variable<T>& a) {
  using R = real_t<T>;
  if constexpr (is_complex_v<T>)
    return map<R>(
        a, [](T z) { return z.imag(); }, [](R g, T, R) { return T(0, g); });  // i*g
  else
    return map<R>(
        a, [](T) { return T(0); }, [](R, T, R) { return T(0); });
}

template <class T>
Variable<real_t<T>> abs(const Variable<T>& a) {
  using R = real_t<T>;
  // d|z|: grad_z = g * sgn(z) = (g / |z|) z, with sgn(0) = 0 (so the subgradient at 0 is 0, as in
  // PyTorch); |z| is the forward's output, not recomputed.
  if constexpr (is_complex_v<T>)
    return map<R>(
        a, [](T z) { return detail::modulus(z); },
        [](R g, T z, R r) { return r == 0 ? T(0) : T(g / r) * z; });
  else
    return map<R>(
        a, [](T x) { return std::abs(x); }, [](R g, T x, R) { return T(g) * sgn_of(x); });
}

template <class T>
Variable<real_t<T>> abs2(const Variable<T>& a) {
  using R = real_t<T>;
  // |z|^2 = x^2 + y^2: dL/dx + i dL/dy = 2 g (x + i y) = 2 g z
  return map<R>(
      a, [](T z) { return R(std::norm(z)); }, [](R g, T z, R) { return T(R(2) * g) * z; });
}

template <class T>
Variable<T> sgn(const Variable<T>& a) {
  using R = real_t<T>;
  if constexpr (is_complex_v<T>) {
    // s = z/|z|: grad_z = (g - s^2 conj(g)) / (2|z|), 0 at z = 0
    return map<T>(
        a, [](T z) { return sgn_of(z); },
        [](T g, T z, T s) {
          R r = detail::modulus(z);
          if (r == 0) return T(0);
          return (g - s * s * std::conj(g)) / (R(2) * r);
        });
  } else {
    return map<T>(
        a, [](T x) { return sgn_of(x); }, [](T, T, T) { return T(0); });
  }
}

template <class T>
Variable<real_t<T>> angle(const Variable<T>& a) {
  using R = real_t<T>;
  if constexpr (is_complex_v<T>) {
    // atan2(y, x): d/dx = -y/|z|^2, d/dy = x/|z|^2, so grad_z = g * i z / |z|^2 (0 at z = 0)
    return map<R>(
        a, [](T z) { return std::arg(z); },
        [](R g, T z, R) {
          R n = std::norm(z);
          if (n == 0) return T(0);
          return T(0, g) * z / n;
        });
  } else {
    return map<R>(
        a, [](T x) { return x < 0 ? T(M_PI) : T(0); }, [](R, T, R) { return T(0); });
  }
}

template <class R>
Variable<std::complex<R>> polar(const Variable<R>& r, const Variable<R>& theta) {
  using C = std::complex<R>;
  const Tensor<R>&vr = r.value(), &vt = theta.value();
  if (vr.shape() != vt.shape())
    throw Error("polar: magnitude of shape " + vr.shape().to_string() + " and angle of shape " +
                vt.shape().to_string() + " differ");
  auto out = Tensor<C>::uninitialized(vr.shape());
  for (int64_t i = 0, n = out.numel(); i < n; ++i) out[i] = std::polar(vr[i], vt[i]);
  Node<R>*pr = r.node(), *pt = theta.node();
  return make_result<C>(
      std::move(out),
      [pr, pt](Node<C>& self) {
        const Tensor<C>&g = self.grad, &y = self.value;
        const int64_t n = g.numel();
        // out = r e^{i t}: grad_r = Re(conj(g) e^{i t}), grad_t = Re(conj(g) * i * out).
        // (e^{i t} rather than PyTorch's sgn(out): equal for r > 0, and also right at r = 0.)
        if (pr->requires_grad) {
          auto gr = Tensor<R>::uninitialized(g.shape());
          for (int64_t i = 0; i < n; ++i)
            gr[i] = std::real(std::conj(g[i]) * std::polar(R(1), pt->value[i]));
          pr->accumulate_grad(std::move(gr));
        }
        if (pt->requires_grad) {
          auto gt = Tensor<R>::uninitialized(g.shape());
          for (int64_t i = 0; i < n; ++i) gt[i] = std::real(std::conj(g[i]) * C(0, 1) * y[i]);
          pt->accumulate_grad(std::move(gt));
        }
      },
      r, theta);
}

template <class R>
Variable<std::complex<R>> make_complex(const Variable<R>& re, const Variable<R>& im) {
  using C = std::complex<R>;
  const Tensor<R>&a = re.value(), &b = im.value();
  if (a.shape() != b.shape())
    throw Error("make_complex: real part of shape " + a.shape().to_string() +
                " and imaginary part of shape " + b.shape().to_string() + " differ");
  auto out = Tensor<C>::uninitialized(a.shape());
  for (int64_t i = 0, n = out.numel(); i < n; ++i) out[i] = C(a[i], b[i]);
  Node<R>*pa = re.node(), *pb = im.node();
  return make_result<C>(
      std::move(out),
      [pa, pb](Node<C>& self) {
        const Tensor<C>& g = self.grad;
        const int64_t n = g.numel();
        // grad_re = Re g, grad_im = Im g
        if (pa->requires_grad) {
          auto ga = Tensor<R>::uninitialized(g.shape());
          for (int64_t i = 0; i < n; ++i) ga[i] = g[i].real();
          pa->accumulate_grad(std::move(ga));
        }
        if (pb->requires_grad) {
          auto gb = Tensor<R>::uninitialized(g.shape());
          for (int64_t i = 0; i < n; ++i) gb[i] = g[i].imag();
          pb->accumulate_grad(std::move(gb));
        }
      },
      re, im);
}

template <class R>
Variable<std::complex<R>> to_complex(const Variable<R>& x) {
  using C = std::complex<R>;
  // A real input used in a complex op takes the real part of the complex gradient.
  return map<C>(
      x, [](R v) { return C(v, 0); }, [](C g, R, C) { return g.real(); });
}

#define CVGNN_INSTANTIATE(T)                             \
  template Variable<T> conj(const Variable<T>&);         \
  template Variable<real_t<T>> real(const Variable<T>&); \
  template Variable<real_t<T>> imag(const Variable<T>&); \
  template Variable<real_t<T>> abs(const Variable<T>&);  \
  template Variable<real_t<T>> abs2(const Variable<T>&); \
  template Variable<T> sgn(const Variable<T>&);          \
  template Variable<real_t<T>> angle(const Variable<T>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

#define CVGNN_INSTANTIATE_REAL(R)                                                          \
  template Variable<std::complex<R>> polar(const Variable<R>&, const Variable<R>&);        \
  template Variable<std::complex<R>> make_complex(const Variable<R>&, const Variable<R>&); \
  template Variable<std::complex<R>> to_complex(const Variable<R>&);
CVGNN_INSTANTIATE_REAL(float)
CVGNN_INSTANTIATE_REAL(double)
#undef CVGNN_INSTANTIATE_REAL

}  // namespace cvgnn::core
