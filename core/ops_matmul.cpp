// Matrix product through Eigen's GEMM on row-major maps of the tensors' storage.
// Backward (PyTorch's rule): grad_A = G B^H, grad_B = A^H G (^H = conjugate transpose).
#include <Eigen/Core>

#include "cvgnn/core/ops.h"

namespace cvgnn::core {

namespace {
template <class T>
using RowMajor = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <class T>
Eigen::Map<const RowMajor<T>> as_matrix(const Tensor<T>& t) {
  return {t.data(), t.shape()[0], t.shape()[1]};
}
template <class T>
Eigen::Map<RowMajor<T>> as_matrix(Tensor<T>& t) {
  return {t.data(), t.shape()[0], t.shape()[1]};
}
}  // namespace

template <class T>
Variable<T> matmul(const Variable<T>& a, const Variable<T>& b) {
  const Tensor<T>&x = a.value(), &y = b.value();
  if (x.rank() != 2 || y.rank() != 2 || x.shape()[1] != y.shape()[0])
    throw Error("matmul: shapes " + x.shape().to_string() + " and " + y.shape().to_string() +
                " are not [m, k] and [k, n]");
  // Zeros, then +=: Eigen's `=` for a GEMM would zero the destination a second time.
  Tensor<T> out(Shape{x.shape()[0], y.shape()[1]});
  if (x.shape()[1] > 0) as_matrix(out).noalias() += as_matrix(x) * as_matrix(y);
  Node<T>*pa = a.node(), *pb = b.node();
  return make_result<T>(
      std::move(out),
      [pa, pb](Node<T>& self) {
        auto G = as_matrix(self.grad);
        if (pa->requires_grad) {
          Tensor<T> ga(pa->value.shape());
          as_matrix(ga).noalias() += G * as_matrix(pb->value).adjoint();
          pa->accumulate_grad(std::move(ga));
        }
        if (pb->requires_grad) {
          Tensor<T> gb(pb->value.shape());
          as_matrix(gb).noalias() += as_matrix(pa->value).adjoint() * G;
          pb->accumulate_grad(std::move(gb));
        }
      },
      a, b);
}

template Variable<float> matmul(const Variable<float>&, const Variable<float>&);
template Variable<double> matmul(const Variable<double>&, const Variable<double>&);
template Variable<cfloat> matmul(const Variable<cfloat>&, const Variable<cfloat>&);
template Variable<cdouble> matmul(const Variable<cdouble>&, const Variable<cdouble>&);

}  // namespace cvgnn::core
