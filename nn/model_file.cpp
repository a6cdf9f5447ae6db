#include "cvgnn/nn/model_file.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace cvgnn::nn {

using json = nlohmann::json;

namespace {

constexpr int64_t kMaxChannels = 1 << 16;
constexpr int64_t kMaxLayers = 1 << 10;

[[noreturn]] void fail(const std::string& what) {
  throw core::Error("model file: " + what);
}

template <class R>
json parameter_json(const std::string& name, const Parameter<R>& p) {
  return std::visit(
      [&](const auto& v) {
        using T = typename std::decay_t<decltype(v.value())>::value_type;
        json data = json::array();
        for (const T& x : v.value().storage()) {
          if constexpr (core::is_complex_v<T>) {
            data.push_back(double(x.real()));
            data.push_back(double(x.imag()));
          } else {
            data.push_back(double(x));
          }
        }
        return json{{"name", name},
                    {"dtype", std::string(core::dtype_name<T>())},
                    {"shape", v.shape().to_vector()},
                    {"data", std::move(data)}};
      },
      p);
}

const json& field(const json& obj, const char* key, const std::string& where) {
  if (!obj.is_object()) fail(where + " is not a JSON object");
  auto it = obj.find(key);
  if (it == obj.end()) fail(where + " has no \"" + key + "\"");
  return *it;
}

int64_t integer_field(const json& obj, const char* key, int64_t lo, int64_t hi,
                      const std::string& where) {
  const json& v = field(obj, key, where);
  if (!v.is_number_integer()) fail(where + "." + key + " is not an integer");
  const int64_t x = v.get<int64_t>();
  if (x < lo || x > hi)
    fail(where + "." + key + " = " + std::to_string(x) + " is outside [" + std::to_string(lo) +
         ", " + std::to_string(hi) + "]");
  return x;
}

std::string string_field(const json& obj, const char* key, const std::string& where) {
  const json& v = field(obj, key, where);
  if (!v.is_string()) fail(where + "." + key + " is not a string");
  return v.get<std::string>();
}

// Copies a parameter entry's data into the module's parameter (converting precision).
template <class R>
void load_parameter(const json& entry, const NamedParameter<R>& target) {
  const std::string where = "parameter \"" + target.name + "\"";
  std::visit(
      [&](auto v) {
        using T = typename std::decay_t<decltype(v.value())>::value_type;
        constexpr bool complex = core::is_complex_v<T>;
        const std::string dtype = string_field(entry, "dtype", where);
        const bool file_complex = dtype == "complex64" || dtype == "complex128";
        if (!file_complex && dtype != "float32" && dtype != "float64")
          fail(where + " has unknown dtype \"" + dtype + "\"");
        if (file_complex != complex)
          fail(where + " is " + dtype + " but the model expects " +
               (complex ? "a complex" : "a real") + " tensor");
        const json& shape = field(entry, "shape", where);
        if (!shape.is_array() || shape.size() != static_cast<std::size_t>(v.shape().rank()))
          fail(where + " has shape " + shape.dump() + ", expected " + v.shape().to_string());
        for (int a = 0; a < v.shape().rank(); ++a)
          if (!shape[a].is_number_integer() || shape[a].template get<int64_t>() != v.shape()[a])
            fail(where + " has shape " + shape.dump() + ", expected " + v.shape().to_string());
        const json& data = field(entry, "data", where);
        const std::size_t expected = static_cast<std::size_t>(v.numel()) * (complex ? 2 : 1);
        if (!data.is_array() || data.size() != expected)
          fail(where + " has " + std::to_string(data.is_array() ? data.size() : 0) +
               " values, expected " + std::to_string(expected));
        auto& out = v.mutable_value();
        for (std::size_t i = 0; i < expected; ++i) {
          if (!data[i].is_number())
            fail(where + " value " + std::to_string(i) + " is " + data[i].dump() +
                 ", not a number");
          const double x = data[i].template get<double>();
          if (!std::isfinite(x)) fail(where + " value " + std::to_string(i) + " is not finite");
          if constexpr (complex) {
            auto& z = out[static_cast<int64_t>(i / 2)];
            using RR = core::real_t<T>;
            z = i % 2 == 0 ? T(RR(x), z.imag()) : T(z.real(), RR(x));
          } else {
            out[static_cast<int64_t>(i)] = static_cast<T>(x);
          }
        }
      },
      target.parameter);
}

}  // namespace

