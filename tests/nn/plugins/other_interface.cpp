// A plugin built for another plugin interface than the library's.
#include <cvgnn/nn/nn.h>

extern "C" __attribute__((visibility("default"))) int cvgnn_plugin_interface_version() {
  return cvgnn::nn::kPluginInterfaceVersion + 1;
}
extern "C" __attribute__((visibility("default"))) void cvgnn_register_plugin() {
  cvgnn::nn::register_architecture<cvgnn::nn::InvariantGNN>("other_interface_invariant");
}
