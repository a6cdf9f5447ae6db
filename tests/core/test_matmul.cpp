// Products are row-invariant: a row of matmul(x, w) or matmul_concat(a, b, w)
// depends on that row of the inputs and on w alone, bit for bit, whatever the row count and the
// row's position (so a swarm split over ranks acts as the whole swarm does). Also their accuracy
// against a long-double reference, across shapes around the kernel's tile edges, and the same
// for their gradients.
#include <catch2/catch.hpp>
#include <cmath>
#include <complex>
#include <cstring>

#include "cvgnn/core/ops.h"
#include "cvgnn/core/random.h"
#include "cvgnn/core/thread_pool.h"
#include "support/core_support.h"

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

namespace {
// The backward (PyTorch's rule, grad_a = G w^H, grad_w = a^H G) against long-double sums, for
// matmul_concat([a, b], w) with a random seed G; and the gradients' bits at 1 and 2 threads.
template <class T>
void check_gradients(Generator& gen) {
  using R = real_t<T>;
  for (int trial = 0; trial < 80; ++trial) {
    // Rows across the pool's row blocks now and then (2048 rows and more are split).
    const bool tall = trial % 20 == 0;  // narrow, so that the reference sums stay quick
    const int64_t m =
        tall ? 2048 + int64_t(gen.below(1500)) : int64_t(gen.below(trial % 3 ? 40 : 300));
    const int64_t k1 = int64_t(gen.below(tall ? 10 : 40)), k2 = int64_t(gen.below(tall ? 10 : 40));
    const int64_t n = 1 + int64_t(gen.below(tall ? 20 : (trial % 4 ? 40 : 70)));
    INFO("m " << m << ", k " << k1 << " + " << k2 << ", n " << n);
    const auto a = Tensor<T>::randn(Shape{m, k1}, gen), b = Tensor<T>::randn(Shape{m, k2}, gen);
    const auto w = Tensor<T>::randn(Shape{k1 + k2, n}, gen);
    const auto seed = Tensor<T>::randn(Shape{m, n}, gen);
    auto gradients = [&](int threads) {
      ScopedThreadCount scoped(threads);
      Variable<T> va(a, true), vb(b, true), vw(w, true);
      matmul_concat(va, vb, vw).backward(seed);
      return std::vector<Tensor<T>>{va.grad(), vb.grad(), vw.grad()};
    };
    const auto one = gradients(1), two = gradients(2);
    for (int i = 0; i < 3; ++i) CHECK(same_bits(one[i].data(), two[i].data(), one[i].numel()));
    auto x_at = [&](int64_t i, int64_t k) {
      return wide(k < k1 ? a.data()[i * k1 + k] : b.data()[i * k2 + k - k1]);
    };
    auto got_x = [&](int64_t i, int64_t k) {
      return wide(k < k1 ? one[0].data()[i * k1 + k] : one[1].data()[i * k2 + k - k1]);
    };
    double worst_x = 0, worst_w = 0;
    for (int64_t i = 0; i < m; ++i)
      for (int64_t k = 0; k < k1 + k2; ++k) {
        std::complex<long double> ref = 0;
        long double scale = 0;
        for (int64_t j = 0; j < n; ++j) {
          const auto g = wide(seed.data()[i * n + j]), v = std::conj(wide(w.data()[k * n + j]));
          ref += g * v;
          scale += std::abs(g) * std::abs(v);
        }
        worst_x = std::max(worst_x, double(std::abs(ref - got_x(i, k)) / (scale + 1e-30L)));
      }
    for (int64_t k = 0; k < k1 + k2; ++k)
      for (int64_t j = 0; j < n; ++j) {
        std::complex<long double> ref = 0;
        long double scale = 0;
        for (int64_t i = 0; i < m; ++i) {
          const auto x = std::conj(x_at(i, k)), g = wide(seed.data()[i * n + j]);
          ref += x * g;
          scale += std::abs(x) * std::abs(g);
        }
        worst_w = std::max(
            worst_w, double(std::abs(ref - wide(one[2].data()[k * n + j])) / (scale + 1e-30L)));
      }
    CHECK(worst_x < 50 * std::numeric_limits<R>::epsilon());
    CHECK(worst_w < 50 * std::sqrt(double(m) + 1) * std::numeric_limits<R>::epsilon());
    // grad_a is row-invariant too: a run of rows' gradient alone gives the same bits.
    if (m > 0 && k1 > 0) {
      const int64_t begin = int64_t(gen.below(uint64_t(m)));
      const int64_t count = 1 + int64_t(gen.below(uint64_t(m - begin)));
      Variable<T> va(rows_subset(a, begin, count), true);
      matmul(va, Variable<T>(rows_subset(w, 0, k1), true))
          .backward(rows_subset(seed, begin, count));
      CHECK(same_bits(va.grad().data(), one[0].data() + begin * k1, count * k1));
    }
  }
}
}  // namespace

