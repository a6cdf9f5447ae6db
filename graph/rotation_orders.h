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
  std::string to_string() const;  // "3x1+2x0"; "" for no channels; parse(to_string()) == *this
  bool operator==(const RotationOrders&) const = default;

 private:
  std::vector<OrderBlock> blocks_;
  int64_t dim_ = 0;
};

}  // namespace cvgnn::graph
