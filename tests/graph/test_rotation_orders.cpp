// RotationOrders: construction normalises blocks, parse / to_string round-trip, per-channel
// queries, negation and concatenation, and every error path.
#include "cvgnn/graph/rotation_orders.h"

#include "cvgnn/core/error.h"
#include "support/graph_support.h"

using Catch::Contains;
using cvgnn::core::Error;
using cvgnn::graph::OrderBlock;
using cvgnn::graph::RotationOrders;

TEST_CASE("RotationOrders drops empty blocks and merges adjacent equal orders", "[orders]") {
  const RotationOrders a({{2, 1}, {0, 5}, {3, 1}, {1, 0}});
  CHECK(a.blocks() == std::vector<OrderBlock>{{5, 1}, {1, 0}});
  CHECK(a.dim() == 6);
  CHECK(a == RotationOrders::parse("5x1+1x0"));
  CHECK(a.channel_orders() == std::vector<int>{1, 1, 1, 1, 1, 0});
  CHECK(a.order(0) == 1);
  CHECK(a.order(5) == 0);
  CHECK_FALSE(a.is_invariant());
  CHECK_FALSE(a.is_uniform(1));
  // Non-adjacent equal orders stay separate blocks: channel order matters.
  const RotationOrders b({{1, 1}, {1, 0}, {1, 1}});
  CHECK(b.blocks().size() == 3);
  CHECK(b.to_string() == "1x1+1x0+1x1");
}

TEST_CASE("RotationOrders with no channels", "[orders]") {
  const RotationOrders none;
  CHECK(none.dim() == 0);
  CHECK(none.blocks().empty());
  CHECK(none.is_invariant());
  CHECK(none.is_uniform(3));
  CHECK(none.to_string().empty());
  CHECK(RotationOrders::parse("") == none);
  CHECK(RotationOrders::parse("  ") == none);
  CHECK(RotationOrders({{0, 1}, {0, 2}}) == none);
  CHECK(RotationOrders::uniform(0, 4) == none);
  CHECK(none.negated() == none);
}

TEST_CASE("RotationOrders parses and prints its text form", "[orders]") {
  CHECK(RotationOrders::parse("3x1") == RotationOrders::uniform(3, 1));
  const RotationOrders mixed = RotationOrders::parse("2x0+4x1+1x-1");
  CHECK(mixed.blocks() == std::vector<OrderBlock>{{2, 0}, {4, 1}, {1, -1}});
  CHECK(mixed.to_string() == "2x0+4x1+1x-1");
  CHECK(RotationOrders::parse(" 2x0 + 4x1 ") == RotationOrders({{2, 0}, {4, 1}}));
  CHECK(RotationOrders::parse("1") == RotationOrders::uniform(1, 1));
  CHECK(RotationOrders::parse("2x+3") == RotationOrders::uniform(2, 3));
  // Round trip for many block lists.
  for (int a = -3; a <= 3; ++a)
    for (int b = -3; b <= 3; ++b) {
      const RotationOrders o({{int64_t(a + 3), a}, {2, b}, {1, a}});
      CHECK(RotationOrders::parse(o.to_string()) == o);
    }
}

TEST_CASE("RotationOrders negation, concatenation and uniformity", "[orders]") {
  const RotationOrders a = RotationOrders::parse("2x1+1x0+3x-2");
  CHECK(a.negated() == RotationOrders::parse("2x-1+1x0+3x2"));
  CHECK(a.negated().negated() == a);
  const RotationOrders b = RotationOrders::parse("1x-2+2x4");
  const RotationOrders ab = a + b;
  CHECK(ab == RotationOrders::parse("2x1+1x0+4x-2+2x4"));
  CHECK(ab.dim() == a.dim() + b.dim());
  std::vector<int> expected = a.channel_orders();
  for (int k : b.channel_orders()) expected.push_back(k);
  CHECK(ab.channel_orders() == expected);
  CHECK(RotationOrders::uniform(4, 0).is_invariant());
  CHECK(RotationOrders::uniform(4, 1).is_uniform(1));
  CHECK_FALSE(RotationOrders::uniform(4, 1).is_uniform(-1));
}

TEST_CASE("RotationOrders rejects bad input with a clear message", "[orders][errors]") {
  CHECK_THROWS_AS(RotationOrders({{-1, 1}}), Error);
  CHECK_THROWS_WITH(RotationOrders({{2, 0}, {-1, 1}}), Contains("negative multiplicity"));
  CHECK_THROWS_WITH(RotationOrders::uniform(-2, 1), Contains("channels = -2 is negative"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1+ax0"), Contains("bad token 'ax0'"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1+3xq"), Contains("bad token '3xq'"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1+3xq"), Contains("the order is not an integer"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1++1x0"), Contains("bad token ''"));
  CHECK_THROWS_WITH(RotationOrders::parse("-2x1"), Contains("the multiplicity is negative"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1x1"), Contains("bad token '2x1x1'"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x"), Contains("bad token '2x'"));
  CHECK_THROWS_WITH(RotationOrders::parse("2x1+"), Contains("bad token ''"));
  const RotationOrders a = RotationOrders::parse("2x1");
  CHECK_THROWS_WITH(a.order(2), Contains("channel 2 is out of range for 2 channels (2x1)"));
  CHECK_THROWS_WITH(a.order(-1), Contains("channel -1 is out of range"));
}

