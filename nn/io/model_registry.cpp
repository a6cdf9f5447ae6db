#include "cvgnn/nn/io/model_registry.h"

#include <algorithm>
#include <map>
#include <mutex>

#include "cvgnn/nn/models/paper_models.h"
#include "cvgnn/nn/models/tensor_product_gnn.h"

namespace cvgnn::nn {

namespace {

struct Registry {
  std::mutex mutex;
  std::map<std::string, Architecture> entries;
};

Registry& registry() {
  static Registry* r = [] {
    auto* reg = new Registry;  // never destroyed: usable from other static destructors
    auto builtin = [&](const std::string& name, Architecture a) { reg->entries.emplace(name, a); };
    Architecture inv;
    inv.make_float = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<float>> {
      return std::make_unique<InvariantGNN<float>>(s);
    };
    inv.make_double = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<double>> {
      return std::make_unique<InvariantGNN<double>>(s);
    };
    inv.parameter_count = &InvariantGNN<float>::spec_parameter_count;
    builtin("invariant", std::move(inv));
    Architecture base;
    base.make_float = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<float>> {
      return std::make_unique<BaselineGNN<float>>(s);
    };
    base.make_double = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<double>> {
      return std::make_unique<BaselineGNN<double>>(s);
    };
    base.parameter_count = &BaselineGNN<float>::spec_parameter_count;
    builtin("baseline", std::move(base));
    Architecture tp;
    tp.make_float = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<float>> {
      return std::make_unique<TensorProductGNN<float>>(s);
    };
    tp.make_double = [](const ModelSpec& s) -> std::unique_ptr<GraphModel<double>> {
      return std::make_unique<TensorProductGNN<double>>(s);
    };
    builtin("tensor_product", std::move(tp));
    return reg;
  }();
  return *r;
}

std::string names_list(const std::map<std::string, Architecture>& entries) {
  std::string s;
  for (const auto& [name, a] : entries) s += (s.empty() ? "\"" : ", \"") + name + "\"";
  return s;
}

}  // namespace

void register_architecture(const std::string& name, Architecture architecture) {
  if (name.empty()) throw core::Error("register_architecture: the name is empty");
  if (!architecture.make_float || !architecture.make_double)
    throw core::Error("register_architecture: \"" + name + "\" needs a float and a double factory");
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  if (!r.entries.emplace(name, std::move(architecture)).second)
    throw core::Error("register_architecture: \"" + name + "\" is already registered");
}

bool is_registered_architecture(const std::string& name) {
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  return r.entries.count(name) > 0;
}

std::vector<std::string> registered_architectures() {
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  std::vector<std::string> names;
  for (const auto& [name, a] : r.entries) names.push_back(name);
  return names;
}

const Architecture& find_architecture(const std::string& name) {
  Registry& r = registry();
  std::lock_guard lock(r.mutex);
  auto it = r.entries.find(name);
  if (it == r.entries.end())
    throw core::Error("unknown architecture \"" + name + "\" (registered: " +
                      names_list(r.entries) +
                      "; a user architecture must be registered with register_architecture "
                      "before its files are loaded)");
  return it->second;  // entries are never removed, so the reference stays valid
}

template <class R>
std::unique_ptr<GraphModel<R>> make_model(const ModelSpec& spec) {
  const Architecture& a = find_architecture(spec.arch);
  std::unique_ptr<GraphModel<R>> model;
  if constexpr (std::is_same_v<R, float>)
    model = a.make_float(spec);
  else
    model = a.make_double(spec);
  if (!model) throw core::Error("architecture \"" + spec.arch + "\": the factory returned null");
  const ModelSpec built = model->spec();
  if (built.arch != spec.arch || built.in != spec.in || built.out != spec.out)
    throw core::Error("architecture \"" + spec.arch + "\": the factory built " +
                      built.to_string() + " from the spec " + spec.to_string());
  return model;
}

template std::unique_ptr<GraphModel<float>> make_model<float>(const ModelSpec&);
template std::unique_ptr<GraphModel<double>> make_model<double>(const ModelSpec&);

}  // namespace cvgnn::nn
