// A plugin whose entry point registers one architecture and then fails: registering a name the
// library already has.
#include <cvgnn/nn/nn.h>

CVGNN_PLUGIN {
  cvgnn::nn::register_architecture<cvgnn::nn::InvariantGNN>("failing_plugin_invariant");
  cvgnn::nn::register_architecture<cvgnn::nn::InvariantGNN>("invariant");
}
