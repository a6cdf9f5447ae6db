// Adam and SGD against hand-computed steps (PyTorch's formulas), the learning-rate schedule,
// and the NLopt full-batch optimizer against the closed-form complex least-squares solution.
#include <Eigen/Dense>

#include "cvgnn/core/ops.h"
#include "cvgnn/nn/optim/full_batch_optimizer.h"
#include "cvgnn/nn/optim/optimizer.h"
#include "support/nn_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {
// Sets a parameter's gradient to exactly g by differentiating sum(g * p).
void set_grad(Variable<double>& p, const std::vector<double>& g) {
  p.zero_grad();
  sum(p * Variable<double>(Tensor<double>(p.shape(), g))).backward();
}
}  // namespace

TEST_CASE("Adam takes PyTorch's steps, bias correction and weight decay included", "[optim]") {
  const double lr = 0.1, b1 = 0.9, b2 = 0.999, eps = 1e-8, wd = 0.01;
  Variable<double> p(Tensor<double>::from_values({2}, {1.0, -2.0}), true);
  nn::Adam<double> adam({p}, {lr, b1, b2, eps, wd});
  const std::vector<std::vector<double>> grads = {{0.5, -1.0}, {0.1, 0.3}, {-0.2, 0.05}};
  std::vector<double> x = {1.0, -2.0}, m(2, 0), v(2, 0);
  for (std::size_t t = 1; t <= grads.size(); ++t) {
    set_grad(p, grads[t - 1]);
    adam.step();
    for (int i = 0; i < 2; ++i) {  // the reference computation, written out
      const double g = grads[t - 1][i] + wd * x[i];
      m[i] = b1 * m[i] + (1 - b1) * g;
      v[i] = b2 * v[i] + (1 - b2) * g * g;
      const double mhat = m[i] / (1 - std::pow(b1, t)), vhat = v[i] / (1 - std::pow(b2, t));
      x[i] -= lr * mhat / (std::sqrt(vhat) + eps);
      CHECK(p.value()[i] == Approx(x[i]).epsilon(1e-12));
    }
  }
  // First step without decay moves every component by lr in the direction of -sign(g).
  Variable<double> q(Tensor<double>::from_values({2}, {0.0, 0.0}), true);
  nn::Adam<double> fresh({q}, {0.01});
  set_grad(q, {3.0, -0.002});
  fresh.step();
  CHECK(q.value()[0] == Approx(-0.01).epsilon(1e-6));
  CHECK(q.value()[1] == Approx(0.01).epsilon(1e-4));
}

TEST_CASE("Adam on a complex parameter is Adam on its real and imaginary parts", "[optim]") {
  Generator gen(9);
  Variable<cdouble> z(Tensor<cdouble>::randn({3}, gen), true);
  Variable<double> re(Tensor<double>(Shape{6}), true);
  for (int i = 0; i < 3; ++i) {
    re.mutable_value()[2 * i] = z.value()[i].real();
    re.mutable_value()[2 * i + 1] = z.value()[i].imag();
  }
  nn::Adam<double> az({z}, {0.05}), ar({re}, {0.05});
  for (int step = 0; step < 5; ++step) {
    auto target = Tensor<cdouble>::randn({3}, gen);
    z.zero_grad();
    sum(abs2(z - Variable<cdouble>(target))).backward();
    std::vector<double> g(6);
    for (int i = 0; i < 3; ++i) {
      g[2 * i] = z.grad()[i].real();
      g[2 * i + 1] = z.grad()[i].imag();
    }
    set_grad(re, g);
    az.step();
    ar.step();
    for (int i = 0; i < 3; ++i) {
      CHECK(z.value()[i].real() == Approx(re.value()[2 * i]).epsilon(1e-14));
      CHECK(z.value()[i].imag() == Approx(re.value()[2 * i + 1]).epsilon(1e-14));
    }
  }
}

