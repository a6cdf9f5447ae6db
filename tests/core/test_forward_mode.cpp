// Reverse-mode gradients of compositions against forward mode with Eigen's AutoDiffScalar.
// AutoDiffScalar is real-only, so every complex number is a pair of real variables (Re, Im)
// and complex arithmetic is written out in real terms. Check points stay away from z = 0,
// where AutoDiffScalar's abs'(0) = +1 differs from PyTorch's 0.
#include <Eigen/Core>
#include <unsupported/Eigen/AutoDiff>

#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;

namespace {

using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;

struct ADComplex {
  AD re, im;
};
ADComplex operator+(const ADComplex& a, const ADComplex& b) {
  return {a.re + b.re, a.im + b.im};
}
ADComplex operator*(const ADComplex& a, const ADComplex& b) {
  return {a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re};
}
ADComplex ad_exp(const ADComplex& z) {
  AD m = exp(z.re);
  return {m * cos(z.im), m * sin(z.im)};
}
// tanh(x + iy) = (sinh 2x + i sin 2y) / (cosh 2x + cos 2y)
ADComplex ad_tanh(const ADComplex& z) {
  AD d = cosh(2 * z.re) + cos(2 * z.im);
  return {sinh(2 * z.re) / d, sin(2 * z.im) / d};
}
AD ad_abs2(const ADComplex& z) {
  return z.re * z.re + z.im * z.im;
}

// Seeds 2n real variables from n complex values: variable 2k is Re z_k, 2k+1 is Im z_k.
std::vector<ADComplex> seed_variables(const std::vector<cdouble>& values, int total, int offset) {
  std::vector<ADComplex> out;
  for (std::size_t k = 0; k < values.size(); ++k) {
    int i = offset + 2 * static_cast<int>(k);
    out.push_back({AD(values[k].real(), total, i), AD(values[k].imag(), total, i + 1)});
  }
  return out;
}

void check_against(const Tensor<cdouble>& grad, const AD& loss, int offset) {
  for (int64_t k = 0; k < grad.numel(); ++k) {
    CHECK(grad[k].real() == Approx(loss.derivatives()[offset + 2 * k]).margin(1e-12));
    CHECK(grad[k].imag() == Approx(loss.derivatives()[offset + 2 * k + 1]).margin(1e-12));
  }
}

}  // namespace

TEST_CASE("forward mode agrees: sum |tanh(z w) + exp(z)|^2", "[forward-mode]") {
  CVGNN_PROPERTY_GENERATOR(gen, 21);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 1 + static_cast<int>(gen.below(6));
    auto zt = Tensor<cdouble>::randn({n}, gen), wt = Tensor<cdouble>::randn({n}, gen);
    Variable<cdouble> z(zt, true), w(wt, true);
    sum(abs2(tanh(z * w) + exp(z))).backward();

    auto zs = seed_variables(zt.to_vector(), 4 * n, 0),
         ws = seed_variables(wt.to_vector(), 4 * n, 2 * n);
    AD loss(0.0, Eigen::VectorXd::Zero(4 * n));
    for (int k = 0; k < n; ++k) loss += ad_abs2(ad_tanh(zs[k] * ws[k]) + ad_exp(zs[k]));
    check_against(z.grad(), loss, 0);
    check_against(w.grad(), loss, 2 * n);
  }
}

TEST_CASE("forward mode agrees: sum |A@B| + angle(A@B) + mean over rows", "[forward-mode]") {
  CVGNN_PROPERTY_GENERATOR(gen, 22);
  for (int trial = 0; trial < 10; ++trial) {
    const int m = 1 + static_cast<int>(gen.below(4)), k = 1 + static_cast<int>(gen.below(4)),
              n = 1 + static_cast<int>(gen.below(4));
    auto at = Tensor<cdouble>::randn({m, k}, gen), bt = Tensor<cdouble>::randn({k, n}, gen);
    Variable<cdouble> A(at, true), B(bt, true);
    auto C = matmul(A, B);
    auto L = sum(abs(C)) + sum(angle(C)) + sum(real(mean(C, 0)));
    L.backward();

    const int total = 2 * (m * k + k * n);
    auto as = seed_variables(at.to_vector(), total, 0),
         bs = seed_variables(bt.to_vector(), total, 2 * m * k);
    AD loss(0.0, Eigen::VectorXd::Zero(total));
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) {
        ADComplex c{AD(0.0, Eigen::VectorXd::Zero(total)), AD(0.0, Eigen::VectorXd::Zero(total))};
        for (int q = 0; q < k; ++q) c = c + as[i * k + q] * bs[q * n + j];
        loss += sqrt(ad_abs2(c)) + atan2(c.im, c.re) + c.re / double(m);
      }
    check_against(A.grad(), loss, 0);
    check_against(B.grad(), loss, 2 * m * k);
  }
}
