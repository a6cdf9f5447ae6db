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

// w [depth, cols] as reals, each row padded with zeros to a whole number of vectors; for complex
// w also the turned copy w' (the lanes (-v, u) of each element u + i v). w is `source` (row-major
// [depth, cols], leading dimension ld) or, with `adjoint`, the adjoint of a row-major
// [cols, depth] source: w[k, j] = conj(source[j, k]), the W^H of a backward's g W^H. Built once
// per product, shared by every row block.
template <class T>
struct PaddedWeights {
  using R = real_t<T>;
  int64_t depth = 0, lanes = 0, stride = 0;  // stride: the padded row length in reals
  std::vector<R> w, turned;
  PaddedWeights(const T* source, int64_t ld, int64_t depth, int64_t cols, bool adjoint = false);
};

// w [sum of depths, cols] (row-major) split into consecutive blocks of depths[0], depths[1], ...
// rows, each padded: the weights of [x_1, ..., x_p] w as the p terms x_q w_q.
template <class T>
std::vector<PaddedWeights<T>> row_blocks_of(const T* w, int64_t cols,
                                            const std::vector<int64_t>& depths) {
  std::vector<PaddedWeights<T>> blocks;
  blocks.reserve(depths.size());
  for (int64_t at = 0; const int64_t depth : depths) {
    blocks.emplace_back(w + at * cols, cols, depth, cols);
    at += depth;
  }
  return blocks;
}

// One term x w of a product: x (rows x depth, leading dimension ldx) and w padded.
template <class T>
struct RowOperand {
  const T* x;
  int64_t ldx;
  const PaddedWeights<T>* w;
};

// Rows [begin, end) of out (leading dimension ldo) = the same rows of the sum of the operands'
// x w (1 to kMaxOperands terms, the same cols, summed in operand order, so the bits are those of
// one product over the concatenated depth; a SAGE layer's [x_i ; a_i] W is two, the real
// baseline's [x_i ; a_i ; phi_i] W three), written without reading out: no zero fill, one pass
// over the output. Row blocks of one product may run concurrently. `from_memory` (the operands
// are larger than the caches) lets a kernel prefetch the rows it reads next; it changes no bits.
constexpr int kMaxOperands = 4;
// Operands of more bytes than this (about twice a core's L2) come from memory (or a shared L3):
// the callers' test for `from_memory`.
constexpr int64_t kFromMemoryBytes = int64_t(2) << 20;
template <class T>
void row_invariant_product(T* out, int64_t ldo, int64_t begin, int64_t end,
                           const RowOperand<T>* operands, int count, bool from_memory = false);

// The weight gradient of a product, row-invariant in the same sense: for every k < depth,
//   out[k, :] <- out[k, :] + sum over rows r in [0, rows), in order, of conj(x[r, k]) g[r, :]
// (x [rows, depth] and g [rows, cols] row-major with leading dimensions ldx and ldg; conj is
// the identity for real T). Each element is summed from zero over r in order (complex: with
// x[r, k] = a + i b and g[r, j] = u + i v, re <- (re + a u) + b v, im <- (im + a v) + b (-u)),
// then added to out. A row of g narrower than half a vector (an output layer of one or two
// complex channels) runs with the lanes along k instead, the same sums term for term. Returns
// false, writing nothing, when a row of g is wider than half a vector but not a whole number of
// half vectors (the caller then uses a GEMM).
template <class T>
bool add_adjoint_row_product(T* out, int64_t ldo, const T* x, int64_t ldx, int64_t depth,
                             const T* g, int64_t ldg, int64_t cols, int64_t rows);

}  // namespace cvgnn::core::detail
