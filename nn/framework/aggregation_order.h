// Which way round a SAGE layer computes mean_j(w_ij x_j) W_n. The mean is linear and w_ij is a
// scalar per edge, so it equals mean_j(w_ij (x_j W_n)): aggregating after the linear map costs
// E x out multiply-adds instead of E x in, at the price of a few more ops (weight slices, a second
// GEMM, adds). That pays when the layer narrows (the paper's last layer, width -> 1 or 2) and the
// saving is worth more than the extra ops' fixed overhead (a few microseconds).
#pragma once

#include <cstdint>

namespace cvgnn::nn {

// Saved multiply-adds below which the extra ops cost more than they save.
inline constexpr int64_t kMinTransformFirstSaving = 16384;

inline bool transform_before_aggregation(int64_t edges, int64_t in, int64_t out) {
  return out < in && edges * (in - out) >= kMinTransformFirstSaving;
}

}  // namespace cvgnn::nn
