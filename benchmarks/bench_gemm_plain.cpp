// Plain Eigen products: what `c.noalias() = a * b` on row-major matrices runs at with the flags of
// a plain program (-O3 -march=native, GCC's default contraction), the reference for bench_gemm.
#include "bench_gemm_plain.h"

#include <Eigen/Core>
#include <memory>

namespace plain_eigen {

namespace {
template <class T>
using RowMajor = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

template <class T>
struct Operands {
  RowMajor<T> a, b, c, g, ga, gb;
};
}  // namespace

template <class T>
std::function<void()> forward(int64_t m, int64_t k, int64_t n) {
  auto x = std::make_shared<Operands<T>>();
  x->a = RowMajor<T>::Random(m, k);
  x->b = RowMajor<T>::Random(k, n);
  x->c.resize(m, n);
  return [x] { x->c.noalias() = x->a * x->b; };
}

template <class T>
std::function<void()> forward_backward(int64_t m, int64_t k, int64_t n) {
  auto x = std::make_shared<Operands<T>>();
  x->a = RowMajor<T>::Random(m, k);
  x->b = RowMajor<T>::Random(k, n);
  x->g = RowMajor<T>::Random(m, n);
  x->c.resize(m, n);
  x->ga.resize(m, k);
  x->gb.resize(k, n);
  return [x] {
    x->c.noalias() = x->a * x->b;
    x->ga.noalias() = x->g * x->b.adjoint();
    x->gb.noalias() = x->a.adjoint() * x->g;
  };
}

template std::function<void()> forward<float>(int64_t, int64_t, int64_t);
template std::function<void()> forward<std::complex<float>>(int64_t, int64_t, int64_t);
template std::function<void()> forward_backward<float>(int64_t, int64_t, int64_t);
template std::function<void()> forward_backward<std::complex<float>>(int64_t, int64_t, int64_t);

}  // namespace plain_eigen
