// Bindings of core/: Variable (the autodiff handle, one Python class for the four element
// types), Generator, a few differentiable ops and the losses.
#include <cvgnn/core/ops.h>
#include <cvgnn/core/random.h>
#include <cvgnn/core/storage.h>
#include <cvgnn/core/thread_pool.h>
#include <cvgnn/nn/optim/loss.h>

#include "bindings.h"
#include "exclusive_use.h"

namespace cvgnn::python {

namespace {

PyVariable new_variable(py::handle obj, bool requires_grad) {
  return variable_from(obj, requires_grad, "Variable", "Variable value");
}

}  // namespace

void bind_core(py::module_& m) {
  py::class_<core::Generator>(m, "Generator",
                              "Seeded random source whose streams are identical on every platform")
      .def(py::init<uint64_t>(), py::arg("seed") = 0)
      .def("uniform", py::overload_cast<>(&core::Generator::uniform))
      .def("normal", py::overload_cast<>(&core::Generator::normal))
      .def("next_u64", &core::Generator::next_u64);

  py::class_<PyVariable>(m, "Variable", R"doc(
A node of cvgnn's reverse-mode autodiff graph (float32, float64, complex64 or complex128).

Variable(value, requires_grad=False) copies `value` (a NumPy array) once. `.value` and `.grad`
are NumPy views of the node's tensors (no copy; writing into `.value` changes the Variable).
A `.grad` view stays valid for as long as it lives: zero_grad marks the gradient as gone (`.grad`
is then None) but keeps its buffer, which the next backward overwrites, so an old view reads the
Variable's latest gradient. Complex gradients follow PyTorch: grad = dL/dRe + i dL/dIm.)doc")
      .def(py::init(&new_variable), py::arg("value"), py::arg("requires_grad") = false)
      .def_property_readonly(
          "value",
          [](py::object self) {
            const auto& pv = self.cast<const PyVariable&>();
            return std::visit(
                [&](const auto& x) -> py::array { return view_numpy(x.value(), self); }, pv.v);
          })
      .def_property_readonly(
          "grad",
          [](py::object self) -> py::object {
            const auto& pv = self.cast<const PyVariable&>();
            return std::visit(
                [&](const auto& x) -> py::object {
                  if (!x.has_grad()) return py::none();
                  // The view must never outlive the buffer: the node keeps it from now on.
                  x.node()->pin_grad();
                  return view_numpy(x.grad(), self);
                },
                pv.v);
          },
          "The accumulated gradient (a view), or None before any backward reached it")
      .def_property(
          "requires_grad",
          [](const PyVariable& pv) {
            return std::visit([](const auto& x) { return x.requires_grad(); }, pv.v);
          },
          [](PyVariable& pv, bool flag) {
            std::visit([&](auto& x) { x.set_requires_grad(flag); }, pv.v);
          })
      .def_property_readonly("shape",
                             [](const PyVariable& pv) {
                               return std::visit(
                                   [](const auto& x) {
                                     auto v = x.shape().to_vector();
                                     py::tuple t(v.size());
                                     for (std::size_t k = 0; k < v.size(); ++k) t[k] = v[k];
                                     return t;
                                   },
                                   pv.v);
                             })
      .def_property_readonly("dtype",
                             [](const PyVariable& pv) {
                               return std::visit(
                                   [](const auto& x) {
                                     using T =
                                         typename std::decay_t<decltype(x.value())>::value_type;
                                     return py::dtype::of<T>();
                                   },
                                   pv.v);
                             })
      .def_property_readonly("is_leaf",
                             [](const PyVariable& pv) {
                               return std::visit([](const auto& x) { return x.node()->is_leaf(); },
                                                 pv.v);
                             })
      .def(
          "backward",
          [](PyVariable& pv, py::object seed, bool retain_graph) {
            std::visit(
                [&](auto& x) {
                  using T = typename std::decay_t<decltype(x.value())>::value_type;
                  if (seed.is_none()) {
                    py::gil_scoped_release release;
                    std::unique_lock graphs(autodiff_mutex());
                    x.backward(retain_graph);
                  } else {
                    const std::vector<int64_t> dims = x.shape().to_vector();
                    core::Tensor<T> s = to_tensor<T>(seed, "backward seed", dims);
                    py::gil_scoped_release release;
                    std::unique_lock graphs(autodiff_mutex());
                    x.backward(s, retain_graph);
                  }
                },
                pv.v);
          },
          py::arg("seed") = py::none(), py::arg("retain_graph") = false,
          "Backward pass. Without a seed the Variable must be a real one-element loss; with one "
          "(an array of the Variable's shape and dtype: dL/dRe + i dL/dIm) any Variable.")
      .def("zero_grad",
           [](PyVariable& pv) {
             py::gil_scoped_release release;
             std::unique_lock graphs(autodiff_mutex());
             std::visit([](auto& x) { x.zero_grad(); }, pv.v);
           })
      .def("retain_grad",
           [](PyVariable& pv) { std::visit([](auto& x) { x.retain_grad(); }, pv.v); })
      .def("detach",
           [](const PyVariable& pv) {
             return std::visit([](const auto& x) { return wrap(x.detach()); }, pv.v);
           })
      .def(
          "numpy",
          [](const PyVariable& pv) {
            return std::visit(
                [](const auto& x) -> py::array { return to_numpy(core::Tensor(x.value())); }, pv.v);
          },
          "A copy of the value as a NumPy array")
      .def("item",
           [](const PyVariable& pv) {
             return std::visit(
                 [](const auto& x) -> py::object { return py::cast(x.value().item()); }, pv.v);
           })
      .def("__repr__",
           [](const PyVariable& pv) {
             return std::visit(
                 [](const auto& x) {
                   using T = typename std::decay_t<decltype(x.value())>::value_type;
                   return "Variable(" + x.value().to_string() + ", dtype=" + dtype_string<T>() +
                          (x.requires_grad() ? ", requires_grad=True)" : ")");
                 },
                 pv.v);
           })
      // + - * / @ with Variables, arrays and numbers: ops.cpp.
      .def("__neg__", [](const PyVariable& a) {
        return std::visit([](const auto& x) { return wrap(-x); }, a.v);
      });

  // sum, mean and the other ops: ops.cpp.
  auto complex_to_real = [&m](const char* name, auto op, const char* doc) {
    m.def(
        name,
        [op, name](const PyVariable& a) -> PyVariable {
          if (auto* z = std::get_if<core::Variable<cfloat>>(&a.v)) return wrap(op(*z));
          if (auto* z = std::get_if<core::Variable<cdouble>>(&a.v)) return wrap(op(*z));
          throw py::type_error(std::string(name) + ": expects a complex Variable");
        },
        py::arg("z"), doc);
  };
  complex_to_real(
      "real", [](const auto& z) { return core::real(z); }, "Re z");
  complex_to_real(
      "imag", [](const auto& z) { return core::imag(z); }, "Im z");
  complex_to_real(
      "abs2", [](const auto& z) { return core::abs2(z); }, "|z|^2");

  m.def(
      "mse",
      [](const PyVariable& pred, const PyVariable& target) -> PyVariable {
        if (auto* p = std::get_if<core::Variable<float>>(&pred.v))
          return wrap(nn::mse(*p, get_variable<float>(target, "target")));
        if (auto* p = std::get_if<core::Variable<double>>(&pred.v))
          return wrap(nn::mse(*p, get_variable<double>(target, "target")));
        throw py::type_error("mse: pred must be a real Variable");
      },
      py::arg("pred"), py::arg("target"), "PyTorch's MSELoss: mean of (pred - target)^2");
  m.def(
      "mean_squared_norm",
      [](const PyVariable& pred, const PyVariable& target) -> PyVariable {
        if (auto* p = std::get_if<core::Variable<float>>(&pred.v))
          return wrap(nn::mean_squared_norm(*p, get_variable<float>(target, "target")));
        if (auto* p = std::get_if<core::Variable<double>>(&pred.v))
          return wrap(nn::mean_squared_norm(*p, get_variable<double>(target, "target")));
        throw py::type_error("mean_squared_norm: pred must be a real Variable");
      },
      py::arg("pred"), py::arg("target"),
      "Mean over rows of |pred_row - target_row|^2 (the baseline's loss)");
  m.def(
      "mean_squared_modulus",
      [](const PyVariable& pred, const PyVariable& target) -> PyVariable {
        if (auto* p = std::get_if<core::Variable<cfloat>>(&pred.v))
          return wrap(nn::mean_squared_modulus(*p, get_variable<cfloat>(target, "target")));
        if (auto* p = std::get_if<core::Variable<cdouble>>(&pred.v))
          return wrap(nn::mean_squared_modulus(*p, get_variable<cdouble>(target, "target")));
        throw py::type_error("mean_squared_modulus: pred must be a complex Variable");
      },
      py::arg("pred"), py::arg("target"),
      "Mean of |pred - target|^2 over all elements (the invariant model's loss)");

  m.def("grad_enabled", &core::grad_enabled);
  m.def("storage_cache_bytes", &core::storage_cache_bytes);
  m.def("num_threads", &core::num_threads, "The library's thread count (core/thread_pool.h)");
  m.def("set_num_threads", &core::set_num_threads, py::arg("threads"),
        "Sets the library's thread count, 1..1024 (results do not depend on it); "
        "CVGNN_NUM_THREADS sets the starting value");
}

}  // namespace cvgnn::python
