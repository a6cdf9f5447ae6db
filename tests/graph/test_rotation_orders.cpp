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
