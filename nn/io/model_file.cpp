#include "cvgnn/nn/io/model_file.h"

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

namespace cvgnn::nn {

using json = nlohmann::json;

namespace {

constexpr int64_t kMaxChannels = 1 << 16;
constexpr int64_t kMaxLayers = 1 << 10;
constexpr int64_t kMaxRank = 8;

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
            if (!std::isfinite(x.real()) || !std::isfinite(x.imag()))
              fail("parameter \"" + name + "\" has a non-finite value; refusing to save it");
            data.push_back(double(x.real()));
            data.push_back(double(x.imag()));
          } else {
            if (!std::isfinite(x))
              fail("parameter \"" + name + "\" has a non-finite value; refusing to save it");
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

json values_json(const std::map<std::string, SpecValue>& values, const std::string& what) {
  json out = json::object();
  for (const auto& [key, value] : values) {
    if (const double* x = std::get_if<double>(&value)) {
      if (!std::isfinite(*x)) fail(what + " \"" + key + "\" is not finite");
      out[key] = *x;
    } else {
      out[key] = std::get<std::string>(value);
    }
  }
  return out;
}

const json& field(const json& obj, const char* key, const std::string& where) {
  if (!obj.is_object()) fail(where + " is not a JSON object");
  auto it = obj.find(key);
  if (it == obj.end()) fail(where + " has no \"" + key + "\"");
  return *it;
}

int64_t integer_value(const json& v, int64_t lo, int64_t hi, const std::string& what) {
  if (!v.is_number_integer()) fail(what + " is not an integer");
  // Unsigned values beyond int64 would wrap in get<int64_t>.
  if (v.is_number_unsigned() && v.get<uint64_t>() > uint64_t(hi))
    fail(what + " = " + v.dump() + " is outside [" + std::to_string(lo) + ", " +
         std::to_string(hi) + "]");
  const int64_t x = v.get<int64_t>();
  if (x < lo || x > hi)
    fail(what + " = " + std::to_string(x) + " is outside [" + std::to_string(lo) + ", " +
         std::to_string(hi) + "]");
  return x;
}

int64_t integer_field(const json& obj, const char* key, int64_t lo, int64_t hi,
                      const std::string& where) {
  return integer_value(field(obj, key, where), lo, hi, where + "." + key);
}

int64_t optional_integer(const json& obj, const char* key, int64_t lo, int64_t hi,
                         const std::string& where) {
  return obj.contains(key) ? integer_field(obj, key, lo, hi, where) : 0;
}

std::string string_field(const json& obj, const char* key, const std::string& where) {
  const json& v = field(obj, key, where);
  if (!v.is_string()) fail(where + "." + key + " is not a string");
  return v.get<std::string>();
}

// Numbers and strings of a "metadata" or "options" object (version 1 metadata: numbers only).
std::map<std::string, SpecValue> read_values(const json& obj, const std::string& what,
                                             bool strings_allowed) {
  if (!obj.is_object()) fail("\"" + what + "\" is not an object");
  std::map<std::string, SpecValue> out;
  for (const auto& [key, value] : obj.items()) {
    if (value.is_number()) {
      const double x = value.get<double>();
      if (!std::isfinite(x)) fail(what + " \"" + key + "\" is not a finite number");
      out[key] = x;
    } else if (value.is_string() && strings_allowed) {
      out[key] = value.get<std::string>();
    } else {
      fail(what + " \"" + key + "\" is not a finite number" +
           (strings_allowed ? " or a string" : ""));
    }
  }
  return out;
}

ModelSpec read_spec(const json& doc, int64_t version) {
  const json& s = field(doc, "spec", "file");
  if (!s.is_object()) fail("\"spec\" is not a JSON object");
  ModelSpec spec;
  spec.arch = string_field(s, "arch", "spec");
  spec.in = integer_field(s, "in", 1, kMaxChannels, "spec");
  spec.out = integer_field(s, "out", 1, kMaxChannels, "spec");
  spec.width = optional_integer(s, "width", 0, kMaxChannels, "spec");
  spec.layers = optional_integer(s, "layers", 0, kMaxLayers, "spec");
  if (version >= 2 && s.contains("options"))
    spec.options = read_values(s["options"], "spec option", /*strings_allowed=*/true);
  return spec;
}

void check_requirements(const ModelSpec& spec, const ModelRequirements& needs) {
  if (needs.in && spec.in != *needs.in)
    fail(spec.to_string() + " takes " + std::to_string(spec.in) + " input channels, the caller " +
         "feeds " + std::to_string(*needs.in));
  if (needs.out && spec.out != *needs.out)
    fail(spec.to_string() + " returns " + std::to_string(spec.out) +
         " output channels, the caller reads " + std::to_string(*needs.out));
}

// A parameter entry whose structure has been checked: what it claims, before any model exists.
struct CheckedEntry {
  const json* entry;
  std::string name;
  bool complex;
  std::vector<int64_t> shape;
};

// Checks one entry's name, dtype, shape and data (every value a finite number that fits R) and
// returns its real scalar count.
template <class R>
CheckedEntry check_entry(const json& entry, std::size_t k, int64_t budget, int64_t& scalars) {
  const std::string where = "parameter " + std::to_string(k);
  CheckedEntry c{&entry, string_field(entry, "name", where), false, {}};
  const std::string named = "parameter \"" + c.name + "\"";
  const std::string dtype = string_field(entry, "dtype", named);
  c.complex = dtype == "complex64" || dtype == "complex128";
  if (!c.complex && dtype != "float32" && dtype != "float64")
    fail(named + " has unknown dtype \"" + dtype + "\"");
  const json& shape = field(entry, "shape", named);
  if (!shape.is_array() || int64_t(shape.size()) > kMaxRank)
    fail(named + " has shape " + shape.dump().substr(0, 80) + ", not an array of at most " +
         std::to_string(kMaxRank) + " extents");
  int64_t numel = 1;
  for (const json& d : shape) {
    const int64_t extent = integer_value(d, 0, budget, named + " shape extent");
    c.shape.push_back(extent);
    if (extent != 0 && numel > budget / extent)
      fail(named + " has shape " + shape.dump() + ", more values than the limit of " +
           std::to_string(budget));
    numel *= extent;
  }
  const int64_t expected = numel * (c.complex ? 2 : 1);
  const json& data = field(entry, "data", named);
  if (!data.is_array() || int64_t(data.size()) != expected)
    fail(named + " has " + std::to_string(data.is_array() ? data.size() : 0) +
         " values, its shape " + shape.dump() + " needs " + std::to_string(expected));
  constexpr double kMax = double(std::numeric_limits<R>::max());
  for (std::size_t i = 0; i < data.size(); ++i) {
    const json& v = data[i];
    if (!v.is_number())
      fail(named + " value " + std::to_string(i) + " is " + v.dump().substr(0, 40) +
           ", not a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(named + " value " + std::to_string(i) + " is not finite");
    if (std::abs(x) > kMax)
      fail(named + " value " + std::to_string(i) + " = " + v.dump() + " overflows " +
           std::string(core::dtype_name<R>()));
  }
  scalars += expected;
  if (scalars > budget)
    fail("the parameters hold more than the limit of " + std::to_string(budget) + " real values");
  return c;
}

// Copies a checked entry into the module parameter it must match exactly.
template <class R>
void fill_parameter(const CheckedEntry& c, const NamedParameter<R>& target) {
  const std::string where = "parameter \"" + target.name + "\"";
  if (c.name != target.name)
    fail("parameter \"" + c.name + "\" found where the model has \"" + target.name + "\"");
  std::visit(
      [&](auto v) {
        using T = typename std::decay_t<decltype(v.value())>::value_type;
        constexpr bool complex = core::is_complex_v<T>;
        if (c.complex != complex)
          fail(where + " is " + (c.complex ? "complex" : "real") + " but the model expects " +
               (complex ? "a complex" : "a real") + " tensor");
        if (c.shape != v.shape().to_vector())
          fail(where + " has shape " + core::Shape(c.shape).to_string() + ", expected " +
               v.shape().to_string());
        const json& data = (*c.entry)["data"];
        auto& out = v.mutable_value();
        using RR = core::real_t<T>;
        for (int64_t i = 0; i < v.numel(); ++i) {
          if constexpr (complex)
            out[i] = T(RR(data[2 * i].template get<double>()),
                       RR(data[2 * i + 1].template get<double>()));
          else
            out[i] = T(data[i].template get<double>());
        }
      },
      target.parameter);
}

json parse_document(const std::string& text) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    fail(std::string("not valid JSON (") + e.what() + ")");
  }
}

// Checks every entry of doc["parameters"] within the limits.
template <class R>
std::vector<CheckedEntry> check_parameters(const json& doc, const ModelFileLimits& limits,
                                           int64_t& scalars) {
  const json& entries = field(doc, "parameters", "file");
  if (!entries.is_array()) fail("\"parameters\" is not an array");
  std::vector<CheckedEntry> checked;
  scalars = 0;
  for (std::size_t k = 0; k < entries.size(); ++k)
    checked.push_back(check_entry<R>(entries[k], k, limits.max_parameters, scalars));
  return checked;
}

template <class R>
void fill_module(Module<R>& module, const std::vector<CheckedEntry>& entries,
                 const std::string& what) {
  const auto expected = module.named_parameters();
  if (entries.size() != expected.size())
    fail("has " + std::to_string(entries.size()) + " parameters, the " + what + " has " +
         std::to_string(expected.size()));
  for (std::size_t k = 0; k < expected.size(); ++k) fill_parameter(entries[k], expected[k]);
}

// The checksum of a "parameters" array: CRC-32 of its compact JSON text, which a parse and a
// dump reproduce exactly (doubles are written with round-trip digits).
std::string parameters_checksum(const json& parameters) {
  try {
    return "crc32:" + core::crc32_hex(core::crc32(parameters.dump()));
  } catch (const json::exception& e) {
    fail(std::string("the parameters cannot be serialized (") + e.what() + ")");
  }
}

// Version 3 files must carry "checksum"; older ones have none (one present is still checked).
void check_checksum(const json& doc, int64_t version) {
  const auto it = doc.find("checksum");
  if (it == doc.end()) {
    if (version >= 3)
      fail("has no \"checksum\" (a version " + std::to_string(version) +
           " model file must have one)");
    return;
  }
  if (!it->is_string()) fail("\"checksum\" is not a string");
  const std::string expected = it->get<std::string>();
  if (expected.rfind("crc32:", 0) != 0 || expected.size() != 14)
    fail("\"checksum\" = " + it->dump().substr(0, 40) + " is not \"crc32:\" and 8 hex digits");
  const std::string found = parameters_checksum(doc["parameters"]);
  if (found != expected)
    fail("checksum mismatch (the file records " + expected + ", its parameters have " + found +
         "): the weights were changed or damaged");
}

std::string with_path(const std::string& path, const core::Error& e) {
  return path + ": " + e.what();
}

}  // namespace

