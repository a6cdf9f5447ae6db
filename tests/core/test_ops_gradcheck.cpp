// Every op's backward rule against central finite differences (gradcheck), on random real and
// complex inputs of several shapes, including broadcasting. Inputs are drawn from a logged seed.
#include <functional>

#include "cvgnn/core/gradcheck.h"
#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;

namespace {

// Real tensor with entries in [lo, hi); complex with real part in [lo, hi), imag in [-1, 1).
Tensor<double> rand_real(const Shape& s, Generator& g, double lo = -1, double hi = 1) {
  return Tensor<double>::uniform(s, g, lo, hi);
}
Tensor<cdouble> rand_complex(const Shape& s, Generator& g, double lo = -1, double hi = 1) {
  Tensor<cdouble> t(s);
  for (auto& z : t.storage()) z = cdouble(g.uniform(lo, hi), g.uniform(-1, 1));
  return t;
}

void expect_gradcheck(const GradcheckFn& f, const std::vector<AnyTensor>& inputs,
                      const std::string& what) {
  auto result = gradcheck(f, inputs);
  INFO(what << "\n" << result.report);
  CHECK(result.ok);
}

// Applies a unary op that exists for both dtypes to whichever the input holds.
template <class Op>
GradcheckFn unary_fn(Op op) {
  return [op](const std::vector<AnyVariable>& in) -> AnyVariable {
    return std::visit([&](const auto& v) -> AnyVariable { return op(v); }, in[0]);
  };
}

template <class Op>
GradcheckFn binary_fn(Op op) {
  return [op](const std::vector<AnyVariable>& in) -> AnyVariable {
    if (auto* a = std::get_if<Variable<double>>(&in[0])) return op(*a, as_real(in[1]));
    return op(as_complex(in[0]), as_complex(in[1]));
  };
}

const std::vector<Shape> kShapes = {Shape{}, Shape{5}, Shape{3, 4}, Shape{2, 3, 4}};
const std::vector<std::pair<Shape, Shape>> kBroadcastPairs = {
    {Shape{3, 4}, Shape{3, 4}},    {Shape{3, 4}, Shape{4}}, {Shape{3, 1}, Shape{1, 4}},
    {Shape{2, 3, 4}, Shape{3, 1}}, {Shape{3, 4}, Shape{}},  {Shape{1}, Shape{3, 4}}};

}  // namespace

TEST_CASE("gradcheck of binary arithmetic with broadcasting", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 1);
  struct Case {
    const char* name;
    GradcheckFn fn;
  };
  std::vector<Case> cases = {
      {"add", binary_fn([](const auto& a, const auto& b) { return add(a, b); })},
      {"sub", binary_fn([](const auto& a, const auto& b) { return sub(a, b); })},
      {"mul", binary_fn([](const auto& a, const auto& b) { return mul(a, b); })},
      {"div", binary_fn([](const auto& a, const auto& b) { return div(a, b); })},
  };
  for (const auto& c : cases)
    for (const auto& [sa, sb] : kBroadcastPairs) {
      std::string what = std::string(c.name) + " " + sa.to_string() + " x " + sb.to_string();
      // Divisors kept away from zero.
      expect_gradcheck(c.fn, {rand_real(sa, gen), rand_real(sb, gen, 0.5, 2.0)}, what + " real");
      expect_gradcheck(c.fn, {rand_complex(sa, gen), rand_complex(sb, gen, 0.5, 2.0)},
                       what + " complex");
    }
}

TEST_CASE("gradcheck of the same variable on both sides of an op", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 2);
  auto f = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    const auto& z = as_complex(in[0]);
    return mul(z, conj(z)) + div(z, add_scalar(z, cdouble(3, 0)));
  };
  expect_gradcheck(f, {rand_complex({4, 3}, gen)}, "z*conj(z) + z/(z+3)");
}

