// Model files: a model's architecture and weights as JSON.
//
//   { "format": "cvgnn-model", "version": 1, "precision": "float32" | "float64",
//     "spec": { "arch": "invariant" | "baseline", "in": 3, "width": 8, "layers": 2, "out": 1 },
//     "metadata": { "action_scale": 10, ... },                       (optional, numbers only)
//     "parameters": [ { "name": "convs.0.weight", "dtype": "complex64", "shape": [6, 8],
//                       "data": [re, im, re, im, ...] }, ... ] }
//
// Values are written with enough digits to round-trip exactly. Files are written atomically
// (a temporary file renamed into place). Loading checks everything and throws core::Error naming
// what is wrong: unreadable or truncated JSON, another format or version, an unknown
// architecture, sizes out of range, a missing, extra, misshapen or mistyped parameter, and
// non-finite values.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <variant>

#include "cvgnn/nn/file_io.h"
#include "cvgnn/nn/models.h"

namespace cvgnn::nn {

inline constexpr int kModelFormatVersion = 1;

template <class R>
using AnyModel = std::variant<std::unique_ptr<InvariantGNN<R>>, std::unique_ptr<BaselineGNN<R>>>;

// Free-form numeric annotations stored beside the weights (e.g. the trainer's action scale).
using ModelMetadata = std::map<std::string, double>;

template <class R>
struct ModelFile {
  AnyModel<R> model;
  ModelMetadata metadata;
};

template <class R>
std::string model_to_json(const Module<R>& model, const ModelSpec& spec,
                          const ModelMetadata& metadata = {});
template <class R>
ModelFile<R> model_file_from_json(const std::string& text);  // weights converted to precision R
template <class R>
AnyModel<R> model_from_json(const std::string& text) {
  return model_file_from_json<R>(text).model;
}

template <class R>
void save_model(const InvariantGNN<R>& model, const std::string& path,
                const ModelMetadata& metadata = {});
template <class R>
void save_model(const BaselineGNN<R>& model, const std::string& path,
                const ModelMetadata& metadata = {});
template <class R>
ModelFile<R> load_model_file(const std::string& path);
template <class R>
AnyModel<R> load_model(const std::string& path) {
  return load_model_file<R>(path).model;
}
// The architecture of either model.
template <class R>
ModelSpec model_spec(const AnyModel<R>& model);

}  // namespace cvgnn::nn
