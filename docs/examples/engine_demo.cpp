// A worked example of cvgnn's engine (docs/engine.md): fit a complex linear map W so that
// X W ~ Y by gradient descent on the mean squared modulus, using PyTorch's complex-gradient
// convention (grad = dL/dRe + i dL/dIm, so plain gradient descent works on complex weights).
#include <cstdio>
#include <cstring>

#include "cvgnn/core/core.h"

using namespace cvgnn::core;

int main() {
  Generator gen(1);
  const Tensor<cdouble> w_true = Tensor<cdouble>::randn({3, 2}, gen);
  const Tensor<cdouble> x = Tensor<cdouble>::randn({64, 3}, gen);
  Tensor<cdouble> y(Shape{64, 2});
  {
    NoGradGuard no_grad;  // data, not part of any graph
    y = matmul(Variable<cdouble>(x), Variable<cdouble>(w_true)).value();
  }

  Variable<cdouble> w(Tensor<cdouble>::zeros({3, 2}), /*requires_grad=*/true);
  const Variable<cdouble> X(x), Y(y);
  double loss_value = 0;
  for (int step = 0; step < 200; ++step) {
    Variable<double> loss = mean(abs2(matmul(X, w) - Y));  // mean |XW - Y|^2, a real scalar
    loss.backward();
    loss_value = loss.value().item();
    for (int64_t i = 0; i < w.numel(); ++i) w.mutable_value()[i] -= 0.3 * w.grad()[i];
    w.zero_grad();
    if (step % 50 == 0) std::printf("step %3d  loss %.3e\n", step, loss_value);
  }
  double err = 0;
  for (int64_t i = 0; i < w.numel(); ++i) err = std::max(err, std::abs(w.value()[i] - w_true[i]));
  std::printf("final loss %.3e, max |W - W_true| = %.3e\n", loss_value, err);

  // Inference of tanh(X W) V in one pass over tiles of rows (RowChain): tanh(X W) is never
  // written as a whole, and the result has the bits of the ops applied one at a time.
  NoGradGuard inference;
  const Variable<cdouble> v(Tensor<cdouble>::randn({2, 4}, gen));
  RowChain<cdouble> chain({X});
  chain.then_product(w).then_map(tanh_map<cdouble>(2)).then_product(v);
  const Tensor<cdouble> fused = chain.run().value();
  const Tensor<cdouble> op_by_op = matmul(tanh(matmul(X, w)), v).value();
  const bool same =
      std::memcmp(fused.data(), op_by_op.data(), sizeof(cdouble) * size_t(fused.numel())) == 0;
  std::printf("row chain [%lld, %lld], the op-by-op bits: %s\n", (long long)fused.dim(0),
              (long long)fused.dim(1), same ? "yes" : "no");
  return err < 1e-6 && same ? 0 : 1;
}
