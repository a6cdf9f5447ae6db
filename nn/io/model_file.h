// Model files: a model's architecture and weights as JSON.
//
//   { "format": "cvgnn-model", "version": 3, "precision": "float32" | "float64",
//     "spec": { "arch": "invariant", "in": 3, "width": 8, "layers": 2, "out": 1,
//               "options": { "heads": 4, "norm": "gcn" } },          (options: numbers, strings)
//     "metadata": { "action_scale": 10, "trained_by": "dagger" },     (numbers and strings)
//     "checksum": "crc32:1a2b3c4d",
//     "parameters": [ { "name": "convs.0.weight", "dtype": "complex64", "shape": [6, 8],
//                       "data": [re, im, re, im, ...] }, ... ] }
//
// "checksum" is the CRC-32 (file_io.h) of the "parameters" array as nlohmann::json::dump writes
// it compactly; version 3 files must have it, and a changed digit of a weight is refused
// ("checksum mismatch"). Any registered architecture (model_registry.h) can be saved and
// loaded. Version 2 files (no checksum) and version 1 files (numeric metadata, no options) are
// still read.
//
// Loading validates the whole file before it allocates the model: the JSON, format, version,
// every spec field and its range, the caller's requirements (ModelRequirements: in and out
// sizes, complex or real features), every parameter entry (name, dtype, shape, data length,
// every value a finite number representable in the target precision: 1e39 is an error for a
// float32 model), the total parameter count against ModelFileLimits and, where the
// architecture can say it, against the count its spec implies. Every error is a core::Error
// that names the file and what is wrong. Files larger than the limit, and files that are not
// regular files (a FIFO, a device), are refused before reading.
//
// Saving refuses a model with a non-finite parameter (it names the parameter), so a diverged
// training run cannot leave an unloadable file. Values are written with enough digits to
// round-trip exactly; files are written atomically (a temporary file renamed into place).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "cvgnn/core/file_io.h"
#include "cvgnn/nn/framework/graph_model.h"
#include "cvgnn/nn/io/model_registry.h"
#include "cvgnn/nn/models/paper_models.h"  // the built-in architectures

namespace cvgnn::nn {

inline constexpr int kModelFormatVersion = 3;

template <class R>
using AnyModel = std::unique_ptr<GraphModel<R>>;

// Free-form annotations stored beside the weights (e.g. the trainer's action scale).
using MetadataValue = SpecValue;
using ModelMetadata = std::map<std::string, MetadataValue>;
// The number stored under `key`, or `fallback` when absent; throws if it holds a string.
double metadata_number(const ModelMetadata& metadata, const std::string& key, double fallback);

// What the caller will feed the model and read from it; checked before the model is built.
struct ModelRequirements {
  std::optional<bool> complex_features;
  std::optional<int64_t> in, out;
};

struct ModelFileLimits {
  int64_t max_file_bytes = int64_t(1) << 30;  // 1 GiB of JSON
  int64_t max_parameters = int64_t(1) << 26;  // real scalars (a complex weight counts twice)
};

template <class R>
struct ModelFile {
  AnyModel<R> model;
  ModelMetadata metadata;
};

template <class R>
std::string model_to_json(const Module<R>& model, const ModelSpec& spec,
                          const ModelMetadata& metadata = {});
template <class R>
std::string model_to_json(const GraphModel<R>& model, const ModelMetadata& metadata = {}) {
  return model_to_json<R>(model, model.spec(), metadata);
}
// Weights are converted to precision R.
template <class R>
ModelFile<R> model_file_from_json(const std::string& text, const ModelRequirements& needs = {},
                                  const ModelFileLimits& limits = {});
template <class R>
AnyModel<R> model_from_json(const std::string& text, const ModelRequirements& needs = {}) {
  return model_file_from_json<R>(text, needs).model;
}

template <class R>
void save_model(const GraphModel<R>& model, const std::string& path,
                const ModelMetadata& metadata = {});
template <class R>
ModelFile<R> load_model_file(const std::string& path, const ModelRequirements& needs = {},
                             const ModelFileLimits& limits = {});
template <class R>
AnyModel<R> load_model(const std::string& path, const ModelRequirements& needs = {}) {
  return load_model_file<R>(path, needs).model;
}

// Copies the parameters of a model file (or its JSON text) into an existing module, checking
// that the names, dtypes and shapes are exactly the module's (any architecture, no registry).
template <class R>
void load_parameters(Module<R>& module, const std::string& path);
template <class R>
void load_parameters_from_json(Module<R>& module, const std::string& text);

template <class R>
ModelSpec model_spec(const AnyModel<R>& model) {
  return model->spec();
}

}  // namespace cvgnn::nn
