// The GEMM rate of core::matmul against a plain Eigen program on the same machine, and the
// machine's copy bandwidth: the peaks that `make bench-compare` derives its floors from.
//
//   build/benchmarks/bench_gemm [--seconds S] [--rounds R] [--peaks FILE]
//
// Each row times the same product through core::matmul (the library, its own flags) and through
// `c.noalias() = a * b` in bench_gemm_plain.cpp (a plain program's flags), in R alternating
// rounds of about S / R seconds each, and keeps each side's best round: the machine's speed
// drifts, and alternating lets both sides see the same conditions. --peaks writes
// "--gflops G --bandwidth B" (torch_compare.py's options) to FILE: G is the complex<float>
// [3200, 64] x [64, 32] rate, the faster of plain Eigen's and core::matmul's (a floor must not be
// beaten by the library's own kernel), B the copy bandwidth (bytes read + written).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "bench_gemm_plain.h"
#include "cvgnn/core/core.h"

using namespace cvgnn::core;

namespace {

using Clock = std::chrono::steady_clock;

// Seconds per call of `run`: repeated for about `budget` seconds, after one warm-up call.
double seconds_per_call(const std::function<void()>& run, double budget) {
  run();
  int64_t calls = 0;
  const auto start = Clock::now();
  double elapsed = 0;
  do {
    run();
    ++calls;
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  } while (elapsed < budget);
  return elapsed / static_cast<double>(calls);
}

struct Pair {
  double library = 1e30, plain = 1e30;  // best seconds per call
};

Pair time_alternating(const std::function<void()>& library, const std::function<void()>& plain,
                      double seconds, int rounds) {
  Pair best;
  for (int r = 0; r < rounds; ++r) {
    best.library = std::min(best.library, seconds_per_call(library, seconds / (2 * rounds)));
    best.plain = std::min(best.plain, seconds_per_call(plain, seconds / (2 * rounds)));
  }
  return best;
}

template <class T>
std::function<void()> library_forward(int64_t m, int64_t k, int64_t n) {
  Generator gen(0);
  Variable<T> a(Tensor<T>::randn({m, k}, gen)), b(Tensor<T>::randn({k, n}, gen));
  return [a, b] {
    auto c = matmul(a, b);
    asm volatile("" : : "r"(c.value().data()) : "memory");
  };
}

template <class T>
std::function<void()> library_forward_backward(int64_t m, int64_t k, int64_t n) {
  Generator gen(0);
  Variable<T> a(Tensor<T>::randn({m, k}, gen), true), b(Tensor<T>::randn({k, n}, gen), true);
  const Tensor<T> seed = Tensor<T>::randn({m, n}, gen);
  return [a, b, seed]() mutable {
    auto c = matmul(a, b);
    c.backward(seed);
    asm volatile("" : : "r"(a.grad().data()), "r"(b.grad().data()) : "memory");
    a.zero_grad();
    b.zero_grad();
  };
}

struct Case {
  const char* type;
  int64_t m, k, n;
  bool backward;
};

// Best seconds of a 2 * bytes copy (bytes read and bytes written) of a buffer far larger than
// the caches.
double copy_bandwidth(int64_t bytes, int rounds) {
  std::vector<char> from(bytes, 1), to(bytes, 0);
  double best = 1e30;
  for (int r = 0; r < rounds + 1; ++r) {  // the first round faults the pages in
    const auto start = Clock::now();
    std::memcpy(to.data(), from.data(), bytes);
    asm volatile("" : : "r"(to.data()) : "memory");
    const double s = std::chrono::duration<double>(Clock::now() - start).count();
    if (r > 0) best = std::min(best, s);
  }
  return 2.0 * static_cast<double>(bytes) / best;
}

[[noreturn]] void usage(const char* why) {
  std::fprintf(
      stderr, "bench_gemm: %s\nusage: bench_gemm [--seconds S] [--rounds R] [--peaks FILE]\n", why);
  std::exit(2);
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 1.0;
  int rounds = 5;
  std::string peaks_path;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (i + 1 >= argc) usage(("missing value after " + arg).c_str());
    if (arg == "--seconds")
      seconds = std::atof(argv[++i]);
    else if (arg == "--rounds")
      rounds = std::atoi(argv[++i]);
    else if (arg == "--peaks")
      peaks_path = argv[++i];
    else
      usage(("unknown option " + arg).c_str());
  }
  if (!(seconds > 0) || rounds < 1) usage("--seconds must be positive and --rounds at least 1");

