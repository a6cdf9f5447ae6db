#include "cvgnn/nn/framework/module.h"

namespace cvgnn::nn {

template <class R>
core::Variable<R> Module<R>::register_parameter(std::string name, core::Tensor<R> value) {
  core::Variable<R> v(std::move(value), /*requires_grad=*/true);
  parameters_.emplace_back(std::move(name), v);
  return v;
}

template <class R>
core::Variable<std::complex<R>> Module<R>::register_parameter(std::string name,
                                                              core::Tensor<std::complex<R>> value) {
  core::Variable<std::complex<R>> v(std::move(value), /*requires_grad=*/true);
  parameters_.emplace_back(std::move(name), v);
  return v;
}

template <class R>
void Module<R>::register_module(std::string name, Module& child) {
  children_.emplace_back(std::move(name), &child);
}

template <class R>
void Module<R>::collect(const std::string& prefix, std::vector<NamedParameter<R>>& out) const {
  for (const auto& [name, p] : parameters_) out.push_back({prefix + name, p});
  for (const auto& [name, child] : children_) child->collect(prefix + name + ".", out);
}

template <class R>
std::vector<NamedParameter<R>> Module<R>::named_parameters() const {
  std::vector<NamedParameter<R>> out;
  collect("", out);
  return out;
}

template <class R>
std::vector<Parameter<R>> Module<R>::parameters() const {
  std::vector<Parameter<R>> out;
  for (auto& np : named_parameters()) out.push_back(std::move(np.parameter));
  return out;
}

template <class R>
int64_t Module<R>::parameter_count() const {
  int64_t n = 0;
  for (const auto& p : parameters())
    std::visit(
        [&](const auto& v) {
          using T = typename std::decay_t<decltype(v.value())>::value_type;
          n += v.numel() * (core::is_complex_v<T> ? 2 : 1);
        },
        p);
  return n;
}

template <class R>
void Module<R>::zero_grad() {
  for (auto& p : parameters()) std::visit([](auto& v) { v.zero_grad(); }, p);
}

template <class R>
void Module<R>::train(bool on) {
  training_ = on;
  for (auto& [name, child] : children_) child->train(on);
}

template class Module<float>;
template class Module<double>;

}  // namespace cvgnn::nn
