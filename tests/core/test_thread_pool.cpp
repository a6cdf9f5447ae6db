// core/thread_pool.h: the block split, the thread count and its validation, determinism of
// reductions across thread counts (the pool's and the broadcast ops' gradient sums), nested
// loops, exceptions.
#include <algorithm>
#include <atomic>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <string>
#include <thread>
#include <vector>

#include "cvgnn/core/error.h"
#include "cvgnn/core/ops.h"
#include "cvgnn/core/random.h"
#include "cvgnn/core/thread_pool.h"
#include "support/core_support.h"

using namespace cvgnn;

TEST_CASE("parallel_for covers every index exactly once in fixed blocks", "[thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9101);
  for (int threads : {1, 2, 3, 5, 9}) {  // 9: more shares than fit on the stack
    core::set_num_threads(threads);
    for (int trial = 0; trial < 200; ++trial) {
      const int64_t n = trial < 3 ? trial : int64_t(gen.below(5000));
      const int64_t grain = 1 + int64_t(gen.below(trial % 2 ? 7 : 600));
      std::vector<int> hits(size_t(n), 0);
      std::vector<int64_t> block_of(size_t(n), -1);
      core::parallel_for_blocks(n, grain, [&](int64_t b, int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          ++hits[size_t(i)];
          block_of[size_t(i)] = b;
        }
      });
      INFO("threads " << threads << ", n " << n << ", grain " << grain);
      for (int64_t i = 0; i < n; ++i) {
        REQUIRE(hits[size_t(i)] == 1);
        REQUIRE(block_of[size_t(i)] == i / grain);  // boundaries from n and grain only
      }
    }
  }
}

TEST_CASE("a held-up block does not hold up the rest of its thread's share", "[thread_pool]") {
  // Each task starts on its own contiguous share of the blocks; the others take what is left of
  // it. Block 0 (the caller's share) waits until some other block of that share has run: only a
  // thread taking over the share can run it while block 0 waits (else this times out).
  cvgnn::testing::ThreadCountGuard guard;
  for (int threads : {2, 3}) {
    core::set_num_threads(threads);
    const int64_t blocks = 64;
    std::atomic<bool> other_ran{false}, timed_out{false};
    std::vector<int> runs(size_t(blocks), 0);
    core::parallel_for_blocks(blocks, 1, [&](int64_t b, int64_t, int64_t) {
      ++runs[size_t(b)];
      if (b == 0) {
        const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(20);
        while (!other_ran.load() && !(timed_out = std::chrono::steady_clock::now() > give_up))
          std::this_thread::yield();
      } else if (b < blocks / threads) {
        other_ran = true;
      }
    });
    INFO("threads " << threads);
    CHECK_FALSE(timed_out.load());
    CHECK(std::all_of(runs.begin(), runs.end(), [](int r) { return r == 1; }));
  }
}

TEST_CASE("parallel_reduce gives the same bits at 1, 2 and 3 threads", "[thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9102);
  for (int trial = 0; trial < 20; ++trial) {
    const int64_t n = int64_t(gen.below(200000));
    std::vector<float> x(static_cast<size_t>(n));
    for (float& v : x) v = float(gen.normal() * std::exp(4 * gen.uniform()));
    std::vector<float> totals;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      totals.push_back(core::parallel_reduce(
          n, 4096, 0.0f,
          [&](int64_t begin, int64_t end) {
            float s = 0;
            for (int64_t i = begin; i < end; ++i) s += x[size_t(i)];
            return s;
          },
          [](float a, float b) { return a + b; }));
    }
    INFO("n " << n);
    REQUIRE(std::memcmp(&totals[0], &totals[1], sizeof(float)) == 0);
    REQUIRE(std::memcmp(&totals[0], &totals[2], sizeof(float)) == 0);
  }
}

