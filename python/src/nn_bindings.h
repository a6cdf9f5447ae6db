// Shared pieces of the nn/ bindings (nn.cpp: models, model files, optimizers; toolkit.cpp: the
// equivariant layers, Sequential, assert_equivariant): holders, model specs and metadata as
// Python values, and the forward that takes NumPy arrays or Variables.
//
// Every Module, GraphLayer and GraphModel is held by a std::shared_ptr, so that a layer object
// can be shared by Python and by the Sequential models built from it, and so that a model loaded
// as a GraphModel<R> comes back to Python as its most derived bound class (InvariantGNN, ...).
#pragma once

#include <memory>
#include <string>
#include <type_traits>

#include <cvgnn/core/error.h>
#include <cvgnn/graph/graph.h>
#include <cvgnn/graph/rotation_orders.h>
#include <cvgnn/nn/framework/graph_model.h>
#include <cvgnn/nn/framework/init.h>
#include <cvgnn/nn/io/model_file.h>

#include "bindings.h"

namespace cvgnn::python {

template <class X>
using Holder = std::shared_ptr<X>;

template <class R>
std::string precision_name() {
  return std::is_same_v<R, float> ? "float32" : "float64";
}

// "float32" -> f(float{}), "float64" -> f(double{}).
template <class F>
py::object by_precision(const std::string& precision, F&& f) {
  if (precision == "float32") return f(float{});
  if (precision == "float64") return f(double{});
  throw py::value_error("precision must be \"float32\" or \"float64\", got \"" + precision + "\"");
}

inline nn::ComplexInit complex_init(const std::string& name) {
  if (name == "he") return nn::ComplexInit::He;
  if (name == "glorot") return nn::ComplexInit::Glorot;
  throw py::value_error("init must be \"he\" or \"glorot\", got \"" + name + "\"");
}

// A RotationOrders argument: a RotationOrders object or its text ("2x0+3x1").
inline graph::RotationOrders orders_from(py::handle obj, const char* what) {
  if (py::isinstance<graph::RotationOrders>(obj)) return obj.cast<graph::RotationOrders>();
  if (py::isinstance<py::str>(obj)) return graph::RotationOrders::parse(obj.cast<std::string>());
  throw py::type_error(std::string(what) +
                       " must be a RotationOrders or a string such as \"3x1\", got " +
                       py::repr(obj).cast<std::string>());
}

// Spec options and metadata: {str: number or str}. Booleans are refused (they would silently
// become 0 / 1).
inline nn::SpecValue spec_value_from(py::handle v, const std::string& key) {
  if (py::isinstance<py::str>(v)) return nn::SpecValue(v.cast<std::string>());
  if (!py::isinstance<py::bool_>(v) &&
      (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v)))
    return nn::SpecValue(v.cast<double>());
  if (!py::isinstance<py::bool_>(v) && py::hasattr(v, "__float__") && !py::hasattr(v, "__len__"))
    return nn::SpecValue(v.cast<double>());  // NumPy scalars
  throw py::type_error("value of \"" + key + "\" must be a number or a string, got " +
                       py::repr(v).cast<std::string>());
}
inline std::map<std::string, nn::SpecValue> spec_values_from(py::handle obj, const char* what) {
  std::map<std::string, nn::SpecValue> out;
  if (obj.is_none()) return out;
  if (!py::isinstance<py::dict>(obj))
    throw py::type_error(std::string(what) + " must be a dict {str: number or str}");
  for (auto item : obj.cast<py::dict>()) {
    if (!py::isinstance<py::str>(item.first))
      throw py::type_error(std::string(what) + " keys must be strings");
    const std::string key = item.first.cast<std::string>();
    out[key] = spec_value_from(item.second, key);
  }
  return out;
}
inline py::dict spec_values_dict(const std::map<std::string, nn::SpecValue>& values) {
  py::dict d;
  for (const auto& [k, v] : values) {
    if (const double* x = std::get_if<double>(&v))
      d[py::str(k)] = *x;
    else
      d[py::str(k)] = std::get<std::string>(v);
  }
  return d;
}

// forward on a NumPy array (no graph recorded, GIL released) or on a Variable (differentiable).
// `check_as`: the name under which non-finite features are refused (nn::check_finite_features)
// before the forward; a layer needs it, a GraphModel checks its own input.
template <class T, class M>
py::object forward_any(const M& m, py::handle x, const graph::Graph& g,
                       const std::string* check_as = nullptr) {
  if (py::isinstance<PyVariable>(x)) {
    const core::Variable<T>& v = get_variable<T>(x.cast<const PyVariable&>(), "x");
    core::Variable<T> y;
    {
      py::gil_scoped_release release;
      if (check_as && v.defined()) nn::check_finite_features(v.value(), *check_as);
      y = m.forward(v, g);
    }
    return py::cast(wrap(std::move(y)));
  }
  core::Variable<T> v(to_tensor<T>(x, "x"));
  core::Tensor<T> y;
  {
    py::gil_scoped_release release;
    if (check_as) nn::check_finite_features(v.value(), *check_as);
    core::NoGradGuard no_grad;
    y = m.forward(v, g).value();
  }
  return to_numpy(std::move(y));
}

// A layer's forward from Python: its input is checked for non-finite entries under the name
// of its Python class (ComplexGCNConv, ...), as a model's forward checks its own.
template <class T, class L>
py::object layer_forward(py::object self, py::handle x, const graph::Graph& g) {
  const std::string name = py::str(py::type::of(self).attr("__name__")).cast<std::string>();
  return forward_any<T, L>(self.cast<const L&>(), x, g, &name);
}

// A C++-owned model handed to Python as its most derived bound class.
template <class R>
py::object model_object(std::unique_ptr<nn::GraphModel<R>> model) {
  return py::cast(Holder<nn::GraphModel<R>>(std::move(model)));
}

}  // namespace cvgnn::python
