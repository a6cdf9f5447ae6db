// The differentiable operations of the engine. Each is a free function that computes its result
// and registers its backward rule; the rules live beside the forward code, one file per family:
//   ops_elementwise.cpp  add sub mul div neg, scalar forms, exp log sqrt tanh square pow
//   ops_complex.cpp      conj real imag abs abs2 sgn angle polar make_complex to_complex
//   ops_activation.cpp   relu leaky_relu sigmoid silu clamp maximum minimum where
//   ops_reduce.cpp       sum mean (all elements, or along one axis)
//   ops_shape.cpp        reshape transpose slice slice_columns concat index_select index_add
//   ops_matmul.cpp       matmul matmul_concat (row-invariant kernels)
// Binary elementwise ops broadcast NumPy-style (size-1 axes and missing leading axes stretch).
// Complex backward rules follow PyTorch's derivative table (SPEC.md section 3); each is written
// with its conj even where T is real and conj is the identity.
#pragma once

#include "cvgnn/core/index.h"
#include "cvgnn/core/variable.h"

namespace cvgnn::core {

// ---- elementwise arithmetic (all four dtypes) ----------------------------------------------
template <class T>
Variable<T> add(const Variable<T>& a, const Variable<T>& b);
template <class T>
Variable<T> sub(const Variable<T>& a, const Variable<T>& b);
template <class T>
Variable<T> mul(const Variable<T>& a, const Variable<T>& b);
template <class T>
Variable<T> div(const Variable<T>& a, const Variable<T>& b);
template <class T>
Variable<T> neg(const Variable<T>& a);
template <class T>
Variable<T> add_scalar(const Variable<T>& a, T s);
template <class T>
Variable<T> mul_scalar(const Variable<T>& a, T s);

template <class T>
Variable<T> exp(const Variable<T>& a);
template <class T>
Variable<T> log(const Variable<T>& a);
template <class T>
Variable<T> sqrt(const Variable<T>& a);
template <class T>
Variable<T> tanh(const Variable<T>& a);
template <class T>
Variable<T> square(const Variable<T>& a);
template <class T>
Variable<T> pow(const Variable<T>& a, real_t<T> exponent);

// ---- complex parts and polar form ----------------------------------------------------------
// Defined for every dtype: on real tensors conj is the identity, imag is zero, angle is 0 or pi.
template <class T>
Variable<T> conj(const Variable<T>& a);
template <class T>
Variable<real_t<T>> real(const Variable<T>& a);
template <class T>
Variable<real_t<T>> imag(const Variable<T>& a);
template <class T>
Variable<real_t<T>> abs(const Variable<T>& a);
template <class T>
Variable<real_t<T>> abs2(const Variable<T>& a);  // |z|^2
template <class T>
Variable<T> sgn(const Variable<T>& a);  // z/|z|, 0 at 0
template <class T>
Variable<real_t<T>> angle(const Variable<T>& a);
// Real inputs (float or double) only:
template <class R>
Variable<std::complex<R>> polar(const Variable<R>& r, const Variable<R>& theta);
template <class R>
Variable<std::complex<R>> make_complex(const Variable<R>& re, const Variable<R>& im);
template <class R>
Variable<std::complex<R>> to_complex(const Variable<R>& x);

// ---- activations and selections -------------------------------------------------------------
// Real inputs (float or double) only. At kinks the gradient is PyTorch's: relu'(0) = 0,
// leaky_relu'(0) = slope, clamp passes it for lo <= x <= hi (bounds included).
template <class R>
Variable<R> relu(const Variable<R>& a);
template <class R>
Variable<R> leaky_relu(const Variable<R>& a, std::type_identity_t<R> negative_slope = R(0.01));
template <class R>
Variable<R> sigmoid(const Variable<R>& a);  // 1 / (1 + e^-x), without overflow for any x
template <class R>
Variable<R> silu(const Variable<R>& a);  // x sigmoid(x) (SiLU, swish) as one op
template <class R>
Variable<R> clamp(const Variable<R>& a, std::type_identity_t<R> lo, std::type_identity_t<R> hi);
// Elementwise max / min, broadcasting like add; on ties each operand gets half the gradient (as
// torch.maximum); NaN propagates.
template <class R>
Variable<R> maximum(const Variable<R>& a, const Variable<R>& b);
template <class R>
Variable<R> minimum(const Variable<R>& a, const Variable<R>& b);
// Every dtype: out = a where condition != 0, else b. The condition is a real tensor of the same
// precision (a mask of 0s and 1s, NumPy's truthiness: any nonzero, NaN included, selects a);
// condition, a and b broadcast together. The gradient goes to the selected operand, 0 to the
// other; the condition is a constant.
template <class T>
Variable<T> where(const Tensor<real_t<T>>& condition, const Variable<T>& a, const Variable<T>& b);

// ---- reductions ----------------------------------------------------------------------------
template <class T>
Variable<T> sum(const Variable<T>& a);  // rank-0 result
template <class T>
Variable<T> mean(const Variable<T>& a);
// Along one axis (negative counts from the end); keepdim keeps it with extent 1.
template <class T>
Variable<T> sum(const Variable<T>& a, int axis, bool keepdim = false);
template <class T>
Variable<T> mean(const Variable<T>& a, int axis, bool keepdim = false);

// ---- shape and indexing --------------------------------------------------------------------
template <class T>
Variable<T> reshape(const Variable<T>& a, const Shape& shape);
template <class T>
Variable<T> transpose(const Variable<T>& a);  // 2-D, no conjugation
template <class T>
Variable<T> slice(const Variable<T>& a, int64_t begin, int64_t end);  // rows
template <class T>
Variable<T> slice_columns(const Variable<T>& a, int64_t begin, int64_t end);  // 2-D: columns
template <class T>
Variable<T> concat(const std::vector<Variable<T>>& parts, int axis);
// out[k] = a[index[k]] along the first axis (gather rows).
template <class T>
Variable<T> index_select(const Variable<T>& a, const Index& index);
// out = dst; out[index[k]] += src[k] along the first axis (scatter-add rows).
template <class T>
Variable<T> index_add(const Variable<T>& dst, const Index& index, const Variable<T>& src);

// ---- linear algebra ------------------------------------------------------------------------
// [m, k] @ [k, n] -> [m, n]. Row-invariant: a row of the result has the same bits whatever the
// other rows (docs/engine.md).
template <class T>
Variable<T> matmul(const Variable<T>& a, const Variable<T>& b);
// [a, b] @ w for a [m, k1], b [m, k2], w [k1 + k2, n], without building [a, b] (one copy of each
// operand less, forward and backward): a SAGE layer's [x_i ; a_i] W. The value and the input
// gradients have the bits of matmul(concat({a, b}, 1), w); so does w's gradient where it runs on
// the row kernel (docs/engine.md: rows of G whole half vectors or narrower than half a vector),
// else it is equal to rounding.
template <class T>
Variable<T> matmul_concat(const Variable<T>& a, const Variable<T>& b, const Variable<T>& w);
// The same for 1 to 4 parts [m, k_q] and w [sum of k_q, n]: the real baseline's
// [x_i ; a_i ; phi_i] W.
template <class T>
Variable<T> matmul_concat(const std::vector<Variable<T>>& parts, const Variable<T>& w);

// ---- operators -----------------------------------------------------------------------------
template <class T>
Variable<T> operator+(const Variable<T>& a, const Variable<T>& b) {
  return add(a, b);
}
template <class T>
Variable<T> operator-(const Variable<T>& a, const Variable<T>& b) {
  return sub(a, b);
}
template <class T>
Variable<T> operator*(const Variable<T>& a, const Variable<T>& b) {
  return mul(a, b);
}
template <class T>
Variable<T> operator/(const Variable<T>& a, const Variable<T>& b) {
  return div(a, b);
}
template <class T>
Variable<T> operator-(const Variable<T>& a) {
  return neg(a);
}
template <class T>
Variable<T> operator+(const Variable<T>& a, std::type_identity_t<T> s) {
  return add_scalar(a, s);
}
template <class T>
Variable<T> operator-(const Variable<T>& a, std::type_identity_t<T> s) {
  return add_scalar(a, T(-s));
}
template <class T>
Variable<T> operator*(const Variable<T>& a, std::type_identity_t<T> s) {
  return mul_scalar(a, s);
}
template <class T>
Variable<T> operator*(std::type_identity_t<T> s, const Variable<T>& a) {
  return mul_scalar(a, s);
}
template <class T>
Variable<T> operator/(const Variable<T>& a, std::type_identity_t<T> s) {
  return mul_scalar(a, T(T(1) / s));
}

}  // namespace cvgnn::core
