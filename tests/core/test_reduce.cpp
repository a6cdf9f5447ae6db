// core::sum and core::mean over all elements (core/ops_reduce.cpp): pairwise summation's error
// bound against long-double sums, the sizes around its leaves and lanes, the empty tensor, and
// the same bits at any thread count.
#include <catch2/catch.hpp>
#include <cmath>
#include <complex>
#include <cstring>
#include <limits>
#include <vector>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/random.h"
#include "cvgnn/core/thread_pool.h"
#include "support/core_support.h"

using namespace cvgnn;
using core::Tensor;
using core::Variable;

namespace {

// Pairwise summation of n terms errs by at most about (sequential adds per leaf lane + lane
// folds + levels) eps sum |x_i| (16 + 4 + log2(n / 256)); a sequential sum's bound is n eps
// sum |x_i|. The test allows (24 + log2 n) eps sum |x_i|.
double pairwise_bound(int64_t n, double eps, double magnitude) {
  return (24 + std::log2(double(std::max<int64_t>(n, 1)))) * eps * magnitude;
}

template <class R>
void check_real_sum(const std::vector<R>& x) {
  const int64_t n = int64_t(x.size());
  long double exact = 0, magnitude = 0;
  for (R v : x) {
    exact += v;
    magnitude += std::abs(v);
  }
  const Tensor<R> t(core::Shape{n}, x);
  const double got = double(core::sum(Variable<R>(t)).value().item());
  INFO("n " << n << " sum " << got << " exact " << double(exact));
  CHECK(std::abs(got - double(exact)) <=
        pairwise_bound(n, std::numeric_limits<R>::epsilon(), double(magnitude)));
  if (n > 0) {
    const double mean = double(core::mean(Variable<R>(t)).value().item());
    CHECK(std::abs(mean - double(exact) / double(n)) <=
          pairwise_bound(n, std::numeric_limits<R>::epsilon(), double(magnitude)) / double(n) +
              4 * std::numeric_limits<R>::epsilon() * std::abs(double(exact)) / double(n));
  }
}

}  // namespace

TEST_CASE("sum and mean stay within pairwise summation's error bound", "[reduce]") {
  CVGNN_PROPERTY_GENERATOR(gen, 9301);
  // Sizes around the lanes (16), the leaves (256) and the thread blocks (32768), then random.
  std::vector<int64_t> sizes = {0, 1, 2, 15, 16, 17, 31, 255, 256, 257, 4097, 32767, 32768, 32769};
  for (int trial = 0; trial < 12; ++trial) sizes.push_back(int64_t(gen.below(300000)));
  for (const int64_t n : sizes) {
    std::vector<float> xf(static_cast<size_t>(n));
    std::vector<double> xd(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      xd[size_t(i)] = gen.normal() * std::exp(6 * gen.uniform());  // magnitudes over e^6
      xf[size_t(i)] = float(xd[size_t(i)]);
    }
    check_real_sum(xf);
    check_real_sum(xd);
    // complex<float>: each part within the bound of its own parts' magnitudes.
    std::vector<core::cfloat> xc(static_cast<size_t>(n));
    long double re = 0, im = 0, mag_re = 0, mag_im = 0;
    for (int64_t i = 0; i < n; ++i) {
      xc[size_t(i)] = {float(gen.normal()), float(gen.normal() * 100)};
      re += xc[size_t(i)].real();
      im += xc[size_t(i)].imag();
      mag_re += std::abs(xc[size_t(i)].real());
      mag_im += std::abs(xc[size_t(i)].imag());
    }
    const core::cfloat got =
        core::sum(Variable<core::cfloat>(Tensor<core::cfloat>(core::Shape{n}, xc))).value().item();
    INFO("n " << n);
    const double eps = std::numeric_limits<float>::epsilon();
    CHECK(std::abs(got.real() - double(re)) <= pairwise_bound(n, eps, double(mag_re)));
    CHECK(std::abs(got.imag() - double(im)) <= pairwise_bound(n, eps, double(mag_im)));
  }
}

TEST_CASE("a sum keeps small terms next to a large one", "[reduce]") {
  // 2^24 then ones: float adds 1 to 2^24 and gets 2^24 back, so a sequential sum of the block
  // loses every one of them (error n - 1); pairwise summation loses at most a leaf lane's 15.
  for (const int64_t n : {int64_t(4096), int64_t(32768), int64_t(100000)}) {
    std::vector<float> x(static_cast<size_t>(n), 1.0f);
    x[0] = 16777216.0f;
    check_real_sum(x);
  }
}

TEST_CASE("sum of an empty tensor is 0 and its mean NaN", "[reduce]") {
  const Variable<float> empty(Tensor<float>(core::Shape{0, 3}));
  CHECK(core::sum(empty).value().item() == 0.0f);
  CHECK(std::isnan(core::mean(empty).value().item()));
}

TEST_CASE("sum and mean give the same bits at 1, 2 and 3 threads", "[reduce][thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9302);
  for (int trial = 0; trial < 8; ++trial) {
    const int64_t n = 32768 + int64_t(gen.below(200000));
    auto x = Tensor<core::cfloat>::randn({n}, gen);
    std::vector<core::cfloat> sums, means;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      sums.push_back(core::sum(Variable<core::cfloat>(x)).value().item());
      means.push_back(core::mean(Variable<core::cfloat>(x)).value().item());
    }
    INFO("n " << n);
    for (int k = 1; k < 3; ++k) {
      CHECK(std::memcmp(&sums[0], &sums[size_t(k)], sizeof(core::cfloat)) == 0);
      CHECK(std::memcmp(&means[0], &means[size_t(k)], sizeof(core::cfloat)) == 0);
    }
  }
}
