#include "cvgnn/nn/io/plugin.h"

#include <dlfcn.h>

#include <algorithm>
#include <exception>
#include <mutex>
#include <set>

#include "cvgnn/core/error.h"
#include "cvgnn/nn/io/model_registry.h"

namespace cvgnn::nn {
namespace {

struct Loaded {
  std::mutex mutex;
  std::set<void*> handles;  // never closed: the registry keeps the plugins' factories
  std::vector<std::string> paths;
};

Loaded& loaded() {
  static Loaded* l = new Loaded;  // never destroyed, like the registry
  return *l;
}

std::string dl_error() {
  const char* e = ::dlerror();
  return e ? e : "unknown error";
}

}  // namespace

std::vector<std::string> load_plugin(const std::string& path) {
  if (path.empty()) throw core::Error("load_plugin: the path is empty");
  Loaded& l = loaded();
  std::lock_guard lock(l.mutex);
  // RTLD_LOCAL: the plugin's own symbols stay its own; it reaches the library through its
  // dependency on libcvgnn.so, which is the copy this process already has.
  void* handle = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle) throw core::Error("load_plugin: cannot load \"" + path + "\": " + dl_error());
  if (l.handles.count(handle)) {
    ::dlclose(handle);  // drops the reference this call added; the first one stays
    return {};
  }
  auto fail = [&](const std::string& why) {
    ::dlclose(handle);
    throw core::Error("load_plugin: \"" + path + "\" " + why);
  };
  using VersionFn = int (*)();
  using RegisterFn = void (*)();
  auto version = reinterpret_cast<VersionFn>(::dlsym(handle, "cvgnn_plugin_interface_version"));
  auto enter = reinterpret_cast<RegisterFn>(::dlsym(handle, "cvgnn_register_plugin"));
  if (!version || !enter)
    fail(
        "is not a cvgnn plugin: it defines no entry point (write one with CVGNN_PLUGIN, "
        "nn/io/plugin.h)");
  if (version() != kPluginInterfaceVersion)
    fail("was built for plugin interface " + std::to_string(version()) + ", this library has " +
         std::to_string(kPluginInterfaceVersion) + " (rebuild it against this cvgnn)");
  const std::vector<std::string> before = registered_architectures();
  try {
    enter();
  } catch (const std::exception& e) {
    // Architectures registered before the failure stay registered (their code must stay loaded).
    l.handles.insert(handle);
    l.paths.push_back(path);
    throw core::Error("load_plugin: \"" + path + "\": " + e.what());
  }
  l.handles.insert(handle);
  l.paths.push_back(path);
  std::vector<std::string> added;
  const std::vector<std::string> after = registered_architectures();
  std::set_difference(after.begin(), after.end(), before.begin(), before.end(),
                      std::back_inserter(added));
  return added;
}

std::vector<std::string> loaded_plugins() {
  Loaded& l = loaded();
  std::lock_guard lock(l.mutex);
  return l.paths;
}

}  // namespace cvgnn::nn
