// Tensor creation, access, reshaping, slicing, concatenation and printing.
#include <sstream>
#include <vector>

#include "cvgnn/core/storage.h"
#include "cvgnn/core/tensor.h"
#include "support/core_support.h"

using namespace cvgnn::core;

TEST_CASE("tensor creation and shape queries", "[tensor]") {
  auto z = Tensor<double>::zeros({2, 3});
  CHECK(z.shape() == Shape{2, 3});
  CHECK(z.rank() == 2);
  CHECK(z.numel() == 6);
  CHECK(z.dim(-1) == 3);
  for (int64_t i = 0; i < z.numel(); ++i) CHECK(z[i] == 0.0);

  auto o = Tensor<cfloat>::ones({4});
  for (int64_t i = 0; i < 4; ++i) CHECK(o[i] == cfloat(1, 0));

  auto f = Tensor<cdouble>::full({2, 2}, cdouble(1, -2));
  CHECK(f.at({1, 0}) == cdouble(1, -2));

  auto v = Tensor<float>::from_values({2, 2}, {1, 2, 3, 4});
  CHECK(v.at({0, 1}) == 2.0f);
  CHECK(v.at({1, 0}) == 3.0f);

  auto s = Tensor<double>::scalar(5.0);
  CHECK(s.rank() == 0);
  CHECK(s.numel() == 1);
  CHECK(s.item() == 5.0);

  Tensor<double> empty(Shape{0, 4});
  CHECK(empty.numel() == 0);
}

TEST_CASE("seeded random tensors reproduce and have the requested moments", "[tensor]") {
  Generator g1(42), g2(42), g3(43);
  auto a = Tensor<double>::randn({1000}, g1);
  auto b = Tensor<double>::randn({1000}, g2);
  auto c = Tensor<double>::randn({1000}, g3);
  CHECK(a.storage() == b.storage());
  CHECK(a.storage() != c.storage());

  Generator gen(7);
  auto z = Tensor<cdouble>::randn({20000}, gen, 2.0);
  double mean_re = 0, power = 0;
  for (auto x : z.storage()) {
    mean_re += x.real();
    power += std::norm(x);
  }
  mean_re /= z.numel();
  power /= z.numel();
  CHECK(std::abs(mean_re) < 0.05);
  CHECK(power == Approx(4.0).epsilon(0.05));  // E|z|^2 = stddev^2

  auto u = Tensor<float>::uniform({5000}, gen, -1.0, 3.0);
  for (auto x : u.storage()) {
    CHECK(x >= -1.0f);
    CHECK(x < 3.0f);
  }
}

TEST_CASE("reshape, transpose, slice and concat move the right elements", "[tensor]") {
  auto t = Tensor<double>::from_values({2, 3}, {1, 2, 3, 4, 5, 6});
  auto r = t.reshape({3, 2});
  CHECK(r.at({2, 1}) == 6.0);
  auto tt = t.transpose();
  CHECK(tt.shape() == Shape{3, 2});
  CHECK(tt.at({2, 0}) == 3.0);
  CHECK(tt.at({0, 1}) == 4.0);

  auto s = Tensor<double>::from_values({3, 2}, {1, 2, 3, 4, 5, 6}).slice(1, 3);
  CHECK(s.shape() == Shape{2, 2});
  CHECK(s.at({0, 0}) == 3.0);
  CHECK(s.at({1, 1}) == 6.0);

  auto a = Tensor<double>::from_values({2, 1}, {1, 2});
  auto b = Tensor<double>::from_values({2, 2}, {3, 4, 5, 6});
  auto c1 = Tensor<double>::concat({a, b}, 1);
  CHECK(c1.shape() == Shape{2, 3});
  CHECK(c1.to_vector() == std::vector<double>{1, 3, 4, 2, 5, 6});
  auto c0 = Tensor<double>::concat({b, b}, 0);
  CHECK(c0.shape() == Shape{4, 2});
  CHECK(c0.at({3, 1}) == 6.0);
}