template <class R>
std::string model_to_json(const Module<R>& model, const ModelSpec& spec,
                          const ModelMetadata& metadata) {
  json params = json::array();
  for (const auto& np : model.named_parameters())
    params.push_back(parameter_json(np.name, np.parameter));
  json doc{{"format", "cvgnn-model"},
           {"version", kModelFormatVersion},
           {"precision", std::string(core::dtype_name<R>())},
           {"spec",
            {{"arch", spec.arch},
             {"in", spec.in},
             {"width", spec.width},
             {"layers", spec.layers},
             {"out", spec.out}}},
           {"parameters", std::move(params)}};
  if (!metadata.empty()) {
    json meta = json::object();
    for (const auto& [key, value] : metadata) {
      if (!std::isfinite(value)) fail("metadata \"" + key + "\" is not finite");
      meta[key] = value;
    }
    doc["metadata"] = std::move(meta);
  }
  return doc.dump(1);
}

template <class R>
ModelFile<R> model_file_from_json(const std::string& text) {
  json doc;
  try {
    doc = json::parse(text);
  } catch (const json::exception& e) {
    fail(std::string("not valid JSON (") + e.what() + ")");
  }
  if (!doc.is_object()) fail("top level is not a JSON object");
  if (string_field(doc, "format", "file") != "cvgnn-model")
    fail("\"format\" is not \"cvgnn-model\"");
  const int64_t version = integer_field(doc, "version", 0, 1 << 20, "file");
  if (version != kModelFormatVersion)
    fail("format version " + std::to_string(version) + " is not supported (this build reads " +
         std::to_string(kModelFormatVersion) + ")");
  const json& s = field(doc, "spec", "file");
  ModelSpec spec;
  spec.arch = string_field(s, "arch", "spec");
  spec.in = integer_field(s, "in", 1, kMaxChannels, "spec");
  spec.width = integer_field(s, "width", 1, kMaxChannels, "spec");
  spec.layers = integer_field(s, "layers", 1, kMaxLayers, "spec");
  spec.out = integer_field(s, "out", 1, kMaxChannels, "spec");
  core::Generator unused(0);  // weights are overwritten below
  ModelMetadata metadata;
  if (auto it = doc.find("metadata"); it != doc.end()) {
    if (!it->is_object()) fail("\"metadata\" is not an object");
    for (const auto& [key, value] : it->items()) {
      if (!value.is_number() || !std::isfinite(value.template get<double>()))
        fail("metadata \"" + key + "\" is not a finite number");
      metadata[key] = value.template get<double>();
    }
  }

  auto fill = [&](const Module<R>& model) {
    const json& entries = field(doc, "parameters", "file");
    if (!entries.is_array()) fail("\"parameters\" is not an array");
    const auto expected = model.named_parameters();
    if (entries.size() != expected.size())
      fail("has " + std::to_string(entries.size()) + " parameters, the " + spec.to_string() +
           " model has " + std::to_string(expected.size()));
    for (std::size_t k = 0; k < expected.size(); ++k) {
      const std::string name = string_field(entries[k], "name", "parameter " + std::to_string(k));
      if (name != expected[k].name)
        fail("parameter " + std::to_string(k) + " is \"" + name + "\", expected \"" +
             expected[k].name + "\"");
      load_parameter(entries[k], expected[k]);
    }
  };
  if (spec.arch == "invariant") {
    auto model =
        std::make_unique<InvariantGNN<R>>(spec.width, spec.layers, unused, spec.in, spec.out);
    fill(*model);
    return {std::move(model), std::move(metadata)};
  }
  if (spec.arch == "baseline") {
    auto model =
        std::make_unique<BaselineGNN<R>>(spec.width, spec.layers, unused, spec.in, spec.out);
    fill(*model);
    return {std::move(model), std::move(metadata)};
  }
  fail("unknown architecture \"" + spec.arch + "\" (expected \"invariant\" or \"baseline\")");
}

template <class R>
void save_model(const InvariantGNN<R>& model, const std::string& path,
                const ModelMetadata& metadata) {
  write_file_atomically(path, model_to_json<R>(model, model.spec(), metadata));
}
template <class R>
void save_model(const BaselineGNN<R>& model, const std::string& path,
                const ModelMetadata& metadata) {
  write_file_atomically(path, model_to_json<R>(model, model.spec(), metadata));
}

template <class R>
ModelFile<R> load_model_file(const std::string& path) {
  try {
    return model_file_from_json<R>(read_file(path));
  } catch (const core::Error& e) {
    throw core::Error(path + ": " + e.what());
  }
}

template <class R>
ModelSpec model_spec(const AnyModel<R>& model) {
  return std::visit([](const auto& m) { return m->spec(); }, model);
}

#define CVGNN_INSTANTIATE(R)                                                                    \
  template std::string model_to_json(const Module<R>&, const ModelSpec&, const ModelMetadata&); \
  template ModelFile<R> model_file_from_json<R>(const std::string&);                            \
  template void save_model(const InvariantGNN<R>&, const std::string&, const ModelMetadata&);   \
  template void save_model(const BaselineGNN<R>&, const std::string&, const ModelMetadata&);    \
  template ModelFile<R> load_model_file<R>(const std::string&);                                 \
  template ModelSpec model_spec(const AnyModel<R>&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