TEST_CASE("nested parallel_for runs inline and completes", "[thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  core::set_num_threads(2);
  std::vector<int64_t> sums(64, 0);
  std::atomic<int> outside_region{0};  // Catch's assertions are not thread-safe: counted here
  core::parallel_for(64, 1, [&](int64_t begin, int64_t end) {
    if (!core::in_parallel_region()) ++outside_region;
    for (int64_t i = begin; i < end; ++i)
      core::parallel_for(1000, 10, [&](int64_t b, int64_t e) {
        for (int64_t j = b; j < e; ++j) sums[size_t(i)] += j;
      });
  });
  REQUIRE(outside_region == 0);
  for (int64_t s : sums) REQUIRE(s == 999 * 1000 / 2);
  REQUIRE_FALSE(core::in_parallel_region());
  {
    core::SerialRegion serial;
    REQUIRE(core::in_parallel_region());
  }
  REQUIRE_FALSE(core::in_parallel_region());
}

TEST_CASE("an exception in a block reaches the caller, the lowest block's first", "[thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  for (int threads : {1, 2}) {
    core::set_num_threads(threads);
    try {
      core::parallel_for_blocks(100, 1, [](int64_t b, int64_t, int64_t) {
        if (b == 37 || b == 80) throw core::Error("block " + std::to_string(b));
      });
      FAIL("no exception");
    } catch (const core::Error& e) {
      REQUIRE(std::string(e.what()) == "block 37");
    }
    // The pool still works afterwards.
    int64_t count = 0;
    core::parallel_for(10, 1, [&](int64_t begin, int64_t end) {
      if (end - begin != 1) throw core::Error("blocks of one");
    });
    count = core::parallel_reduce(
        10, 3, int64_t(0), [](int64_t b, int64_t e) { return e - b; },
        [](int64_t a, int64_t b) { return a + b; });
    REQUIRE(count == 10);
  }
}

TEST_CASE("thread counts are validated", "[thread_pool]") {
  cvgnn::testing::ThreadCountGuard guard;
  REQUIRE_THROWS_WITH(core::set_num_threads(0), Catch::Contains("not a thread count"));
  REQUIRE_THROWS_WITH(core::set_num_threads(-3), Catch::Contains("not a thread count"));
  REQUIRE_THROWS_WITH(core::set_num_threads(core::kMaxThreads + 1),
                      Catch::Contains("not a thread count"));
  core::set_num_threads(3);
  REQUIRE(core::num_threads() == 3);
  REQUIRE(core::parse_thread_count("4", "--threads") == 4);
  for (const char* bad : {"", "0", "-1", "two", "2x", " 2", "+2", "99999999999999999999", "1025"})
    REQUIRE_THROWS_WITH(core::parse_thread_count(bad, "--threads"),
                        Catch::Contains("--threads = '" + std::string(bad) + "'") &&
                            Catch::Contains("not a thread count"));
}

TEST_CASE("CVGNN_NUM_THREADS is read and validated", "[thread_pool]") {
  const char* saved = std::getenv("CVGNN_NUM_THREADS");
  const std::string saved_value = saved ? saved : "";
  ::unsetenv("CVGNN_NUM_THREADS");
  REQUIRE(core::threads_from_environment(7) == 7);
  ::setenv("CVGNN_NUM_THREADS", "3", 1);
  REQUIRE(core::threads_from_environment(7) == 3);
  ::setenv("CVGNN_NUM_THREADS", "lots", 1);
  REQUIRE_THROWS_WITH(
      core::threads_from_environment(7),
      Catch::Contains("CVGNN_NUM_THREADS = 'lots'") && Catch::Contains("not a thread count"));
  ::setenv("CVGNN_NUM_THREADS", "0", 1);
  REQUIRE_THROWS_AS(core::threads_from_environment(7), core::Error);
  if (saved)
    ::setenv("CVGNN_NUM_THREADS", saved_value.c_str(), 1);
  else
    ::unsetenv("CVGNN_NUM_THREADS");
}

