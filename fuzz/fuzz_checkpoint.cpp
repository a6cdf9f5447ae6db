// libFuzzer target: the checkpoint reader (sim::validate_checkpoint_json).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::checkpoint_target(data, size);
  return 0;
}
