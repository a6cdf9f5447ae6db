// RotationOrders: how the channels of a feature tensor transform under a change of frame, as
// e3nn's Irreps does for O(3). A channel of rotation order k (an irreducible representation of
// SO(2)) transforms under a frame change delta_i at node i as z -> e^{-i k delta_i} z
// (SPEC.md section 6): order 0 is invariant, order 1 a planar vector in the node's frame (the
// paper's features and actions), order -1 its conjugate. A message of order k from j to i is
// brought into i's frame by rot_ij^k.
//
// The description is a list of blocks "multiplicity x order" in channel order, e.g. "2x0+4x1" is
// two invariant channels followed by four of order 1. Blocks of multiplicity 0 are dropped and
// adjacent blocks of equal order merged, so equal channel orders give equal objects.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace cvgnn::graph {

struct OrderBlock {
  int64_t multiplicity;
  int order;
  bool operator==(const OrderBlock&) const = default;
};

// The channels [begin, end) of one block, all of rotation order `order` (e3nn's
// Irreps.slices()): a layer reads its blocks' column ranges from these, never by hand.
struct OrderSlice {
  int order;
  int64_t begin, end;
  int64_t size() const { return end - begin; }
  bool operator==(const OrderSlice&) const = default;
};

class RotationOrders {
 public:
  RotationOrders() = default;  // no channels
  // Throws core::Error for a negative multiplicity.
  explicit RotationOrders(std::vector<OrderBlock> blocks);
  // "3x1", "2x0+4x1+1x-1", "" (no channels); a bare order "1" means one channel ("1x1").
  // Spaces around tokens are allowed. Throws core::Error naming the bad token.
  static RotationOrders parse(std::string_view text);
  // `channels` channels of order `order`.
  static RotationOrders uniform(int64_t channels, int order);

  int64_t dim() const { return dim_; }  // total channels
  const std::vector<OrderBlock>& blocks() const { return blocks_; }
  std::vector<int> channel_orders() const;  // one per channel
  int order(int64_t channel) const;         // throws for a channel outside [0, dim)
  bool is_invariant() const;                // every channel of order 0 (true for dim 0)
  bool is_uniform(int k) const;             // every channel of order k (true for dim 0)
  RotationOrders negated() const;           // the orders of conj: k -> -k
  RotationOrders operator+(const RotationOrders& other) const;  // channels of this, then other

  // ---- bookkeeping for layers ----
  std::vector<OrderSlice> slices() const;    // one per block, in channel order
  int64_t count(int k) const;                // channels of order k
  std::vector<int> distinct_orders() const;  // the orders present, ascending
  int max_abs_order() const;                 // max |k| (0 for no channels)
  // The orders of channels [begin, end); throws unless 0 <= begin <= end <= dim().
  RotationOrders slice(int64_t begin, int64_t end) const;
  // This, `times` times over (the heads of an attention layer); throws for times < 0.
  RotationOrders repeated(int64_t times) const;
  // The orders of the channels times an edge attribute of order a (r_ij^a: k -> k + a).
  RotationOrders shifted(int a) const;
  // The orders of the full planar product: channel (c, d) = c * other.dim() + d of
  // x[c] y[d] has order k(c) + k(d) (the SO(2) Clebsch-Gordan product; conj(y) gives
  // k(c) - k(d): times other.negated()).
  RotationOrders operator*(const RotationOrders& other) const;
  // The same channels grouped by order, ascending (e3nn's Irreps.sort()), and the permutation:
  // channel i of the sorted orders is channel permutation[i] of this (stable within an order).
  struct Sorted;
  Sorted sorted() const;
  std::string to_string() const;  // "3x1+2x0"; "" for no channels; parse(to_string()) == *this
  bool operator==(const RotationOrders&) const = default;

 private:
  std::vector<OrderBlock> blocks_;
  int64_t dim_ = 0;
};

struct RotationOrders::Sorted {
  RotationOrders orders;
  std::vector<int64_t> permutation;
};

}  // namespace cvgnn::graph