TEST_CASE("gradcheck of unary analytic ops", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3);
  struct Case {
    const char* name;
    GradcheckFn fn;
    double lo, hi;  // domain of the real part
  };
  std::vector<Case> cases = {
      {"neg", unary_fn([](const auto& v) { return neg(v); }), -1, 1},
      {"exp", unary_fn([](const auto& v) { return exp(v); }), -1, 1},
      {"log", unary_fn([](const auto& v) { return log(v); }), 0.5, 2},
      {"sqrt", unary_fn([](const auto& v) { return sqrt(v); }), 0.5, 2},
      {"tanh", unary_fn([](const auto& v) { return tanh(v); }), -1, 1},
      {"square", unary_fn([](const auto& v) { return square(v); }), -1, 1},
      {"pow 3", unary_fn([](const auto& v) { return pow(v, 3.0); }), -1, 1},
      {"pow 0.5", unary_fn([](const auto& v) { return pow(v, 0.5); }), 0.5, 2},
      {"pow -1.5", unary_fn([](const auto& v) { return pow(v, -1.5); }), 0.5, 2},
      {"add_scalar", unary_fn([](const auto& v) {
         using T = typename std::decay_t<decltype(v.value())>::value_type;
         return add_scalar(v, T(0.25));
       }),
       -1, 1},
      {"conj", unary_fn([](const auto& v) { return conj(v); }), -1, 1},
      {"sgn", unary_fn([](const auto& v) { return sgn(v); }), 0.5, 2},
  };
  for (const auto& c : cases)
    for (const auto& s : kShapes) {
      std::string what = std::string(c.name) + " " + s.to_string();
      expect_gradcheck(c.fn, {rand_real(s, gen, c.lo, c.hi)}, what + " real");
      expect_gradcheck(c.fn, {rand_complex(s, gen, c.lo, c.hi)}, what + " complex");
    }
  auto mul_by_complex = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return mul_scalar(as_complex(in[0]), cdouble(0.3, -1.7));
  };
  expect_gradcheck(mul_by_complex, {rand_complex({3, 2}, gen)}, "mul_scalar complex");
}

TEST_CASE("gradcheck of complex-to-real ops and the polar form", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 4);
  // Complex -> real maps, away from z = 0 where abs, sgn and angle are not differentiable.
  std::vector<std::pair<const char*, GradcheckFn>> to_real = {
      {"real", [](const auto& in) -> AnyVariable { return real(as_complex(in[0])); }},
      {"imag", [](const auto& in) -> AnyVariable { return imag(as_complex(in[0])); }},
      {"abs", [](const auto& in) -> AnyVariable { return abs(as_complex(in[0])); }},
      {"abs2", [](const auto& in) -> AnyVariable { return abs2(as_complex(in[0])); }},
      {"angle", [](const auto& in) -> AnyVariable { return angle(as_complex(in[0])); }},
  };
  for (const auto& [name, fn] : to_real)
    for (const auto& s : kShapes)
      expect_gradcheck(fn, {rand_complex(s, gen, 0.3, 2)}, std::string(name) + " " + s.to_string());

  // The same ops on real inputs (abs away from 0).
  std::vector<std::pair<const char*, GradcheckFn>> real_in = {
      {"real(real)", [](const auto& in) -> AnyVariable { return real(as_real(in[0])); }},
      {"abs(real)", [](const auto& in) -> AnyVariable { return abs(as_real(in[0])); }},
      {"abs2(real)", [](const auto& in) -> AnyVariable { return abs2(as_real(in[0])); }},
  };
  for (const auto& [name, fn] : real_in) {
    auto x = rand_real({6}, gen, 0.2, 1.0);
    for (int64_t i = 0; i < 6; i += 2) x[i] = -x[i];
    expect_gradcheck(fn, {x}, name);
  }

  auto polar_fn = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return polar(as_real(in[0]), as_real(in[1]));
  };
  auto make_complex_fn = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return make_complex(as_real(in[0]), as_real(in[1]));
  };
  auto to_complex_fn = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return mul(to_complex(as_real(in[0])), as_complex(in[1]));
  };
  for (const auto& s : kShapes) {
    expect_gradcheck(polar_fn, {rand_real(s, gen, -1, 2), rand_real(s, gen, -4, 4)},
                     "polar " + s.to_string());
    expect_gradcheck(make_complex_fn, {rand_real(s, gen), rand_real(s, gen)},
                     "make_complex " + s.to_string());
    expect_gradcheck(to_complex_fn, {rand_real(s, gen), rand_complex(s, gen)},
                     "to_complex " + s.to_string());
  }
  // polar at r = 0 is differentiable in r (the gradient is e^{i theta}).
  expect_gradcheck(polar_fn, {Tensor<double>::zeros({3}), rand_real({3}, gen, -3, 3)},
                   "polar at r = 0");
}

TEST_CASE("gradcheck of reductions", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 5);
  auto sum_all = unary_fn([](const auto& v) { return sum(v); });
  auto mean_all = unary_fn([](const auto& v) { return mean(v); });
  for (const auto& s : kShapes) {
    expect_gradcheck(sum_all, {rand_real(s, gen)}, "sum " + s.to_string());
    expect_gradcheck(mean_all, {rand_complex(s, gen)}, "mean " + s.to_string());
  }
  for (int axis : {0, 1, 2, -1})
    for (bool keep : {false, true}) {
      auto fs = unary_fn([axis, keep](const auto& v) { return sum(v, axis, keep); });
      auto fm = unary_fn([axis, keep](const auto& v) { return mean(v, axis, keep); });
      std::string what = "axis " + std::to_string(axis) + (keep ? " keepdim" : "");
      expect_gradcheck(fs, {rand_real({2, 3, 4}, gen)}, "sum " + what);
      expect_gradcheck(fm, {rand_complex({2, 3, 4}, gen)}, "mean " + what);
      expect_gradcheck(fs, {rand_complex({2, 3, 4}, gen)}, "sum complex " + what);
    }
}

