#include "cvgnn/nn/models/paper_models.h"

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
void check_arch(const ModelSpec& spec, const char* arch) {
  if (spec.arch != arch)
    throw core::Error(std::string("a \"") + arch + "\" model cannot be built from a \"" +
                      spec.arch + "\" spec");
}
// Sum over layers of (rows per input channel * in_l + extra rows) * out_l * scalars per weight,
// in int64 with every factor bounded by the caller.
int64_t stack_weight_count(const ModelSpec& s, int64_t rows_per_in, int64_t extra_rows,
                           int64_t scalars) {
  int64_t n = 0;
  for (int64_t l = 0; l < s.layers; ++l)
    n += (rows_per_in * layer_in(l, s.in, s.width) + extra_rows) *
         layer_out(l, s.layers, s.width, s.out) * scalars;
  return n;
}
}  // namespace

// The generator for models built from a spec: their weights are overwritten by the loader.
static core::Generator& unused_generator() {
  thread_local core::Generator gen(0);
  return gen;
}

template <class R>
InvariantGNN<R>::InvariantGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in,
                              int64_t out, ComplexInit init)
    : spec_("invariant", in, width, layers, out) {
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
InvariantGNN<R>::InvariantGNN(const ModelSpec& spec)
    : InvariantGNN(spec.width, spec.layers, unused_generator(), spec.in, spec.out) {
  check_arch(spec, "invariant");
}

template <class R>
int64_t InvariantGNN<R>::spec_parameter_count(const ModelSpec& s) {
  check_sizes("InvariantGNN", s.in, s.width, s.layers, s.out);
  // Complex W [2 in_l, out_l] per layer; bias and phase [W] per activation.
  return stack_weight_count(s, 2, 0, 2) + (s.layers - 1) * 2 * s.width;
}

template <class R>
std::vector<const GraphLayer<R, std::complex<R>>*> InvariantGNN<R>::complex_stages() const {
  std::vector<const GraphLayer<R, C>*> stages;
  for (std::size_t l = 0; l < convs.size(); ++l) {
    stages.push_back(convs[l].get());
    if (l < activations.size()) stages.push_back(activations[l].get());
  }
  return stages;
}

template <class R>
BaselineGNN<R>::BaselineGNN(int64_t width, int64_t layers, core::Generator& gen, int64_t in,
                            int64_t out)
    : spec_("baseline", in, width, layers, out) {
  check_sizes("BaselineGNN", in, width, layers, out);
  for (int64_t l = 0; l < layers; ++l) {
    convs.push_back(std::make_unique<SAGEConv<R>>(layer_in(l, in, width),
                                                  layer_out(l, layers, width, out), gen));
    this->register_module("convs." + std::to_string(l), *convs.back());
    if (l + 1 < layers)
      activations.push_back(std::make_unique<Activation<R>>(ActivationKind::kTanh, width));
  }
}

template <class R>
BaselineGNN<R>::BaselineGNN(const ModelSpec& spec)
    : BaselineGNN(spec.width, spec.layers, unused_generator(), spec.in, spec.out) {
  check_arch(spec, "baseline");
}

template <class R>
int64_t BaselineGNN<R>::spec_parameter_count(const ModelSpec& s) {
  check_sizes("BaselineGNN", s.in, s.width, s.layers, s.out);
  // Real W [2 in_l + 1, out_l] and bias [out_l] per layer.
  return stack_weight_count(s, 2, 1, 1) + (s.layers - 1) * s.width + s.out;
}

template <class R>
std::vector<const GraphLayer<R, R>*> BaselineGNN<R>::real_stages() const {
  std::vector<const GraphLayer<R, R>*> stages;
  for (std::size_t l = 0; l < convs.size(); ++l) {
    stages.push_back(convs[l].get());
    if (l < activations.size()) stages.push_back(activations[l].get());
  }
  return stages;
}

template class InvariantGNN<float>;
template class InvariantGNN<double>;
template class BaselineGNN<float>;
template class BaselineGNN<double>;

}  // namespace cvgnn::nn
