// The equivariant-toolkit models the benchmarks share (bench_toolkit, and bench_compare with
// its PyTorch twin in torch_compare.py): L layers of 3 -> W -> ... -> W -> 1 order-1 channels
// with a NormGate between layers,
//   gcn_model  ComplexGCNConv layers;
//   gat_model  ComplexGATConv layers, the hidden ones with 4 heads of W/4 channels concatenated,
//              the last one with 1 head of 1 channel (or, with GatLayer::kOutside, the same
//              model with docs/extending.md's GAT written from outside the library).
#pragma once

#include <memory>
#include <utility>

#include "cvgnn/nn/framework/sequential.h"
#include "cvgnn/nn/layers/complex_gat_conv.h"
#include "cvgnn/nn/layers/complex_gcn_conv.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "extending/outside_gat.h"

namespace cvgnn::benchmarks {

// A Sequential that knows its spec ("gcn" or "gat", 3 -> W -> 1, L layers), so bench_compare
// can save it with nn::model_to_json like the built-in models.
class ToolkitModel : public nn::Sequential<float, core::cfloat> {
 public:
  explicit ToolkitModel(nn::ModelSpec spec) : spec_(std::move(spec)) {}
  const nn::ModelSpec& spec() const { return spec_; }

 private:
  nn::ModelSpec spec_;
};

inline std::unique_ptr<ToolkitModel> gcn_model(int64_t layers, int64_t width,
                                               core::Generator& gen) {
  using graph::RotationOrders;
  auto model = std::make_unique<ToolkitModel>(nn::ModelSpec("gcn", 3, width, layers, 1));
  for (int64_t l = 0; l < layers; ++l) {
    const int64_t in = l == 0 ? 3 : width, out = l + 1 == layers ? 1 : width;
    model->emplace_back<nn::ComplexGCNConv<float>>(RotationOrders::uniform(in, 1),
                                                   RotationOrders::uniform(out, 1), gen);
    if (l + 1 < layers) model->emplace_back<nn::NormGate<float>>(RotationOrders::uniform(out, 1));
  }
  return model;
}

enum class GatLayer { kShipped, kOutside };

inline std::unique_ptr<ToolkitModel> gat_model(int64_t layers, int64_t width, core::Generator& gen,
                                               GatLayer layer = GatLayer::kShipped) {
  using graph::RotationOrders;
  auto model = std::make_unique<ToolkitModel>(nn::ModelSpec("gat", 3, width, layers, 1));
  for (int64_t l = 0; l < layers; ++l) {
    const int64_t in = l == 0 ? 3 : width;
    const bool last = l + 1 == layers;
    nn::GATOptions options;
    options.heads = last ? 1 : 4;
    const auto per_head = RotationOrders::uniform(last ? 1 : width / 4, 1);
    if (layer == GatLayer::kOutside)
      model->emplace_back<OutsideGATConv<float>>(RotationOrders::uniform(in, 1), per_head,
                                                 options.heads, gen);
    else
      model->emplace_back<nn::ComplexGATConv<float>>(RotationOrders::uniform(in, 1), per_head, gen,
                                                     options);
    if (!last) model->emplace_back<nn::NormGate<float>>(RotationOrders::uniform(width, 1));
  }
  return model;
}

}  // namespace cvgnn::benchmarks
