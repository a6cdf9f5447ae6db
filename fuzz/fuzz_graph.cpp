// libFuzzer target: graph::Graph built from arrays, as Python builds it (constructors,
// from_orientations, with_edge_attributes).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::graph_target(data, size);
  return 0;
}
