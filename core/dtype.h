// Element types of cvgnn tensors and the few traits the engine needs about them.
#pragma once

#include <complex>
#include <string_view>
#include <type_traits>

namespace cvgnn::core {

using cfloat = std::complex<float>;
using cdouble = std::complex<double>;

template <class T>
struct is_complex : std::false_type {};
template <class R>
struct is_complex<std::complex<R>> : std::true_type {};
template <class T>
inline constexpr bool is_complex_v = is_complex<T>::value;

// The four element types a Tensor may hold.
template <class T>
inline constexpr bool is_element_v = std::is_same_v<T, float> || std::is_same_v<T, double> ||
                                     std::is_same_v<T, cfloat> || std::is_same_v<T, cdouble>;

template <class T>
struct real_of {
  using type = T;
};
template <class R>
struct real_of<std::complex<R>> {
  using type = R;
};
// real_t<complex<double>> = double, real_t<double> = double.
template <class T>
using real_t = typename real_of<T>::type;
// complex_t<double> = complex<double>, complex_t<complex<double>> = complex<double>.
template <class T>
using complex_t = std::complex<real_t<T>>;

template <class T>
constexpr std::string_view dtype_name() {
  if constexpr (std::is_same_v<T, float>) return "float32";
  if constexpr (std::is_same_v<T, double>) return "float64";
  if constexpr (std::is_same_v<T, cfloat>) return "complex64";
  if constexpr (std::is_same_v<T, cdouble>) return "complex128";
  return "unknown";
}

// conj that keeps real types real (std::conj(double) returns a complex).
template <class T>
constexpr T conj_of(const T& x) {
  if constexpr (is_complex_v<T>)
    return std::conj(x);
  else
    return x;
}
template <class T>
constexpr real_t<T> real_of_value(const T& x) {
  if constexpr (is_complex_v<T>)
    return x.real();
  else
    return x;
}

}  // namespace cvgnn::core
