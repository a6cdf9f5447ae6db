#include "cvgnn/core/shape.h"

#include <sstream>

#include "cvgnn/core/error.h"

namespace cvgnn::core {

Shape::Shape(std::initializer_list<int64_t> dims) {
  assign(dims.begin(), dims.size());
}
Shape::Shape(const std::vector<int64_t>& dims) {
  assign(dims.data(), dims.size());
}

void Shape::assign(const int64_t* dims, std::size_t rank) {
  if (rank > static_cast<std::size_t>(kMaxRank))
    throw Error("Shape: rank " + std::to_string(rank) + " exceeds the maximum of " +
                std::to_string(kMaxRank));
  for (std::size_t i = 0; i < rank; ++i) {
    if (dims[i] < 0) throw Error("Shape: negative extent " + std::to_string(dims[i]));
    dims_[i] = dims[i];
  }
  rank_ = static_cast<int>(rank);
}

int Shape::normalize_axis(int axis, const char* op) const {
  int a = axis < 0 ? axis + rank_ : axis;
  if (a < 0 || a >= rank_)
    throw Error(std::string(op) + ": axis " + std::to_string(axis) + " out of range for shape " +
                to_string());
  return a;
}

int64_t Shape::dim(int axis) const {
  return dims_[normalize_axis(axis, "Shape::dim")];
}

int64_t Shape::numel() const {
  int64_t n = 1;
  for (int i = 0; i < rank_; ++i) n *= dims_[i];
  return n;
}

Shape Shape::with_dim(int axis, int64_t extent) const {
  Shape s = *this;
  s.dims_[normalize_axis(axis, "Shape::with_dim")] = extent;
  return s;
}

Shape Shape::without_dim(int axis) const {
  int a = normalize_axis(axis, "Shape::without_dim");
  Shape s;
  for (int i = 0; i < rank_; ++i)
    if (i != a) s.dims_[s.rank_++] = dims_[i];
  return s;
}

std::string Shape::to_string() const {
  std::ostringstream os;
  os << '[';
  for (int i = 0; i < rank_; ++i) os << (i ? ", " : "") << dims_[i];
  os << ']';
  return os.str();
}

bool Shape::operator==(const Shape& other) const {
  if (rank_ != other.rank_) return false;
  for (int i = 0; i < rank_; ++i)
    if (dims_[i] != other.dims_[i]) return false;
  return true;
}

Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op) {
  if (a == b) return a;
  int rank = std::max(a.rank(), b.rank());
  std::vector<int64_t> out(rank);
  for (int i = 0; i < rank; ++i) {
    int ia = a.rank() - rank + i, ib = b.rank() - rank + i;
    int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    if (da != db && da != 1 && db != 1)
      throw Error(std::string(op) + ": shapes " + a.to_string() + " and " + b.to_string() +
                  " cannot be broadcast together");
    out[i] = da == 1 ? db : da;
  }
  return Shape(out);
}

}  // namespace cvgnn::core