TEST_CASE("broadcast ops and their gradient sums are right and the same at 1, 2 and 3 threads",
          "[thread_pool][broadcast]") {
  // y = a + bias + col * row over [N, C]; L = sum(y * w). Then grad_bias[j] = sum_i w[i, j],
  // grad_col[i] = sum_j w[i, j] row[j], grad_row[j] = sum_i w[i, j] col[i]. N reaches several
  // of sum_to's fixed chunks (32768 elements) and of the elementwise blocks.
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9107);
  for (int trial = 0; trial < 24; ++trial) {
    const int64_t n = trial == 0 ? 0 : trial == 1 ? 1 : int64_t(gen.below(9000));
    const int64_t c = 1 + int64_t(gen.below(trial % 3 == 0 ? 3 : 40));
    const bool flat_bias = trial % 2 == 0;  // bias [C], else [1, C]
    INFO("trial " << trial << ": N = " << n << ", C = " << c);
    const auto a = core::Tensor<float>::randn({n, c}, gen);
    const auto w = core::Tensor<float>::randn({n, c}, gen);
    const auto bias =
        core::Tensor<float>::randn(flat_bias ? core::Shape{c} : core::Shape{1, c}, gen);
    const auto col = core::Tensor<float>::randn({n, 1}, gen);
    const auto row = core::Tensor<float>::randn({1, c}, gen);
    std::vector<std::vector<core::Tensor<float>>> results;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      core::Variable<float> va(a, true), vb(bias, true), vc(col, true), vr(row, true);
      // The bias on either side of the add (both orders of broadcast_apply).
      const core::Variable<float> y = (trial % 4 < 2 ? va + vb : vb + va) + vc * vr;
      core::sum(y * core::Variable<float>(w)).backward();
      results.push_back({y.value(), va.grad(), vb.grad(), vc.grad(), vr.grad()});
    }
    for (size_t t = 1; t < results.size(); ++t)
      for (size_t k = 0; k < results[0].size(); ++k) {
        INFO("threads " << t + 1 << ", tensor " << k);
        REQUIRE(results[t][k].to_vector() == results[0][k].to_vector());
      }
    const auto& r = results[0];
    int64_t wrong_values = 0, wrong_grads = 0;  // elementwise: exact
    for (int64_t i = 0; i < n; ++i)
      for (int64_t j = 0; j < c; ++j) {
        wrong_values += r[0][i * c + j] != (a[i * c + j] + bias[j]) + col[i] * row[j];
        wrong_grads += r[1][i * c + j] != w[i * c + j];
      }
    REQUIRE(wrong_values == 0);
    REQUIRE(wrong_grads == 0);
    // The bias gradient is sum_to's documented sum, bit for bit: chunks of 32768 / C rows, each
    // summed from zero in row order, then the chunks' sums added in order.
    const int64_t chunk = std::max<int64_t>(1, core::kElementsPerBlock / c);
    int64_t wrong_order = 0;
    for (int64_t j = 0; j < c; ++j) {
      float total = 0;
      for (int64_t first = 0; first < n; first += chunk) {
        float part = 0;
        for (int64_t i = first; i < std::min(n, first + chunk); ++i) part += w[i * c + j];
        total += part;
      }
      wrong_order += r[2][j] != total;
    }
    REQUIRE(wrong_order == 0);
    int64_t inaccurate = 0;
    for (int64_t j = 0; j < c; ++j) {
      double bias_sum = 0, row_sum = 0, scale = 0;
      for (int64_t i = 0; i < n; ++i) {
        bias_sum += w[i * c + j];
        row_sum += double(w[i * c + j]) * col[i];
        scale += std::abs(double(w[i * c + j])) * (1 + std::abs(double(col[i])));
      }
      inaccurate += std::abs(r[2][j] - bias_sum) > 1e-5 * (1 + scale);
      inaccurate += std::abs(r[4][j] - row_sum) > 1e-5 * (1 + scale);
    }
    for (int64_t i = 0; i < n; ++i) {
      double col_sum = 0, scale = 0;
      for (int64_t j = 0; j < c; ++j) {
        col_sum += double(w[i * c + j]) * row[j];
        scale += std::abs(double(w[i * c + j]) * row[j]);
      }
      inaccurate += std::abs(r[3][i] - col_sum) > 1e-5 * (1 + scale);
    }
    REQUIRE(inaccurate == 0);
  }
}

