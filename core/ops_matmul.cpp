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
          const int64_t k = pa->value.dim(1), n = self.grad.dim(1);
          Tensor<T> gb(pb->value.shape());
          if (k > n) {
            // grad_b = a^H g as (g^T conj(a))^T: for a wider than g (a weight gradient with
            // more inputs than outputs) Eigen runs this form up to 2x faster, and avoids a
            // shape-and-alignment case (complex [3200, 64]^H [3200, 32]) where a^H g ran at
            // a sixth of the GEMM rate.
            Tensor<T> transposed(Shape{n, k});
            as_matrix(transposed).noalias() += G.transpose() * as_matrix(pa->value).conjugate();
            as_matrix(gb) = as_matrix(transposed).transpose();
          } else {
            as_matrix(gb).noalias() += as_matrix(pa->value).adjoint() * G;
          }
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
