// The two interfaces every graph network in cvgnn implements.
//
//   GraphLayer<R, T>  one stage y = f(x, G) on node features of scalar type T (real R or complex
//                     std::complex<R>), where row i of y depends only on x_i, the rows x_j of i's
//                     in-neighbours and the data of the edges j -> i (rotations, angles, edge
//                     attributes) and, at most, the in-degrees of those neighbours. Layers that
//                     need no neighbour at all (activations) say so with uses_neighbours().
//   GraphModel<R>     a whole model: a ModelSpec (what a model file records), a forward on
//                     complex or real node features, and, for models built as a chain of
//                     GraphLayers, that chain (stages), which lets the per-agent runtime
//                     (agent_runtime.h) run the model one agent at a time, and which is the
//                     model's forward unless it says otherwise.
//
// Inference fusion is part of the protocol: under a NoGradGuard a chain of layers (a model's
// stages, a Sequential) runs through GraphLayer::fuse, which lets row-local work (products by a
// weight, elementwise activations) of neighbouring layers run in one pass over tiles of rows
// (core::RowChain) instead of writing an [N, C] tensor between every two of them. Any layer
// takes part: the default fuse runs its forward. The result has the bits of the forwards run one
// after another.
//
// The locality contract of GraphLayer is what makes a layer distributable: an agent that knows
// its own row, its senders' rows and degrees and its incoming edges can compute its output row.
#pragma once

#include <complex>
#include <cstdint>
#include <map>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include "cvgnn/core/row_chain.h"
#include "cvgnn/core/variable.h"
#include "cvgnn/graph/graph.h"
#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

// A free-form value in a model's spec options or metadata: a number or a string. Integers are
// stored as doubles (exact up to 2^53; store larger ones, such as 64-bit seeds, as strings).
class SpecValue : public std::variant<double, std::string> {
 public:
  using Base = std::variant<double, std::string>;
  SpecValue() : Base(0.0) {}
  SpecValue(double x) : Base(x) {}  // NOLINT: implicit on purpose, like the variant's
  template <class I>
  requires(std::is_integral_v<I> && !std::is_same_v<I, bool>) SpecValue(I x)
      : Base(static_cast<double>(x)) {}               // NOLINT
  SpecValue(std::string s) : Base(std::move(s)) {}    // NOLINT
  SpecValue(const char* s) : Base(std::string(s)) {}  // NOLINT
  // Equal when of the same kind and value (so `metadata.at("episodes") == 400` works).
  bool operator==(const SpecValue& other) const {
    return static_cast<const Base&>(*this) == static_cast<const Base&>(other);
  }
};
using SpecOptions = std::map<std::string, SpecValue>;

// What a model file records about an architecture: the registered architecture name, the node
// feature sizes every graph model has (in and out channels; complex or real as the model says),
// and, where they apply, width and layers (0 where they do not). `options` holds whatever else
// a user architecture needs to be rebuilt (e.g. {"heads": 4}).
struct ModelSpec {
  ModelSpec() = default;
  ModelSpec(std::string arch_name, int64_t in_channels, int64_t width_, int64_t layers_,
            int64_t out_channels, SpecOptions options_ = {})
      : arch(std::move(arch_name)),
        in(in_channels),
        width(width_),
        layers(layers_),
        out(out_channels),
        options(std::move(options_)) {}

  std::string arch;
  int64_t in = 0, width = 0, layers = 0, out = 0;
  SpecOptions options;

  std::string to_string() const;  // "invariant 3->16->1, 3 layers"
  // Typed access to options; throw core::Error naming the option if absent or of another type.
  double number(const std::string& key) const;
  double number(const std::string& key, double fallback) const;
  int64_t integer(const std::string& key) const;  // a number that is a whole value
  int64_t integer(const std::string& key, int64_t fallback) const;
  const std::string& string(const std::string& key) const;
};