TEST_CASE("three-axis broadcasts are right and the same at 1, 2 and 3 threads",
          "[thread_pool][broadcast]") {
  // y = x * s + t with x [B, N, C], s [B, 1, C], t [1, N, 1]: rows over two outer axes, split
  // into blocks that start mid-way through the outer index (the odometer's seek).
  cvgnn::testing::ThreadCountGuard guard;
  CVGNN_PROPERTY_GENERATOR(gen, 9109);
  for (int trial = 0; trial < 12; ++trial) {
    const int64_t batch = 1 + int64_t(gen.below(5)), n = int64_t(gen.below(3000)),
                  c = 1 + int64_t(gen.below(12));
    INFO("trial " << trial << ": B = " << batch << ", N = " << n << ", C = " << c);
    const auto x = core::Tensor<float>::randn({batch, n, c}, gen);
    const auto scale = core::Tensor<float>::randn({batch, 1, c}, gen);
    const auto shift = core::Tensor<float>::randn({1, n, 1}, gen);
    const auto w = core::Tensor<float>::randn({batch, n, c}, gen);
    std::vector<std::vector<core::Tensor<float>>> results;
    for (int threads : {1, 2, 3}) {
      core::set_num_threads(threads);
      core::Variable<float> vx(x, true), vs(scale, true), vt(shift, true);
      const core::Variable<float> y = vx * vs + vt;
      core::sum(y * core::Variable<float>(w)).backward();
      results.push_back({y.value(), vx.grad(), vs.grad(), vt.grad()});
    }
    for (size_t t = 1; t < results.size(); ++t)
      for (size_t k = 0; k < results[0].size(); ++k) {
        INFO("threads " << t + 1 << ", tensor " << k);
        REQUIRE(results[t][k].to_vector() == results[0][k].to_vector());
      }
    const auto& r = results[0];
    int64_t wrong = 0, inaccurate = 0;
    std::vector<double> grad_scale(size_t(batch * c), 0.0), grad_shift(size_t(n), 0.0);
    std::vector<double> size_scale(grad_scale.size(), 0.0), size_shift(grad_shift.size(), 0.0);
    for (int64_t b = 0; b < batch; ++b)
      for (int64_t i = 0; i < n; ++i)
        for (int64_t j = 0; j < c; ++j) {
          const int64_t at = (b * n + i) * c + j;
          wrong += r[0][at] != x[at] * scale[b * c + j] + shift[i];  // elementwise: exact
          wrong += r[1][at] != w[at] * scale[b * c + j];
          grad_scale[size_t(b * c + j)] += double(w[at]) * x[at];
          size_scale[size_t(b * c + j)] += std::abs(double(w[at]) * x[at]);
          grad_shift[size_t(i)] += w[at];
          size_shift[size_t(i)] += std::abs(double(w[at]));
        }
    for (size_t k = 0; k < grad_scale.size(); ++k)
      inaccurate += std::abs(r[2][int64_t(k)] - grad_scale[k]) > 1e-5 * (1 + size_scale[k]);
    for (size_t k = 0; k < grad_shift.size(); ++k)
      inaccurate += std::abs(r[3][int64_t(k)] - grad_shift[k]) > 1e-5 * (1 + size_shift[k]);
    REQUIRE(wrong == 0);
    REQUIRE(inaccurate == 0);
  }
}