double metadata_number(const ModelMetadata& metadata, const std::string& key, double fallback) {
  auto it = metadata.find(key);
  if (it == metadata.end()) return fallback;
  if (const double* x = std::get_if<double>(&it->second)) return *x;
  throw core::Error("model metadata \"" + key + "\" is a string, not a number");
}

template <class R>
std::string model_to_json(const Module<R>& model, const ModelSpec& spec,
                          const ModelMetadata& metadata) {
  if (spec.arch.empty()) fail("the spec has no architecture name");
  json params = json::array();
  for (const auto& np : model.named_parameters())
    params.push_back(parameter_json(np.name, np.parameter));
  json s{{"arch", spec.arch}, {"in", spec.in}, {"out", spec.out}};
  if (spec.width > 0) s["width"] = spec.width;
  if (spec.layers > 0) s["layers"] = spec.layers;
  if (!spec.options.empty()) s["options"] = values_json(spec.options, "spec option");
  const std::string checksum = parameters_checksum(params);
  json doc{{"format", "cvgnn-model"},
           {"version", kModelFormatVersion},
           {"precision", std::string(core::dtype_name<R>())},
           {"spec", std::move(s)},
           {"checksum", checksum},
           {"parameters", std::move(params)}};
  if (!metadata.empty()) doc["metadata"] = values_json(metadata, "metadata");
  return doc.dump(1);
}

