// relu, leaky_relu, sigmoid, silu, clamp, maximum / minimum and where: values, PyTorch's gradients
// at the kinks, gradcheck on random inputs (with broadcasting), float against double, and errors.
#include <cmath>
#include <limits>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;
using Catch::Contains;

namespace {

void expect_gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                      const std::string& what) {
  auto result = gradcheck(f, inputs);
  INFO(what << "\n" << result.report);
  CHECK(result.ok);
}

template <class R>
std::vector<R> grad_at(Variable<R> (*op)(const Variable<R>&), std::vector<R> x) {
  Variable<R> v(Tensor<R>(Shape{int64_t(x.size())}, x), true);
  sum(op(v)).backward();
  return v.grad().to_vector();
}

}  // namespace

TEST_CASE("relu, leaky_relu, sigmoid and clamp values", "[ops][activation]") {
  Variable<double> x(Tensor<double>(Shape{5}, {-2.0, -0.0, 0.0, 0.5, 3.0}));
  CHECK(relu(x).value().to_vector() == std::vector<double>{0, 0, 0, 0.5, 3});
  CHECK(leaky_relu(x, 0.1).value().to_vector() == std::vector<double>{-0.2, 0, 0, 0.5, 3});
  CHECK(leaky_relu(x).value()[0] == Approx(-0.02));  // PyTorch's default slope 0.01
  CHECK(clamp(x, -1.0, 1.0).value().to_vector() == std::vector<double>{-1, 0, 0, 0.5, 1});
  const auto s = sigmoid(x).value();
  CHECK(s[2] == 0.5);
  CHECK(s[4] == Approx(1.0 / (1.0 + std::exp(-3.0))).epsilon(1e-15));
  CHECK(s[0] == Approx(1.0 / (1.0 + std::exp(2.0))).epsilon(1e-15));
  // No overflow for large |x|.
  Variable<float> big(Tensor<float>(Shape{2}, {-1000.0f, 1000.0f}), true);
  auto sb = sigmoid(big);
  CHECK(sb.value().to_vector() == std::vector<float>{0.0f, 1.0f});
  sum(sb).backward();
  CHECK(big.grad().all_finite());
  // silu = x sigmoid(x) (torch.nn.functional.silu), finite at any x, its gradient too.
  const auto si = silu(x).value();
  for (int k = 0; k < 5; ++k) CHECK(si[k] == Approx(x.value()[k] * s[k]).epsilon(1e-15));
  Variable<float> wide(Tensor<float>(Shape{3}, {-1000.0f, 0.0f, 1000.0f}), true);
  auto sw = silu(wide);
  CHECK(sw.value().to_vector() == std::vector<float>{-0.0f, 0.0f, 1000.0f});
  sum(sw).backward();
  CHECK(wide.grad().to_vector() == std::vector<float>{0.0f, 0.5f, 1.0f});
  // NaN passes through clamp (as torch.clamp).
  Variable<double> nan(Tensor<double>::full(Shape{1}, NAN));
  CHECK(std::isnan(clamp(nan, -1.0, 1.0).value()[0]));
}

TEST_CASE("activation gradients at the kinks are PyTorch's", "[ops][activation]") {
  CHECK(grad_at<double>(relu<double>, {-1.0, 0.0, 1.0}) == std::vector<double>{0, 0, 1});
  Variable<double> x(Tensor<double>(Shape{3}, {-1.0, 0.0, 1.0}), true);
  sum(leaky_relu(x, 0.2)).backward();
  CHECK(x.grad().to_vector() == std::vector<double>{0.2, 0.2, 1});
  x.zero_grad();
  // clamp: the gradient passes on [lo, hi], bounds included.
  Variable<double> c(Tensor<double>(Shape{5}, {-2.0, -1.0, 0.0, 1.0, 2.0}), true);
  sum(clamp(c, -1.0, 1.0)).backward();
  CHECK(c.grad().to_vector() == std::vector<double>{0, 1, 1, 1, 0});
  // maximum / minimum: ties split the gradient in half.
  Variable<double> a(Tensor<double>(Shape{3}, {1.0, 2.0, 3.0}), true);
  Variable<double> b(Tensor<double>(Shape{3}, {2.0, 2.0, 1.0}), true);
  sum(maximum(a, b)).backward();
  CHECK(a.grad().to_vector() == std::vector<double>{0, 0.5, 1});
  CHECK(b.grad().to_vector() == std::vector<double>{1, 0.5, 0});
  a.zero_grad();
  b.zero_grad();
  sum(minimum(a, b)).backward();
  CHECK(a.grad().to_vector() == std::vector<double>{1, 0.5, 0});
  CHECK(b.grad().to_vector() == std::vector<double>{0, 0.5, 1});
  a.zero_grad();
  sum(maximum(a, a)).backward();  // = a
  CHECK(a.grad().to_vector() == std::vector<double>{1, 1, 1});
}

