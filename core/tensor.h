// Tensor<T>: a dense, row-major, N-dimensional array of float, double, complex<float> or
// complex<double>. Value semantics (copying copies the data); the autodiff layer (variable.h)
// shares tensors through its nodes, so tensors themselves stay simple.
#pragma once

#include <algorithm>
#include <cstdint>
#include <initializer_list>
#include <iosfwd>
#include <string>
#include <vector>

#include "cvgnn/core/dtype.h"
#include "cvgnn/core/error.h"
#include "cvgnn/core/random.h"
#include "cvgnn/core/shape.h"
#include "cvgnn/core/storage.h"

namespace cvgnn::core {

template <class T>
class Tensor {
  static_assert(is_element_v<T>, "Tensor holds float, double, complex<float> or complex<double>");

 public:
  using value_type = T;

  Tensor() = default;  // empty: shape [0], no storage
  // Zeros.
  explicit Tensor(const Shape& shape) : shape_(shape), data_(shape.numel()) {
    std::fill(data_.begin(), data_.end(), T(0));
  }
  Tensor(const Shape& shape, T fill) : shape_(shape), data_(shape.numel(), fill) {}
  // Takes `values` (row-major); their count must equal shape.numel().
  Tensor(const Shape& shape, const std::vector<T>& values);

  static Tensor zeros(const Shape& shape) { return Tensor(shape); }
  // Elements left unspecified: for an output that the caller overwrites in full before reading.
  static Tensor uninitialized(const Shape& shape) { return Tensor(shape, Uninitialized{}); }
  static Tensor ones(const Shape& shape) { return Tensor(shape, T(1)); }
  static Tensor full(const Shape& shape, T value) { return Tensor(shape, value); }
  static Tensor scalar(T value) { return Tensor(Shape{}, value); }
  static Tensor from_values(const Shape& shape, std::initializer_list<T> values) {
    return Tensor(shape, std::vector<T>(values));
  }
  // Standard normal entries; for complex T the real and imaginary parts are independent
  // N(0, stddev^2 / 2), so E|z|^2 = stddev^2 as for torch.randn.
  static Tensor randn(const Shape& shape, Generator& gen, double stddev = 1.0);
  // Uniform entries in [lo, hi); for complex T both parts are drawn from [lo, hi).
  static Tensor uniform(const Shape& shape, Generator& gen, double lo = 0.0, double hi = 1.0);

  const Shape& shape() const { return shape_; }
  int rank() const { return shape_.rank(); }
  int64_t dim(int axis) const { return shape_.dim(axis); }
  int64_t numel() const { return static_cast<int64_t>(data_.size()); }

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  Storage<T>& storage() { return data_; }
  const Storage<T>& storage() const { return data_; }
  std::vector<T> to_vector() const { return {data_.begin(), data_.end()}; }
  T& operator[](int64_t flat) { return data_[flat]; }
  const T& operator[](int64_t flat) const { return data_[flat]; }

  // Bounds-checked element access by multi-index.
  T& at(std::initializer_list<int64_t> index);
  const T& at(std::initializer_list<int64_t> index) const;
  // The value of a one-element tensor.
  T item() const;

  // Same data, new shape (numel must match).
  Tensor reshape(const Shape& shape) const;
  // Transpose of a 2-D tensor (no conjugation).
  Tensor transpose() const;
  // Rows [begin, end) along the first axis.
  Tensor slice(int64_t begin, int64_t end) const;
  // Concatenation along `axis`; all other extents must agree.
  static Tensor concat(const std::vector<Tensor>& parts, int axis);

  bool all_finite() const;
  std::string to_string(int max_per_axis = 6) const;

 private:
  int64_t flat_index(std::initializer_list<int64_t> index, const char* op) const;
  struct Uninitialized {};
  Tensor(const Shape& shape, Uninitialized) : shape_(shape), data_(shape.numel()) {}

  Shape shape_ = Shape{0};
  Storage<T> data_;
};

template <class T>
std::ostream& operator<<(std::ostream& os, const Tensor<T>& t);

extern template class Tensor<float>;
extern template class Tensor<double>;
extern template class Tensor<cfloat>;
extern template class Tensor<cdouble>;

}  // namespace cvgnn::core
