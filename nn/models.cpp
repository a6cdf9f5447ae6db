#include "cvgnn/nn/models.h"

#include "cvgnn/core/ops.h"

namespace cvgnn::nn {

namespace {
void check_sizes(const char* model, int64_t in, int64_t width, int64_t layers, int64_t out) {
  if (in <= 0 || width <= 0 || out <= 0 || layers < 1)
    throw core::Error(std::string(model) + ": sizes must be positive and layers >= 1, got in " +
                      std::to_string(in) + ", width " + std::to_string(width) + ", layers " +
                      std::to_string(layers) + ", out " + std::to_string(out));
}
// Channel count entering layer l of an L-layer in -> W ... W -> out stack.
int64_t layer_in(int64_t l, int64_t in, int64_t width) {
  return l == 0 ? in : width;
}
int64_t layer_out(int64_t l, int64_t layers, int64_t width, int64_t out) {
  return l == layers - 1 ? out : width;
}
}  // namespace

std::string ModelSpec::to_string() const {
  return arch + " " + std::to_string(in) + "->" + std::to_string(width) + "->" +
         std::to_string(out) + ", " + std::to_string(layers) + " layers";
}

template <class R>
InvariantGNN<R>::InvariantGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in,
                              int64_t out, ComplexInit init)
    : spec_{"invariant", in, width, layers, out} {
  check_sizes("InvariantGNN", in, width, layers, out);
  for (int64_t l = 0; l < layers; ++l) {
    convs.push_back(std::make_unique<ComplexSAGEConv<R>>(
        layer_in(l, in, width), layer_out(l, layers, width, out), gen, init));
    this->register_module("convs." + std::to_string(l), *convs.back());
    if (l + 1 < layers) {
      activations.push_back(std::make_unique<PhaseAmplitudeTanh<R>>(width));
      this->register_module("activations." + std::to_string(l), *activations.back());
    }
  }
}

template <class R>
core::Variable<std::complex<R>> InvariantGNN<R>::forward(const core::Variable<C>& x,
                                                         const graph::Graph& graph) const {
  core::Variable<C> h = x;
  for (std::size_t l = 0; l < convs.size(); ++l) {
    h = convs[l]->forward(h, graph);
    if (l < activations.size()) h = activations[l]->forward(h);
  }
  return h;
}

template <class R>
BaselineGNN<R>::BaselineGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in,
                            int64_t out)
    : spec_{"baseline", in, width, layers, out} {
  check_sizes("BaselineGNN", in, width, layers, out);
  for (int64_t l = 0; l < layers; ++l) {
    convs.push_back(std::make_unique<SAGEConv<R>>(layer_in(l, in, width),
                                                  layer_out(l, layers, width, out), gen));
    this->register_module("convs." + std::to_string(l), *convs.back());
  }
}

template <class R>
core::Variable<R> BaselineGNN<R>::forward(const core::Variable<R>& x,
                                          const graph::Graph& graph) const {
  const core::Variable<R> angle_mean = edge_angle_mean<R>(graph);
  core::Variable<R> h = x;
  for (std::size_t l = 0; l < convs.size(); ++l) {
    h = convs[l]->forward(h, graph, angle_mean);
    if (l + 1 < convs.size()) h = core::tanh(h);
  }
  return h;
}

template class InvariantGNN<float>;
template class InvariantGNN<double>;
template class BaselineGNN<float>;
template class BaselineGNN<double>;

}  // namespace cvgnn::nn
