// Every kind of bad input to an op throws an Error naming the op and the shapes or index.
#include "cvgnn/core/ops.h"
#include "support/core_support.h"

using namespace cvgnn::core;
using Catch::Contains;

namespace {
Variable<double> zeros(const Shape& s) {
  return Variable<double>(Tensor<double>::zeros(s), true);
}
}  // namespace

TEST_CASE("broadcast mismatches name the op and both shapes", "[errors]") {
  auto a = zeros({3, 4}), b = zeros({2, 4});
  CHECK_THROWS_WITH(add(a, b), Contains("add") && Contains("[3, 4]") && Contains("[2, 4]"));
  CHECK_THROWS_WITH(sub(a, b), Contains("sub"));
  CHECK_THROWS_WITH(mul(a, zeros({5})), Contains("mul") && Contains("[5]"));
  CHECK_THROWS_WITH(div(a, b), Contains("div"));
}

TEST_CASE("matmul, polar and make_complex check their shapes", "[errors]") {
  CHECK_THROWS_WITH(matmul(zeros({2, 3}), zeros({2, 3})), Contains("matmul") && Contains("[2, 3]"));
  CHECK_THROWS_WITH(matmul(zeros({6}), zeros({6, 1})), Contains("matmul"));
  CHECK_THROWS_WITH(matmul_concat(zeros({2, 3}), zeros({2, 1}), zeros({3, 2})),
                    Contains("matmul_concat") && Contains("[3, 2]"));
  CHECK_THROWS_WITH(matmul_concat(zeros({2, 3}), zeros({3, 1}), zeros({4, 2})),
                    Contains("matmul_concat"));
  CHECK_THROWS_WITH(polar(zeros({2}), zeros({3})), Contains("polar") && Contains("[3]"));
  CHECK_THROWS_WITH(make_complex(zeros({2}), zeros({2, 1})), Contains("make_complex"));
}

TEST_CASE("reductions and shape ops check axes and extents", "[errors]") {
  auto a = zeros({2, 3});
  CHECK_THROWS_WITH(sum(a, 2), Contains("sum") && Contains("axis 2"));
  CHECK_THROWS_WITH(mean(a, -3), Contains("mean") && Contains("axis -3"));
  CHECK_THROWS_WITH(reshape(a, {5}), Contains("reshape") && Contains("[5]"));
  CHECK_THROWS_WITH(transpose(zeros({2, 3, 4})), Contains("transpose"));
  CHECK_THROWS_WITH(slice(a, 1, 5), Contains("slice") && Contains("[1, 5)"));
  CHECK_THROWS_WITH(slice(a, 2, 1), Contains("slice"));
  CHECK_THROWS_WITH(slice_columns(a, 1, 9), Contains("slice_columns") && Contains("[1, 9)"));
  CHECK_THROWS_WITH(slice_columns(reshape(a, Shape{a.value().numel()}), 0, 1), Contains("2-D"));
  CHECK_THROWS_WITH(concat<double>({a, zeros({2, 4})}, 0), Contains("concat"));
  CHECK_THROWS_WITH(concat<double>({}, 0), Contains("concat"));
}

TEST_CASE("index ops name the offending index and position", "[errors]") {
  auto a = zeros({4, 2});
  CHECK_THROWS_WITH(index_select(a, Index{0, 4}),
                    Contains("index_select") && Contains("index 4") && Contains("position 1"));
  CHECK_THROWS_WITH(index_select(a, Index{-1}), Contains("index -1"));
  CHECK_THROWS_WITH(index_add(a, Index{0, 1}, zeros({3, 2})),
                    Contains("index_add") && Contains("[3, 2]"));
  CHECK_THROWS_WITH(index_add(a, Index{0}, zeros({1, 3})), Contains("index_add"));
  CHECK_THROWS_WITH(index_add(a, Index{7}, zeros({1, 2})), Contains("index 7"));
  CHECK_THROWS_WITH(index_select(Variable<double>(Tensor<double>::scalar(1)), Index{0}),
                    Contains("rank-0"));
}

TEST_CASE("errors leave no partial graph behind", "[errors]") {
  auto a = zeros({2, 2});
  try {
    add(a, zeros({3}));
  } catch (const Error&) {
  }
  auto y = sum(a * a);
  y.backward();
  CHECK(a.grad().numel() == 4);
}