TEST_CASE("SGD with momentum, the schedule hook and optimizer state", "[optim]") {
  Variable<double> p(Tensor<double>::from_values({1}, {1.0}), true);
  nn::SGD<double> sgd({p}, 0.1, 0.9);
  set_grad(p, {2.0});
  sgd.step();  // buf = g
  CHECK(p.value()[0] == Approx(1.0 - 0.1 * 2.0));
  set_grad(p, {1.0});
  sgd.step();  // buf = 0.9 * 2 + 1
  CHECK(p.value()[0] == Approx(0.8 - 0.1 * 2.8));

  Variable<double> q(Tensor<double>::from_values({1}, {0.0}), true);
  nn::SGD<double> scheduled({q}, 1.0);
  scheduled.set_schedule([](int64_t step, double base) { return base / double(step); });
  for (int k = 0; k < 3; ++k) {
    set_grad(q, {1.0});
    scheduled.step();
  }
  CHECK(q.value()[0] == Approx(-(1.0 + 0.5 + 1.0 / 3)));
  CHECK(scheduled.steps_taken() == 3);

  // A parameter without a gradient is left alone.
  Variable<double> untouched(Tensor<double>::from_values({1}, {5.0}), true);
  nn::Adam<double> a({untouched});
  a.step();
  CHECK(untouched.value()[0] == 5.0);

  // State round trip and its errors.
  auto state = sgd.state();
  nn::SGD<double> other({p}, 0.1, 0.9);
  other.load_state(state, sgd.steps_taken());
  CHECK(other.state() == state);
  CHECK_THROWS_WITH(other.load_state({}, 0), Catch::Contains("buffers"));
  CHECK_THROWS_WITH(nn::SGD<double>({p}, -1.0), Catch::Contains("learning rate"));
  CHECK_THROWS_WITH(nn::Adam<double>({p}, {std::nan("")}), Catch::Contains("learning rate"));
}

TEST_CASE("the NLopt optimizer reaches the closed-form complex least-squares solution",
          "[optim][nlopt]") {
  Generator gen(11);
  const int64_t rows = 40, in = 4, out = 3;
  auto xt = Tensor<cdouble>::randn({rows, in}, gen), yt = Tensor<cdouble>::randn({rows, out}, gen);
  // W* = (X^H X)^{-1} X^H Y
  Eigen::MatrixXcd X(rows, in), Y(rows, out);
  for (int64_t i = 0; i < rows; ++i) {
    for (int64_t k = 0; k < in; ++k) X(i, k) = xt.at({i, k});
    for (int64_t k = 0; k < out; ++k) Y(i, k) = yt.at({i, k});
  }
  Eigen::MatrixXcd w_star = (X.adjoint() * X).ldlt().solve(X.adjoint() * Y);

  for (std::string algorithm : {"LD_LBFGS", "LD_TNEWTON", "LD_MMA"}) {
    Variable<cdouble> w(Tensor<cdouble>::zeros({in, out}), true);
    Variable<cdouble> x(xt), y(yt);
    nn::FullBatchOptimizer<double> opt({w}, {algorithm, 5000, 1e-15});
    auto result = opt.minimize([&] { return mean(abs2(matmul(x, w) - y)); });
    INFO(algorithm << " " << result.status << " after " << result.evaluations << " evaluations");
    double err = 0;
    for (int64_t i = 0; i < in; ++i)
      for (int64_t k = 0; k < out; ++k)
        err = std::max(err, std::abs(w.value().at({i, k}) - w_star(i, k)));
    CHECK(err < 1e-5);
    const double best = ((X * w_star - Y).cwiseAbs2().sum()) / double(rows * out);
    CHECK(result.loss == Approx(best).epsilon(1e-8));
  }
}

TEST_CASE("the NLopt optimizer reports bad algorithms and non-finite losses",
          "[optim][nlopt][errors]") {
  Variable<double> w(Tensor<double>::ones({2}), true);
  CHECK_THROWS_WITH(nn::FullBatchOptimizer<double>({w}, {"LD_NOPE"}),
                    Catch::Contains("unknown NLopt algorithm"));
  CHECK_THROWS_WITH(nn::FullBatchOptimizer<double>({w}, {"LN_COBYLA"}),
                    Catch::Contains("derivative-free"));
  nn::FullBatchOptimizer<double> opt({w});
  CHECK_THROWS_WITH(opt.minimize([&] { return sum(log(w - 5.0)); }), Catch::Contains("not finite"));
  CHECK_THROWS_WITH(opt.minimize([&]() -> Variable<double> { throw Error("custom failure"); }),
                    Catch::Contains("custom failure"));
}
