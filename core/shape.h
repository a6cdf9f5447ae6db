// Shape: the extents of a dense row-major tensor, stored inline (no heap) up to kMaxRank axes.
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

namespace cvgnn::core {

inline constexpr int kMaxRank = 6;

class Shape {
 public:
  Shape() = default;  // rank 0: a scalar with one element
  Shape(std::initializer_list<int64_t> dims);
  explicit Shape(const std::vector<int64_t>& dims);

  int rank() const { return rank_; }
  int64_t operator[](int axis) const { return dims_[axis]; }
  // Extent of `axis`; negative axes count from the end. Throws on a bad axis.
  int64_t dim(int axis) const;
  int64_t numel() const;
  // Normalises a possibly negative axis into [0, rank), naming `op` in the error.
  int normalize_axis(int axis, const char* op) const;

  Shape with_dim(int axis, int64_t extent) const;
  Shape without_dim(int axis) const;
  std::vector<int64_t> to_vector() const { return {dims_.begin(), dims_.begin() + rank_}; }
  std::string to_string() const;  // "[3, 4]"

  bool operator==(const Shape& other) const;
  bool operator!=(const Shape& other) const { return !(*this == other); }

 private:
  void assign(const int64_t* dims, std::size_t rank);
  std::array<int64_t, kMaxRank> dims_{};
  int rank_ = 0;
};

// NumPy broadcasting of two shapes (axes aligned from the right, size-1 axes stretch).
// Throws an Error naming `op` and both shapes when they are incompatible.
Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op);

}  // namespace cvgnn::core