namespace {
// Random orders: up to 6 blocks of multiplicity 0-4 and order -3..3 (empty ones included).
RotationOrders random_orders(cvgnn::core::Generator& gen) {
  std::vector<OrderBlock> blocks;
  for (uint64_t b = 0, n = gen.below(7); b < n; ++b)
    blocks.push_back({int64_t(gen.below(5)), int(gen.below(7)) - 3});
  return RotationOrders(std::move(blocks));
}
}  // namespace

TEST_CASE("RotationOrders bookkeeping agrees with the channel orders", "[orders][property]") {
  CVGNN_PROPERTY_GENERATOR(gen, 3701);
  for (int trial = 0; trial < 300; ++trial) {
    const RotationOrders x = random_orders(gen), y = random_orders(gen);
    const std::vector<int> kx = x.channel_orders(), ky = y.channel_orders();
    INFO("x = '" << x.to_string() << "', y = '" << y.to_string() << "'");
    // slices: contiguous, covering, each of its block's order.
    int64_t next = 0;
    for (const auto& s : x.slices()) {
      REQUIRE(s.begin == next);
      REQUIRE(s.size() > 0);
      for (int64_t c = s.begin; c < s.end; ++c) REQUIRE(kx[size_t(c)] == s.order);
      next = s.end;
    }
    REQUIRE(next == x.dim());
    // count and distinct_orders.
    int64_t total = 0;
    for (int k : x.distinct_orders()) {
      REQUIRE(x.count(k) == std::count(kx.begin(), kx.end(), k));
      total += x.count(k);
    }
    REQUIRE(total == x.dim());
    int max_abs = 0;
    for (int k : kx) max_abs = std::max(max_abs, std::abs(k));
    REQUIRE(x.max_abs_order() == max_abs);
    // slice.
    const int64_t begin = int64_t(gen.below(uint64_t(x.dim() + 1)));
    const int64_t end = begin + int64_t(gen.below(uint64_t(x.dim() - begin + 1)));
    REQUIRE(x.slice(begin, end).channel_orders() ==
            std::vector<int>(kx.begin() + begin, kx.begin() + end));
    // repeated and shifted.
    const int64_t times = int64_t(gen.below(4));
    std::vector<int> rep;
    for (int64_t t = 0; t < times; ++t) rep.insert(rep.end(), kx.begin(), kx.end());
    REQUIRE(x.repeated(times).channel_orders() == rep);
    const int a = int(gen.below(5)) - 2;
    const std::vector<int> shifted = x.shifted(a).channel_orders();
    for (size_t c = 0; c < kx.size(); ++c) REQUIRE(shifted[c] == kx[c] + a);
    // The product: channel c * dim(y) + d has order k(c) + k(d), and a product of channels of
    // those orders does transform with it.
    const std::vector<int> product = (x * y).channel_orders();
    REQUIRE(int64_t(product.size()) == x.dim() * y.dim());
    const double delta = gen.uniform(-3, 3);
    const std::complex<double> u(gen.normal(), gen.normal()), v(gen.normal(), gen.normal());
    const auto turn = [&](int k) { return std::polar(1.0, -k * delta); };
    for (size_t c = 0; c < kx.size(); ++c)
      for (size_t d = 0; d < ky.size(); ++d) {
        const int k = product[c * ky.size() + d];
        REQUIRE(k == kx[c] + ky[d]);
        REQUIRE(std::abs((turn(kx[c]) * u) * (turn(ky[d]) * v) - turn(k) * (u * v)) < 1e-12);
      }
    // sorted: grouped by ascending order, a stable permutation of the channels.
    const auto sorted = x.sorted();
    const std::vector<int> ks = sorted.orders.channel_orders();
    REQUIRE(std::is_sorted(ks.begin(), ks.end()));
    REQUIRE(int64_t(sorted.permutation.size()) == x.dim());
    for (size_t i = 0; i < ks.size(); ++i) {
      REQUIRE(ks[i] == kx[size_t(sorted.permutation[i])]);
      if (i > 0 && ks[i] == ks[i - 1]) REQUIRE(sorted.permutation[i] > sorted.permutation[i - 1]);
    }
    std::vector<int64_t> seen = sorted.permutation;
    std::sort(seen.begin(), seen.end());
    for (size_t i = 0; i < seen.size(); ++i) REQUIRE(seen[i] == int64_t(i));
  }
}

TEST_CASE("RotationOrders bookkeeping rejects bad arguments", "[orders][errors]") {
  const RotationOrders x = RotationOrders::parse("2x0+3x1");
  CHECK_THROWS_WITH(x.slice(2, 6), Contains("[2, 6) are not within the 5 channels"));
  CHECK_THROWS_WITH(x.slice(3, 2), Contains("not within"));
  CHECK_THROWS_WITH(x.slice(-1, 2), Contains("not within"));
  CHECK_THROWS_WITH(x.repeated(-1), Contains("times = -1 is negative"));
  CHECK(x.slice(1, 3) == RotationOrders::parse("1x0+1x1"));
  CHECK(x.repeated(2).to_string() == "2x0+3x1+2x0+3x1");
  CHECK(x.shifted(-1).to_string() == "2x-1+3x0");
  CHECK((RotationOrders::parse("1x1") * x).to_string() == "2x1+3x2");
  CHECK(x.slices() == std::vector<cvgnn::graph::OrderSlice>{{0, 0, 2}, {1, 2, 5}});
}
