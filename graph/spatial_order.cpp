#include "cvgnn/graph/spatial_order.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include "cvgnn/core/error.h"

namespace cvgnn::graph {

namespace {

// Spreads the low 32 bits of v over the even bits of the result.
uint64_t spread_bits(uint64_t v) {
  v &= 0xffffffffULL;
  v = (v | (v << 16)) & 0x0000ffff0000ffffULL;
  v = (v | (v << 8)) & 0x00ff00ff00ff00ffULL;
  v = (v | (v << 4)) & 0x0f0f0f0f0f0f0f0fULL;
  v = (v | (v << 2)) & 0x3333333333333333ULL;
  v = (v | (v << 1)) & 0x5555555555555555ULL;
  return v;
}

}  // namespace

std::vector<int64_t> spatial_order(const core::Tensor<double>& positions, double cell) {
  if (positions.rank() != 2 || positions.dim(1) != 2)
    throw core::Error("spatial_order: positions must be [N, 2], got " +
                      positions.shape().to_string());
  if (!(cell > 0) || !std::isfinite(cell))
    throw core::Error("spatial_order: cell size must be positive and finite, got " +
                      std::to_string(cell));
  const int64_t n = positions.dim(0);
  const double* p = positions.data();
  double min_x = 0, min_y = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(p[2 * i]) || !std::isfinite(p[2 * i + 1]))
      throw core::Error("spatial_order: position " + std::to_string(i) + " is not finite");
    min_x = i == 0 ? p[0] : std::min(min_x, p[2 * i]);
    min_y = i == 0 ? p[1] : std::min(min_y, p[2 * i + 1]);
  }
  // Cell coordinates are clamped to 32 bits: beyond 4e9 cells per axis the order is still a
  // valid permutation, only coarser.
  auto cell_of = [&](double v, double lo) {
    return static_cast<uint64_t>(std::min((v - lo) / cell, 4294967295.0));
  };
  std::vector<uint64_t> key(n);
  for (int64_t i = 0; i < n; ++i)
    key[i] =
        spread_bits(cell_of(p[2 * i], min_x)) | (spread_bits(cell_of(p[2 * i + 1], min_y)) << 1);
  std::vector<int64_t> order(n);
  std::iota(order.begin(), order.end(), int64_t(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](int64_t a, int64_t b) { return key[a] < key[b]; });
  return order;
}

std::vector<int64_t> degree_window_order(const Graph& graph, int64_t window) {
  if (window < 1)
    throw core::Error("degree_window_order: window = " + std::to_string(window) +
                      " must be at least 1");
  const int64_t n = graph.num_nodes();
  const std::vector<double>& degree = graph.in_degree();
  std::vector<int64_t> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), int64_t(0));
  for (int64_t begin = 0; begin < n; begin += window)
    std::stable_sort(order.begin() + begin, order.begin() + std::min(n, begin + window),
                     [&](int64_t a, int64_t b) { return degree[a] < degree[b]; });
  return order;
}

template <class T>
core::Tensor<T> permute_rows(const core::Tensor<T>& t, std::span<const int64_t> order) {
  if (t.rank() < 1) throw core::Error("permute_rows: needs a tensor of rank >= 1");
  const int64_t rows = t.dim(0), row = rows > 0 ? t.numel() / rows : 0;
  auto out = core::Tensor<T>::uninitialized(t.shape().with_dim(0, int64_t(order.size())));
  for (std::size_t k = 0; k < order.size(); ++k) {
    if (order[k] < 0 || order[k] >= rows)
      throw core::Error("permute_rows: order[" + std::to_string(k) +
                        "] = " + std::to_string(order[k]) + " is out of range for " +
                        std::to_string(rows) + " rows");
    std::copy_n(t.data() + order[k] * row, row, out.data() + int64_t(k) * row);
  }
  return out;
}

std::vector<int64_t> inverse_permutation(std::span<const int64_t> order) {
  const int64_t n = static_cast<int64_t>(order.size());
  std::vector<int64_t> inverse(n, -1);
  for (int64_t k = 0; k < n; ++k) {
    if (order[k] < 0 || order[k] >= n || inverse[order[k]] != -1)
      throw core::Error("inverse_permutation: entry " + std::to_string(k) + " (" +
                        std::to_string(order[k]) + ") makes this not a permutation of 0.." +
                        std::to_string(n - 1));
    inverse[order[k]] = k;
  }
  return inverse;
}

template core::Tensor<float> permute_rows(const core::Tensor<float>&, std::span<const int64_t>);
template core::Tensor<double> permute_rows(const core::Tensor<double>&, std::span<const int64_t>);
template core::Tensor<core::cfloat> permute_rows(const core::Tensor<core::cfloat>&,
                                                 std::span<const int64_t>);
template core::Tensor<core::cdouble> permute_rows(const core::Tensor<core::cdouble>&,
                                                  std::span<const int64_t>);

}  // namespace cvgnn::graph
