// libFuzzer target: the model-file reader (nn::model_file_from_json<float>).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cvgnn::fuzz::model_file_target(data, size);
  return 0;
}
