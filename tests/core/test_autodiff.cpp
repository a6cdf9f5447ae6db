// The reverse-mode machinery: accumulation, graph freeing, no-grad mode, detach, deep chains.
#include <cmath>
#include <memory>

#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;

namespace {
Variable<double> leaf(std::initializer_list<double> v, bool grad = true) {
  return Variable<double>(
      Tensor<double>(Shape{static_cast<int64_t>(v.size())}, std::vector<double>(v)), grad);
}
}  // namespace

TEST_CASE("gradients are summed where a value is used more than once", "[autodiff]") {
  auto x = leaf({1.0, 2.0, -3.0});
  // L = sum(x*x + 3x) -> dL/dx = 2x + 3
  auto y = sum(x * x + x * 3.0);
  y.backward();
  CHECK(x.grad()[0] == Approx(5.0));
  CHECK(x.grad()[1] == Approx(7.0));
  CHECK(x.grad()[2] == Approx(-3.0));
  CHECK(y.value().item() == Approx(1 + 4 + 9 + 3 * 0.0));
}

TEST_CASE("leaf gradients accumulate across backward calls until zeroed", "[autodiff]") {
  auto x = leaf({2.0});
  sum(x * x).backward();
  sum(x * x).backward();
  CHECK(x.grad()[0] == Approx(8.0));
  x.zero_grad();
  CHECK_FALSE(x.has_grad());
  sum(x * x).backward();
  CHECK(x.grad()[0] == Approx(4.0));
}

TEST_CASE("backward frees the graph unless retained", "[autodiff]") {
  auto x = leaf({1.0, 2.0});
  auto h = exp(x);
  std::weak_ptr<NodeBase> h_node = h.node_ptr();
  auto y = sum(h * h);
  h = Variable<double>();  // only the graph keeps h alive now
  CHECK_FALSE(h_node.expired());
  y.backward();
  CHECK(h_node.expired());  // intermediate values are gone
  CHECK_THROWS_WITH(y.backward(), Catch::Contains("already freed"));

  auto a = leaf({3.0});
  auto z = sum(a * a);
  z.backward(/*retain_graph=*/true);
  z.backward();
  CHECK(a.grad()[0] == Approx(12.0));
}

TEST_CASE("non-leaf gradients are dropped unless retain_grad is asked", "[autodiff]") {
  auto x = leaf({1.0, -1.0});
  auto h = x * 2.0;
  auto k = x * 3.0;
  k.retain_grad();
  sum(h * k).backward();
  CHECK_FALSE(h.has_grad());
  REQUIRE(k.has_grad());
  CHECK(k.grad()[0] == Approx(2.0));
  CHECK(x.grad()[0] == Approx(12.0));  // d(6x^2)/dx
}

TEST_CASE("no-grad guard records no graph; detach cuts history", "[autodiff]") {
  auto x = leaf({1.0});
  {
    NoGradGuard guard;
    CHECK_FALSE(grad_enabled());
    auto y = x * x;
    CHECK_FALSE(y.requires_grad());
    CHECK(y.node()->parents.empty());
    { NoGradGuard nested; }
    CHECK_FALSE(grad_enabled());
  }
  CHECK(grad_enabled());
  auto d = (x * 5.0).detach();
  CHECK_FALSE(d.requires_grad());
  CHECK(d.value()[0] == 5.0);
  auto y = sum(d * x);
  y.backward();
  CHECK(x.grad()[0] == Approx(5.0));  // d is a constant
}

TEST_CASE("requires_grad is set on leaves only; missing gradients are reported", "[autodiff]") {
  auto x = leaf({1.0}, false);
  auto c = leaf({2.0}, false);
  CHECK_FALSE((x * c).requires_grad());
  x.set_requires_grad(true);
  auto y = x * c;
  CHECK(y.requires_grad());
  CHECK_THROWS_WITH(y.set_requires_grad(false), Catch::Contains("leaf"));
  sum(y).backward();
  CHECK_THROWS_WITH(c.grad(), Catch::Contains("does not require grad"));
  CHECK_THROWS_WITH(sum(c * c).backward(), Catch::Contains("does not require grad"));
  CHECK_THROWS_WITH(Variable<double>().value(), Catch::Contains("undefined"));
}