TEST_CASE("printing shows dtype, shape and values", "[tensor]") {
  auto t = Tensor<cdouble>::from_values({2}, {cdouble(1, 2), cdouble(3, -4)});
  std::ostringstream os;
  os << t;
  CHECK(os.str() == "Tensor<complex128>[2] [1+2i, 3-4i]");
  auto big = Tensor<double>::zeros({100});
  CHECK(big.to_string().find("...") != std::string::npos);
}

TEST_CASE("tensor misuse throws errors naming the problem", "[tensor][errors]") {
  auto t = Tensor<double>::zeros({2, 3});
  CHECK_THROWS_WITH(t.at({2, 0}),
                    Catch::Contains("index 2 out of range") && Catch::Contains("[2, 3]"));
  CHECK_THROWS_WITH(t.at({0}), Catch::Contains("1 indices"));
  CHECK_THROWS_WITH(t.reshape({4, 2}), Catch::Contains("[2, 3]") && Catch::Contains("[4, 2]"));
  CHECK_THROWS_WITH(t.slice(1, 3), Catch::Contains("out of range"));
  CHECK_THROWS_WITH(t.item(), Catch::Contains("6 elements"));
  CHECK_THROWS_WITH(Tensor<double>::concat({t, Tensor<double>::zeros({3, 3})}, 1),
                    Catch::Contains("does not match"));
  CHECK_THROWS_WITH(Tensor<double>(Shape{2}, std::vector<double>{1, 2, 3}),
                    Catch::Contains("3 values"));
  CHECK_THROWS_WITH((Shape{1, 2, 3, 4, 5, 6, 7}), Catch::Contains("rank 7"));
  CHECK_THROWS_WITH(Shape({-1}), Catch::Contains("negative"));
  CHECK_THROWS_WITH(t.transpose().reshape({6}).transpose(), Catch::Contains("2-D"));
}

TEST_CASE("zeros stay zeros when the storage cache hands back a used block", "[tensor]") {
  // Blocks of at least 16 KiB are cached per thread; fill one with garbage, free it, and ask for
  // the same size again (the cache returns the same block).
  const Shape shape{64, 64};
  const void* reused = nullptr;
  {
    auto used = Tensor<cfloat>::uninitialized(shape);
    for (int64_t i = 0; i < used.numel(); ++i) used[i] = cfloat(7, -3);
    reused = used.data();
  }
  const Tensor<cfloat> fresh(shape);
  CHECK(fresh.data() == reused);  // the test is only meaningful if the block was reused
  for (int64_t i = 0; i < fresh.numel(); ++i) REQUIRE(fresh[i] == cfloat(0, 0));
  {
    auto used = Tensor<double>::full({4096}, 5.0);
    (void)used;
  }
  const auto zeros = Tensor<double>::zeros({4096});
  for (int64_t i = 0; i < zeros.numel(); ++i) REQUIRE(zeros[i] == 0.0);
}

TEST_CASE("the storage cache keeps a large step's blocks: 16 of the largest block, past 1 GiB",
          "[tensor][storage]") {
  storage_cache_clear();
  // 13 blocks of 80 MiB live at once (1040 MiB), then all freed: a fixed 1 GiB bound would
  // return the last one to the system; 16 x 80 MiB keeps them all for the next step's reuse.
  const std::size_t block = std::size_t(80) << 20;
  {
    std::vector<Tensor<float>> live;
    for (int k = 0; k < 13; ++k)
      live.push_back(Tensor<float>::uninitialized({int64_t(block / sizeof(float))}));
  }
  CHECK(storage_cache_bytes() == 13 * block);
  // The next allocation of that size reuses a cached block.
  {
    const auto again = Tensor<float>::uninitialized({int64_t(block / sizeof(float))});
    CHECK(storage_cache_bytes() == 12 * block);
  }
  storage_cache_clear();
  CHECK(storage_cache_bytes() == 0);
}
