// Known values of PyTorch's complex-gradient convention: grad(z) = dL/dRe + i dL/dIm.
#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;

namespace {
bool close(cdouble a, cdouble b, double tol = 1e-12) {
  return std::abs(a - b) <= tol * (1 + std::abs(b));
}
}  // namespace

TEST_CASE("grad of |z|^2 is 2z, of |z| is z/|z|, of angle is iz/|z|^2", "[complex]") {
  CVGNN_PROPERTY_GENERATOR(gen, 11);
  auto zt = Tensor<cdouble>::randn({16}, gen);
  {
    Variable<cdouble> z(zt, true);
    sum(abs2(z)).backward();
    for (int64_t i = 0; i < 16; ++i) CHECK(close(z.grad()[i], 2.0 * zt[i]));
  }
  {
    Variable<cdouble> z(zt, true);
    sum(abs(z)).backward();
    for (int64_t i = 0; i < 16; ++i) CHECK(close(z.grad()[i], zt[i] / std::abs(zt[i])));
  }
  {
    Variable<cdouble> z(zt, true);
    sum(angle(z)).backward();
    for (int64_t i = 0; i < 16; ++i)
      CHECK(close(z.grad()[i], cdouble(0, 1) * zt[i] / std::norm(zt[i])));
  }
}

TEST_CASE("grad of Re and Im parts and of Re(z^2)", "[complex]") {
  auto zt = Tensor<cdouble>::from_values({2}, {cdouble(1.5, -0.5), cdouble(-2, 3)});
  Variable<cdouble> a(zt, true), b(zt, true), c(zt, true);
  sum(real(a)).backward();
  sum(imag(b)).backward();
  sum(real(square(c))).backward();  // holomorphic f: grad = conj(f'(z)) = 2 conj(z)
  for (int64_t i = 0; i < 2; ++i) {
    CHECK(close(a.grad()[i], cdouble(1, 0)));
    CHECK(close(b.grad()[i], cdouble(0, 1)));
    CHECK(close(c.grad()[i], 2.0 * std::conj(zt[i])));
  }
}

TEST_CASE("grad of sum(|A@B|^2) matches its closed form", "[complex]") {
  CVGNN_PROPERTY_GENERATOR(gen, 12);
  auto at = Tensor<cdouble>::randn({4, 3}, gen), bt = Tensor<cdouble>::randn({3, 5}, gen);
  Variable<cdouble> A(at, true), B(bt, true);
  auto C = matmul(A, B);
  sum(abs2(C)).backward();
  // dL/dA = 2 C B^H, dL/dB = 2 A^H C
  const auto& c = C.value();
  for (int i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) {
      cdouble expect = 0;
      for (int j = 0; j < 5; ++j) expect += 2.0 * c.at({i, j}) * std::conj(bt.at({k, j}));
      CHECK(close(A.grad().at({i, k}), expect, 1e-10));
    }
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 5; ++j) {
      cdouble expect = 0;
      for (int i = 0; i < 4; ++i) expect += 2.0 * std::conj(at.at({i, k})) * c.at({i, j});
      CHECK(close(B.grad().at({k, j}), expect, 1e-10));
    }
}

TEST_CASE("abs and sgn have zero gradient at zero; sgn(0) = 0", "[complex]") {
  Variable<cdouble> z(Tensor<cdouble>::zeros({2}), true);
  auto s = sgn(z);
  CHECK(s.value()[0] == cdouble(0, 0));
  sum(abs(z) + real(s)).backward();
  CHECK(z.grad()[0] == cdouble(0, 0));
  Variable<double> x(Tensor<double>::zeros({1}), true);
  sum(abs(x)).backward();
  CHECK(x.grad()[0] == 0.0);
}

TEST_CASE("a real leaf used in complex ops gets the real part of the complex gradient",
          "[complex]") {
  Variable<double> r(Tensor<double>::from_values({1}, {2.0}), true);
  Variable<cdouble> w(Tensor<cdouble>::from_values({1}, {cdouble(0.5, 3.0)}), false);
  // L = |r w|^2 = r^2 |w|^2 -> dL/dr = 2 r |w|^2
  sum(abs2(mul(to_complex(r), w))).backward();
  CHECK(r.grad()[0] == Approx(2 * 2.0 * std::norm(cdouble(0.5, 3.0))));
}

TEST_CASE("float and complex<float> follow the same rules", "[complex]") {
  Variable<cfloat> z(Tensor<cfloat>::from_values({1}, {cfloat(1, 2)}), true);
  sum(abs2(z)).backward();
  CHECK(std::abs(z.grad()[0] - cfloat(2, 4)) < 1e-6f);
  Variable<float> x(Tensor<float>::from_values({2}, {1, -2}), true);
  sum(tanh(x) * x).backward();
  CHECK(x.grad()[1] ==
        Approx(std::tanh(-2.0) + (-2.0) * (1 - std::pow(std::tanh(-2.0), 2))).epsilon(1e-5));
}
