// Shared helpers for the sim tests: random swarm states and tolerance checks on complex numbers.
#pragma once

#include <cmath>
#include <complex>
#include <numbers>

#include "cvgnn/core/random.h"
#include "cvgnn/sim/env/swarm.h"

namespace cvgnn::sim::testing {

// N agents uniform in a square of side `side`, no two closer than `spacing` (so the distance
// floor stays out of comparisons with exact formulas), velocities uniform in [-3, 3]^2, random
// frames.
inline SwarmState random_state(core::Generator& gen, int64_t n, double side,
                               double spacing = 0.02) {
  SwarmState s;
  for (int64_t i = 0; i < n; ++i) {
    std::complex<double> p;
    bool clear = false;
    while (!clear) {
      p = {gen.uniform(0, side), gen.uniform(0, side)};
      clear = true;
      for (const auto& q : s.positions) clear = clear && std::abs(p - q) >= spacing;
    }
    s.positions.push_back(p);
    s.velocities.push_back({gen.uniform(-3, 3), gen.uniform(-3, 3)});
    s.thetas.push_back(gen.uniform(-std::numbers::pi, std::numbers::pi));
  }
  return s;
}

// |a - b| <= tol * max(1, |b|).
inline bool close(std::complex<double> a, std::complex<double> b, double tol = 1e-10) {
  return std::abs(a - b) <= tol * std::max(1.0, std::abs(b));
}

}  // namespace cvgnn::sim::testing