TEST_CASE("maximum and minimum broadcast and propagate NaN", "[ops][activation]") {
  Variable<double> a(Tensor<double>(Shape{2, 3}, {1, 5, -1, 0, 2, 7}), true);
  Variable<double> b(Tensor<double>(Shape{3}, {2, 2, 2}), true);
  auto m = maximum(a, b);
  CHECK(m.value().to_vector() == std::vector<double>{2, 5, 2, 2, 2, 7});
  sum(m).backward();
  CHECK(a.grad().to_vector() == std::vector<double>{0, 1, 0, 0, 0.5, 1});
  CHECK(b.grad().to_vector() == std::vector<double>{2, 0.5, 1});
  CHECK(minimum(a, b).value().to_vector() == std::vector<double>{1, 2, -1, 0, 2, 2});
  Variable<double> n(Tensor<double>::full(Shape{1}, NAN));
  CHECK(std::isnan(maximum(n, b).value()[1]));
  CHECK(std::isnan(minimum(b, n).value()[2]));
  CHECK_THROWS_WITH(maximum(a, Variable<double>(Tensor<double>(Shape{2}))), Contains("maximum"));
}

TEST_CASE("where selects by a real condition, broadcasting, for every dtype", "[ops][activation]") {
  const Tensor<double> mask(Shape{2, 1}, {1.0, 0.0});
  Variable<double> a(Tensor<double>(Shape{2, 3}, {1, 2, 3, 4, 5, 6}), true);
  Variable<double> b(Tensor<double>::scalar(-1.0), true);
  auto y = where(mask, a, b);
  CHECK(y.value().to_vector() == std::vector<double>{1, 2, 3, -1, -1, -1});
  sum(y).backward();
  CHECK(a.grad().to_vector() == std::vector<double>{1, 1, 1, 0, 0, 0});
  CHECK(b.grad().item() == 3.0);
  // Complex values with a float mask: any nonzero selects a.
  const Tensor<float> mask_f(Shape{3}, {0.0f, 2.0f, -0.5f});
  Variable<cfloat> ca(Tensor<cfloat>(Shape{3}, {cfloat(1, 1), cfloat(2, 2), cfloat(3, 3)}), true);
  Variable<cfloat> cb(Tensor<cfloat>(Shape{3}, {cfloat(0, 9), cfloat(0, 8), cfloat(0, 7)}), true);
  auto cy = where(mask_f, ca, cb);
  CHECK(cy.value().to_vector() == std::vector<cfloat>{cfloat(0, 9), cfloat(2, 2), cfloat(3, 3)});
  cy.backward(Tensor<cfloat>(Shape{3}, {cfloat(1, 2), cfloat(3, 4), cfloat(5, 6)}));
  CHECK(ca.grad().to_vector() == std::vector<cfloat>{0, cfloat(3, 4), cfloat(5, 6)});
  CHECK(cb.grad().to_vector() == std::vector<cfloat>{cfloat(1, 2), 0, 0});
  Variable<float> fa(Tensor<float>(Shape{3}, {1, 2, 3}));
  CHECK(where(mask_f, fa, fa).value().to_vector() == std::vector<float>{1, 2, 3});
  Variable<cdouble> za(Tensor<cdouble>(Shape{3}), true);
  sum(real(where(mask, za, za))).backward();  // mask [2, 1] broadcasts against [3]: [2, 3]
  CHECK(za.grad().to_vector() == std::vector<cdouble>{2, 2, 2});
  CHECK_THROWS_WITH(where(Tensor<double>(Shape{4}), a, b), Contains("where"));
}