template <class R, class T>
class GraphLayer : public Module<R> {
 public:
  // x: [N, in_channels()] with N = graph.num_nodes(); returns [N, out_channels()].
  virtual core::Variable<T> forward(const core::Variable<T>& x,
                                    const graph::Graph& graph) const = 0;
  virtual int64_t in_channels() const = 0;
  virtual int64_t out_channels() const = 0;
  // False for layers whose row i depends on x_i alone (no communication round needed).
  virtual bool uses_neighbours() const { return true; }
  // Appends the layer's stages in order (a composite appends its children's).
  virtual void append_stages(std::vector<const GraphLayer*>& out) const { out.push_back(this); }
  // Throws core::Error naming `layer` unless x is [graph.num_nodes(), in_channels()].
  void check_input(const core::Variable<T>& x, const graph::Graph& graph, const char* layer) const;
  // The same for the rows a fused chain holds ([chain.rows(), chain.cols()]).
  void check_input(const core::RowChain<T>& chain, const graph::Graph& graph,
                   const char* layer) const;

  // Inference: appends this layer to `chain`, the row-local stages pending on the rows of the
  // layer's input. The default runs what is pending, then forward. A layer whose forward is a
  // product by a weight or a row-local map, or ends or starts with one, appends that part
  // instead (ComplexSAGEConv, SAGEConv, PhaseAmplitudeTanh, Activation). An override must give
  // forward's bits and check its input as forward does. Called only without autodiff recording.
  virtual void fuse(core::RowChain<T>& chain, const graph::Graph& graph) const {
    chain = core::RowChain<T>({forward(chain.run(), graph)});
  }
};

// Throws core::Error naming `who`, the row, column and value of the first entry of x that is
// not finite: the check at a model's input (GraphModel::forward, and the Python layers'
// forward), since NaN or inf node features would otherwise come out as NaN rows without a
// word. One pass over x.
template <class T>
void check_finite_features(const core::Tensor<T>& x, const std::string& who);

// y = stages[n-1]( ... stages[0](x, G) ..., G): op by op when autodiff records, else fused
// through GraphLayer::fuse (the same bits). Throws core::Error when `stages` is empty.
template <class R, class T>
core::Variable<T> run_stages(const std::vector<const GraphLayer<R, T>*>& stages,
                             const core::Variable<T>& x, const graph::Graph& graph);

template <class R>
class GraphModel : public Module<R> {
 public:
  using C = std::complex<R>;

  virtual ModelSpec spec() const = 0;
  // True: the model takes and returns complex features (forward on Variable<C>); false: real.
  virtual bool complex_features() const = 0;

  // The forward of the model's kind; the other one throws core::Error, as does a non-finite
  // entry of x (check_finite_features). By default a model built as a chain runs its stages
  // (run_stages: fused for inference); a model that is not a chain overrides the forward of its
  // kind.
  virtual core::Variable<C> forward(const core::Variable<C>& x, const graph::Graph& graph) const;
  virtual core::Variable<R> forward(const core::Variable<R>& x, const graph::Graph& graph) const;

  // The per-edge frame data forward reads of a graph (graph::Graph::from_orientations builds
  // only that when asked); the default, both, is right for any model.
  virtual graph::Graph::FrameParts frame_parts() const { return graph::Graph::FrameParts::kBoth; }

  // The model as a chain of graph layers (empty when it is not one): forward(x, G) must equal
  // applying the stages in order.
  virtual std::vector<const GraphLayer<R, C>*> complex_stages() const { return {}; }
  virtual std::vector<const GraphLayer<R, R>*> real_stages() const { return {}; }

  int64_t in_channels() const { return spec().in; }
  int64_t out_channels() const { return spec().out; }
};

extern template class GraphLayer<float, float>;
extern template class GraphLayer<double, double>;
extern template class GraphLayer<float, std::complex<float>>;
extern template class GraphLayer<double, std::complex<double>>;
extern template class GraphModel<float>;
extern template class GraphModel<double>;
extern template core::Variable<float> run_stages(
    const std::vector<const GraphLayer<float, float>*>&, const core::Variable<float>&,
    const graph::Graph&);
extern template core::Variable<double> run_stages(
    const std::vector<const GraphLayer<double, double>*>&, const core::Variable<double>&,
    const graph::Graph&);
extern template core::Variable<std::complex<float>> run_stages(
    const std::vector<const GraphLayer<float, std::complex<float>>*>&,
    const core::Variable<std::complex<float>>&, const graph::Graph&);
extern template core::Variable<std::complex<double>> run_stages(
    const std::vector<const GraphLayer<double, std::complex<double>>*>&,
    const core::Variable<std::complex<double>>&, const graph::Graph&);

}  // namespace cvgnn::nn
