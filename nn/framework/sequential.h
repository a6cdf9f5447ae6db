// Containers of modules.
//   ModuleList<R>      owns modules, registered under their index ("0", "1", ...), so a model's
//                      parameter names are "layers.0.weight" and so on.
//   Sequential<R, T>   a chain of GraphLayers, itself a GraphLayer: y = f_n(... f_1(x, G) ..., G).
//                      Widths are checked as layers are added; its stages (for the per-agent
//                      runtime) are its layers' stages in order; its inference is fused
//                      (GraphLayer::fuse), nested Sequentials included.
#pragma once

#include <memory>
#include <utility>
#include <vector>

#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

template <class R>
class ModuleList : public Module<R> {
 public:
  template <class M>
  M& push_back(std::unique_ptr<M> module) {
    M& ref = *module;
    this->register_module(std::to_string(modules_.size()), ref);
    modules_.push_back(std::move(module));
    return ref;
  }
  template <class M, class... Args>
  M& emplace_back(Args&&... args) {
    return push_back(std::make_unique<M>(std::forward<Args>(args)...));
  }
  std::size_t size() const { return modules_.size(); }
  bool empty() const { return modules_.empty(); }
  Module<R>& operator[](std::size_t i) { return *modules_.at(i); }
  const Module<R>& operator[](std::size_t i) const { return *modules_.at(i); }

 private:
  std::vector<std::unique_ptr<Module<R>>> modules_;
};

template <class R, class T>
class Sequential : public GraphLayer<R, T> {
 public:
  // Appends a layer; throws core::Error if its input width is not the previous output width.
  template <class L>
  L& push_back(std::unique_ptr<L> layer) {
    if (!layers_.empty() && layer->in_channels() != layers_.back()->out_channels())
      throw core::Error("Sequential: layer " + std::to_string(layers_.size()) + " takes " +
                        std::to_string(layer->in_channels()) +
                        " channels, the previous one returns " +
                        std::to_string(layers_.back()->out_channels()));
    L& ref = *layer;
    this->register_module(std::to_string(layers_.size()), ref);
    layers_.push_back(std::move(layer));
    return ref;
  }
  template <class L, class... Args>
  L& emplace_back(Args&&... args) {
    return push_back(std::make_unique<L>(std::forward<Args>(args)...));
  }

  // The layers one after another; for inference fused (run_stages, GraphLayer::fuse).
  core::Variable<T> forward(const core::Variable<T>& x, const graph::Graph& graph) const override {
    if (layers_.empty()) throw core::Error("Sequential: no layers");
    std::vector<const GraphLayer<R, T>*> layers;
    for (const auto& layer : layers_) layers.push_back(layer.get());
    return run_stages<R, T>(layers, x, graph);
  }
  void fuse(core::RowChain<T>& chain, const graph::Graph& graph) const override {
    if (layers_.empty()) throw core::Error("Sequential: no layers");
    for (const auto& layer : layers_) layer->fuse(chain, graph);
  }
  int64_t in_channels() const override {
    return layers_.empty() ? 0 : layers_.front()->in_channels();
  }
  int64_t out_channels() const override {
    return layers_.empty() ? 0 : layers_.back()->out_channels();
  }
  bool uses_neighbours() const override {
    for (const auto& layer : layers_)
      if (layer->uses_neighbours()) return true;
    return false;
  }
  void append_stages(std::vector<const GraphLayer<R, T>*>& out) const override {
    for (const auto& layer : layers_) layer->append_stages(out);
  }
  // Its stages, flattened.
  std::vector<const GraphLayer<R, T>*> stages() const {
    std::vector<const GraphLayer<R, T>*> out;
    append_stages(out);
    return out;
  }
  std::size_t size() const { return layers_.size(); }
  const GraphLayer<R, T>& operator[](std::size_t i) const { return *layers_.at(i); }

 private:
  std::vector<std::unique_ptr<GraphLayer<R, T>>> layers_;
};

}  // namespace cvgnn::nn
