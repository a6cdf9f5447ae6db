// The reference for bench_gemm: the same products as a plain Eigen program writes them,
// compiled in their own translation unit with a plain program's flags (benchmarks/CMakeLists.txt).
#pragma once

#include <complex>
#include <cstdint>
#include <functional>

namespace plain_eigen {

// c = a b with a [m, k], b [k, n], row-major, random; each call of the result runs the product
// once (`c.noalias() = a * b`).
template <class T>
std::function<void()> forward(int64_t m, int64_t k, int64_t n);
// The forward product and the two products of its backward: c = a b, ga = g b^H, gb = a^H g.
template <class T>
std::function<void()> forward_backward(int64_t m, int64_t k, int64_t n);

extern template std::function<void()> forward<float>(int64_t, int64_t, int64_t);
extern template std::function<void()> forward<std::complex<float>>(int64_t, int64_t, int64_t);
extern template std::function<void()> forward_backward<float>(int64_t, int64_t, int64_t);
extern template std::function<void()> forward_backward<std::complex<float>>(int64_t, int64_t,
                                                                            int64_t);

}  // namespace plain_eigen