TEST_CASE("gradcheck of shape and indexing ops", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 6);
  auto f_reshape = unary_fn([](const auto& v) { return square(reshape(v, {4, 3})); });
  auto f_transpose = unary_fn([](const auto& v) { return square(transpose(v)); });
  auto f_slice = unary_fn([](const auto& v) { return square(slice(v, 1, 3)); });
  expect_gradcheck(f_reshape, {rand_complex({3, 4}, gen)}, "reshape");
  expect_gradcheck(f_transpose, {rand_complex({3, 4}, gen)}, "transpose");
  expect_gradcheck(f_slice, {rand_real({4, 3}, gen)}, "slice");
  expect_gradcheck(f_slice, {rand_complex({4, 3}, gen)}, "slice complex");
  auto f_columns = unary_fn([](const auto& v) { return square(slice_columns(v, 1, 3)); });
  expect_gradcheck(f_columns, {rand_real({3, 4}, gen)}, "slice_columns");
  expect_gradcheck(f_columns, {rand_complex({3, 4}, gen)}, "slice_columns complex");

  for (int axis : {0, 1}) {
    auto f_concat = [axis](const std::vector<AnyVariable>& in) -> AnyVariable {
      const auto &a = as_complex(in[0]), &b = as_complex(in[1]);
      return square(concat<cdouble>({a, b, a}, axis));
    };
    expect_gradcheck(f_concat, {rand_complex({2, 3}, gen), rand_complex({2, 3}, gen)},
                     "concat axis " + std::to_string(axis));
  }

  for (int trial = 0; trial < 10; ++trial) {
    const int64_t rows = 1 + gen.below(6), picks = gen.below(12), cols = 1 + gen.below(4);
    std::vector<int64_t> idx(picks);
    for (auto& i : idx) i = gen.below(rows);  // repeats and unpicked rows on purpose
    Index index(idx);
    auto f_select = [index](const std::vector<AnyVariable>& in) -> AnyVariable {
      return square(index_select(as_complex(in[0]), index));
    };
    auto f_add = [index](const std::vector<AnyVariable>& in) -> AnyVariable {
      return square(index_add(as_complex(in[0]), index, as_complex(in[1])));
    };
    auto f_add_real = [index](const std::vector<AnyVariable>& in) -> AnyVariable {
      return square(index_add(as_real(in[0]), index, as_real(in[1])));
    };
    std::string what = std::to_string(rows) + " rows, " + std::to_string(picks) + " indices";
    expect_gradcheck(f_select, {rand_complex({rows, cols}, gen)}, "index_select " + what);
    expect_gradcheck(f_add, {rand_complex({rows, cols}, gen), rand_complex({picks, cols}, gen)},
                     "index_add " + what);
    expect_gradcheck(f_add_real, {rand_real({rows, cols}, gen), rand_real({picks, cols}, gen)},
                     "index_add real " + what);
  }
}

TEST_CASE("gradcheck of matmul", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7);
  auto f = binary_fn([](const auto& a, const auto& b) { return matmul(a, b); });
  for (auto [m, k, n] : std::vector<std::tuple<int64_t, int64_t, int64_t>>{
           {1, 1, 1}, {3, 4, 2}, {5, 2, 6}, {2, 7, 1}}) {
    std::string what = std::to_string(m) + "x" + std::to_string(k) + "x" + std::to_string(n);
    expect_gradcheck(f, {rand_real({m, k}, gen), rand_real({k, n}, gen)}, "matmul real " + what);
    expect_gradcheck(f, {rand_complex({m, k}, gen), rand_complex({k, n}, gen)},
                     "matmul complex " + what);
  }
}

