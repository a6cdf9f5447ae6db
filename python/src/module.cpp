// The extension module cvgnn._cvgnn; the package's __init__.py re-exports it as `cvgnn`.
#include <exception>
#include <string>

#include <cvgnn/core/error.h>

#include "bindings.h"

PYBIND11_MODULE(_cvgnn, m) {
  namespace py = pybind11;
  m.doc() = "cvgnn: complex-valued, basis-invariant graph neural networks (C++ extension)";
  // Every core::Error (bad shapes, files, configurations, non-finite values) raises cvgnn.Error,
  // a ValueError: it reports bad input, like the binding's own ValueError / TypeError checks.
  static py::handle error_type =
      py::register_exception<cvgnn::core::Error>(m, "Error", PyExc_ValueError);
  // A message may quote bytes of a malformed input that are not UTF-8: they are shown as \xNN
  // escapes, where PyErr_SetString would lose the whole message.
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const cvgnn::core::Error& e) {
      const std::string what = e.what();
      PyObject* message = PyUnicode_DecodeUTF8(what.data(), static_cast<Py_ssize_t>(what.size()),
                                               "backslashreplace");
      PyErr_SetObject(error_type.ptr(), message);
      Py_XDECREF(message);
    }
  });
  cvgnn::python::bind_core(m);
  cvgnn::python::bind_graph(m);
  cvgnn::python::bind_ops(m);
  cvgnn::python::bind_nn(m);
  cvgnn::python::bind_message_passing(m);
  cvgnn::python::bind_toolkit(m);
  cvgnn::python::bind_sim(m);
  cvgnn::python::bind_tasks(m);
  cvgnn::python::bind_plugin(m);
}
