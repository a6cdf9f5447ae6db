// The row-invariant product (row_invariant_product.h): the operand checks and the real views of
// the operands; the kernels, and their layouts, are in
// core/kernels/row_invariant_product_kernels.h. Compiled without contraction (core/CMakeLists.txt),
// as the kernels require.
#include "row_invariant_product.h"

#include <string>

#include "cvgnn/core/error.h"
#include "cvgnn/core/kernels/row_invariant_product_kernels.h"

namespace cvgnn::core::detail {

namespace kernel = kernels::row_invariant;
static_assert(kMaxOperands <= kernel::kMaxTerms);

template <class T>
PaddedWeights<T>::PaddedWeights(const T* source, int64_t ld, int64_t rows, int64_t cols,
                                bool adjoint)
    : depth(rows), lanes(is_complex_v<T> ? 2 * cols : cols) {
  stride = kernel::pad_weights(source, ld, rows, cols, adjoint, w, turned);
}

template <class T>
void row_invariant_product(T* out, int64_t ldo, int64_t begin, int64_t end,
                           const RowOperand<T>* operands, int count, bool from_memory) {
  using R = real_t<T>;
  constexpr bool C = is_complex_v<T>;
  constexpr int64_t scale = C ? 2 : 1;
  if (count < 1 || count > kMaxOperands)
    throw Error("row_invariant_product: 1 to " + std::to_string(kMaxOperands) + " operands");
  kernel::Operand<R> ops[kMaxOperands];
  for (int i = 0; i < count; ++i) {
    const PaddedWeights<T>& w = *operands[i].w;
    ops[i] = {reinterpret_cast<const R*>(operands[i].x) + scale * begin * operands[i].ldx,
              scale * operands[i].ldx,
              w.w.data(),
              C ? w.turned.data() : nullptr,
              w.stride,
              w.depth};
  }
  kernel::product<R, C>(ops, count, end - begin, reinterpret_cast<R*>(out) + scale * begin * ldo,
                        scale * ldo, operands[0].w->lanes, from_memory);
}

template <class T>
bool add_adjoint_row_product(T* out, int64_t ldo, const T* x, int64_t ldx, int64_t depth,
                             const T* g, int64_t ldg, int64_t cols, int64_t rows) {
  using R = real_t<T>;
  constexpr bool C = is_complex_v<T>;
  constexpr int64_t scale = C ? 2 : 1;
  return kernel::add_adjoint_product<R, C>(reinterpret_cast<R*>(out), ldo,
                                           reinterpret_cast<const R*>(x), scale * ldx, depth,
                                           reinterpret_cast<const R*>(g), scale * ldg, cols, rows);
}

#define CVGNN_INSTANTIATE(T)                                                                    \
  template struct PaddedWeights<T>;                                                             \
  template void row_invariant_product(T*, int64_t, int64_t, int64_t, const RowOperand<T>*, int, \
                                      bool);                                                    \
  template bool add_adjoint_row_product(T*, int64_t, const T*, int64_t, int64_t, const T*,      \
                                        int64_t, int64_t, int64_t);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
CVGNN_INSTANTIATE(cfloat)
CVGNN_INSTANTIATE(cdouble)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::core::detail
