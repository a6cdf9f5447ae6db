#include "cvgnn/core/tensor.h"

#include <cmath>
#include <cstring>
#include <iomanip>
#include <ostream>
#include <sstream>

namespace cvgnn::core {

template <class T>
Tensor<T>::Tensor(const Shape& shape, const std::vector<T>& values)
    : shape_(shape), data_(values.begin(), values.end()) {
  if (static_cast<int64_t>(data_.size()) != shape_.numel())
    throw Error("Tensor: " + std::to_string(data_.size()) + " values given for shape " +
                shape_.to_string() + " (" + std::to_string(shape_.numel()) + " elements)");
}

template <class T>
Tensor<T> Tensor<T>::randn(const Shape& shape, Generator& gen, double stddev) {
  Tensor t(shape);
  for (auto& x : t.data_) {
    if constexpr (is_complex_v<T>) {
      double s = stddev / std::sqrt(2.0);
      double re = gen.normal() * s, im = gen.normal() * s;
      x = T(static_cast<real_t<T>>(re), static_cast<real_t<T>>(im));
    } else {
      x = static_cast<T>(gen.normal() * stddev);
    }
  }
  return t;
}

template <class T>
Tensor<T> Tensor<T>::uniform(const Shape& shape, Generator& gen, double lo, double hi) {
  Tensor t(shape);
  for (auto& x : t.data_) {
    if constexpr (is_complex_v<T>) {
      double re = gen.uniform(lo, hi), im = gen.uniform(lo, hi);
      x = T(static_cast<real_t<T>>(re), static_cast<real_t<T>>(im));
    } else {
      x = static_cast<T>(gen.uniform(lo, hi));
    }
  }
  return t;
}

template <class T>
int64_t Tensor<T>::flat_index(std::initializer_list<int64_t> index, const char* op) const {
  if (static_cast<int>(index.size()) != rank())
    throw Error(std::string(op) + ": " + std::to_string(index.size()) +
                " indices given for a tensor of shape " + shape_.to_string());
  int64_t flat = 0;
  int axis = 0;
  for (int64_t i : index) {
    if (i < 0 || i >= shape_[axis])
      throw Error(std::string(op) + ": index " + std::to_string(i) + " out of range for axis " +
                  std::to_string(axis) + " of shape " + shape_.to_string());
    flat = flat * shape_[axis] + i;
    ++axis;
  }
  return flat;
}

template <class T>
T& Tensor<T>::at(std::initializer_list<int64_t> index) {
  return data_[flat_index(index, "Tensor::at")];
}
template <class T>
const T& Tensor<T>::at(std::initializer_list<int64_t> index) const {
  return data_[flat_index(index, "Tensor::at")];
}

template <class T>
T Tensor<T>::item() const {
  if (numel() != 1)
    throw Error("Tensor::item: tensor of shape " + shape_.to_string() + " has " +
                std::to_string(numel()) + " elements, not 1");
  return data_[0];
}

template <class T>
Tensor<T> Tensor<T>::reshape(const Shape& shape) const {
  if (shape.numel() != numel())
    throw Error("reshape: cannot view shape " + shape_.to_string() + " as " + shape.to_string());
  Tensor t = *this;
  t.shape_ = shape;
  return t;
}

template <class T>
Tensor<T> Tensor<T>::transpose() const {
  if (rank() != 2) throw Error("transpose: expects a 2-D tensor, got shape " + shape_.to_string());
  int64_t r = shape_[0], c = shape_[1];
  Tensor t(Shape{c, r});
  for (int64_t i = 0; i < r; ++i)
    for (int64_t j = 0; j < c; ++j) t.data_[j * r + i] = data_[i * c + j];
  return t;
}

template <class T>
Tensor<T> Tensor<T>::slice(int64_t begin, int64_t end) const {
  if (rank() < 1) throw Error("slice: cannot slice a rank-0 tensor");
  if (begin < 0 || end < begin || end > shape_[0])
    throw Error("slice: rows [" + std::to_string(begin) + ", " + std::to_string(end) +
                ") out of range for shape " + shape_.to_string());
  int64_t row = shape_[0] == 0 ? 0 : numel() / shape_[0];
  Tensor t(shape_.with_dim(0, end - begin));
  std::copy(data_.begin() + begin * row, data_.begin() + end * row, t.data_.begin());
  return t;
}

template <class T>
Tensor<T> Tensor<T>::concat(const std::vector<Tensor>& parts, int axis) {
  if (parts.empty()) throw Error("concat: no tensors given");
  const Shape& first = parts[0].shape();
  int a = first.normalize_axis(axis, "concat");
  int64_t total = 0;
  for (const auto& p : parts) {
    bool ok = p.rank() == first.rank();
    for (int i = 0; ok && i < first.rank(); ++i)
      if (i != a && p.shape()[i] != first[i]) ok = false;
    if (!ok)
      throw Error("concat: shape " + p.shape().to_string() + " does not match " +
                  first.to_string() + " outside axis " + std::to_string(a));
    total += p.shape()[a];
  }
  Tensor out = uninitialized(first.with_dim(a, total));  // the parts cover it
  int64_t outer = 1, inner = 1;
  for (int i = 0; i < a; ++i) outer *= first[i];
  for (int i = a + 1; i < first.rank(); ++i) inner *= first[i];
  int64_t offset = 0;
  for (const auto& p : parts) {
    int64_t chunk = p.shape()[a] * inner;
    for (int64_t o = 0; o < outer; ++o)
      std::copy(p.data_.begin() + o * chunk, p.data_.begin() + (o + 1) * chunk,
                out.data_.begin() + o * total * inner + offset);
    offset += chunk;
  }
  return out;
}

template <class T>
bool Tensor<T>::all_finite() const {
  for (const auto& x : data_) {
    if constexpr (is_complex_v<T>) {
      if (!std::isfinite(x.real()) || !std::isfinite(x.imag())) return false;
    } else {
      if (!std::isfinite(x)) return false;
    }
  }
  return true;
}

namespace {
template <class T>
void print_value(std::ostream& os, const T& x) {
  if constexpr (is_complex_v<T>)
    os << x.real() << (x.imag() < 0 ? "-" : "+") << std::abs(x.imag()) << 'i';
  else
    os << x;
}

template <class T>
void print_axis(std::ostream& os, const Tensor<T>& t, int axis, int64_t offset, int max) {
  const Shape& s = t.shape();
  int64_t stride = 1;
  for (int i = axis + 1; i < s.rank(); ++i) stride *= s[i];
  os << '[';
  for (int64_t i = 0; i < s[axis]; ++i) {
    if (i == max && s[axis] > max + 1) {
      os << ", ...";
      i = s[axis] - 1;
    }
    if (i) os << ", ";
    if (axis + 1 == s.rank())
      print_value(os, t[offset + i]);
    else
      print_axis(os, t, axis + 1, offset + i * stride, max);
  }
  os << ']';
}
}  // namespace

template <class T>
std::string Tensor<T>::to_string(int max_per_axis) const {
  std::ostringstream os;
  os << std::setprecision(6) << "Tensor<" << dtype_name<T>() << ">" << shape_.to_string() << ' ';
  if (rank() == 0)
    print_value(os, data_[0]);
  else
    print_axis(os, *this, 0, 0, max_per_axis);
  return os.str();
}

template <class T>
std::ostream& operator<<(std::ostream& os, const Tensor<T>& t) {
  return os << t.to_string();
}

template class Tensor<float>;
template class Tensor<double>;
template class Tensor<cfloat>;
template class Tensor<cdouble>;
template std::ostream& operator<<(std::ostream&, const Tensor<float>&);
template std::ostream& operator<<(std::ostream&, const Tensor<double>&);
template std::ostream& operator<<(std::ostream&, const Tensor<cfloat>&);
template std::ostream& operator<<(std::ostream&, const Tensor<cdouble>&);

}  // namespace cvgnn::core