namespace {

template <class R>
ModelFile<R> read_model_document(const std::string& text, const ModelRequirements& needs,
                                 const ModelFileLimits& limits) {
  if (int64_t(text.size()) > limits.max_file_bytes)
    fail("has " + std::to_string(text.size()) + " bytes, more than the limit of " +
         std::to_string(limits.max_file_bytes));
  const json doc = parse_document(text);
  if (!doc.is_object()) fail("top level is not a JSON object");
  if (string_field(doc, "format", "file") != "cvgnn-model")
    fail("\"format\" is not \"cvgnn-model\"");
  const int64_t version = integer_field(doc, "version", 0, 1 << 20, "file");
  if (version < 1 || version > kModelFormatVersion)
    fail("format version " + std::to_string(version) + " is not supported (this build reads 1 " +
         "to " + std::to_string(kModelFormatVersion) + ")");
  const ModelSpec spec = read_spec(doc, version);
  ModelMetadata metadata;
  if (doc.contains("metadata"))
    metadata = read_values(doc["metadata"], "metadata", /*strings_allowed=*/version >= 2);
  check_requirements(spec, needs);
  const Architecture& arch = find_architecture(spec.arch);

  // Everything the file claims is checked before the model is allocated.
  int64_t scalars = 0;
  const std::vector<CheckedEntry> entries = check_parameters<R>(doc, limits, scalars);
  if (arch.parameter_count) {
    const int64_t implied = arch.parameter_count(spec);
    if (implied > limits.max_parameters)
      fail(spec.to_string() + " has " + std::to_string(implied) +
           " parameters, more than the limit of " + std::to_string(limits.max_parameters));
    if (implied != scalars)
      fail("holds " + std::to_string(scalars) + " parameter values, the " + spec.to_string() +
           " model has " + std::to_string(implied));
  }
  AnyModel<R> model = make_model<R>(spec);
  if (needs.complex_features && model->complex_features() != *needs.complex_features)
    fail(spec.to_string() + " takes " + (model->complex_features() ? "complex" : "real") +
         " features, the caller needs " + (*needs.complex_features ? "complex" : "real") + " ones");
  fill_module<R>(*model, entries, spec.to_string() + " model");
  // Last, so that an entry that does not fit the model is named rather than reported as a
  // checksum mismatch (the model built so far is bounded by the checks above and dropped).
  check_checksum(doc, version);
  return {std::move(model), std::move(metadata)};
}

}  // namespace

