// libFuzzer target: model JSON from a string, as Python reads it (nn::model_from_json), and a
// forward.
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::model_json_target(data, size);
  return 0;
}