TEST_CASE("gradcheck of the activations and selections", "[ops][activation][gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 41);
  const std::vector<Shape> shapes = {Shape{}, Shape{5}, Shape{3, 4}};
  for (const Shape& s : shapes) {
    const Tensor<double> x = Tensor<double>::uniform(s, gen, -2, 2);
    auto unary = [](auto op) -> GradcheckFn {
      return [op](const std::vector<AnyVariable>& in) -> AnyVariable { return op(as_real(in[0])); };
    };
    expect_gradcheck(unary([](const auto& v) { return relu(v); }), {x}, "relu");
    expect_gradcheck(unary([](const auto& v) { return leaky_relu(v, 0.3); }), {x}, "leaky_relu");
    expect_gradcheck(unary([](const auto& v) { return sigmoid(v); }), {x}, "sigmoid");
    expect_gradcheck(unary([](const auto& v) { return silu(v); }), {x}, "silu");
    expect_gradcheck(unary([](const auto& v) { return clamp(v, -0.7, 1.1); }), {x}, "clamp");
  }
  const std::vector<std::pair<Shape, Shape>> pairs = {{Shape{3, 4}, Shape{3, 4}},
                                                      {Shape{3, 4}, Shape{4}},
                                                      {Shape{3, 1}, Shape{1, 4}},
                                                      {Shape{}, Shape{2, 3}}};
  for (const auto& [sa, sb] : pairs) {
    const std::vector<AnyTensor> in = {Tensor<double>::uniform(sa, gen, -1, 1),
                                       Tensor<double>::uniform(sb, gen, -1, 1)};
    expect_gradcheck(
        [](const std::vector<AnyVariable>& v) -> AnyVariable {
          return maximum(as_real(v[0]), as_real(v[1]));
        },
        in, "maximum " + sa.to_string() + " " + sb.to_string());
    expect_gradcheck(
        [](const std::vector<AnyVariable>& v) -> AnyVariable {
          return minimum(as_real(v[0]), as_real(v[1]));
        },
        in, "minimum");
    Tensor<double> mask(sa);
    for (auto& m : mask.storage()) m = gen.below(2) ? 1.0 : 0.0;
    expect_gradcheck(
        [mask](const std::vector<AnyVariable>& v) -> AnyVariable {
          return where(mask, as_real(v[0]), as_real(v[1]));
        },
        in, "where real");
    Tensor<cdouble> ca = Tensor<cdouble>::uniform(sa, gen, -1, 1),
                    cb = Tensor<cdouble>::uniform(sb, gen, -1, 1);
    expect_gradcheck(
        [mask](const std::vector<AnyVariable>& v) -> AnyVariable {
          return where(mask, as_complex(v[0]), as_complex(v[1]));
        },
        {ca, cb}, "where complex");
  }
}

TEST_CASE("float activations agree with double", "[ops][activation]") {
  CVGNN_PROPERTY_GENERATOR(gen, 42);
  const Tensor<double> x = Tensor<double>::uniform(Shape{200}, gen, -30, 30);
  Tensor<float> xf(x.shape());
  for (int64_t i = 0; i < x.numel(); ++i) xf[i] = float(x[i]);
  Variable<double> vd(x);
  Variable<float> vf(xf);
  auto close = [](const Tensor<float>& f, const Tensor<double>& d) {
    double m = 0;
    for (int64_t i = 0; i < d.numel(); ++i)
      m = std::max(m, std::abs(double(f[i]) - d[i]) / (1.0 + std::abs(d[i])));
    return m;
  };
  CHECK(close(sigmoid(vf).value(), sigmoid(vd).value()) <= 1e-6);
  CHECK(close(relu(vf).value(), relu(vd).value()) <= 1e-6);
  CHECK(close(leaky_relu(vf, 0.2f).value(), leaky_relu(vd, 0.2).value()) <= 1e-6);
  CHECK(close(clamp(vf, -3.0f, 4.0f).value(), clamp(vd, -3.0, 4.0).value()) <= 1e-6);
}

TEST_CASE("clamp rejects lo > hi", "[ops][activation][errors]") {
  Variable<double> x(Tensor<double>(Shape{2}));
  CHECK_THROWS_WITH(clamp(x, 1.0, -1.0), Contains("clamp: lo = 1.000000 must not exceed hi"));
  CHECK_THROWS_WITH(clamp(x, NAN, 1.0), Contains("clamp: lo = nan"));
}