TEST_CASE("gradcheck of matmul_concat, and it equals matmul of the concatenation",
          "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 17);
  auto f = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    if (auto* a = std::get_if<Variable<double>>(&in[0]))
      return matmul_concat(*a, as_real(in[1]), as_real(in[2]));
    return matmul_concat(as_complex(in[0]), as_complex(in[1]), as_complex(in[2]));
  };
  for (auto [m, k1, k2, n] : std::vector<std::tuple<int64_t, int64_t, int64_t, int64_t>>{
           {1, 1, 1, 1}, {4, 3, 2, 2}, {3, 1, 5, 4}, {5, 6, 6, 1}, {3, 2, 0, 3}}) {
    const std::string what = std::to_string(m) + ": " + std::to_string(k1) + "+" +
                             std::to_string(k2) + " -> " + std::to_string(n);
    expect_gradcheck(
        f, {rand_real({m, k1}, gen), rand_real({m, k2}, gen), rand_real({k1 + k2, n}, gen)},
        "matmul_concat real " + what);
    const auto a = rand_complex({m, k1}, gen), b = rand_complex({m, k2}, gen),
               w = rand_complex({k1 + k2, n}, gen);
    expect_gradcheck(f, {a, b, w}, "matmul_concat complex " + what);
    const auto fused =
        matmul_concat(Variable<cdouble>(a), Variable<cdouble>(b), Variable<cdouble>(w)).value();
    const auto plain = matmul(concat<cdouble>({Variable<cdouble>(a), Variable<cdouble>(b)}, 1),
                              Variable<cdouble>(w))
                           .value();
    for (int64_t i = 0; i < fused.numel(); ++i) CHECK(std::abs(fused[i] - plain[i]) < 1e-12);
  }
}

TEST_CASE("gradcheck of a composition like a complex GNN layer", "[gradcheck][ops]") {
  CVGNN_PROPERTY_GENERATOR(gen, 8);
  // y = sgn(c) * tanh(|c| + b) with c = X W, a phase-amplitude activation built from parts.
  auto f = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    const auto &x = as_complex(in[0]), &w = as_complex(in[1]);
    const auto& b = as_real(in[2]);
    auto c = matmul(x, w);
    auto amp = tanh(add(abs(c), b));
    return mul(sgn(c), to_complex(amp));
  };
  expect_gradcheck(f, {rand_complex({5, 3}, gen), rand_complex({3, 4}, gen), rand_real({4}, gen)},
                   "phase-amplitude layer");
}

TEST_CASE("gradcheck fails on a wrong backward rule", "[gradcheck]") {
  CVGNN_PROPERTY_GENERATOR(gen, 9);
  // A "square" whose backward forgets the conjugate: right for real inputs, wrong for complex.
  auto broken_square = [](const Variable<cdouble>& a) {
    Tensor<cdouble> out = a.value();
    for (auto& z : out.storage()) z = z * z;
    Node<cdouble>* pa = a.node();
    return make_result<cdouble>(
        std::move(out),
        [pa](Node<cdouble>& self) {
          Tensor<cdouble> g = self.grad;
          for (int64_t i = 0; i < g.numel(); ++i) g[i] *= 2.0 * pa->value[i];  // missing conj
          send_grad(pa, std::move(g));
        },
        a);
  };
  auto f = [&](const std::vector<AnyVariable>& in) -> AnyVariable {
    return broken_square(as_complex(in[0]));
  };
  auto result = gradcheck(f, {rand_complex({4}, gen)});
  CHECK_FALSE(result.ok);
  CHECK(result.report.find("analytic") != std::string::npos);
}

namespace {
// The "adding an op" example of docs/engine.md, verbatim.
template <class R>
Variable<std::complex<R>> rotate(const Variable<std::complex<R>>& x, R phi) {
  using C = std::complex<R>;
  const C rot = std::polar(R(1), phi);
  Tensor<C> out = x.value();
  for (auto& v : out.storage()) v *= rot;
  Node<C>* px = x.node();
  return make_result<C>(
      std::move(out),
      [px, rot](Node<C>& self) {
        Tensor<C> g = self.grad;
        for (auto& v : g.storage()) v *= std::conj(rot);  // g * conj(d y / d x)
        send_grad(px, std::move(g));
      },
      x);
}
}  // namespace

TEST_CASE("the custom-op example of docs/engine.md passes gradcheck", "[gradcheck][docs]") {
  CVGNN_PROPERTY_GENERATOR(gen, 10);
  auto f = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return square(rotate(as_complex(in[0]), 0.7));
  };
  expect_gradcheck(f, {rand_complex({3, 2}, gen)}, "rotate");
  // and the gradcheck example of the same page
  auto g = [](const std::vector<AnyVariable>& in) -> AnyVariable {
    return mul(sgn(as_complex(in[0])), to_complex(tanh(as_real(in[1]))));
  };
  GradcheckResult r =
      gradcheck(g, {Tensor<cdouble>::randn({4, 3}, gen), Tensor<double>::randn({4, 3}, gen)});
  CHECK(r.ok);
}
