// The CSR row kernels (graph/detail/csr_kernels.h) against their scalar reference
// (graph/detail/csr_reference.h), bit for bit: every row width up to past four wide vectors
// (so every tile, narrow, pair and scalar tier, and the two-row kernels for 1 and 3 complex
// channels and for one or two wide vectors), rows of degree 0, 1 and 97, real and complex
// coefficients, float and double, a column block of a wider row, and rows written out of order.
#include <complex>
#include <numeric>

#include "cvgnn/graph/detail/csr_kernels.h"
#include "cvgnn/graph/detail/csr_reference.h"
#include "kernels/kernel_sweep.h"

namespace {

using namespace cvgnn;
using testing::differing_bits;

struct Case {
  int64_t rows, len, stride, column;  // len reals from `column` of rows `stride` reals apart
  bool reordered;
};

template <class R>
void check_real_rows(const Case& c, core::Generator& gen) {
  const int64_t sources = 13;
  const auto csr = testing::random_csr(testing::sweep_degrees(c.rows, gen), sources, gen);
  const auto in = testing::random_reals<R>(std::max(sources, c.rows) * c.stride, gen);
  const auto weights = testing::random_reals<R>(csr.slots(), gen);
  const auto scales = testing::random_reals<double>(c.rows, gen);
  std::vector<int64_t> order(static_cast<size_t>(c.rows));
  std::iota(order.begin(), order.end(), 0);
  if (c.reordered) std::reverse(order.begin(), order.end());
  const auto weight = [&](int64_t k) { return weights[size_t(k)]; };
  const auto scale = [&](int64_t r) { return scales[size_t(r)]; };
  std::vector<R> got(in.size(), R(-7)), want(in.size(), R(-7));
  graph::detail::csr_real_weighted<R>(c.rows, csr.ptr.data(), csr.other.data(), weight, scale,
                                      in.data() + c.column, got.data() + c.column, c.len, c.stride,
                                      graph::detail::RowOrder{order.data()});
  graph::detail::reference::csr_real_weighted<R>(
      c.rows, csr.ptr.data(), csr.other.data(), weight, scale, in.data() + c.column,
      want.data() + c.column, c.len, c.stride, order.data());
  INFO("real rows: " << c.rows << " rows of " << c.len << " reals from column " << c.column
                     << " (stride " << c.stride << "), float: " << (std::is_same_v<R, float>));
  REQUIRE(differing_bits(got, want) == 0);
}

template <class R>
void check_complex_rows(const Case& c, core::Generator& gen) {
  const int64_t sources = 13, channels = c.len / 2;
  const auto csr = testing::random_csr(testing::sweep_degrees(c.rows, gen), sources, gen);
  const auto in = testing::random_reals<R>(std::max(sources, c.rows) * c.stride, gen);
  const auto parts = testing::random_reals<double>(2 * csr.slots(), gen);
  const auto scales = testing::random_reals<double>(c.rows, gen);
  std::vector<int64_t> order(static_cast<size_t>(c.rows));
  std::iota(order.begin(), order.end(), 0);
  if (c.reordered) std::reverse(order.begin(), order.end());
  const auto coefficient = [&](int64_t k) {
    return core::cdouble(parts[size_t(2 * k)], parts[size_t(2 * k + 1)]);
  };
  const auto scale = [&](int64_t r) { return scales[size_t(r)]; };
  std::vector<R> got(in.size(), R(-7)), want(in.size(), R(-7));
  graph::detail::csr_complex_weighted<R>(c.rows, csr.ptr.data(), csr.other.data(), coefficient,
                                         scale, in.data() + c.column, got.data() + c.column,
                                         channels, c.stride, graph::detail::RowOrder{order.data()});
  graph::detail::reference::csr_complex_weighted<R>(
      c.rows, csr.ptr.data(), csr.other.data(), coefficient, scale, in.data() + c.column,
      want.data() + c.column, channels, c.stride, order.data());
  INFO("complex rows: " << c.rows << " rows of " << channels << " channels from column " << c.column
                        << " (stride " << c.stride << "), float: " << (std::is_same_v<R, float>));
  REQUIRE(differing_bits(got, want) == 0);
}

template <class R>
void sweep(core::Generator& gen) {
  // Past four wide vectors of floats at 64 bytes (64 reals), so that every tier of csr_row is
  // reached at every width.
  for (int64_t len = 0; len <= 4 * 16 + 16 + 3; ++len) {
    for (int64_t rows : {1, 2, 11, 70}) {
      const bool reordered = rows == 11;
      check_real_rows<R>({rows, len, len, 0, reordered}, gen);
      if (len % 2 == 0) check_complex_rows<R>({rows, len, len, 0, reordered}, gen);
    }
    // A column block of a wider row (one rotation order or one head of a row).
    check_real_rows<R>({9, len, len + 5, 3, false}, gen);
    if (len % 2 == 0) check_complex_rows<R>({9, len, len + 6, 2, false}, gen);
  }
  // No rows at all.
  check_real_rows<R>({0, 8, 8, 0, false}, gen);
  check_complex_rows<R>({0, 8, 8, 0, false}, gen);
}

}  // namespace

KERNEL_SWEEP_CASE("the CSR row kernels give their scalar reference's bits at every layout") {
  CVGNN_PROPERTY_GENERATOR(gen, 9101);
  sweep<float>(gen);
  sweep<double>(gen);
}
