// The vectorisable float kernels behind the fused activations and the attention softmax
// (core/fast_math.h) against libm in double precision.
#include <catch2/catch.hpp>

#include <cmath>
#include <complex>
#include <limits>

#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/random.h"
#include "support/core_support.h"

namespace {

// Distance from x to the correctly rounded float of `exact`, in ulps of that float.
double ulps(float x, double exact) {
  const float rounded = static_cast<float>(exact);
  const double ulp = std::nextafter(rounded, std::numeric_limits<float>::infinity()) - rounded;
  return std::abs(double(x) - exact) / ulp;
}

}  // namespace

TEST_CASE("fast_exp is within 2 ulp of exp over the whole float range", "[fast_math]") {
  CVGNN_PROPERTY_GENERATOR(gen, 0x0e4f);
  using cvgnn::core::detail::fast_exp;
  double worst = 0;
  for (int k = 0; k < 200000; ++k) {
    const float x = static_cast<float>(gen.uniform(-87.0, 88.72));
    const double err = ulps(fast_exp(x), std::exp(double(x)));
    worst = std::max(worst, err);
    if (err > 2.0) FAIL("fast_exp(" << x << ") = " << fast_exp(x) << ", exp = " << std::exp(x));
  }
  INFO("worst error " << worst << " ulp");
  CHECK(worst <= 2.0);
  // Denormal results, underflow to 0, overflow to inf, NaN and the exact points.
  CHECK(fast_exp(0.0f) == 1.0f);
  CHECK(fast_exp(-100.0f) == Approx(std::exp(-100.0f)).epsilon(1e-5));
  CHECK(fast_exp(-110.0f) == 0.0f);
  CHECK(fast_exp(-std::numeric_limits<float>::infinity()) == 0.0f);
  CHECK(fast_exp(89.0f) == std::numeric_limits<float>::infinity());
  CHECK(fast_exp(std::numeric_limits<float>::infinity()) == std::numeric_limits<float>::infinity());
  CHECK(std::isnan(fast_exp(std::numeric_limits<float>::quiet_NaN())));
  CHECK(std::isfinite(fast_exp(88.72f)));
}

TEST_CASE("modulus of complex<float> is |z| to within an ulp without overflow", "[fast_math]") {
  CVGNN_PROPERTY_GENERATOR(gen, 0x0a65);
  using cvgnn::core::detail::modulus;
  for (int k = 0; k < 100000; ++k) {
    // Magnitudes from 1e-38 to 1e38: the squares of such floats overflow or underflow in float.
    const double scale = std::pow(10.0, gen.uniform(-38.0, 38.0));
    const std::complex<float> z(float(gen.uniform(-1.0, 1.0) * scale),
                                float(gen.uniform(-1.0, 1.0) * scale));
    const double exact = std::hypot(double(z.real()), double(z.imag()));
    if (exact == 0) continue;
    const double err = ulps(modulus(z), exact);
    if (err > 1.0) FAIL("modulus(" << z << ") = " << modulus(z) << ", |z| = " << exact);
  }
  CHECK(modulus(std::complex<float>(3, 4)) == 5.0f);
  CHECK(modulus(std::complex<float>(0, 0)) == 0.0f);
  CHECK(modulus(std::complex<float>(2e38f, 2e38f)) == Approx(2.8284271e38f));
  CHECK(std::isinf(modulus(std::complex<float>(std::numeric_limits<float>::infinity(), 0))));
  CHECK(modulus(std::complex<double>(3, 4)) == 5.0);
}
