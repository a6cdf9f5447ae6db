// The kernel-reference sweep's graphs (graph/ kernels): node i has sweep_degrees' in-degree
// from random sources, edges in destination order or shuffled (then the out-CSR's edge ids jump
// around, as a scattered pass meets them).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "cvgnn/core/index.h"
#include "cvgnn/graph/graph.h"
#include "kernels/kernel_sweep.h"

namespace cvgnn::testing {
namespace {

// A graph whose node i has sweep_degrees' in-degree, from random sources; its edges in
// destination order or shuffled.
graph::Graph sweep_graph(int64_t nodes, bool sorted, core::Generator& gen) {
  const auto degree = sweep_degrees(nodes, gen);
  std::vector<int64_t> src, dst;
  for (int64_t i = 0; i < nodes; ++i)
    for (int64_t k = 0; k < degree[size_t(i)]; ++k) {
      src.push_back(int64_t(gen.below(uint64_t(nodes))));
      dst.push_back(i);
    }
  if (!sorted)
    for (size_t e = src.size(); e > 1; --e) {
      const size_t f = size_t(gen.below(e));
      std::swap(src[e - 1], src[f]);
      std::swap(dst[e - 1], dst[f]);
    }
  return graph::Graph(nodes, core::Index(src), core::Index(dst));
}

}  // namespace
}  // namespace cvgnn::testing
