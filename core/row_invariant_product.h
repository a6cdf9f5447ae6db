// The row-invariant product (internal to core; used by ops_matmul.cpp):
//   out[i, :] += x[i, :] w,
// each element computed by the same sequence of roundings over k in order, whatever the row
// count, the row's position or the thread count:
//   real:     out[i, j] <- out[i, j] + x[i, k] w[k, j]   (from 0; a multiply, then an add)
//   complex:  with x[i, k] = a + i b and w[k, j] = u + i v,
//             re <- (re + a u) + b (-v),  im <- (im + a v) + b u.
// Eigen's GEMM does not promise that (rows past its last full panel, and few-row products, sum
// over k in other orders), and a swarm split over MPI ranks needs it: a rank's share of the rows
// must give the bits those rows get in the whole swarm's matrix.
#pragma once

#include <cstdint>
#include <vector>

#include "cvgnn/core/dtype.h"

namespace cvgnn::core::detail {

// w [depth, cols] (row-major, leading dimension ld) as reals, each row padded with zeros to a
// whole number of vectors; for complex w also the turned copy w' (the lanes (-v, u) of each
// element u + i v). Built once per product, shared by every row block.
template <class T>
struct PaddedWeights {
  using R = real_t<T>;
  int64_t depth = 0, lanes = 0, stride = 0;  // stride: the padded row length in reals
  std::vector<R> w, turned;
  PaddedWeights(const T* source, int64_t ld, int64_t depth, int64_t cols);
};

// One term x w of a product: x (rows x depth, leading dimension ldx) and w padded.
template <class T>
struct RowOperand {
  const T* x;
  int64_t ldx;
  const PaddedWeights<T>* w;
};

// Rows [begin, end) of out (leading dimension ldo) = the same rows of the sum of the operands'
// x w (one or two terms, the same cols; a SAGE layer's [x_i ; a_i] W is two), written without
// reading out: no zero fill, one pass over the output. Row blocks of one product may run
// concurrently.
template <class T>
void row_invariant_product(T* out, int64_t ldo, int64_t begin, int64_t end,
                           const RowOperand<T>* operands, int count);

}  // namespace cvgnn::core::detail
