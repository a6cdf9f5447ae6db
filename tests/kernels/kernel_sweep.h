// What the kernel-reference sweep's sources share (tests/kernels/CMakeLists.txt compiles each
// of them at 16-, 32- and 64-byte vectors): a test-case macro naming the width, random rows and
// CSRs from the logged seed, and a bit-for-bit comparison.
#pragma once

#include <catch2/catch.hpp>

#include <cstdint>
#include <cstring>
#include <vector>

#include "cvgnn/core/kernels/simd.h"
#include "support/core_support.h"

#define CVGNN_SWEEP_STRING_(x) #x
#define CVGNN_SWEEP_STRING(x) CVGNN_SWEEP_STRING_(x)
// A test case of the sweep, named with the vector width its source was compiled for.
#define KERNEL_SWEEP_CASE(name) \
  TEST_CASE(name " (" CVGNN_SWEEP_STRING(CVGNN_KERNEL_WIDE_BYTES) "-byte vectors)", "[kernels]")

namespace cvgnn::testing {
// Internal linkage: every width's copy of these helpers stays in its own object file.
namespace {

// A CSR of `rows` rows over `sources` input rows, row r with degree[r] slots of random sources.
struct SweepCsr {
  std::vector<int64_t> ptr, other;
  int64_t slots() const { return ptr.back(); }
};
inline SweepCsr random_csr(const std::vector<int64_t>& degree, int64_t sources,
                           core::Generator& gen) {
  SweepCsr csr;
  csr.ptr.push_back(0);
  for (int64_t d : degree) {
    for (int64_t k = 0; k < d; ++k) csr.other.push_back(int64_t(gen.below(uint64_t(sources))));
    csr.ptr.push_back(int64_t(csr.other.size()));
  }
  return csr;
}

// Degrees that exercise every path of a row kernel: 0 (an isolated node), 1, pairs of rows of
// equal and of unequal degree (the two-row kernels), a high degree, and random ones.
inline std::vector<int64_t> sweep_degrees(int64_t rows, core::Generator& gen) {
  std::vector<int64_t> degree(static_cast<size_t>(rows));
  const int64_t fixed[] = {0, 1, 3, 3, 0, 5, 2, 7, 97, 1};
  for (int64_t r = 0; r < rows; ++r) degree[size_t(r)] = r < 10 ? fixed[r] : int64_t(gen.below(9));
  return degree;
}

template <class R>
std::vector<R> random_reals(int64_t n, core::Generator& gen) {
  std::vector<R> v(static_cast<size_t>(n));
  for (R& x : v) x = R(gen.normal());
  return v;
}

// Elements whose bits differ.
template <class R>
int64_t differing_bits(const std::vector<R>& a, const std::vector<R>& b) {
  if (a.size() != b.size()) return -1;
  int64_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) n += std::memcmp(&a[i], &b[i], sizeof(R)) != 0;
  return n;
}

}  // namespace
}  // namespace cvgnn::testing
