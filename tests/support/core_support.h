// Helpers shared by the tests of every layer: a logged seed for property tests, tolerance and
// bit-identity checks, the thread-count guard and scratch directories. The headers of the
// layers above (graph_support.h, nn_support.h, sim_support.h) include this one.
#pragma once

#include <catch2/catch.hpp>
#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "cvgnn/core/random.h"
#include "cvgnn/core/tensor.h"
#include "cvgnn/core/thread_pool.h"
#include "support/scratch_directory.h"

namespace cvgnn::testing {

// The base seed for property tests: CVGNN_TEST_SEED from the environment, else a fixed value.
// It is logged (INFO) so a failing case names the seed that reproduces it.
inline uint64_t test_seed() {
  const char* env = std::getenv("CVGNN_TEST_SEED");
  return env ? std::strtoull(env, nullptr, 10) : 20261213ULL;
}

// The elements of a and b whose bits differ (-1 when the shapes differ): bit-identity checks
// then report a count instead of printing whole tensors.
template <class T>
int64_t differing_elements(const core::Tensor<T>& a, const core::Tensor<T>& b) {
  if (a.shape() != b.shape()) return -1;
  int64_t n = 0;
  for (int64_t i = 0; i < a.numel(); ++i)
    n += std::memcmp(a.data() + i, b.data() + i, sizeof(T)) != 0;
  return n;
}

// |a - b| <= tol * max(1, |b|).
inline bool close(std::complex<double> a, std::complex<double> b, double tol = 1e-10) {
  return std::abs(a - b) <= tol * std::max(1.0, std::abs(b));
}

// Restores the library's thread count when a test that sets it ends (also on a failed REQUIRE).
struct ThreadCountGuard : core::ScopedThreadCount {
  ThreadCountGuard() : core::ScopedThreadCount(core::num_threads()) {}
};

}  // namespace cvgnn::testing

// Opens a property test: a Generator `gen` seeded from test_seed() + salt, logged on failure.
#define CVGNN_PROPERTY_GENERATOR(gen, salt)                                        \
  const uint64_t gen##_seed = ::cvgnn::testing::test_seed() + (salt);              \
  INFO("property seed " << gen##_seed << " (set CVGNN_TEST_SEED to change base)"); \
  ::cvgnn::core::Generator gen(gen##_seed)
