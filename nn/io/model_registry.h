// The architecture registry: architecture name -> how to build a model from a model file's spec.
//
// load_model (model_file.h) builds whatever architecture a file names through this registry, so
// a user architecture becomes loadable by registering it once, before loading:
//
//   template <class R> class MyGAT : public nn::GraphModel<R> {
//    public:
//     explicit MyGAT(const nn::ModelSpec& spec);   // reads spec.in, spec.out, spec.options
//     ...
//   };
//   nn::register_architecture<MyGAT>("my_gat");
//
// "invariant" (InvariantGNN) and "baseline" (BaselineGNN) are registered from the start. An
// architecture may also say how many real parameters a spec implies (a static
// `int64_t spec_parameter_count(const ModelSpec&)` on the class, found automatically): model files
// then check a file's parameter list against it before allocating the model, so a small file
// cannot make the loader build a huge model. Without it the loader checks the file's own
// parameter count against its size limit before building and compares afterwards.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cvgnn/nn/framework/graph_model.h"

namespace cvgnn::nn {

template <class R>
using ModelFactory = std::function<std::unique_ptr<GraphModel<R>>(const ModelSpec&)>;
using ParameterCountFn = std::function<int64_t(const ModelSpec&)>;

struct Architecture {
  ModelFactory<float> make_float;
  ModelFactory<double> make_double;
  ParameterCountFn parameter_count;  // optional
};

// Registers `name`; throws core::Error if it is empty or already registered (re-registering
// the same name is a mistake that would make files ambiguous).
void register_architecture(const std::string& name, Architecture architecture);

namespace detail {
template <class M>
concept HasParameterCount = requires(const ModelSpec& s) {
  { M::spec_parameter_count(s) } -> std::convertible_to<int64_t>;
};
}  // namespace detail

// M<R> must derive from GraphModel<R> and be constructible from a ModelSpec, for R = float and
// double.
template <template <class> class M>
void register_architecture(const std::string& name) {
  Architecture a;
  a.make_float = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<float>> {
    return std::make_unique<M<float>>(s);
  };
  a.make_double = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<double>> {
    return std::make_unique<M<double>>(s);
  };
  if constexpr (detail::HasParameterCount<M<float>>)
    a.parameter_count = [](const ModelSpec& s) { return int64_t(M<float>::spec_parameter_count(s)); };
  register_architecture(name, std::move(a));
}

bool is_registered_architecture(const std::string& name);
std::vector<std::string> registered_architectures();  // sorted
// The registered entry; throws core::Error naming the architecture and the registered ones.
const Architecture& find_architecture(const std::string& name);

// Builds the model a spec describes (random weights), checking that the result reports the
// same architecture, in and out sizes.
template <class R>
std::unique_ptr<GraphModel<R>> make_model(const ModelSpec& spec);

}  // namespace cvgnn::nn
