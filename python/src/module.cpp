// The extension module cvgnn._cvgnn; the package's __init__.py re-exports it as `cvgnn`.
#include <cvgnn/core/error.h>

#include "bindings.h"

PYBIND11_MODULE(_cvgnn, m) {
  namespace py = pybind11;
  m.doc() = "cvgnn: complex-valued, basis-invariant graph neural networks (C++ extension)";
  // Every core::Error (bad shapes, files, configurations, non-finite values) raises cvgnn.Error,
  // a ValueError: it reports bad input, like the binding's own ValueError / TypeError checks.
  py::register_exception<cvgnn::core::Error>(m, "Error", PyExc_ValueError);
  cvgnn::python::bind_core(m);
  cvgnn::python::bind_graph(m);
  cvgnn::python::bind_nn(m);
  cvgnn::python::bind_toolkit(m);
  cvgnn::python::bind_sim(m);
}
