// A chain of row-local stages, run for inference in one pass over tiles of rows:
//   y = s_k( ... s_2( s_1([x_1 | ... | x_p]) ) ... )
// where each stage is a product by a weight (out[r, :] = in[r, :] w) or a map that acts on
// each row alone (an activation). Applied op by op, every stage writes an [N, C] tensor that the
// next one reads back from memory once N C no longer fits the caches (a 100k-node layer of 32
// complex channels: 25.6 MB written and read per stage). Here each tile of rows goes through
// every stage while it sits in the core's L1/L2, and only the last stage's rows are written.
//
// The bits are those of the ops applied one at a time: the products run on matmul's
// row-invariant kernel (a row's bits depend on that row alone, row_invariant_product.h), so a
// map must be row-local too (the same output bits for a row wherever it sits and however many
// rows come with it), as every elementwise activation is.
//
// Inference only: no autodiff graph is recorded, so run() under grad mode with an input that
// requires grad is a core::Error (wrap it in a NoGradGuard).
//
//   core::NoGradGuard inference;
//   core::RowChain<C> chain({x, a});               // the parts of the first product's rows
//   chain.then_product(w1).then_map(activation).then_product(w2);
//   core::Variable<C> y = chain.run();             // [N, cols of w2]
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "cvgnn/core/variable.h"

namespace cvgnn::core {

// out[r, :] = f(in[r, :]) for `rows` contiguous rows of the stage's columns (row-major, leading
// dimension the column count; in and out never overlap). With more than one thread a map runs
// on several tiles at once, so it must not write shared state.
template <class T>
using RowMap = std::function<void(const T* in, T* out, int64_t rows)>;

// core::tanh's function as a map on rows of `cols` elements (the same bits as core::tanh).
template <class T>
RowMap<T> tanh_map(int64_t cols);

template <class T>
class RowChain {
 public:
  // The chain's input: 1 to 4 rank-2 parts with one row count, side by side ([x_1 | ... | x_p]
  // without building it). More than one part needs a product as the first stage.
  explicit RowChain(std::vector<Variable<T>> parts);

  // Appends rows times w, w [cols(), n] (for the first stage, the parts' columns in order).
  RowChain& then_product(const Variable<T>& w);
  // Appends a row-local map; the column count stays.
  RowChain& then_map(RowMap<T> map);

  int64_t rows() const { return rows_; }
  int64_t cols() const { return cols_; }  // the columns of the last stage's output
  bool empty() const { return stages_.empty(); }

  // Runs every stage: [rows(), cols()]. With no stages, the one input part itself.
  Variable<T> run() const;

 private:
  struct Stage {
    Variable<T> weight;  // a product's, or undefined for a map
    RowMap<T> map;
    int64_t cols;  // output columns
  };
  std::vector<Variable<T>> parts_;
  std::vector<Stage> stages_;
  int64_t rows_ = 0, cols_ = 0;
};

extern template RowMap<float> tanh_map<float>(int64_t);
extern template RowMap<double> tanh_map<double>(int64_t);
extern template RowMap<cfloat> tanh_map<cfloat>(int64_t);
extern template RowMap<cdouble> tanh_map<cdouble>(int64_t);
extern template class RowChain<float>;
extern template class RowChain<double>;
extern template class RowChain<cfloat>;
extern template class RowChain<cdouble>;

}  // namespace cvgnn::core
