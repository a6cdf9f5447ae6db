// cvgnn.load_plugin: a user's C++ architectures (nn/io/plugin.h) in Python. The extension links
// the shared library libcvgnn.so, as the plugin does, so both use the process's one registry.
#include <cvgnn/nn/io/plugin.h>

#include "bindings.h"

namespace cvgnn::python {

void bind_plugin(py::module_& m) {
  m.def(
      "load_plugin",
      [](const py::object& path_like) {
        const auto path = py::module_::import("os").attr("fspath")(path_like).cast<std::string>();
        // dlopen would search the library path for a bare name; a name here is a file.
        const std::string file = path.find('/') == std::string::npos ? "./" + path : path;
        py::gil_scoped_release release;
        return nn::load_plugin(file);
      },
      py::arg("path"),
      "Loads a shared object of C++ architectures (built with CVGNN_PLUGIN against the "
      "installed cvgnn) and returns the architecture names it registered; they are then known "
      "to make_model, load_model and DaggerTrainer. Loading it again returns [].");
  m.def("loaded_plugins", &nn::loaded_plugins, "The plugins loaded so far, in load order");
}

}  // namespace cvgnn::python
