#include "cvgnn/graph/rotation_orders.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <limits>

#include "cvgnn/core/error.h"

namespace cvgnn::graph {

namespace {

using core::Error;

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The whole of `s` as an integer of type I, or false.
template <class I>
bool parse_integer(std::string_view s, I& value) {
  s = trim(s);
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  return ec == std::errc() && end == s.data() + s.size();
}

}  // namespace

RotationOrders::RotationOrders(std::vector<OrderBlock> blocks) {
  for (const OrderBlock& b : blocks) {
    if (b.multiplicity < 0)
      throw Error("RotationOrders: block " + std::to_string(b.multiplicity) + "x" +
                  std::to_string(b.order) + " has a negative multiplicity");
    if (b.multiplicity == 0) continue;
    if (dim_ > std::numeric_limits<int64_t>::max() - b.multiplicity)
      throw Error("RotationOrders: too many channels");
    dim_ += b.multiplicity;
    if (!blocks_.empty() && blocks_.back().order == b.order)
      blocks_.back().multiplicity += b.multiplicity;
    else
      blocks_.push_back(b);
  }
}

RotationOrders RotationOrders::parse(std::string_view text) {
  std::vector<OrderBlock> blocks;
  if (trim(text).empty()) return RotationOrders();
  size_t start = 0;
  while (start <= text.size()) {
    size_t plus = text.find('+', start);
    // A '+' right after 'x' is the sign of an order ("2x+1"), not a separator.
    while (plus != std::string_view::npos && plus > start &&
           trim(text.substr(start, plus - start)).ends_with('x'))
      plus = text.find('+', plus + 1);
    const size_t end = plus == std::string_view::npos ? text.size() : plus;
    const std::string_view token = trim(text.substr(start, end - start));
    const auto bad = [&](const char* why) {
      throw Error("RotationOrders::parse: bad token '" + std::string(token) + "' in '" +
                  std::string(text) + "': " + why);
    };
    if (token.empty()) bad("expected 'MULTIPLICITYxORDER', e.g. '3x1'");
    const size_t x = token.find('x');
    OrderBlock block{1, 0};
    if (x == std::string_view::npos) {
      if (!parse_integer(token, block.order)) bad("expected 'MULTIPLICITYxORDER', e.g. '3x1'");
    } else {
      if (!parse_integer(token.substr(0, x), block.multiplicity))
        bad("the multiplicity is not an integer");
      if (block.multiplicity < 0) bad("the multiplicity is negative");
      if (!parse_integer(token.substr(x + 1), block.order)) bad("the order is not an integer");
    }
    blocks.push_back(block);
    if (plus == std::string_view::npos) break;
    start = plus + 1;
  }
  return RotationOrders(std::move(blocks));
}

RotationOrders RotationOrders::uniform(int64_t channels, int order) {
  if (channels < 0)
    throw Error("RotationOrders::uniform: channels = " + std::to_string(channels) + " is negative");
  return RotationOrders({{channels, order}});
}

std::vector<int> RotationOrders::channel_orders() const {
  std::vector<int> out;
  out.reserve(size_t(dim_));
  for (const OrderBlock& b : blocks_) out.insert(out.end(), size_t(b.multiplicity), b.order);
  return out;
}

int RotationOrders::order(int64_t channel) const {
  if (channel < 0 || channel >= dim_)
    throw Error("RotationOrders::order: channel " + std::to_string(channel) +
                " is out of range for " + std::to_string(dim_) + " channels (" + to_string() + ")");
  for (const OrderBlock& b : blocks_) {
    if (channel < b.multiplicity) return b.order;
    channel -= b.multiplicity;
  }
  return 0;  // unreachable: the range check above
}

bool RotationOrders::is_invariant() const {
  return is_uniform(0);
}

bool RotationOrders::is_uniform(int k) const {
  for (const OrderBlock& b : blocks_)
    if (b.order != k) return false;
  return true;
}

RotationOrders RotationOrders::negated() const {
  std::vector<OrderBlock> blocks = blocks_;
  for (OrderBlock& b : blocks) b.order = -b.order;
  return RotationOrders(std::move(blocks));
}

RotationOrders RotationOrders::operator+(const RotationOrders& other) const {
  std::vector<OrderBlock> blocks = blocks_;
  blocks.insert(blocks.end(), other.blocks_.begin(), other.blocks_.end());
  return RotationOrders(std::move(blocks));
}

std::vector<OrderSlice> RotationOrders::slices() const {
  std::vector<OrderSlice> out;
  int64_t begin = 0;
  for (const OrderBlock& b : blocks_) {
    out.push_back({b.order, begin, begin + b.multiplicity});
    begin += b.multiplicity;
  }
  return out;
}

int64_t RotationOrders::count(int k) const {
  int64_t n = 0;
  for (const OrderBlock& b : blocks_)
    if (b.order == k) n += b.multiplicity;
  return n;
}

std::vector<int> RotationOrders::distinct_orders() const {
  std::vector<int> out;
  for (const OrderBlock& b : blocks_) out.push_back(b.order);
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

int RotationOrders::max_abs_order() const {
  int m = 0;
  for (const OrderBlock& b : blocks_) m = std::max(m, std::abs(b.order));
  return m;
}

RotationOrders RotationOrders::slice(int64_t begin, int64_t end) const {
  if (begin < 0 || begin > end || end > dim_)
    throw Error("RotationOrders::slice: channels [" + std::to_string(begin) + ", " +
                std::to_string(end) + ") are not within the " + std::to_string(dim_) +
                " channels of '" + to_string() + "'");
  std::vector<OrderBlock> blocks;
  for (const OrderSlice& s : slices()) {
    const int64_t lo = std::max(begin, s.begin), hi = std::min(end, s.end);
    if (lo < hi) blocks.push_back({hi - lo, s.order});
  }
  return RotationOrders(std::move(blocks));
}

RotationOrders RotationOrders::repeated(int64_t times) const {
  if (times < 0)
    throw Error("RotationOrders::repeated: times = " + std::to_string(times) + " is negative");
  if (dim_ > 0 && times > std::numeric_limits<int64_t>::max() / dim_)
    throw Error("RotationOrders::repeated: too many channels");
  std::vector<OrderBlock> blocks;
  for (int64_t t = 0; t < times; ++t) blocks.insert(blocks.end(), blocks_.begin(), blocks_.end());
  return RotationOrders(std::move(blocks));
}

RotationOrders RotationOrders::shifted(int a) const {
  std::vector<OrderBlock> blocks = blocks_;
  for (OrderBlock& b : blocks) b.order += a;
  return RotationOrders(std::move(blocks));
}

RotationOrders RotationOrders::operator*(const RotationOrders& other) const {
  if (dim_ > 0 && other.dim_ > std::numeric_limits<int64_t>::max() / dim_)
    throw Error("RotationOrders: the product has too many channels");
  // Channel c of this times every channel of other, c by c: each block of this contributes
  // its multiplicity copies of other shifted by the block's order.
  std::vector<OrderBlock> blocks;
  for (const OrderBlock& b : blocks_)
    for (int64_t copy = 0; copy < b.multiplicity; ++copy)
      for (const OrderBlock& o : other.blocks_)
        blocks.push_back({o.multiplicity, b.order + o.order});
  return RotationOrders(std::move(blocks));
}

RotationOrders::Sorted RotationOrders::sorted() const {
  Sorted out;
  std::vector<OrderBlock> blocks;
  for (int k : distinct_orders()) {
    for (const OrderSlice& s : slices())
      if (s.order == k)
        for (int64_t c = s.begin; c < s.end; ++c) out.permutation.push_back(c);
    blocks.push_back({count(k), k});
  }
  out.orders = RotationOrders(std::move(blocks));
  return out;
}

std::string RotationOrders::to_string() const {
  std::string out;
  for (const OrderBlock& b : blocks_) {
    if (!out.empty()) out += '+';
    out += std::to_string(b.multiplicity) + "x" + std::to_string(b.order);
  }
  return out;
}

}  // namespace cvgnn::graph
