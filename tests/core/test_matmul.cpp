// Products are row-invariant: a row of matmul(x, w) or matmul_concat(a, b, w)
// depends on that row of the inputs and on w alone, bit for bit, whatever the row count and the
// row's position (so a swarm split over ranks acts as the whole swarm does). Also their accuracy
// against a long-double reference, across shapes around the kernel's tile edges.
#include <catch2/catch.hpp>
#include <cmath>
#include <complex>
#include <cstring>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/random.h"
#include "test_support.h"

using namespace cvgnn;
using namespace cvgnn::core;

namespace {
template <class T>
Tensor<T> rows_subset(const Tensor<T>& t, int64_t begin, int64_t count) {
  Tensor<T> out(Shape{count, t.dim(1)});
  if (count > 0 && t.dim(1) > 0)  // memcpy takes no null pointer, even for 0 bytes
    std::memcpy(out.data(), t.data() + begin * t.dim(1), sizeof(T) * count * t.dim(1));
  return out;
}

template <class T>
bool same_bits(const T* a, const T* b, int64_t n) {
  return n == 0 || std::memcmp(a, b, sizeof(T) * size_t(n)) == 0;
}

template <class T>
std::complex<long double> wide(T v) {
  if constexpr (is_complex_v<T>)
    return {static_cast<long double>(v.real()), static_cast<long double>(v.imag())};
  else
    return static_cast<long double>(v);
}

template <class T>
void check_row_invariance(Generator& gen) {
  for (int trial = 0; trial < 150; ++trial) {
    const int64_t m = 1 + int64_t(gen.below(trial % 3 ? 40 : 300));
    const int64_t k1 = int64_t(gen.below(40)), k2 = int64_t(gen.below(40));
    const int64_t n = 1 + int64_t(gen.below(trial % 4 ? 40 : 130));
    INFO("m " << m << ", k " << k1 << " + " << k2 << ", n " << n);
    const auto a = Tensor<T>::randn(Shape{m, k1}, gen), b = Tensor<T>::randn(Shape{m, k2}, gen);
    const auto w = Tensor<T>::randn(Shape{k1 + k2, n}, gen);
    const auto w_top = rows_subset(w, 0, k1);
    const auto whole = matmul(Variable<T>(a), Variable<T>(w_top)).value();
    const auto whole_concat = matmul_concat(Variable<T>(a), Variable<T>(b), Variable<T>(w)).value();
    // Accuracy: against a long-double sum.
    double worst = 0;
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) {
        std::complex<long double> ref = 0;
        long double scale = 0;
        for (int64_t k = 0; k < k1 + k2; ++k) {
          const auto x = wide(k < k1 ? a.data()[i * k1 + k] : b.data()[i * k2 + k - k1]);
          ref += x * wide(w.data()[k * n + j]);
          scale += std::abs(x) * std::abs(wide(w.data()[k * n + j]));
        }
        worst = std::max(
            worst, double(std::abs(ref - wide(whole_concat.data()[i * n + j])) / (scale + 1e-30L)));
      }
    CHECK(worst < 50 * std::numeric_limits<real_t<T>>::epsilon());
    // A random run of rows computed on its own gives the same bits.
    const int64_t begin = int64_t(gen.below(uint64_t(m)));
    const int64_t count = 1 + int64_t(gen.below(uint64_t(m - begin)));
    const auto part = matmul(Variable<T>(rows_subset(a, begin, count)), Variable<T>(w_top)).value();
    CHECK(same_bits(part.data(), whole.data() + begin * n, count * n));
    const auto part_concat =
        matmul_concat(Variable<T>(rows_subset(a, begin, count)),
                      Variable<T>(rows_subset(b, begin, count)), Variable<T>(w))
            .value();
    CHECK(same_bits(part_concat.data(), whole_concat.data() + begin * n, count * n));
  }
}
}  // namespace

TEST_CASE("a product's rows do not depend on the other rows", "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7301);
  check_row_invariance<float>(gen);
  check_row_invariance<double>(gen);
  check_row_invariance<cfloat>(gen);
  check_row_invariance<cdouble>(gen);
}

TEST_CASE("row invariance holds across the pool's row blocks and when recording the graph",
          "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7302);
  // 5000 rows: several of the pool's row blocks; the last rows of the last block against the
  // same rows alone.
  const auto x = Tensor<cfloat>::randn(Shape{5000, 24}, gen);
  const Variable<cfloat> w(Tensor<cfloat>::randn(Shape{24, 40}, gen));
  const auto whole = matmul(Variable<cfloat>(x), w).value();
  const auto tail = matmul(Variable<cfloat>(rows_subset(x, 4993, 7)), w).value();
  CHECK(same_bits(tail.data(), whole.data() + 4993 * 40, 7 * 40));
  const auto one = matmul(Variable<cfloat>(rows_subset(x, 1030, 1)), w).value();
  CHECK(same_bits(one.data(), whole.data() + 1030 * 40, 40));
  // A forward that records its graph (weights that require grad) gives the same bits.
  const Variable<cfloat> trained(w.value(), true);
  const auto recorded = matmul(Variable<cfloat>(rows_subset(x, 4993, 7)), trained);
  REQUIRE(recorded.requires_grad());
  CHECK(same_bits(recorded.value().data(), whole.data() + 4993 * 40, 7 * 40));
}