TEST_CASE("a product's gradients are accurate and the same at any thread count", "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7303);
  check_gradients<float>(gen);
  check_gradients<double>(gen);
  check_gradients<cfloat>(gen);
  check_gradients<cdouble>(gen);
}

namespace {
template <class T>
void check_parts_against_concatenation(Generator& gen) {
  for (int trial = 0; trial < 60; ++trial) {
    const int64_t count = 1 + int64_t(gen.below(4)), m = int64_t(gen.below(trial % 5 ? 30 : 200));
    // Rows of 8k entries are whole vectors in every build: the weight gradient's own kernel,
    // bit for bit. Other widths may take Eigen's GEMM for it (docs/engine.md): close, not equal.
    // So are rows of at most 16 bytes (fewer reals than half a vector, or exactly half).
    const bool whole = trial % 2 == 0, narrow = trial % 4 == 1;
    const int64_t n = whole    ? 8 * (1 + int64_t(gen.below(4)))
                      : narrow ? 1 + int64_t(gen.below(16 / sizeof(T)))
                               : 1 + int64_t(gen.below(40));
    std::vector<Tensor<T>> values;
    int64_t depth = 0;
    for (int64_t q = 0; q < count; ++q) {
      const int64_t k = int64_t(gen.below(trial % 3 ? 6 : 20));  // a part may be empty
      values.push_back(Tensor<T>::randn(Shape{m, k}, gen));
      depth += k;
    }
    const auto w = Tensor<T>::randn(Shape{depth, n}, gen);
    const auto seed = Tensor<T>::randn(Shape{m, n}, gen);
    INFO("parts " << count << ", m " << m << ", depth " << depth << ", n " << n);
    std::vector<Variable<T>> fused_parts, plain_parts;
    for (const auto& v : values) {
      fused_parts.emplace_back(v, true);
      plain_parts.emplace_back(v, true);
    }
    Variable<T> fused_w(w, true), plain_w(w, true);
    auto fused = matmul_concat(fused_parts, fused_w);
    auto plain = matmul(concat(plain_parts, 1), plain_w);
    CHECK(same_bits(fused.value().data(), plain.value().data(), m * n));
    fused.backward(seed);
    plain.backward(seed);
    for (int64_t q = 0; q < count; ++q)
      CHECK(
          same_bits(fused_parts[q].grad().data(), plain_parts[q].grad().data(), values[q].numel()));
    if (whole || n * int64_t(sizeof(T)) <= 16) {
      CHECK(same_bits(fused_w.grad().data(), plain_w.grad().data(), w.numel()));
    } else {
      const double tol = 100 * std::numeric_limits<real_t<T>>::epsilon() * (1 + std::sqrt(m));
      for (int64_t k = 0; k < w.numel(); ++k)
        CHECK(std::abs(wide(fused_w.grad()[k]) - wide(plain_w.grad()[k])) <=
              tol * (1 + std::abs(wide(plain_w.grad()[k]))));
    }
  }
}
}  // namespace

namespace {
// grad_w = a^H G column by column: the columns of a narrow G (fewer reals a row than half a
// vector: the across-k kernel) give the bits the same columns get inside a G of 8 columns
// (whole vectors: the kernel along G's columns), at any thread count.
template <class T>
void check_weight_gradient_columns(Generator& gen) {
  for (int trial = 0; trial < 40; ++trial) {
    const int64_t m = int64_t(gen.below(trial % 8 ? 60 : 3000));
    const int64_t k = 1 + int64_t(gen.below(trial % 3 ? 40 : 70));
    const int64_t n = 1 + int64_t(gen.below(uint64_t(std::max<size_t>(16 / sizeof(T), 1))));
    const int64_t wide_n = 8;
    INFO("m " << m << ", k " << k << ", n " << n);
    const auto a = Tensor<T>::randn(Shape{m, k}, gen);
    const auto seed_wide = Tensor<T>::randn(Shape{m, wide_n}, gen);
    Tensor<T> seed(Shape{m, n});
    for (int64_t i = 0; i < m; ++i)
      for (int64_t j = 0; j < n; ++j) seed.data()[i * n + j] = seed_wide.data()[i * wide_n + j];
    const auto narrow_grad = [&](int threads) {
      ScopedThreadCount scoped(threads);
      Variable<T> w(Tensor<T>::randn(Shape{k, n}, gen), true);
      matmul(Variable<T>(a), w).backward(seed);
      return w.grad();
    };
    Variable<T> w_wide(Tensor<T>::randn(Shape{k, wide_n}, gen), true);
    matmul(Variable<T>(a), w_wide).backward(seed_wide);
    const auto one = narrow_grad(1), two = narrow_grad(2);
    CHECK(same_bits(one.data(), two.data(), one.numel()));
    bool same = true;
    for (int64_t i = 0; i < k; ++i)
      same = same && same_bits(one.data() + i * n, w_wide.grad().data() + i * wide_n, n);
    CHECK(same);
  }
}
}  // namespace