template <class R>
ModelFile<R> model_file_from_json(const std::string& text, const ModelRequirements& needs,
                                  const ModelFileLimits& limits) {
  try {
    return read_model_document<R>(text, needs, limits);
  } catch (const core::Error& e) {
    // Errors of the registry or of a user factory get the same prefix as the reader's own.
    const std::string what = e.what();
    if (what.rfind("model file: ", 0) == 0) throw;
    fail(what);
  }
}

template <class R>
void load_parameters_from_json(Module<R>& module, const std::string& text) {
  const json doc = parse_document(text);
  if (!doc.is_object()) fail("top level is not a JSON object");
  int64_t scalars = 0;
  const ModelFileLimits limits;
  const std::vector<CheckedEntry> entries = check_parameters<R>(doc, limits, scalars);
  // Before the module is touched: a refused file leaves it as it was.
  const auto version = doc.find("version");
  check_checksum(doc, version != doc.end() && version->is_number_integer()
                          ? version->get<int64_t>()
                          : int64_t(kModelFormatVersion));
  fill_module<R>(module, entries, "module");
}

template <class R>
void save_model(const GraphModel<R>& model, const std::string& path,
                const ModelMetadata& metadata) {
  core::write_file_atomically(path, model_to_json<R>(model, model.spec(), metadata));
}

template <class R>
ModelFile<R> load_model_file(const std::string& path, const ModelRequirements& needs,
                             const ModelFileLimits& limits) {
  try {
    return model_file_from_json<R>(core::read_file(path, limits.max_file_bytes), needs, limits);
  } catch (const core::Error& e) {
    throw core::Error(with_path(path, e));
  }
}

template <class R>
void load_parameters(Module<R>& module, const std::string& path) {
  try {
    load_parameters_from_json<R>(module, core::read_file(path, ModelFileLimits{}.max_file_bytes));
  } catch (const core::Error& e) {
    throw core::Error(with_path(path, e));
  }
}

#define CVGNN_INSTANTIATE(R)                                                                    \
  template std::string model_to_json(const Module<R>&, const ModelSpec&, const ModelMetadata&); \
  template ModelFile<R> model_file_from_json<R>(const std::string&, const ModelRequirements&,   \
                                                const ModelFileLimits&);                        \
  template void save_model(const GraphModel<R>&, const std::string&, const ModelMetadata&);     \
  template ModelFile<R> load_model_file<R>(const std::string&, const ModelRequirements&,        \
                                           const ModelFileLimits&);                             \
  template void load_parameters<R>(Module<R>&, const std::string&);                             \
  template void load_parameters_from_json<R>(Module<R>&, const std::string&);
CVGNN_INSTANTIATE(float)
CVGNN_INSTANTIATE(double)
#undef CVGNN_INSTANTIATE

}  // namespace cvgnn::nn
