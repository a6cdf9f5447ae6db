// Generator: a seeded random source whose streams are identical on every platform.
// std::mt19937_64 is fully specified by the standard; the distributions below are written here
// (the standard library's normal/uniform distributions are implementation-defined).
#pragma once

#include <cstdint>
#include <random>

namespace cvgnn::core {

class Generator {
 public:
  explicit Generator(uint64_t seed = 0) : engine_(seed) {}

  uint64_t next_u64() { return engine_(); }
  // Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Standard normal (Box-Muller; the spare value is kept for the next call).
  double normal();
  double normal(double mean, double stddev) { return mean + stddev * normal(); }
  // Uniform integer in [0, n), n > 0.
  uint64_t below(uint64_t n);

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace cvgnn::core