  // The paper's layer GEMMs on a batch of 32 graphs (3200 nodes): k = 2 c_in for the invariant
  // models' [x, aggregate] W (4 x 32, 3 x 16, 2 x 8), one graph (100 nodes), and the baseline's
  // real products with its bias column (k = 2 c_in + 1).
  const std::vector<Case> cases = {
      {"complex<float>", 3200, 64, 32, false}, {"complex<float>", 3200, 64, 32, true},
      {"complex<float>", 3200, 32, 16, false}, {"complex<float>", 3200, 16, 8, false},
      {"complex<float>", 100, 64, 32, false},  {"float", 3200, 64, 32, false},
      {"float", 3200, 65, 32, false},          {"float", 3200, 64, 32, true},
      {"float", 3200, 33, 16, false},
  };
  std::printf(
      "GEMM [m, k] x [k, n], one thread: core::matmul against plain Eigen "
      "(c.noalias() = a * b), best of %d alternating rounds\n",
      rounds);
  std::printf("%-15s %-20s %14s %14s %7s\n", "type", "m x k x n", "cvgnn GFLOP/s", "Eigen GFLOP/s",
              "ratio");
  double peak_flops = 0;
  for (const Case& c : cases) {
    const bool complex_type = std::strcmp(c.type, "float") != 0;
    std::function<void()> library, plain;
    if (complex_type) {
      library = c.backward ? library_forward_backward<cfloat>(c.m, c.k, c.n)
                           : library_forward<cfloat>(c.m, c.k, c.n);
      plain = c.backward ? plain_eigen::forward_backward<cfloat>(c.m, c.k, c.n)
                         : plain_eigen::forward<cfloat>(c.m, c.k, c.n);
    } else {
      library = c.backward ? library_forward_backward<float>(c.m, c.k, c.n)
                           : library_forward<float>(c.m, c.k, c.n);
      plain = c.backward ? plain_eigen::forward_backward<float>(c.m, c.k, c.n)
                         : plain_eigen::forward<float>(c.m, c.k, c.n);
    }
    // A complex multiply-add is 8 real flops; forward + backward is three products.
    const double flops =
        (complex_type ? 8.0 : 2.0) * static_cast<double>(c.m * c.k * c.n) * (c.backward ? 3 : 1);
    const Pair t = time_alternating(library, plain, seconds, rounds);
    const double library_rate = flops / t.library, plain_rate = flops / t.plain;
    char shape[64];
    std::snprintf(shape, sizeof shape, "%lldx%lldx%lld%s", static_cast<long long>(c.m),
                  static_cast<long long>(c.k), static_cast<long long>(c.n),
                  c.backward ? " fwd+bwd" : "");
    std::printf("%-15s %-20s %14.1f %14.1f %6.0f%%\n", c.type, shape, library_rate / 1e9,
                plain_rate / 1e9, 100.0 * library_rate / plain_rate);
    std::fflush(stdout);
    if (complex_type && c.m == 3200 && c.k == 64 && c.n == 32 && !c.backward)
      peak_flops = std::max(plain_rate, library_rate);
  }
  const double bandwidth = copy_bandwidth(int64_t{512} << 20, rounds);
  std::printf("copy bandwidth (memcpy of 512 MiB, bytes read + written): %.1f GB/s\n",
              bandwidth / 1e9);
  std::printf(
      "peaks for the floors: GEMM %.1f GFLOP/s (the faster of plain Eigen and core::matmul, "
      "complex<float> 3200x64x32), memory %.1f GB/s\n",
      peak_flops / 1e9, bandwidth / 1e9);
  if (!peaks_path.empty()) {
    const std::filesystem::path path(peaks_path), temp(peaks_path + ".tmp");
    {
      std::ofstream out(temp);
      out << "--gflops " << peak_flops / 1e9 << " --bandwidth " << bandwidth / 1e9 << "\n";
      if (!out) {
        std::fprintf(stderr, "bench_gemm: cannot write %s\n", temp.c_str());
        return 1;
      }
    }
    std::filesystem::rename(temp, path);
  }
  return 0;
}
