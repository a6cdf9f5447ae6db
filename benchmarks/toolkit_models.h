// The equivariant-toolkit models the benchmarks share (bench_toolkit, and bench_compare with
// its PyTorch twin in torch_compare.py): L layers of 3 -> W -> ... -> W -> 1 order-1 channels
// with a NormGate between layers,
//   gcn_model  ComplexGCNConv layers;
//   gat_model  ComplexGATConv layers, the hidden ones with 4 heads of W/4 channels concatenated,
//              the last one with 1 head of 1 channel (or, with GatLayer::kOutside, the same
//              model with docs/extending.md's GAT written from outside the library);
// and the edge-conditioned stacks, which read the relative position r_ij (edge attribute 0, a
// graph from paper_graph_batch(count, true)) and use a Bessel radial basis (8, cutoff 1):
//   so2_tp_model          SO2TensorProductConv layers (max_power 1), hidden channels of
//                         orders 0, 1, 2 (W/4, W/2, W/4);
//   so2_conv_model        SO2Conv layers (max_order_change 1), the same hidden orders;
//   gated_model           InvariantGatedConv layers (use_lengths, gate MLP hidden 32), order 1;
//   pair_attention_model  PairAttentionConv layers, the hidden ones with 4 heads of W/4
//                         order-1 channels, the last one with 1 head of 1 channel.
#pragma once

#include <memory>
#include <utility>

#include "cvgnn/nn/framework/sequential.h"
#include "cvgnn/nn/layers/complex_gat_conv.h"
#include "cvgnn/nn/layers/complex_gcn_conv.h"
#include "cvgnn/nn/layers/invariant_gated_conv.h"
#include "cvgnn/nn/layers/norm_gate.h"
#include "cvgnn/nn/layers/pair_attention_conv.h"
#include "cvgnn/nn/layers/so2_conv.h"
#include "cvgnn/nn/layers/so2_tensor_product_conv.h"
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

// The hidden orders of the tensor-product stacks: W/4, W/2 and W/4 channels of orders 0, 1, 2
// (as bench_toolkit's layer cases).
inline graph::RotationOrders mixed_orders(int64_t width) {
  const int64_t m = width / 4;
  return graph::RotationOrders({{m, 0}, {width - 2 * m, 1}, {m, 2}});
}

inline nn::RadialBasis toolkit_radial() { return {nn::RadialBasisKind::kBessel, 8, 1.0}; }

// 3 order-1 inputs -> hidden(W) -> ... -> 1 order-1 output, a NormGate after every hidden layer;
// add(in, out, last) appends one layer.
template <class AddLayer>
std::unique_ptr<ToolkitModel> conditioned_stack(const std::string& arch, int64_t layers,
                                                int64_t width, graph::RotationOrders hidden,
                                                AddLayer add) {
  using graph::RotationOrders;
  auto model = std::make_unique<ToolkitModel>(nn::ModelSpec(arch, 3, width, layers, 1));
  for (int64_t l = 0; l < layers; ++l) {
    const bool last = l + 1 == layers;
    const RotationOrders in = l == 0 ? RotationOrders::uniform(3, 1) : hidden;
    add(*model, in, last ? RotationOrders::uniform(1, 1) : hidden, last);
    if (!last) model->emplace_back<nn::NormGate<float>>(hidden);
  }
  return model;
}

inline std::unique_ptr<ToolkitModel> so2_tp_model(int64_t layers, int64_t width,
                                                  core::Generator& gen) {
  return conditioned_stack("so2_tp", layers, width, mixed_orders(width),
                           [&](ToolkitModel& m, auto in, auto out, bool) {
                             nn::TensorProductOptions o;
                             o.radial = toolkit_radial();
                             o.max_power = 1;
                             m.emplace_back<nn::SO2TensorProductConv<float>>(in, out, gen, o);
                           });
}

inline std::unique_ptr<ToolkitModel> so2_conv_model(int64_t layers, int64_t width,
                                                    core::Generator& gen) {
  return conditioned_stack("so2_conv", layers, width, mixed_orders(width),
                           [&](ToolkitModel& m, auto in, auto out, bool) {
                             nn::SO2ConvOptions o;
                             o.radial = toolkit_radial();
                             o.max_order_change = 1;
                             m.emplace_back<nn::SO2Conv<float>>(in, out, gen, o);
                           });
}

inline std::unique_ptr<ToolkitModel> gated_model(int64_t layers, int64_t width,
                                                 core::Generator& gen) {
  return conditioned_stack("gated", layers, width, graph::RotationOrders::uniform(width, 1),
                           [&](ToolkitModel& m, auto in, auto out, bool) {
                             nn::GatedConvOptions o;
                             o.use_lengths = true;
                             o.radial = toolkit_radial();
                             m.emplace_back<nn::InvariantGatedConv<float>>(in, out, gen, o);
                           });
}

inline std::unique_ptr<ToolkitModel> pair_attention_model(int64_t layers, int64_t width,
                                                          core::Generator& gen) {
  return conditioned_stack(
      "pair_attention", layers, width, graph::RotationOrders::uniform(width, 1),
      [&](ToolkitModel& m, auto in, auto, bool last) {
        const int64_t heads = last ? 1 : 4;
        m.emplace_back<nn::PairAttentionConv<float>>(
            in, graph::RotationOrders::uniform(last ? 1 : width / 4, 1), heads, gen);
      });
}

}  // namespace cvgnn::benchmarks