namespace {
// The forward column by column: a narrow product (1 or 2 complex or 1 to 4 real columns: rows
// packed four to a vector for float) gives the bits its columns get inside a product of 24 columns
// (the kernel along w's columns), for 1 to 3 parts of any depth (0 and odd included), row
// counts around the packed tiles' 4 and 24, operands larger than the caches (trial 5: the
// kernel then prefetches), at 1 and 2 threads.
template <class T>
void check_product_columns(Generator& gen) {
  for (int trial = 0; trial < 60; ++trial) {
    const bool from_memory = trial == 5;  // > 2 MiB of operands
    const int64_t m = from_memory       ? 12000 + int64_t(gen.below(500))
                      : trial % 10 == 0 ? 2048 + int64_t(gen.below(3000))
                                        : int64_t(gen.below(trial % 2 ? 30 : 130));
    const int parts = from_memory ? 3 : 1 + int(gen.below(3));
    std::vector<int64_t> depth(static_cast<size_t>(parts));
    int64_t total = 0;
    for (auto& d : depth)
      total += d =
          from_memory ? 12 + int64_t(gen.below(8)) : int64_t(gen.below(trial % 3 ? 20 : 5));
    const int64_t n = 1 + int64_t(gen.below(is_complex_v<T> ? 2 : 4)), wide_n = 24;
    INFO("m " << m << ", parts " << parts << ", depth " << total << ", n " << n);
    std::vector<Variable<T>> xs;
    for (int64_t d : depth) xs.emplace_back(Tensor<T>::randn(Shape{m, d}, gen));
    const auto w_wide = Tensor<T>::randn(Shape{total, wide_n}, gen);
    Tensor<T> w(Shape{total, n});
    for (int64_t k = 0; k < total; ++k)
      for (int64_t j = 0; j < n; ++j) w.data()[k * n + j] = w_wide.data()[k * wide_n + j];
    const auto wide = matmul_concat(xs, Variable<T>(w_wide)).value();
    const auto narrow = [&](int threads) {
      ScopedThreadCount scoped(threads);
      return matmul_concat(xs, Variable<T>(w)).value();
    };
    const auto one = narrow(1), two = narrow(2);
    CHECK(same_bits(one.data(), two.data(), one.numel()));
    bool same = true;
    for (int64_t i = 0; i < m; ++i)
      same = same && same_bits(one.data() + i * n, wide.data() + i * wide_n, n);
    CHECK(same);
  }
}
}  // namespace

TEST_CASE("a product's columns do not depend on how many columns w has", "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7306);
  check_product_columns<float>(gen);
  check_product_columns<double>(gen);
  check_product_columns<cfloat>(gen);
  check_product_columns<cdouble>(gen);
}

TEST_CASE("a weight gradient's columns do not depend on how many columns G has", "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7305);
  check_weight_gradient_columns<float>(gen);
  check_weight_gradient_columns<double>(gen);
  check_weight_gradient_columns<cfloat>(gen);
  check_weight_gradient_columns<cdouble>(gen);
}

TEST_CASE("matmul_concat of 1 to 4 parts is matmul of their concatenation", "[matmul]") {
  CVGNN_PROPERTY_GENERATOR(gen, 7304);
  check_parts_against_concatenation<float>(gen);
  check_parts_against_concatenation<double>(gen);
  check_parts_against_concatenation<cfloat>(gen);
  check_parts_against_concatenation<cdouble>(gen);
  using V = Variable<float>;
  const V a(Tensor<float>::zeros(Shape{3, 2})), b(Tensor<float>::zeros(Shape{4, 1}));
  CHECK_THROWS_WITH(matmul_concat<float>({a, b}, V(Tensor<float>::zeros(Shape{3, 2}))),
                    Catch::Contains("matmul_concat: parts [3, 2], [4, 1], and w [3, 2] are not "
                                    "1 to 4 parts [m, k_q] and w [sum of k_q, n]"));
  CHECK_THROWS_WITH(matmul_concat<float>({a, a, a}, V(Tensor<float>::zeros(Shape{5, 2}))),
                    Catch::Contains("are not 1 to 4 parts"));
  CHECK_THROWS_WITH(matmul_concat<float>({a, a, a, a, a}, V(Tensor<float>::zeros(Shape{10, 2}))),
                    Catch::Contains("are not 1 to 4 parts"));
  CHECK_THROWS_WITH(matmul_concat<float>({}, V(Tensor<float>::zeros(Shape{0, 2}))),
                    Catch::Contains("are not 1 to 4 parts"));
}
