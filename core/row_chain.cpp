#include "cvgnn/core/row_chain.h"

#include <algorithm>
#include <string>
#include <utility>

#include "cvgnn/core/error.h"
#include "cvgnn/core/fast_math.h"
#include "cvgnn/core/thread_pool.h"
#include "row_invariant_product.h"

namespace cvgnn::core {

template <class T>
RowMap<T> tanh_map(int64_t cols) {
  if (cols < 0) throw Error("tanh_map: negative column count " + std::to_string(cols));
  return [cols](const T* in, T* out, int64_t rows) {
    for (int64_t i = 0; i < rows * cols; ++i) {
      if constexpr (is_complex_v<T>)
        out[i] = std::tanh(in[i]);
      else
        out[i] = detail::real_tanh(in[i]);
    }
  };
}

template <class T>
RowChain<T>::RowChain(std::vector<Variable<T>> parts) : parts_(std::move(parts)) {
  if (parts_.empty() || int(parts_.size()) > detail::kMaxOperands)
    throw Error("RowChain: 1 to " + std::to_string(detail::kMaxOperands) + " input parts, got " +
                std::to_string(parts_.size()));
  rows_ = -1;
  for (const Variable<T>& p : parts_) {
    if (!p.defined()) throw Error("RowChain: an input part is an undefined Variable");
    if (p.value().rank() != 2)
      throw Error("RowChain: input parts must be [N, C], got " + p.shape().to_string());
    if (rows_ >= 0 && p.dim(0) != rows_)
      throw Error("RowChain: input parts have " + std::to_string(rows_) + " and " +
                  std::to_string(p.dim(0)) + " rows");
    rows_ = p.dim(0);
    cols_ += p.dim(1);
  }
}

template <class T>
RowChain<T>& RowChain<T>::then_product(const Variable<T>& w) {
  if (!w.defined()) throw Error("RowChain: then_product with an undefined weight");
  if (w.value().rank() != 2 || w.dim(0) != cols_)
    throw Error("RowChain: a product of rows of " + std::to_string(cols_) +
                " columns needs a weight [" + std::to_string(cols_) + ", n], got " +
                w.shape().to_string());
  stages_.push_back({w, {}, w.dim(1)});
  cols_ = w.dim(1);
  return *this;
}

template <class T>
RowChain<T>& RowChain<T>::then_map(RowMap<T> map) {
  if (!map) throw Error("RowChain: then_map with an empty function");
  if (stages_.empty() && parts_.size() > 1)
    throw Error("RowChain: a chain of " + std::to_string(parts_.size()) +
                " input parts must start with a product");
  stages_.push_back({Variable<T>(), std::move(map), cols_});
  return *this;
}

template <class T>
Variable<T> RowChain<T>::run() const {
  if (grad_enabled()) {
    bool any = false;
    for (const Variable<T>& p : parts_) any = any || p.requires_grad();
    for (const Stage& s : stages_) any = any || (s.weight.defined() && s.weight.requires_grad());
    if (any)
      throw Error(
          "RowChain: inference only (it records no gradients): run it under a NoGradGuard or on "
          "inputs that do not require grad");
  }
  if (stages_.empty()) {
    if (parts_.size() > 1)
      throw Error("RowChain: " + std::to_string(parts_.size()) +
                  " input parts and no product to combine them");
    return parts_[0];
  }
  // Padded weights per product, built once: the first product's w split into each part's block
  // of rows (one operand per part, as matmul_concat), later products one operand.
  std::vector<std::vector<detail::PaddedWeights<T>>> weights(stages_.size());
  for (size_t s = 0; s < stages_.size(); ++s) {
    if (!stages_[s].weight.defined()) continue;
    const Tensor<T>& m = stages_[s].weight.value();
    const int64_t n = m.dim(1);
    std::vector<int64_t> depths;
    if (s == 0)
      for (const Variable<T>& p : parts_) depths.push_back(p.dim(1));
    else
      depths.push_back(m.dim(0));
    weights[s] = detail::row_blocks_of(m.data(), n, depths);
  }
  // Tiles of about 32 KiB of the widest stage's rows (a stage's input and output tiles stay in
  // L1/L2; with much smaller tiles the 32-channel layers of a batch are slower than op by op),
  // a multiple of 24 rows: whole tiles of the product kernel's 3, 6, 12 and 24 rows.
  int64_t widest = cols_;
  for (const Stage& s : stages_) widest = std::max(widest, s.cols);
  const int64_t row_bytes = std::max<int64_t>(1, widest * int64_t(sizeof(T)));
  constexpr int64_t kTileBytes = 32768, kRowMultiple = 24;
  const int64_t tile =
      std::max<int64_t>(kRowMultiple, (kTileBytes / row_bytes) / kRowMultiple * kRowMultiple);
  // The first product may read its parts from memory (as matmul's); later stages read a tile
  // in cache.
  int64_t input_bytes = 0;
  for (const Variable<T>& p : parts_) input_bytes += p.value().numel() * int64_t(sizeof(T));
  const bool from_memory = input_bytes > detail::kFromMemoryBytes;

  auto out = Tensor<T>::uninitialized(Shape{rows_, cols_});
  // Parallel blocks of about 1024 rows, whole tiles (a row's bits do not depend on either).
  const int64_t grain = (1024 + tile - 1) / tile * tile;
  parallel_for(rows_, grain, [&](int64_t begin, int64_t end) {
    // A stage's output goes to one of two scratch tiles (the last stage's to `out`).
    const int64_t held = std::min(tile, end - begin);
    Tensor<T> scratch[2];
    if (stages_.size() > 1) scratch[0] = Tensor<T>::uninitialized(Shape{held, widest});
    if (stages_.size() > 2) scratch[1] = Tensor<T>::uninitialized(Shape{held, widest});
    for (int64_t r0 = begin; r0 < end; r0 += tile) {
      const int64_t t = std::min(tile, end - r0);
      const T* in = nullptr;  // the previous stage's rows (ld: its columns), or the parts
      int64_t in_cols = 0;
      for (size_t s = 0; s < stages_.size(); ++s) {
        const Stage& stage = stages_[s];
        const bool last = s + 1 == stages_.size();
        T* dst = last ? out.data() + r0 * cols_ : scratch[s % 2].data();
        if (stage.weight.defined()) {
          detail::RowOperand<T> ops[detail::kMaxOperands];
          int count = 0;
          if (s == 0) {
            for (size_t q = 0; q < parts_.size(); ++q, ++count)
              ops[q] = {parts_[q].value().data() + r0 * parts_[q].dim(1), parts_[q].dim(1),
                        &weights[s][q]};
          } else {
            ops[0] = {in, in_cols, &weights[s][0]};
            count = 1;
          }
          detail::row_invariant_product(dst, stage.cols, 0, t, ops, count, s == 0 && from_memory);
        } else {
          stage.map(s == 0 ? parts_[0].value().data() + r0 * parts_[0].dim(1) : in, dst, t);
        }
        in = dst;
        in_cols = stage.cols;
      }
    }
  });
  return Variable<T>(std::move(out));
}

template RowMap<float> tanh_map<float>(int64_t);
template RowMap<double> tanh_map<double>(int64_t);
template RowMap<cfloat> tanh_map<cfloat>(int64_t);
template RowMap<cdouble> tanh_map<cdouble>(int64_t);
template class RowChain<float>;
template class RowChain<double>;
template class RowChain<cfloat>;
template class RowChain<cdouble>;

}  // namespace cvgnn::core
