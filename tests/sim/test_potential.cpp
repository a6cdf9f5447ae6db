// The flocking potential: its AutoDiff gradient equals the closed form, and make_potential turns
// any scalar-generic potential into one the controller can use.
#include "cvgnn/sim/env/potential.h"

#include <cmath>

#include "cvgnn/sim/env/nominal_controller.h"
#include "cvgnn/sim/env/potential_autodiff.h"
#include "support/sim_support.h"

using namespace cvgnn::sim;
using Catch::Contains;
using cvgnn::testing::close;

TEST_CASE("AutoDiff gradient of V equals the closed form", "[sim][potential][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 101);
  const Potential v = flocking_potential();
  CHECK(v.name() == "flocking");
  for (int trial = 0; trial < 2000; ++trial) {
    const double radius = std::exp(gen.uniform(std::log(0.01), std::log(10.0)));
    const cdouble r = std::polar(radius, gen.uniform(-3.2, 3.2));
    INFO("r = " << r);
    REQUIRE(close(v.gradient(r), flocking_potential_gradient(r), 1e-13));
    const double r2 = std::norm(r);
    REQUIRE(std::abs(v.value(r) - (1.0 / r2 + std::log(r2))) <=
            1e-13 * std::abs(v.value(r)) + 1e-15);
  }
  // The gradient vanishes at |r| = 1 (the potential's minimum) and points outwards beyond it.
  CHECK(std::abs(v.gradient(cdouble(0.6, 0.8))) < 1e-15);
  CHECK(v.gradient(cdouble(2.0, 0.0)).real() > 0.0);
  CHECK(v.gradient(cdouble(0.5, 0.0)).real() < 0.0);
}

TEST_CASE("batched gradient equals one-at-a-time", "[sim][potential]") {
  CVGNN_PROPERTY_GENERATOR(gen, 102);
  const Potential v = flocking_potential();
  std::vector<cdouble> r(257), out(257);
  for (auto& x : r) x = {gen.uniform(0.1, 2), gen.uniform(-2, 2)};
  v.gradient(r, out);
  for (size_t k = 0; k < r.size(); ++k) REQUIRE(out[k] == v.gradient(r[k]));
  std::vector<cdouble> wrong(3);
  CHECK_THROWS_WITH(v.gradient(r, wrong), Contains("257") && Contains("3"));
}

namespace {
// A user-written potential: V = |r|^4 / 4 + cos(x), gradient (|r|^2 x - sin x, |r|^2 y).
struct QuarticPotential {
  template <class S>
  S operator()(const S& x, const S& y) const {
    using std::cos;
    const S r2 = x * x + y * y;
    return 0.25 * r2 * r2 + cos(x);
  }
};
}  // namespace

TEST_CASE("make_potential differentiates a user potential", "[sim][potential][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 103);
  const Potential q = make_potential("quartic", QuarticPotential{});
  for (int trial = 0; trial < 500; ++trial) {
    const cdouble r(gen.uniform(-3, 3), gen.uniform(-3, 3));
    const double r2 = std::norm(r);
    const cdouble expected(r2 * r.real() - std::sin(r.real()), r2 * r.imag());
    REQUIRE(close(q.gradient(r), expected, 1e-13));
  }
  // The controller uses whichever potential it is given: with V = 0 only alignment remains.
  const Potential zero = make_potential("zero", [](const auto& x, const auto&) { return 0.0 * x; });
  SwarmConfig config;
  config.num_agents = 3;
  config.u_max = INFINITY;
  SwarmState s{{{0, 0}, {0.5, 0}, {0.25, 0.4}}, {{1, 0}, {0, 1}, {-1, -1}}, {0, 0, 0}};
  NominalActions a = NominalController(config, ControllerMode::kCentralized, zero)(s);
  CHECK(close(a.global[0], -(3.0 * s.velocities[0] - cdouble(0, 0))));
  NominalActions b =
      NominalController(config, ControllerMode::kCentralized, flocking_potential())(s);
  CHECK(std::abs(b.global[0] - a.global[0]) > 1.0);  // the repulsion is there with V
}

TEST_CASE("Potential rejects missing functions", "[sim][potential][errors]") {
  CHECK_THROWS_WITH(Potential("empty", nullptr, nullptr), Contains("empty"));
}