TEST_CASE("backward needs a real scalar or an explicit seed of the output's shape", "[autodiff]") {
  auto z = Variable<cdouble>(Tensor<cdouble>::full({1}, cdouble(1, 1)), true);
  CHECK_THROWS_WITH((z * z).backward(), Catch::Contains("complex"));
  auto x = leaf({1.0, 2.0});
  CHECK_THROWS_WITH((x * x).backward(), Catch::Contains("not a scalar"));
  CHECK_THROWS_WITH((x * x).backward(Tensor<double>::ones({3})),
                    Catch::Contains("seed of shape [3]"));
  auto y = x * x;
  y.backward(Tensor<double>::from_values({2}, {1.0, 10.0}));
  CHECK(x.grad()[1] == Approx(40.0));
}

TEST_CASE("a 10^6-node chain runs backward and is destroyed without recursion",
          "[autodiff][slow]") {
  constexpr int kDepth = 1000000;
  auto x = leaf({0.5});
  {
    auto y = x;
    for (int i = 0; i < kDepth; ++i) y = add_scalar(y, 1e-6);
    y = sum(y);
    y.backward();
    CHECK(x.grad()[0] == Approx(1.0));
    CHECK(y.value().item() == Approx(1.5));
  }
  {
    // Dropped without backward: the destructor must not recurse a million frames deep.
    auto y = x;
    for (int i = 0; i < kDepth; ++i) y = mul_scalar(y, 1.0);
  }
  SUCCEED("no stack overflow");
}

TEST_CASE("a diamond-shaped graph gives the exact gradient", "[autodiff]") {
  // L = sum(exp(x) * tanh(x) + exp(x)) through shared subexpressions.
  auto x = leaf({0.3, -0.7});
  auto e = exp(x);
  auto t = tanh(x);
  sum(e * t + e).backward();
  for (int i = 0; i < 2; ++i) {
    double v = x.value()[i], ev = std::exp(v), tv = std::tanh(v);
    CHECK(x.grad()[i] == Approx(ev * tv + ev * (1 - tv * tv) + ev));
  }
}

TEST_CASE("column slices of one tensor fill its gradient, used whole or not",
          "[autodiff][property]") {
  // slice_columns' backward adds each slice's gradient into its columns of the input's gradient,
  // in place once the input has one. Slices may overlap, leave columns out, repeat, and mix with
  // uses of the whole tensor; the gradient is the sum of every use's, zero where none reaches.
  // Integer-valued seeds keep every sum exact, whatever order the uses' gradients arrive in.
  CVGNN_PROPERTY_GENERATOR(gen, 611);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t rows = int64_t(gen.below(70)), cols = 1 + int64_t(gen.below(9));
    const int uses = 1 + int(gen.below(4));
    const bool whole_first = gen.below(2) == 1, whole_last = gen.below(2) == 1;
    INFO("trial " << trial << ": [" << rows << ", " << cols << "], " << uses << " slices");
    auto integers = [&](int64_t r, int64_t c) {
      std::vector<cfloat> v(size_t(r * c));
      for (auto& e : v) e = cfloat(float(int(gen.below(9)) - 4), float(int(gen.below(9)) - 4));
      return Tensor<cfloat>(Shape{r, c}, v);
    };
    Variable<cfloat> x(integers(rows, cols), true);
    std::vector<cfloat> expected(size_t(rows * cols), cfloat(0));
    std::vector<Variable<float>> terms;
    const auto use_whole = [&] {
      const Tensor<cfloat> w = integers(rows, cols);
      for (int64_t i = 0; i < rows * cols; ++i) expected[size_t(i)] += w[i];
      terms.push_back(real(sum(x * Variable<cfloat>(w))));
    };
    if (whole_first) use_whole();
    for (int u = 0; u < uses; ++u) {
      const int64_t begin = int64_t(gen.below(uint64_t(cols + 1)));
      const int64_t end = begin + int64_t(gen.below(uint64_t(cols - begin + 1)));
      const Tensor<cfloat> w = integers(rows, end - begin);
      for (int64_t i = 0; i < rows; ++i)
        for (int64_t c = begin; c < end; ++c)
          expected[size_t(i * cols + c)] += w[i * (end - begin) + (c - begin)];
      terms.push_back(real(sum(slice_columns(x, begin, end) * Variable<cfloat>(w))));
    }
    if (whole_last) use_whole();
    Variable<float> loss = terms[0];
    for (size_t t = 1; t < terms.size(); ++t) loss = loss + terms[t];
    loss.backward();
    // d Re(sum(x w)) / d conj(x) = conj(w) under the PyTorch convention (SPEC.md).
    REQUIRE(x.has_grad());
    int64_t wrong = 0;
    for (int64_t i = 0; i < rows * cols; ++i)
      wrong += x.grad()[i] != std::conj(expected[size_t(i)]);
    CHECK(wrong == 0);
  }
}

