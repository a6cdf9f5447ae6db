// Plugins: a user's architectures compiled into a shared object and loaded at run time, so that
// a program, the Python package (cvgnn.load_plugin) and the `cvgnn` command (--plugin) all know
// them. A plugin links the shared library cvgnn::cvgnn, so it registers into the process's one
// registry (model_registry.h). It defines its entry point with CVGNN_PLUGIN:
//
//   #include <cvgnn/nn/nn.h>
//   CVGNN_PLUGIN {
//     cvgnn::nn::register_architecture<MyGAT>("my_gat");
//   }
//
// and is built as a module: add_library(my_gat MODULE my_gat.cpp), linked to cvgnn::cvgnn.
// load_plugin calls the entry point once per plugin; an exception it throws (a name registered
// twice, say) comes back as core::Error naming the plugin, never as a failure during loading.
#pragma once

#include <string>
#include <vector>

namespace cvgnn::nn {

// The interface a plugin is compiled against; load_plugin refuses another.
inline constexpr int kPluginInterfaceVersion = 1;

// Loads the shared object at `path` (dlopen: a path with a '/' is a file, a bare name is looked
// up in the library search path) and runs its entry point. Returns the architectures it
// registered, sorted. Loading the same object again returns {} and registers nothing. Throws
// core::Error naming the path when it cannot be loaded, is not a cvgnn plugin, was built for
// another plugin interface, or its entry point throws.
std::vector<std::string> load_plugin(const std::string& path);

// The plugins loaded so far, as given to load_plugin, in load order.
std::vector<std::string> loaded_plugins();

}  // namespace cvgnn::nn

// The plugin's entry point; the body follows the macro, as a function body.
#define CVGNN_PLUGIN                                                                       \
  extern "C" __attribute__((visibility("default"))) int cvgnn_plugin_interface_version() { \
    return ::cvgnn::nn::kPluginInterfaceVersion;                                           \
  }                                                                                        \
  extern "C" __attribute__((visibility("default"))) void cvgnn_register_plugin()
