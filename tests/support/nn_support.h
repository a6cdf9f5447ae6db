// Shared pieces of the nn tests: random inputs and graph sizes, and the baseline's real-pair
// layout. Error measures are the library's (nn::relative_error in
// cvgnn/nn/framework/equivariance.h).
#pragma once

#include <algorithm>
#include <cmath>
#include <complex>

#include "cvgnn/core/tensor.h"
#include "cvgnn/graph/frames.h"
#include "cvgnn/graph/graph.h"
#include "support/graph_support.h"

namespace cvgnn::testing {

// Complex features [N, C] cast to precision R.
template <class R>
core::Tensor<std::complex<R>> random_features(int64_t n, int64_t c, core::Generator& gen) {
  return core::Tensor<std::complex<R>>::randn({n, c}, gen);
}

// [N, 2C] reals [Re g_1, Im g_1, ...] from complex [N, C] (the baseline's input layout).
template <class R>
core::Tensor<R> as_real_pairs(const core::Tensor<std::complex<R>>& g) {
  core::Tensor<R> out(core::Shape{g.dim(0), 2 * g.dim(1)});
  for (int64_t i = 0; i < g.numel(); ++i) {
    out[2 * i] = g[i].real();
    out[2 * i + 1] = g[i].imag();
  }
  return out;
}

template <class R>
core::Tensor<std::complex<R>> as_complex_pairs(const core::Tensor<R>& x) {
  core::Tensor<std::complex<R>> out(core::Shape{x.dim(0), x.dim(1) / 2});
  for (int64_t i = 0; i < out.numel(); ++i) out[i] = {x[2 * i], x[2 * i + 1]};
  return out;
}

// A random graph size for property tests: 0 and 1 appear often, then up to max_nodes.
inline int64_t random_graph_size(core::Generator& gen, int64_t max_nodes) {
  const uint64_t pick = gen.below(10);
  if (pick == 0) return 0;
  if (pick == 1) return 1;
  return 2 + static_cast<int64_t>(gen.below(static_cast<uint64_t>(max_nodes - 1)));
}

// A graph for inference tests (fused against op by op): mostly small (random_graph_size, so
// empty and one-node graphs too), every fourth of `trial` up to 1500 nodes at a mean in-degree
// of 8, so that the last layer of a width-16 or -32 model transforms first.
inline graph::Graph inference_case_graph(core::Generator& gen, int trial) {
  graph::RandomGraphOptions options;
  const bool large = trial % 4 == 3;
  options.mean_in_degree = large ? 8.0 : 4.0;
  const int64_t n = large ? 200 + int64_t(gen.below(1300)) : random_graph_size(gen, 60);
  return graph::random_graph(n, gen, options);
}

}  // namespace cvgnn::testing