TEST_CASE("a pinned gradient buffer is never freed or moved while its node lives",
          "[autodiff][pin]") {
  // What a NumPy view of .grad relies on (python/src/core.cpp): every way a gradient arrives
  // (moved in, copied in, column slices) and every way it is forgotten (zero_grad, a backward
  // that frees non-leaf gradients) keeps the pinned buffer, and each new gradient is written
  // into it whole. The unpinned engine moves and frees buffers as before.
  CVGNN_PROPERTY_GENERATOR(gen, 907);
  for (int trial = 0; trial < 100; ++trial) {
    const int64_t rows = 1 + int64_t(gen.below(40)), cols = 1 + int64_t(gen.below(6));
    INFO("trial " << trial << ": [" << rows << ", " << cols << "]");
    Variable<cdouble> x(Tensor<cdouble>::randn({rows, cols}, gen), true);
    Variable<cdouble> w(Tensor<cdouble>::randn({rows, cols}, gen));
    auto loss_of = [&](int form) {
      switch (form) {
        case 0:
          return real(sum(x * w));  // moved in
        case 1:
          return real(sum(x * w)) + real(sum(x * w));  // moved, then added
        default:
          return real(sum(slice_columns(x, 0, cols) * w));  // column slices
      }
    };
    loss_of(0).backward();
    Node<cdouble>* node = x.node();
    node->pin_grad();
    const cdouble* buffer = x.grad().data();
    for (int step = 0; step < 6; ++step) {
      x.zero_grad();
      CHECK_FALSE(x.has_grad());
      CHECK(node->grad.data() == buffer);  // kept, not freed
      const int form = int(gen.below(3));
      loss_of(form).backward();
      REQUIRE(x.has_grad());
      CHECK(x.grad().data() == buffer);  // the new gradient written into it
      int64_t wrong = 0;
      const cdouble factor = form == 1 ? 2.0 : 1.0;
      for (int64_t i = 0; i < rows * cols; ++i)
        wrong += x.grad()[i] != factor * std::conj(w.value()[i]);
      CHECK(wrong == 0);
    }
    // A value whose shape changes gets a new buffer; the pinned one stays allocated.
    x.zero_grad();
    x.mutable_value() = Tensor<cdouble>::randn({rows + 1, cols}, gen);
    w = Variable<cdouble>(Tensor<cdouble>::randn({rows + 1, cols}, gen));
    real(sum(x * w)).backward();
    CHECK(x.grad().shape() == Shape{rows + 1, cols});
    CHECK(x.grad().data() != buffer);
    // Reading the old buffer is a use after free unless it is still held (ASan, make test-asan).
    double sum_of_old = 0;
    for (int64_t i = 0; i < rows * cols; ++i) sum_of_old += std::abs(buffer[i]);
    CHECK(std::isfinite(sum_of_old));
  }
  // Unpinned: zero_grad frees the buffer (no memory is held for gradients nobody views).
  Variable<double> y(Tensor<double>::ones({64}), true);
  sum(y * y).backward();
  y.zero_grad();
  CHECK(y.node()->grad.numel() == 0);
}
