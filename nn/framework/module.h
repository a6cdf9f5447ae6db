// Module: the base of every layer and model. A module owns named parameters (real or complex
// Variables that require grad) and named child modules; parameters() walks the tree in
// registration order, so optimizers, model files and per-agent runtimes all see the same order.
#pragma once

#include <complex>
#include <cstdint>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "cvgnn/core/variable.h"

namespace cvgnn::nn {

// A parameter handle: shares its node with the module's member, so updating the value through
// either updates both. R is the real precision (float or double).
template <class R>
using Parameter = std::variant<core::Variable<R>, core::Variable<std::complex<R>>>;

template <class R>
struct NamedParameter {
  std::string name;  // dotted path, e.g. "convs.0.weight"
  Parameter<R> parameter;
};

template <class R>
class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;  // children are registered by address
  Module& operator=(const Module&) = delete;

  std::vector<NamedParameter<R>> named_parameters() const;
  std::vector<Parameter<R>> parameters() const;
  // Number of real scalars (a complex weight counts twice).
  int64_t parameter_count() const;
  void zero_grad();

  // Train/eval flag, propagated to children (no cvgnn module behaves differently today; the
  // flag is for user modules such as dropout).
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }

 protected:
  core::Variable<R> register_parameter(std::string name, core::Tensor<R> value);
  core::Variable<std::complex<R>> register_parameter(std::string name,
                                                     core::Tensor<std::complex<R>> value);
  void register_module(std::string name, Module& child);

 private:
  void collect(const std::string& prefix, std::vector<NamedParameter<R>>& out) const;

  std::vector<std::pair<std::string, Parameter<R>>> parameters_;
  std::vector<std::pair<std::string, Module*>> children_;
  bool training_ = true;
};

extern template class Module<float>;
extern template class Module<double>;

}  // namespace cvgnn::nn
